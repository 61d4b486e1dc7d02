"""Period-N orbits by multiple shooting (tbsjax.periodic.shooting_orbit).

Checked against what the shooting Newton did not make: a dense solve of the full
(N·n)² cyclic system for the condensed step, an independent solve of each segment with
another solver at a tight tolerance (Dopri8 at 1e-11) for the period-2 orbit of the
rattling 0.13 mm, 429 rpm case, Newton on P (tbsjax.periodic.periodic_orbit) for a
period-1 orbit, and, under ``stress``, jax.jacfwd of one two-revolution solve for the
period-2 multipliers.
"""

import jax
import numpy as np
import pytest

import tbsjax
from tbsjax import periodic as per
from tbsjax.model import n_states, state_scale
from tbsjax.periodic import _shooting

SCENE = tbsjax.Scene()
#: the quasi-steady fit's solver (identify.models.STEADY_SOLVER)
SOLVER = tbsjax.SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7, max_steps=400_000)
TIGHT = tbsjax.SolverConfig(name="Dopri8", rtol=1e-11, atol=1e-11, max_steps=2_000_000)
#: the stand-in data/qs_130um_429rpm: it repeats after two revolutions, not after one
P429 = tbsjax.Params.paper(clearance_mm=0.13, rpm=429, K=2e9, mu=7.83e7)
P300 = tbsjax.Params.paper(clearance_mm=0.07, rpm=300, mu=3.5e7)
N_STATES = n_states(SCENE)


def scaled(p, y):
    return np.asarray(y) / np.asarray(state_scale(SCENE, p))


#: the revolution map's own noise at this case: moving the start by 1e-10 (scaled) moves
#: P by 4e-4–2.4e-3 (the step controller at the impacts; 7e-4–1.2e-3 at 1e-9), so
#: continuity holds to ~2.5e-3 at best; 10·tol is the acceptance
TOL = 1e-3


@pytest.fixture(scope="session")
def orbit2():
    return per.shooting_orbit(P429, period=2, solver=SOLVER, settle_cycles=60, tol=TOL, max_iter=30)


def test_condensed_step_solves_the_dense_cyclic_system():
    rng = np.random.default_rng(3)
    N, n = 3, 5
    M = rng.normal(size=(N, n, n)) * 0.7
    c = rng.normal(size=(N, n))
    J = np.zeros((N * n, N * n))
    for i in range(N):
        J[i * n : (i + 1) * n, i * n : (i + 1) * n] = M[i]
        j = (i + 1) % N
        J[i * n : (i + 1) * n, j * n : (j + 1) * n] -= np.eye(n)
    dense = np.linalg.solve(J, -c.reshape(-1)).reshape(N, n)
    delta, phi = jax.jit(_shooting._condensed_step)(M, c)
    np.testing.assert_allclose(np.asarray(delta), dense, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(phi), M[2] @ M[1] @ M[0], rtol=1e-12, atol=1e-14)


def test_period_two_orbit_closes_under_an_independent_tight_solve(orbit2):
    o = orbit2
    assert o.period == 2
    assert o.status_name in ("successful", "unstable"), o.status_name
    assert float(o.residual) <= 10 * TOL
    tight = jax.jit(lambda y: per.revolution_map(P429, y, scene=SCENE, solver=TIGHT))
    y1, st1 = tight(o.states[0])
    y2, st2 = tight(o.states[1])
    assert int(st1) == 0 and int(st2) == 0
    # each segment joins the next: the Tsit5 1e-7 orbit against Dopri8 at 1e-11
    assert np.max(np.abs(scaled(P429, y1 - o.states[1]))) < 1e-2
    assert np.max(np.abs(scaled(P429, y2 - o.states[0]))) < 1e-2
    # a genuine period-2 orbit: one revolution does not close it
    assert np.max(np.abs(scaled(P429, o.states[1] - o.states[0]))) > 1.0
    # the multipliers are those of the product of the two monodromies
    m = np.abs(o.multipliers)
    assert np.all(np.diff(m) <= 1e-12) and np.isfinite(m).all()
    assert bool(o.ok) == (m[0] < 1.0)


def test_warm_start_from_the_orbit_takes_no_step(orbit2):
    o = per.shooting_orbit(P429, orbit2.states, period=2, solver=SOLVER, settle_cycles=0, tol=TOL)
    assert int(o.iterations) <= 1 and float(o.residual) <= 10 * TOL
    assert np.max(np.abs(scaled(P429, o.states - orbit2.states))) < 2e-2


def test_period_one_shooting_is_newtons_orbit():
    o = per.shooting_orbit(P300, period=1, solver=SOLVER)
    ref = tbsjax.periodic_orbit(P300, solver=SOLVER)
    assert o.ok and ref.ok
    assert np.max(np.abs(scaled(P300, o.y0 - ref.y0))) < 1e-6
    np.testing.assert_allclose(np.abs(o.multipliers[:2]), np.abs(ref.multipliers[:2]), atol=1e-4)


@pytest.mark.stress
def test_period_two_multipliers_match_jacfwd_of_p_squared(orbit2):
    """The condensed product M_1·M_0 of the segment monodromies (tangent equations
    solved with the primal) against jax.jacfwd of one two-revolution solve. The two
    solves step differently at the impacts, so on this noisy map they agree to ~8 % on a
    leading multiplier of ~1.6e3 and to 0.3 % on the next."""
    jac = jax.jit(jax.jacfwd(lambda y: per.revolution_map(P429, y, period=2, scene=SCENE, solver=SOLVER)[0]))(
        orbit2.states[0]
    )
    ref = np.sort(np.abs(np.linalg.eigvals(np.asarray(jac))))[::-1]
    np.testing.assert_allclose(np.abs(orbit2.multipliers[:2]), ref[:2], rtol=0.12)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(period=0), "period"),
        (dict(period=9), "period"),
        (dict(period=2.0), "period"),
        (dict(period=True), "period"),
        (dict(period=2, tol=0.5), "tol"),
        (dict(period=2, max_iter=0), "max_iter"),
        (dict(period=2, settle_cycles=-1), "settle_cycles"),
        (dict(period=2, y_guess=np.zeros((3, N_STATES))), "y_guess"),
        (dict(period=2, y_guess=np.full(N_STATES, np.nan)), "y_guess"),
        (dict(period=2, y_guess=np.zeros((2, N_STATES)), settle_cycles=5), "settle_cycles"),
    ],
)
def test_bad_input_names_the_field(kwargs, field):
    with pytest.raises(tbsjax.InputError, match=rf"^{field}: must"):
        per.shooting_orbit(P429, solver=SOLVER, **kwargs)


def test_implicit_solver_is_refused():
    with pytest.raises(tbsjax.InputError, match="solver"):
        per.shooting_orbit(P429, period=2, solver=tbsjax.SolverConfig(name="Kvaerno5"))
