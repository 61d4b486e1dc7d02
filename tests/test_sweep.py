"""Sweeps (tbsjax.sweeps): vmapped members equal single simulate() runs, a failing
member keeps its status without spoiling the others, CSV, grid parsing, gradients
against finite differences, and 2 devices against 1 (subprocess, stress).

Compile budget: one sweep executable (Tsit5, 1 cycle, 36 samples, chunks of 4), one
simulate() executable with the same solver, one gradient executable."""

import csv
import functools
import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import SWEEP_SOLVER_FLAGS

import tbsjax
from tbsjax.cli import main
from tbsjax.sweeps import expand_grid, parse_values
from tbsjax.sweeps._grid import execution_plan

MU_DAMPED = 3.5e7  # tests/conftest.py: impacts at 1 cm/s lose ~20% of their energy

#: max_steps is chosen so that 60 rpm (≈8.5k steps per cycle) runs out of budget while
#: 429 and 1500 rpm (≈1–2.5k) finish: one static solver, one failing member per clearance.
SOLVER = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=5000)
RUN = dict(solver=SOLVER, cycles=1, samples=36)
GRID = {"clearance_mm": "0.07,0.13", "rpm": [60, 429, 1500]}
CHUNK = 4  # 6 members -> 2 chunks, the second padded: exercises ordering and padding
SLOTS = 2  # the pool steps 2 of a chunk's 4 members at a time: exercises the refill


@pytest.fixture(scope="module")
def base():
    return tbsjax.Params.paper(mu=MU_DAMPED)


@pytest.fixture(scope="module")
def result(base):
    return tbsjax.sweep(base, grid=GRID, chunk_size=CHUNK, slots=SLOTS, **RUN)


@pytest.fixture(scope="module")
def lockstep(base):
    return tbsjax.sweep(base, grid=GRID, chunk_size=CHUNK, schedule="lockstep", **RUN)


def test_sweep_is_the_public_function():
    # tbsjax.sweep is the function (the family is the subpackage tbsjax.sweeps, so nothing
    # shadows it), the same object the subpackage's face exports
    import tbsjax.sweeps

    assert callable(tbsjax.sweep) and tbsjax.sweep is tbsjax.sweeps.sweep
    assert tbsjax.sweep.__module__ == "tbsjax.sweeps._sweep"


def test_grid_order_and_shape(result):
    assert result.grid_shape == (2, 3)
    np.testing.assert_array_equal(result.swept["clearance_mm"], [0.07] * 3 + [0.13] * 3)
    np.testing.assert_array_equal(result.swept["rpm"], [60, 429, 1500] * 2)
    assert result.timing["chunks"] == 2 and result.timing["chunk_size"] == CHUNK
    assert result.on_grid(result.eta_Md).shape == (2, 3)


def test_members_equal_single_simulate(result):
    for i in np.flatnonzero(result.ok):
        tr = tbsjax.simulate(result.member_params(i), **RUN)
        assert float(tr.params.rpm) == pytest.approx(result.swept["rpm"][i])
        assert result.delta_alpha[i] == pytest.approx(tr.delta_alpha, rel=1e-6)
        assert result.eta_Md[i] == pytest.approx(tr.eta_Md, rel=1e-6)
        assert result.max_abs_y3_ddot[i] == pytest.approx(np.max(np.abs(tr["y3_ddot"])), rel=1e-6)
        fmax = max(np.max(tr[f"Fa_{k}"]) for k in (1, 2, 3))
        assert result.max_contact_force[i] == pytest.approx(fmax, rel=1e-6)
        frac = [np.mean(tr[f"lam_{k}"]) for k in (1, 2, 3)]
        np.testing.assert_allclose(result.contact_fraction[i], frac, atol=1e-12)
        # the pool steps diffrax's solver and controller as a single solve does: the same steps
        assert int(result.steps[i]) == tr.solver.steps
        assert int(result.rejected_steps[i]) == tr.solver.rejected_steps
    # the physics the figures must show: a larger clearance tilts the shaft more
    da = result.on_grid(result.delta_alpha)
    assert np.all(da[1, 1:] > da[0, 1:])


def test_failing_member_reports_status_and_spares_others(result):
    fails = result.swept["rpm"] == 60
    assert np.array_equal(~result.ok, fails)
    assert {result.status_names[i] for i in np.flatnonzero(fails)} == {"max_steps_reached"}
    assert np.all(np.isnan(result.delta_alpha[fails])) and np.all(np.isnan(result.eta_Md[fails]))
    assert np.all(result.steps[fails] == SOLVER.max_steps)
    assert np.all(np.isfinite(result.delta_alpha[~fails]))
    assert result.n_failed == 2
    # independent confirmation: the single run of that member raises for the same reason
    with pytest.raises(tbsjax.SimulationError, match="max_steps_reached"):
        tbsjax.simulate(result.member_params(int(np.flatnonzero(fails)[0])), **RUN)


def test_order_does_not_change_results_and_values_do_not_recompile(base, result):
    given = tbsjax.sweep(base, grid=GRID, chunk_size=CHUNK, slots=SLOTS, order="given", **RUN)
    assert given.timing["compile_s"] == 0.0  # same static set-up: no new compile
    np.testing.assert_array_equal(given.steps, result.steps)
    np.testing.assert_allclose(given.eta_Md, result.eta_Md, rtol=1e-12)
    # lockstep: grid order mixes 60 rpm with 1500 rpm in a chunk; cost order groups them
    assert result.lockstep_efficiency > given.lockstep_efficiency


def test_pool_equals_lockstep_and_wastes_less(result, lockstep):
    """The pool (default) and the lockstep vmapped diffeqsolve take the same steps and give
    the same figures (the pool calls diffrax's solver and controller as its loop does);
    the pool refills a finished member's slot, so fewer slot-steps are wasted."""
    assert result.timing["schedule"] == "pool" and result.timing["slots"] == SLOTS
    assert lockstep.timing["schedule"] == "lockstep" and lockstep.timing["slots"] is None
    np.testing.assert_array_equal(result.steps, lockstep.steps)
    np.testing.assert_array_equal(result.rejected_steps, lockstep.rejected_steps)
    np.testing.assert_array_equal(result.status, lockstep.status)
    for name in ("delta_alpha", "eta_Md", "max_abs_y3_ddot", "max_contact_force"):
        np.testing.assert_allclose(getattr(result, name), getattr(lockstep, name), rtol=1e-9, equal_nan=True)
    np.testing.assert_allclose(result.contact_fraction, lockstep.contact_fraction, atol=1e-12)
    # chunk 0 holds 60 rpm (5000 steps, out of budget) beside 429 rpm (~1.5-2.5k): the
    # lockstep block of 4 idles ~40%; the pool keeps 2 slots busy but for the chunk's tail
    assert lockstep.lockstep_efficiency < 0.75
    assert result.lockstep_efficiency > lockstep.lockstep_efficiency + 0.1


#: a pool queue: the last member is padding (valid False)
POOL_RPM = [1500.0, 60.0, 429.0, 1500.0, 1500.0]


@functools.cache
def _pool():
    """run_pool of POOL_RPM with 2 slots, the budget an argument (one compile)."""
    import jax

    from tbsjax.solve import run_pool
    from tbsjax.sweeps import SWEEP_OUTPUTS
    from tbsjax.sweeps._chunk import kept_figures

    scene = tbsjax.Scene().replace(outputs=SWEEP_OUTPUTS)
    return jax.jit(
        lambda q, v, budget: run_pool(
            q,
            v,
            1.0,
            scene=scene,
            solver=SOLVER,
            samples=36,
            slots=SLOTS,
            figures=lambda raw: kept_figures(raw, ("alpha",)),
            budget=budget,
        )
    )


def _run_pool(budget):
    import jax
    import jax.numpy as jnp

    ps = [tbsjax.Params.paper(mu=MU_DAMPED, rpm=r, clearance_mm=0.13) for r in POOL_RPM]
    queue = jax.tree.map(lambda *xs: jnp.stack(xs), *ps)
    valid = jnp.array([True, True, True, True, False])
    out, stats = _pool()(queue, valid, jnp.asarray(budget, jnp.int32))
    return jax.tree.map(np.asarray, out), {k: int(v) for k, v in stats.items()}


def test_pool_figures_of_a_failed_member_and_padding():
    """Pool internals: padding (valid False) takes no steps; a member out of budget keeps
    max_steps_reached and NaN figures; the others are unaffected; every real member is
    harvested exactly once (the output row order is the queue's), and the pool ends by
    itself, well inside its default budget (a pool that refills a slot with the same
    queued member again, or never reaches the end of its queue, fails here: a member
    never started is reported budget_exhausted with 0 steps)."""
    from tbsjax.solve import BUDGET_EXHAUSTED, status_name
    from tbsjax.solve._pool import default_budget

    budget = default_budget(5, SLOTS, SOLVER.max_steps)
    out, stats = _run_pool(budget)
    steps = out["steps"]
    assert steps[4] == 0  # padding
    assert status_name(out["status"][1]) == "max_steps_reached"
    assert steps[1] == SOLVER.max_steps and np.isnan(float(out["eta_Md"][1]))
    assert steps[0] == steps[3] > 0  # the same member twice: the same steps
    assert np.all(out["ok"][[0, 2, 3]])
    assert np.all(np.isfinite(out["traces"]["alpha"][[0, 2, 3]]))
    # every live slot-step is one member step
    assert stats["live"] == int(steps[:4].sum())
    # each of the 5 queued members (padding included) harvested once, none by the budget
    assert stats["harvests"] == 5 and BUDGET_EXHAUSTED not in out["status"]
    assert stats["iterations"] < budget


def test_pool_budget_stops_a_member_that_cannot_finish():
    """A budget of batched steps that ends the pool part-way: the member that finished
    keeps its figures bit for bit, the two still running (60 rpm needs 5000 steps, 429 rpm
    is cut half-way) are written with status budget_exhausted, the steps they took and
    NaN figures, and the member never started with that status and 0 steps."""
    from tbsjax._compat import RESULT_NAMES
    from tbsjax.solve import BUDGET_EXHAUSTED, STATUS_NAMES
    from tbsjax.solve._pool import default_budget

    full, _ = _run_pool(default_budget(5, SLOTS, SOLVER.max_steps))
    s0, s2 = int(full["steps"][0]), int(full["steps"][2])
    budget = s0 + s2 // 2  # member 2 starts in member 0's slot at s0
    out, stats = _run_pool(budget)
    assert STATUS_NAMES[BUDGET_EXHAUSTED] == "budget_exhausted" and BUDGET_EXHAUSTED not in RESULT_NAMES
    assert stats["iterations"] == budget and stats["harvests"] == 3
    assert out["status"][0] == 0 and out["ok"][0]
    for k in ("delta_alpha", "eta_Md", "steps"):
        assert out[k][0] == full[k][0]
    np.testing.assert_array_equal(out["status"][1:4], [BUDGET_EXHAUSTED] * 3)
    np.testing.assert_array_equal(out["steps"][1:4], [budget, budget - s0, 0])
    assert not np.any(out["ok"][1:4]) and np.all(np.isnan(out["eta_Md"][1:4]))


def test_chunk_budget_marks_unfinished_members_and_the_sweep_goes_on(base, result, tmp_path, capsys):
    """chunk_steps=3000: in the first chunk (the cost order puts the two 60 rpm and the two
    429 rpm members there, 60 rpm first) the 60 rpm members are stopped at 3000 steps and
    the 429 rpm members never start; the second chunk (1500 rpm, ~1k steps) finishes and
    equals the unbudgeted sweep bit for bit. The CLI's --chunk-steps writes the status."""
    budgeted = tbsjax.sweep(base, grid=GRID, chunk_size=CHUNK, slots=SLOTS, chunk_steps=3000, **RUN)
    assert budgeted.timing["compile_s"] == 0.0  # the budget is an argument, not compiled in
    rpm = budgeted.swept["rpm"]
    names = np.array(budgeted.status_names)
    assert list(names[rpm == 60]) == list(names[rpm == 429]) == ["budget_exhausted"] * 2
    assert np.all(budgeted.steps[rpm == 60] == 3000) and np.all(budgeted.steps[rpm == 429] == 0)
    assert np.all(np.isnan(budgeted.eta_Md[rpm < 1000]))
    fast = rpm == 1500
    assert np.all(budgeted.ok[fast])
    for name in ("delta_alpha", "eta_Md", "steps", "status"):
        np.testing.assert_array_equal(getattr(budgeted, name)[fast], getattr(result, name)[fast])
    out = tmp_path / "b.csv"
    argv = ["sweep", "--clearance-mm", "0.07,0.13", "--rpm", "60,429,1500", "--mu", "3.5e7"]
    argv += ["--solver", "Tsit5", "--rtol", "1e-6", "--atol", "1e-6", "--max-steps", "5000"]
    argv += ["--cycles", "1", "--samples", "36", "--chunk-size", str(CHUNK), "--slots", str(SLOTS)]
    assert main(argv + ["--chunk-steps", "3000", "--quiet", "--out", str(out)]) == 0
    assert "failed members: 4 (budget_exhausted)" in capsys.readouterr().err
    with open(out) as fh:
        assert [r["status"] for r in csv.DictReader(fh)] == list(names)
    with pytest.raises(tbsjax.InputError, match="^chunk_steps: the chunk budget is the pool's"):
        tbsjax.sweep(base, grid=GRID, schedule="lockstep", chunk_steps=10, **RUN)
    with pytest.raises(tbsjax.InputError, match=r"^chunk_steps: must be an integer in \[1, "):
        tbsjax.sweep(base, grid=GRID, chunk_steps=0, **RUN)


def test_sweep_schedule_and_slots_are_checked(base):
    with pytest.raises(tbsjax.InputError, match="schedule"):
        tbsjax.sweep(base, grid={"rpm": [60]}, schedule="eager")
    with pytest.raises(tbsjax.InputError, match="slots"):
        tbsjax.sweep(base, grid={"rpm": [60]}, slots=0)
    with pytest.raises(tbsjax.InputError, match="schedule: 'pool' computes no derivatives"):
        tbsjax.sweep(base, grid={"rpm": [60]}, schedule="pool", wrt="r0")


def test_execution_plan_covers_every_member_and_deals_round_robin():
    cost = np.array([5.0, 1.0, 4.0, 3.0, 2.0])
    plan = execution_plan(cost, 5, 4, 2)
    assert plan.shape == (2, 4)
    assert set(plan.ravel()) == set(range(5))
    # chunk 0 holds the 4 costliest (0, 2, 3, 4); device 0 gets ranks 0, 2 -> members 0, 3
    np.testing.assert_array_equal(plan[0], [0, 3, 2, 4])
    np.testing.assert_array_equal(plan[1], [1, 1, 1, 1])  # padding repeats the last member
    plan2, valid = execution_plan(cost, 5, 4, 2, return_valid=True)
    np.testing.assert_array_equal(plan2, plan)
    np.testing.assert_array_equal(valid, [[True] * 4, [True, False, False, False]])


def test_cli_writes_csv_with_the_sweep_values(tmp_path, result, capsys):
    out = tmp_path / "s.csv"
    rc = main(
        [
            "sweep",
            "--clearance-mm",
            "0.07,0.13",
            "--rpm",
            "60,429,1500",
            "--mu",
            "3.5e7",
            *SWEEP_SOLVER_FLAGS,
            "--cycles",
            "1",
            "--samples",
            "36",
            "--chunk-size",
            str(CHUNK),
            "--slots",
            str(SLOTS),
            "--quiet",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    assert "6 members (2 failed)" in capsys.readouterr().out
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    header = list(rows[0])
    required = [
        "clearance_mm",
        "rpm",
        "delta_alpha_rad",
        "eta_Md_Nm",
        "max_abs_y3_ddot_m_s2",
        "max_contact_force_N",
        "contact_fraction_1",
        "contact_fraction_2",
        "contact_fraction_3",
        "steps",
        "status",
    ]
    assert header[:2] == ["clearance_mm", "rpm"]
    assert [h for h in header if h in required] == required
    assert len(rows) == 6
    for i, row in enumerate(rows):
        assert float(row["clearance_mm"]) == result.swept["clearance_mm"][i]
        assert float(row["rpm"]) == result.swept["rpm"][i]
        assert row["status"] == result.status_names[i]
        assert int(row["steps"]) == result.steps[i]
        v = float(row["eta_Md_Nm"])
        assert (math.isnan(v) and not result.ok[i]) or v == result.eta_Md[i]
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["members"] == 6 and side["failed"] == 2 and side["grid"]["rpm"] == [60, 429, 1500] * 2


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["--rpm", "60:1500"], "rpm: a range must be start:stop:count"),
        (["--rpm", "60:1500:x"], "rpm: count in start:stop:count must be an integer"),
        (["--rpm", "60,abc"], "rpm: not a number"),
        (["--rpm=-5,60"], "rpm: must be in (0, 100000] rpm"),
        (["--clearance-mm", "0.07,inf", "--rpm", "60,75"], "clearance_mm: values must be finite"),
        (["--rpm", "75"], "give at least one parameter with several values"),
        (["--param", "Kx=1,2"], "unknown sweep parameter 'Kx'"),
        (["--param", "K=-1,1e9"], "K: must be > 0"),
        (["--param", "r0=1e-4,2e-4", "--clearance-mm", "0.1"], "r0 given twice"),
    ],
)
def test_cli_bad_grid_exits_2_without_output(tmp_path, capsys, argv, msg):
    out = tmp_path / "bad.csv"
    assert main(["sweep", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tbsjax: error: ") and msg in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_parse_values():
    np.testing.assert_allclose(parse_values("x", "0.06:1.5:16"), np.linspace(0.06, 1.5, 16))
    assert parse_values("x", "0.06:1.5:16")[[0, -1]].tolist() == [0.06, 1.5]  # inclusive
    assert parse_values("x", "60,75,183,429,1500").tolist() == [60, 75, 183, 429, 1500]
    np.testing.assert_allclose(parse_values("K", "1e8:1e10:3:log"), [1e8, 1e9, 1e10])
    assert parse_values("x", 2.5).tolist() == [2.5]
    assert parse_values("x", [1, 2]).tolist() == [1.0, 2.0]
    assert parse_values("x", "3:3:1").tolist() == [3.0]
    for bad, msg in [
        ("", "empty"),
        ("1:2:0", "count"),
        ("1:2:1", "count 1 needs start == stop"),
        ("1:2:3:lin", "a range must be"),
        ("-1:2:3:log", "log range"),
        ("nan", "finite"),
        ([], "non-empty"),
    ]:
        with pytest.raises(tbsjax.InputError, match=msg):
            parse_values("x", bad)
    names, values, shape = expand_grid({"K": "1,2,3", "rpm": "60,75"})
    assert names == ["K", "rpm"] and shape == (3, 2)
    np.testing.assert_array_equal(values[:, 0], [1, 1, 2, 2, 3, 3])  # first key slowest
    with pytest.raises(tbsjax.InputError, match="r0 given twice"):
        expand_grid({"r0": [1e-4], "clearance_mm": [0.1]})


#: gradients are checked at a tight tolerance: at 1e-6 the adaptive step sequence makes
#: central differences scatter by ±2.5 % with h (docs/sweeps.md), at 1e-9 by < 0.1 %.
GRAD_SOLVER = tbsjax.SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9, max_steps=20000)


def test_gradient_through_sweep_matches_finite_differences(base, tmp_path):
    r0, h = 0.13e-3, 1e-7  # m; h = 0.08 % of r0
    g = tbsjax.sweep(
        base,
        grid={"r0": [r0 - h, r0 + h], "rpm": [429, 1500]},
        chunk_size=CHUNK,
        solver=GRAD_SOLVER,
        cycles=1,
        samples=36,
        wrt=("r0", "clearance_mm"),
        of=("delta_alpha", "eta_Md"),
    )
    assert g.ok.all()
    for fig in ("delta_alpha", "eta_Md"):
        vals = g.on_grid(getattr(g, fig))  # (2 r0, 2 rpm)
        central = (vals[1] - vals[0]) / (2 * h)
        # mean of the forward-mode derivatives at r0 ± h: the derivative at r0 to O(h²)
        ad = g.on_grid(g.gradients[(fig, "r0")]).mean(axis=0)
        np.testing.assert_allclose(ad, central, rtol=3e-3)
        assert np.all(np.abs(ad) > 100)  # not a vanishing derivative: δ_α grows with r0
        # rig units: d/d(clearance_mm) = d/dr0 · 1e-3 m/mm
        np.testing.assert_allclose(
            g.gradients[(fig, "clearance_mm")], g.gradients[(fig, "r0")] * 1e-3, rtol=1e-12
        )
    # the CLI's --grad writes the same derivatives (same compiled executable)
    out = tmp_path / "g.csv"
    assert (
        main(
            [
                "sweep",
                "--param",
                f"r0={r0 - h},{r0 + h}",
                "--rpm",
                "429,1500",
                "--mu",
                "3.5e7",
                "--solver",
                "Tsit5",
                "--rtol",
                "1e-9",
                "--atol",
                "1e-9",
                "--max-steps",
                "20000",
                "--cycles",
                "1",
                "--samples",
                "36",
                "--chunk-size",
                str(CHUNK),
                "--grad",
                "r0",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0])[:2] == ["rpm", "r0_m"]  # named flags first, then --param
    col = [float(r["d_delta_alpha_rad__d_r0_m"]) for r in rows]  # rpm slowest here
    np.testing.assert_allclose(col, g.gradients[("delta_alpha", "r0")][[0, 2, 1, 3]], rtol=1e-12)


TWO_DEVICES = textwrap.dedent("""
    import os, json, numpy as np
    import jax, tbsjax
    tbsjax.configure()  # a program of its own: the entry point configures the process
    assert jax.device_count() == 2, jax.devices()
    base = tbsjax.Params.paper(mu=3.5e7)
    solver = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=5000)
    kw = dict(grid={"clearance_mm": "0.07,0.13", "rpm": [60, 429, 1500]}, solver=solver,
              cycles=1, samples=36, chunk_size=4)
    two = tbsjax.sweep(base, **kw)
    one = tbsjax.sweep(base, devices=jax.devices()[:1], **kw)
    print(json.dumps({"devices": [two.timing["devices"], one.timing["devices"]],
                      "steps": [two.steps.tolist(), one.steps.tolist()],
                      "eta": [two.eta_Md.tolist(), one.eta_Md.tolist()],
                      "status": [two.status_names, one.status_names]}))
""")


@pytest.mark.stress
def test_two_devices_equal_one(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    proc = subprocess.run(
        [sys.executable, "-c", TWO_DEVICES],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["devices"] == [2, 1]
    assert res["steps"][0] == res["steps"][1]
    assert res["status"][0] == res["status"][1]
    np.testing.assert_allclose(
        np.array(res["eta"][0], float), np.array(res["eta"][1], float), rtol=1e-12, equal_nan=True
    )


TWO_DEVICES_DEFAULT = textwrap.dedent("""
    import json, jax, tbsjax
    tbsjax.configure()  # a program of its own: the entry point configures the process
    assert jax.device_count() == 2, jax.devices()
    kw = dict(grid={"clearance_mm": "0.07,0.13", "rpm": "75,429"}, cycles=1, samples=30,
              chunk_size=4)
    base = tbsjax.Params.paper(mu=3.5e7)
    two = tbsjax.sweep(base, **kw)
    one = tbsjax.sweep(base, devices=jax.devices()[:1], **kw)
    print(json.dumps({"steps": [two.steps.tolist(), one.steps.tolist()],
                      "eta": [two.eta_Md.tolist(), one.eta_Md.tolist()],
                      "status": [two.status_names, one.status_names]}))
""")


@pytest.mark.stress
def test_default_solver_on_two_devices(tmp_path):
    """The default fused Kvaerno5 runs under shard_map (each device its own loop); its
    members agree with one device's to what rounding can move them. A batched solve rounds
    differently, and the adaptive steps drift with it: `python tools/rounding_spread.py`
    perturbs K in the 13th digit and measures, on these members, steps moving by up to 7.1 %
    (the 429 rpm members) and η_Md by up to 0.48 %. The bounds are ~3x those: a real fault
    (another tolerance or cycle count on one device, members swapped between devices) moves
    steps by > 50 % or η by far more. One machine measured 5.6 % in steps (1410 vs 1335)."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    proc = subprocess.run(
        [sys.executable, "-c", TWO_DEVICES_DEFAULT],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["status"][0] == res["status"][1] == ["successful"] * 4
    np.testing.assert_allclose(res["steps"][0], res["steps"][1], rtol=0.2)
    np.testing.assert_allclose(res["eta"][0], res["eta"][1], rtol=1.5e-2)


def test_plots_of_a_sweep(result, tmp_path):
    from tbsjax.io import plot_eta_map, plot_merit_vs_speed
    from tbsjax.io._plots import _sweep_plane

    cl, rpm, table = _sweep_plane(result)
    assert cl.tolist() == [0.07, 0.13] and rpm.tolist() == [60, 429, 1500]
    for i, c in enumerate(cl):
        for j, r in enumerate(rpm):
            k = table[i, j]
            assert result.swept["clearance_mm"][k] == c and result.swept["rpm"][k] == r
    for fn in (plot_merit_vs_speed, plot_eta_map):  # NaN (failed) members must not break them
        path = fn(result, tmp_path / f"{fn.__name__}.png")
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(tbsjax.InputError, match="keep_traces"):
        from tbsjax.io import plot_clearance_traces

        plot_clearance_traces(result, tmp_path / "x.png")


def test_default_solver_sweeps_on_one_device():
    """The project default (fused Kvaerno5) through the sweep's pool on one device. (The
    shard_map regression on 2 devices is test_default_solver_on_two_devices, stress; the
    comparison with independent solves is tests/test_sweep_reference.py.)"""
    import tbsjax

    r = tbsjax.sweep(
        tbsjax.Params.paper(mu=3.5e7), grid={"rpm": "75,183"}, cycles=1, samples=30, chunk_size=2
    )
    assert list(r.status) == [0, 0]  # diffrax RESULTS.successful
    assert np.all(np.isfinite(r.delta_alpha)) and np.all(r.delta_alpha > 1e-3)
    # faster crank, harder first fall onto the rollers: larger torque deviation
    assert r.eta_Md[1] > r.eta_Md[0] > 0


@pytest.mark.stress
@pytest.mark.timing
def test_pool_throughput_against_a_loop_of_single_solves(base):
    """The pool's throughput on the 80-member grid (16 clearances x 5 speeds, Tsit5 1e-6, one
    cycle): the pool against a Python loop of single jitted solves of the same members,
    best of 3 interleaved rounds in CPU time. The ratios are benchmarks/sweep.py's job
    (docs/sweeps.md: 3.0-3.3x wall, 2.9-3.3x CPU); this bound only guards against losing
    the re-batching, with room for a shared CI machine. Steps equal the loop's."""
    import time

    import jax

    from tbsjax.sweeps import SWEEP_OUTPUTS, expand_grid, member_fields, member_figures

    solver = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6)
    grid = {"clearance_mm": "0.06:1.5:16", "rpm": "60,75,183,429,1500"}
    kw = dict(grid=grid, solver=solver, cycles=1, samples=90)
    scene = tbsjax.Scene().replace(outputs=SWEEP_OUTPUTS)
    names, values, _ = expand_grid(grid)
    fields = member_fields(base, names, values)
    members = [tbsjax.Params(**{k: v[i] for k, v in fields.items()}) for i in range(len(values))]
    single = (
        jax.jit(
            lambda p: member_figures(
                tbsjax.solve_cycles(p, 1.0, scene=scene, solver=solver, samples=90, adjoint="forward")
            )
        )
        .lower(members[0])
        .compile()
    )
    first = tbsjax.sweep(base, **kw)  # compiles the pool
    loop_t, pool_t = [], []  # CPU seconds of this process: other jobs do not count
    for _ in range(3):
        t0 = time.process_time()
        loop = [jax.block_until_ready(single(p)) for p in members]
        loop_t.append(time.process_time() - t0)
        t0 = time.process_time()
        res = tbsjax.sweep(base, **kw)
        pool_t.append(time.process_time() - t0)
    np.testing.assert_array_equal(res.steps, [int(o["steps"]) for o in loop])
    np.testing.assert_array_equal(res.steps, first.steps)
    assert res.timing["slots"] == 32 and res.lockstep_efficiency > 0.9
    ratio = min(loop_t) / min(pool_t)
    # docs/sweeps.md claims ≥ 3x (measured 2.9-3.3x CPU, idle); the bound is that claim less
    # 20% for a shared CI machine (a 1.5x bound could not tell 1.9x from 3x); a regression
    # to lockstep-like waste (1.0-1.2x) fails it by far
    assert ratio > 2.4, f"CPU s: pool {min(pool_t):.2f} vs loop {min(loop_t):.2f}: {ratio:.2f}x"
