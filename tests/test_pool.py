"""The pool (tbsjax.solve.run_pool) against single solves of the same members.

The pool restates diffrax's integration loop (tbsjax/_compat.py holds the rules), so a
member must take exactly the steps of its own ``solve_cycles`` and give the same figures
to rounding; its slots are refilled as members finish (the iteration count is that of
greedy list scheduling of the members' step counts), padding takes no steps, a member
out of budget keeps its status and NaN figures without touching the others.

Compile budget (default run): one pool executable and one single-solve executable
(Tsit5, 1 cycle, 36 samples); the default implicit solver's pair is a stress test.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tbsjax
from tbsjax.solve import run_pool, solve_cycles, status_name

MU_DAMPED = 3.5e7
#: 60 rpm needs ≈8.5k Tsit5 steps per cycle: out of this budget; the others finish
SOLVER = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=5000)
SAMPLES = 36
SLOTS = 2
#: queue order; the last member is padding (valid False)
RPM = [1500.0, 60.0, 429.0, 183.0, 1500.0, 1500.0]
VALID = [True, True, True, True, True, False]


def _figures(raw):
    return dict(
        steps=raw.steps,
        rejected=raw.rejected_steps,
        status=raw.status,
        ok=raw.ok,
        alpha=raw.observables["alpha"],
        y=raw.y,
        **raw.merit,
    )


def _members():
    return [tbsjax.Params.paper(mu=MU_DAMPED, rpm=r, clearance_mm=0.13) for r in RPM]


def _pool(solver, slots=SLOTS):
    queue = jax.tree.map(lambda *xs: jnp.stack(xs), *_members())
    fn = jax.jit(
        lambda q, v: run_pool(
            q, v, 1.0, scene=tbsjax.Scene(), solver=solver, samples=SAMPLES, slots=slots, figures=_figures
        )
    )
    out, stats = fn(queue, jnp.asarray(VALID))
    return jax.tree.map(np.asarray, out), {k: int(v) for k, v in stats.items()}


def _singles(solver):
    """Each member by solve_cycles (the pool steps batched=True, forward-mode loops)."""
    one = jax.jit(
        lambda p: _figures(
            solve_cycles(p, 1.0, solver=solver, samples=SAMPLES, adjoint="forward", batched=True)
        )
    )
    return [jax.tree.map(np.asarray, one(p)) for p, v in zip(_members(), VALID) if v]


def _list_schedule(steps, slots):
    """Iterations of a pool that hands each freed slot the next queued member at once."""
    free = [0] * slots
    for s in steps:
        i = int(np.argmin(free))
        free[i] += s
    return max(free)


@pytest.fixture(scope="module")
def tsit5():
    return _pool(SOLVER), _singles(SOLVER)


def _check_against_singles(out, singles):
    for j, ref in enumerate(singles):
        assert int(out["steps"][j]) == int(ref["steps"]), j
        assert int(out["rejected"][j]) == int(ref["rejected"]), j
        assert int(out["status"][j]) == int(ref["status"]), j
        if bool(ref["ok"]):
            for name in ("delta_alpha", "eta_Md"):
                np.testing.assert_allclose(out[name][j], ref[name], rtol=1e-12, atol=0)
            np.testing.assert_allclose(
                out["alpha"][j], ref["alpha"], rtol=0, atol=1e-12 * np.ptp(ref["alpha"])
            )
            np.testing.assert_allclose(out["y"][j], ref["y"], rtol=1e-12, atol=1e-15)
        else:
            assert np.all(np.isnan(out["alpha"][j])) and np.isnan(out["eta_Md"][j])


def test_members_equal_single_solves(tsit5):
    (out, _), singles = tsit5
    assert [bool(r["ok"]) for r in singles] == [True, False, True, True, True]
    _check_against_singles(out, singles)


def test_failed_member_keeps_its_status_and_budget(tsit5):
    (out, _), _ = tsit5
    assert status_name(out["status"][1]) == "max_steps_reached"
    assert int(out["steps"][1]) == SOLVER.max_steps and not bool(out["ok"][1])


def test_padding_takes_no_steps_and_duplicates_agree(tsit5):
    (out, stats), _ = tsit5
    assert int(out["steps"][5]) == 0
    assert int(out["steps"][0]) == int(out["steps"][4]) > 0  # one member twice
    np.testing.assert_array_equal(out["alpha"][0], out["alpha"][4])
    assert stats["live"] == int(out["steps"][:5].sum())  # every live slot-step a member step


def test_slots_are_refilled_as_members_finish(tsit5):
    """Iterations equal greedy list scheduling of the step counts over 2 slots; without
    the refill (a wave of 2, then the next) it would be more."""
    (out, stats), _ = tsit5
    steps = [int(s) for s in out["steps"][:5]]
    assert stats["iterations"] == _list_schedule(steps, SLOTS)
    waves = sum(max(steps[i : i + SLOTS]) for i in range(0, len(steps), SLOTS))
    assert stats["iterations"] < waves


@pytest.mark.stress
def test_default_solver_members_match_single_solves():
    """The default implicit solver (FusedKvaerno, batched form) in the pool. Its stage
    solve inverts a matrix, which XLA rounds differently batched (the pool's slots) and
    unbatched (a single solve), and the contact's impacts amplify that into different
    adaptive step sequences: measured steps 637/642, 4520/4553, 1292/1221, 2641/2659,
    δ_α within 1.6e-5 and η_Md within 5.4e-4 relative, α within 2.6e-4 of its range. So:
    statuses equal, steps within 10%, figures within the solve's accuracy (not to
    rounding), and the refill as above."""
    solver = tbsjax.SolverConfig(max_steps=5000)
    (out, stats), singles = _pool(solver, slots=3), _singles(solver)
    for j, ref in enumerate(singles):
        assert int(out["status"][j]) == int(ref["status"]), j
        if bool(ref["ok"]):
            assert abs(int(out["steps"][j]) - int(ref["steps"])) <= 0.1 * int(ref["steps"]), j
            for name in ("delta_alpha", "eta_Md"):
                np.testing.assert_allclose(out[name][j], ref[name], rtol=2e-3)
            np.testing.assert_allclose(
                out["alpha"][j], ref["alpha"], rtol=0, atol=1e-3 * np.ptp(ref["alpha"])
            )
    assert stats["iterations"] == _list_schedule([int(s) for s in out["steps"][:5]], 3)
