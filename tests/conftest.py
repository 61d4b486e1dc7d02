"""Shared fixtures. JAX compilation dominates test time, so tests share compiled
solves: use the configurations below (same scene, solver and samples hit the same
compiled executable in tbsjax.solve's in-process cache, and the persistent cache
across sessions)."""

import os

import pytest

import tbsjax

# The entry point configures the process (importing tbsjax changes nothing global):
# 64-bit mode and the persistent compilation cache (TBSJAX_CACHE_DIR, else the repo's
# .jax_cache, shared by every test session).
tbsjax.configure(
    cache_dir=os.environ.get("TBSJAX_CACHE_DIR")
    or os.path.join(os.path.dirname(__file__), "..", ".jax_cache")
)

#: Damping that makes impacts lose ~20% of their energy at 1 cm/s (docs/model.md).
MU_DAMPED = 3.5e7

#: The solver most tests share (the project default).
SOLVER = tbsjax.SolverConfig()
#: A fast explicit solver for tests whose point is physics, not the solver.
FAST = tbsjax.SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7)


@pytest.fixture(scope="session")
def paper_params():
    return tbsjax.Params.paper()


@pytest.fixture(scope="session")
def damped_params():
    return tbsjax.Params.paper(mu=MU_DAMPED)


@pytest.fixture(scope="session")
def damped_trace(damped_params):
    """Default solver, 2 cycles, 360 samples, damped contact at 0.07 mm / 75 rpm."""
    return tbsjax.simulate(damped_params, cycles=2, samples=360)


#: A tight-tolerance reference by another method (explicit, 8th order) for the damped
#: case of `damped_trace`: the same saved times, the same observation code.
REFERENCE = tbsjax.SolverConfig(name="Dopri8", rtol=1e-10, atol=1e-10, max_steps=200_000)


@pytest.fixture(scope="session")
def damped_reference(damped_params):
    """Dopri8 at rtol = atol = 1e-10 of `damped_trace`'s case (2 cycles, 360 samples):
    21,772 steps, ~12 s with its compile; agrees with scipy's DOP853 at 1e-10 on the
    same vector field to 3e-7 of each signal's range (tests/test_reference_solutions.py,
    stress)."""
    import jax

    raw = jax.jit(
        lambda pp: tbsjax.solve_cycles(
            pp, 2.0, scene=tbsjax.Scene(), solver=REFERENCE, samples=360, adjoint="forward"
        )
    )(damped_params)
    assert bool(raw.ok)
    return raw


#: Small Tsit5 sweeps of the store and cluster tests (one compile shared by both files)
SWEEP_SOLVER = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=5000)
SWEEP_KW = dict(solver=SWEEP_SOLVER, cycles=1, samples=36, chunk_size=4, slots=2)
# the same solver on the command line
SWEEP_SOLVER_FLAGS = ("--solver", "Tsit5", "--rtol", "1e-6", "--atol", "1e-6", "--max-steps", "5000")
#: Small steady sweeps (steady='periodic') of the store, cluster and steady tests: the
#: executable of one revolution per pass shared by all three files. 60 rpm needs ~8.7k
#: steps per revolution (out of this budget: a failed member); 240-300 rpm settle to
#: 1e-3 in ~8-12 revolutions, so no member is sent to Newton (no Newton compile here).
STEADY_GRID = {"clearance_mm": "0.07,0.13", "rpm": [60, 240, 270, 300]}
STEADY_KW = dict(
    solver=SWEEP_SOLVER,
    samples=36,
    chunk_size=4,
    slots=2,
    steady="periodic",
    settle_tol=1e-3,
    settle_cycles=16,
    last=2,
    max_period=2,
)
#: every per-member figure of a SweepResult
SWEEP_FIGURES = (
    "delta_alpha",
    "eta_Md",
    "max_abs_y3_ddot",
    "max_contact_force",
    "contact_fraction",
    "steps",
    "rejected_steps",
    "status",
    "ok",
)


def assert_same_sweep(a, b):
    """Two SweepResults equal member by member, bit for bit, in every figure (and every
    steady column of a steady sweep)."""
    import numpy as np

    for name in SWEEP_FIGURES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert set(a.steady) == set(b.steady)
    for name in a.steady:
        np.testing.assert_array_equal(a.steady[name], b.steady[name], err_msg=name)


def make_trace(
    channels, noise=None, *, t=None, rpm=183.0, clearance_mm=0.07, theta0=0.0, start=None, path=None
):
    """An in-memory record (identify's MeasuredTrace; no file is written) for the identify
    tests: the crank turning at `rpm` from `theta0` (θ1 = θ0 + ω t), its sidecar stating
    the condition, `noise` ({channel: σ}, SI) as its noise_std when given, and `start`
    when given (a run-up from that known state; without it the record is quasi-steady).
    `t` defaults to the run-up tests' 1 kHz grid from 1 ms (t_k = k ms, k = 1..N, N the
    channels' length); `path` to synthetic_<clearance_mm>.csv."""
    from pathlib import Path

    import numpy as np

    from tbsjax.identify.records import MeasuredTrace

    if t is None:
        t = np.arange(1, len(next(iter(channels.values()))) + 1) * 1e-3
    side = {"clearance_mm": clearance_mm, "rpm": rpm}
    if noise:
        side["noise_std"] = {tbsjax.io.column_name(c): s for c, s in noise.items()}
    if start is not None:
        side["start"] = start
    theta1 = theta0 + rpm * tbsjax.RPM * t
    return MeasuredTrace(
        Path(path or f"synthetic_{clearance_mm}.csv"), t, theta1, channels, clearance_mm, rpm, side
    )


def pytest_terminal_summary(terminalreporter):
    """Each test file's time (setup, call and teardown summed) and, under xdist, each
    worker's: the suite's budget is spent per file (``--dist loadfile`` keeps a file on
    one worker), so the file list shows where the time goes and whether both workers
    stay busy to the end. Printed with ``--durations`` (CI's log)."""
    if terminalreporter.config.getoption("durations", None) is None:
        return
    files: dict = {}
    workers: dict = {}
    for reports in terminalreporter.stats.values():
        for rep in reports:
            nodeid = getattr(rep, "nodeid", None)
            duration = getattr(rep, "duration", None)
            if not nodeid or duration is None:
                continue
            path = nodeid.split("::", 1)[0]
            files[path] = files.get(path, 0.0) + duration
            worker = getattr(rep, "node", None)
            name = getattr(getattr(worker, "gateway", None), "id", "main")
            workers[name] = workers.get(name, 0.0) + duration
    if not files:
        return
    tr = terminalreporter
    tr.write_sep("=", "time per test file (s, setup + call + teardown)")
    for path, seconds in sorted(files.items(), key=lambda kv: -kv[1]):
        tr.write_line(f"{seconds:8.1f}  {path}")
    tr.write_line(f"{sum(files.values()):8.1f}  all files")
    for name, seconds in sorted(workers.items()):
        tr.write_line(f"{seconds:8.1f}  worker {name}")
