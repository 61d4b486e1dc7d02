"""Hard cases stay numerically stable, marker `stress` (CI runs it).

The matrix and its checks live in tests/stability_matrix.py (also the table of
docs/stability.md); this module runs every case once (one compiled primal solve and
one compiled forward-mode derivative serve them all) and asserts per case:

* status successful within max_steps = 200 000 (Tsit5, rtol = atol = 1e-7);
* the saved start is the requested one (zero eccentricity: δ = −r0 exactly);
* no NaN or inf in any saved state, time or observable;
* δ_max ≤ δ_E, the depth at which one station would hold all the energy in play;
* |W − E − ΔE_mech| ≤ b × (max|W| + max|E|) at every saved time, b = stability.energy_bound:
  3e-6 at ≥ 429 rpm, 1e-4 damped at 60 rpm, 1.5e-3 elastic at 60 rpm (3-5× the measured worst);
* the directional derivative of the trace loss along (K, μ, r0) (all components
  non-zero) is finite, and on the smooth cases each component matches central
  finite differences to 2 %.

Plus: an out-of-reach case returns NaN (never inf) with status max_steps_reached, and
the command line turns it into a one-line SimulationError naming the limit and what
to change; a failure after a real solve leaves no output file.

Horizon: a quarter crank cycle per matrix case (250 ms at 60 rpm, 10 ms at 1500 rpm)
from the centred start, which covers the fall into contact, the first impacts and,
with strong damping, settling; the ≥ 50-cycle cases are at 1500 rpm where a cycle
costs ~1500 steps.
"""

from __future__ import annotations

import functools
import math
import os

import pytest

pytestmark = pytest.mark.stress

import stability_matrix as stability  # the matrix, also a script printing docs/stability.md's table

CASES = stability.all_cases()


@functools.cache
def record(case):
    return stability.run_case(case)


def test_matrix_covers_the_issue():
    """180 matrix cases (4 K × 5 r0 × 3 speeds × 3 μ), r0 = 0 exactly among them,
    ≥ 50-cycle horizons and pressed starts."""
    m = [c for c in CASES if c.family == "matrix"]
    assert len(m) == 180 and {c.r0 for c in m} == {0.0, 1e-6, 0.06e-3, 0.13e-3, 1.5e-3}
    assert max(c.cycles for c in CASES) >= 50
    assert sum(c.press > 0 for c in CASES) >= 2
    assert sum(c.smooth for c in CASES) >= 6


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_hard_case(case):
    r = record(case)
    assert r.status == "successful", f"{r.status} after {r.steps} steps"
    assert r.steps < stability.SOLVER.max_steps
    assert r.start_ok, f"start δ = {r.delta_start:g} m"
    assert r.finite and not r.any_inf
    assert r.delta_max <= r.delta_bound, f"δ_max {r.delta_max:g} m > δ_E {r.delta_bound:g} m"
    bound = stability.energy_bound(case)
    assert r.energy_rel <= bound, f"energy residual {r.energy_rel:.2e} of the work (bound {bound:g})"
    assert r.grad_finite, f"directional derivative {r.dloss}"
    if case.smooth:
        assert (r.fd_rel <= stability.FD_RTOL).all(), f"FD disagreement K/μ/r0 {r.fd_rel}"


def test_out_of_reach_is_nan_not_inf():
    """60 rpm, K = 1e11 for 50 cycles needs ~3 million steps: the shared solve stops at
    its budget with status max_steps_reached, and what it returns is NaN, never inf."""
    case = stability.Case(1e11, 1e-6, 60.0, 2.0, cycles=50, family="out-of-reach")
    r = stability.run_case(case, gradients=False)
    assert r.status == "max_steps_reached"
    assert not r.finite and not r.any_inf
    assert math.isnan(r.delta_max) and math.isnan(r.loss)


# --- the command line with a real solve ----------------------------------------------------


def _listing(d):
    return sorted(os.path.relpath(os.path.join(r, f), d) for r, ds, fs in os.walk(d) for f in fs + ds)


def test_cli_real_solve_failures_leave_nothing(tmp_path, capsys, monkeypatch):
    """One compile (same scene, solver, samples) serves three runs: over the step budget
    (SimulationError, exit 2), a write that fails after a successful solve (exit 2), and
    the control that writes its three files."""
    from tbsjax.cli import main
    from tbsjax.io import _plots as plots

    base = [
        "simulate",
        "--solver",
        "Tsit5",
        "--max-steps",
        "4000",
        "--rpm",
        "1500",
        "--samples",
        "16",
        "--out",
        str(tmp_path / "run.csv"),
    ]
    (tmp_path / "keep.txt").write_text("unrelated\n")
    before = _listing(tmp_path)

    assert main(base + ["--cycles", "40"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "max_steps_reached" in err and "max_steps=4000" in err and "raise SolverConfig(max_steps" in err
    assert _listing(tmp_path) == before

    real_plot = plots.plot_trace

    def full_disk(trace, path, **kw):
        real_plot(trace, path, **kw)  # the PNG temporary is complete, then the disk fills
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "plot_trace", full_disk)
    assert main(base + ["--cycles", "1"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        f"tbsjax: error: --out: cannot write '{tmp_path / 'run.csv'}': No space left on device"
    ]
    assert _listing(tmp_path) == before

    monkeypatch.setattr(plots, "plot_trace", real_plot)
    assert main(base + ["--cycles", "1"]) == 0, capsys.readouterr().err
    assert _listing(tmp_path) == sorted(before + ["run.csv", "run.json", "run.png"])
