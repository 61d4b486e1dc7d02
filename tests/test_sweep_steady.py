"""Settled behaviour of every member: sweep(steady='periodic').

Default run (the shared small steady sweep of conftest, one compiled revolution per
pass): members settle in the pool until their state repeats, each chunk in the run
phase of every sweep; a failed member keeps its status and NaN figures; the chunk budget
stops what cannot finish and the sweep goes on; the label rules; the arguments.

Stress (the periodic default solver, Tsit5 1e-6 with 200k steps): the reference is the
settling sweep after 30 revolutions of the same members (at 0.07 mm, μ = 3.5e7 and
300-310 rpm the orbit's largest Floquet multiplier is ~0.25, so 30 revolutions leave
0.25^30 ≈ 1e-18 of the start's transient). Settled members must give its figures to
the settling tolerance, members sent to the batched Newton to the solver's accuracy with
the multipliers tbsjax.periodic_orbit finds for them one by one, and a rattling member
(360 rpm, different figures every revolution) is labelled 'not periodic' with a spread.
"""

import csv

import numpy as np
import pytest
from conftest import STEADY_GRID, STEADY_KW

import tbsjax
from tbsjax.cli import main
from tbsjax.periodic import DEFAULT_SOLVER

MU_DAMPED = 3.5e7
GRID = {"clearance_mm": [0.07], "rpm": [300, 310, 360]}
KW = dict(solver=DEFAULT_SOLVER, samples=36)


@pytest.fixture(scope="module")
def base():
    return tbsjax.Params.paper(mu=MU_DAMPED)


@pytest.fixture(scope="module")
def small(base):
    return tbsjax.sweep(base, grid=STEADY_GRID, **STEADY_KW)


def test_members_settle_in_the_pool_and_a_failed_one_keeps_its_status(small):
    st, rpm = small.steady, small.swept["rpm"]
    assert small.timing["chunks"] == 2 and small.timing["schedule"] == "pool"
    assert small.timing["paths"] == {"settled": 6, "newton": 0, "unsettled": 0, "failed": 2}
    assert small.timing["newton_tried"] == 0
    slow = rpm == 60  # ~8.7k steps per revolution: out of the 5000-step budget
    assert set(np.array(small.status_names)[slow]) == {"max_steps_reached"}
    assert np.all(np.isnan(small.eta_Md[slow])) and list(st["label"][slow]) == ["not periodic"] * 2
    good = ~slow
    assert list(st["label"][good]) == ["periodic"] * 6 and list(st["source"][good]) == ["settling"] * 6
    # settled to 1e-3 state scales over the last two revolutions: the two reported
    # revolutions agree to a few 1e-4 of their figures, and the settling took 6-20
    # revolutions, more at the higher speeds (whose multipliers are larger)
    assert np.all(st["delta_alpha_spread"][good] < 3e-3 * small.delta_alpha[good])
    assert np.all(st["eta_Md_spread"][good] < 3e-3 * small.eta_Md[good])
    np.testing.assert_allclose(st["strobe_alpha"][good, 0], st["strobe_alpha"][good, 1], rtol=3e-3)
    revs = small.on_grid(st["revolutions"])
    assert np.all((revs[:, 1:] >= 4) & (revs[:, 1:] <= 16))
    assert np.all(revs[:, 3] >= revs[:, 1])
    # the contraction per revolution estimates |m|max: small, growing with the speed
    c = small.on_grid(st["contraction"])[:, 1:]
    assert np.all((c > 0) & (c < 0.8))
    assert np.all(np.isnan(st["max_multiplier"]))  # no member was shot
    # steps: every revolution's, summed (measured 2.8-3.4k per revolution at these speeds)
    assert np.all(small.steps[good] > 2000 * st["revolutions"][good])


def test_chunk_budget_stops_what_cannot_finish_and_the_sweep_goes_on(base, small):
    """A budget of 50k batched steps per chunk: the first chunk (60 and 240 rpm: the 60
    rpm members fail after 5000 steps, the 240 rpm ones settle within ~35k iterations of
    its 2 slots) is not or barely touched, the second (270 and 300 rpm, ~70k iterations)
    is stopped: every member is either the unbudgeted sweep's, bit for bit, or reported
    budget_exhausted with NaN figures, and both chunks are written."""
    res = tbsjax.sweep(base, grid=STEADY_GRID, chunk_steps=50_000, **STEADY_KW)
    assert res.timing["compile_s"] == 0.0  # the budget is an argument of the executable
    assert res.timing["chunks_run"] == 2
    rpm = res.swept["rpm"]
    cut = np.array(res.status_names) == "budget_exhausted"
    assert np.all(cut[rpm == 300]) and not np.any(cut[rpm == 60])
    for name in ("delta_alpha", "eta_Md", "steps", "status"):
        np.testing.assert_array_equal(getattr(res, name)[~cut], getattr(small, name)[~cut])
    assert np.all(np.isnan(res.eta_Md[cut])) and not np.any(res.ok[cut])
    assert list(res.steady["path"][cut]) == ["failed"] * int(cut.sum())


def test_cli_steady_columns(tmp_path, small):
    out = tmp_path / "p.csv"
    argv = ["sweep", "--clearance-mm", "0.07,0.13", "--rpm", "60,240,270,300", "--mu", "3.5e7"]
    argv += ["--solver", "Tsit5", "--rtol", "1e-6", "--atol", "1e-6", "--max-steps", "5000"]
    argv += ["--samples", "36", "--chunk-size", "4", "--slots", "2", "--steady", "periodic"]
    argv += ["--settle-tol", "1e-3", "--settle-cycles", "16", "--last", "2", "--max-period", "2"]
    assert main(argv + ["--quiet", "--out", str(out)]) == 0
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert [r["steady"] for r in rows] == list(small.steady["label"])
    assert [r["steady_path"] for r in rows] == list(small.steady["path"])
    assert [float(r["eta_Md_Nm"]) for r in rows] == pytest.approx(list(small.eta_Md), nan_ok=True, rel=0)
    assert [int(r["settling_revolutions"]) for r in rows] == list(small.steady["revolutions"])
    assert {"alpha_strobe_2_rad", "Md_dev_strobe_2_Nm", "max_abs_multiplier", "contraction"} <= set(rows[0])
    assert not (tmp_path / "p.store").exists()  # removed once the outputs are written


@pytest.fixture(scope="module")
def shooting(base):
    return tbsjax.sweep(base, grid=GRID, steady="periodic", max_period=1, last=2, **KW)


@pytest.fixture(scope="module")
def settled(base):
    return tbsjax.sweep(base, grid=GRID, cycles=30, **KW)


@pytest.mark.stress
def test_settled_members_equal_the_settled_reference(shooting, settled):
    st = shooting.steady
    assert list(st["label"]) == ["periodic", "periodic", "not periodic"]
    assert list(st["path"]) == ["settled", "settled", "unsettled"]
    per = st["label"] == "periodic"
    # settled to 1e-4 state scales: the figures to ~1e-5 (measured 3e-6)
    np.testing.assert_allclose(shooting.delta_alpha[per], settled.delta_alpha[per], rtol=5e-5)
    np.testing.assert_allclose(shooting.eta_Md[per], settled.eta_Md[per], rtol=5e-5)
    assert np.all(st["delta_alpha_spread"][per] < 1e-4 * shooting.delta_alpha[per])
    # the contraction estimate against the orbit's |m|max (0.24-0.25, test_periodic.py)
    assert np.all((st["contraction"][per] > 0.1) & (st["contraction"][per] < 0.5))
    # the rattling member: not settled in 20 revolutions, Newton fails, its revolutions differ
    assert st["orbit_status"][2] == "not_converged" and np.isnan(st["max_multiplier"][2])
    assert shooting.ok[2] and st["delta_alpha_spread"][2] > 0.01 * shooting.delta_alpha[2]
    assert abs(shooting.delta_alpha[2] / settled.delta_alpha[2] - 1) < 0.5


@pytest.mark.stress
def test_members_sent_to_newton_are_shot_batched(base, settled):
    """settle_cycles=5: 300 and 310 rpm (which settle in ~12 revolutions) go to the
    batched Newton after 5; their orbits give the settled figures to the solver's accuracy
    and the multipliers of tbsjax.periodic_orbit (one member at a time, from its own 5
    settled revolutions), then 2 revolutions are observed in the pool."""
    res = tbsjax.sweep(base, grid=GRID, steady="periodic", max_period=1, last=2, settle_cycles=5, **KW)
    st = res.steady
    assert list(st["path"]) == ["newton", "newton", "unsettled"]
    assert list(st["source"][:2]) == ["shooting"] * 2 and list(st["label"][:2]) == ["periodic"] * 2
    assert res.timing["newton_tried"] == 3 and list(st["revolutions"]) == [5, 5, 5]
    np.testing.assert_allclose(res.delta_alpha[:2], settled.delta_alpha[:2], rtol=2e-5)
    np.testing.assert_allclose(res.eta_Md[:2], settled.eta_Md[:2], rtol=2e-5)
    for i in range(2):
        orbit = tbsjax.periodic_orbit(res.member_params(i), max_period=1)
        assert orbit.status_name == "successful"
        np.testing.assert_allclose(st["max_multiplier"][i], float(orbit.max_multiplier), rtol=1e-3)
    assert np.all(st["delta_alpha_spread"][:2] < 1e-6 * res.delta_alpha[:2])


def test_steady_arguments_are_checked(base, tmp_path, capsys):
    grid = {"rpm": [300, 310]}
    for kwargs, msg in [
        (dict(steady="shooting"), "^steady:"),
        (dict(steady="periodic"), "^solver: steady='periodic' needs an explicit"),  # Kvaerno5
        (dict(steady="periodic", keep_traces=("alpha",), **KW), "^keep_traces: not available"),
        (dict(steady="periodic", wrt="r0", **KW), "^wrt: not available"),
        (dict(steady="periodic", schedule="lockstep", **KW), "^schedule: steady='periodic' settles in"),
        (
            dict(steady="periodic", last=4, settle_cycles=4, **KW),
            r"^settle_cycles: must be at least last \+ 1",
        ),
        (dict(steady="periodic", settle_tol=0.0, **KW), r"^settle_tol: must be a number in \[1e-12, 1\]"),
        (dict(steady="periodic", max_newton=0, **KW), r"^max_newton: must be an integer in \[1, 1000\]"),
    ]:
        with pytest.raises(tbsjax.InputError, match=msg):
            tbsjax.sweep(base, grid=grid, **kwargs)
    argv = ["sweep", "--rpm", "300,310", "--solver", "Tsit5", "--steady", "periodic"]
    assert main(argv + ["--settle-cycles", "1", "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tbsjax: error: settle_cycles: must be at least") and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_minimal_period_of_strobe_samples():
    """The label's period from the revolutions observed: a shot period-2 orbit whose
    revolutions coincide is period 1; a settled member whose samples repeat is periodic;
    a drifting one is not; too few revolutions keep the shot period."""
    from tbsjax.sweeps._steady import minimal_period, period_label

    a, b = 5e-3, 4e-3
    d = np.array([0.1, -0.2, 0.1, -0.2])
    assert minimal_period([a, b, a, b], d, 4, 1e-6, found=2) == 2
    assert minimal_period([a, a, a, a], [0.1] * 4, 4, 1e-6, found=2) == 1
    assert minimal_period([a, a * (1 + 1e-5), a, a], [0.1] * 4, 4, 1e-4) == 1  # settled
    assert minimal_period([a, a * (1 + 1e-3), a, a], [0.1] * 4, 4, 1e-4) == 0  # rattling
    assert minimal_period([a, b, a * 0.9, b * 1.1], d, 4, 1e-4) == 0
    assert minimal_period([a, b], d[:2], 4, 1e-6, found=3) == 3
    assert minimal_period([np.nan, a], d[:2], 4, 1e-6) == 0
    assert [period_label(n) for n in (0, 1, 2)] == ["not periodic", "periodic", "period-2"]


def test_settled_period_needs_the_repeat_over_the_reported_revolutions():
    """Column p of the counts: how many revolutions running started where the one p
    earlier started. With last = 4, period 1 needs 4 such revolutions, period 2 needs 3
    (the 4 reported revolutions repeat with period 2), and the smaller period wins."""
    from tbsjax.sweeps._steady import settled_period

    counts = np.array(
        [
            [0, 4, 0],  # period 1 over 4 revolutions
            [0, 3, 0],  # not yet
            [0, 0, 3],  # period 2
            [0, 5, 5],  # both: the smaller
            [0, 0, 2],
        ]
    )
    np.testing.assert_array_equal(settled_period(counts, 4), [1, 0, 2, 1, 0])
    np.testing.assert_array_equal(settled_period(counts, 1), [1, 1, 2, 1, 2])
