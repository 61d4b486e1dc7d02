"""Periodic steady states (tbsjax.periodic).

Every number is checked against something the Newton solver did not make: settling
by simulation (the orbit it converges to, and its contraction rate per revolution),
central finite differences of the map and of the orbit, a plain solve without
sensitivities, and separate unbatched solves. The default run shares one compiled
Newton (default solver Tsit5 1e-6, N = 1); heavier checks are marked ``stress``.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tbsjax
from tbsjax import periodic as per
from tbsjax.model import state_scale
from tbsjax.periodic import _orbit
from tbsjax.solve import initial_y

MU_DAMPED = 3.5e7  # tests/conftest.py: impacts at 1 cm/s lose ~20% of their energy
SCENE = tbsjax.Scene()
SOLVER = per.DEFAULT_SOLVER  # Tsit5 1e-6, the quasi-steady fit's solver
SETTLE = 30  # revolutions of the settling reference (|m| 0.24: 0.24^12 ~ 1e-7 already)
TIGHT = tbsjax.SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9)
TS = 8  # save times over one revolution for the sensitivity checks


def scaled(p, y):
    return np.asarray(y) / np.asarray(state_scale(SCENE, p))


@pytest.fixture(scope="session")
def p300():
    return tbsjax.Params.paper(clearance_mm=0.07, rpm=300, mu=MU_DAMPED)


@pytest.fixture(scope="session")
def p183():
    return tbsjax.Params.paper(clearance_mm=0.13, rpm=183, mu=MU_DAMPED)


@pytest.fixture(scope="session")
def orbit300(p300):
    return tbsjax.periodic_orbit(p300)


@pytest.fixture(scope="session")
def orbit183(p183):
    return tbsjax.periodic_orbit(p183)


@pytest.fixture(scope="session")
def settled300(p300):
    """States after each of SETTLE revolutions from the paper's centred start."""
    fn = jax.jit(lambda p, y: per.settle(p, y, SETTLE, scene=SCENE, solver=SOLVER, save_each=True))
    ys, status = fn(p300, initial_y(p300, SCENE))
    assert int(status) == 0
    return np.asarray(ys)


@pytest.fixture(scope="session")
def map_fn():
    return jax.jit(lambda p, y: per.revolution_map(p, y, scene=SCENE, solver=SOLVER)[0])


def test_orbit_is_a_fixed_point(p300, orbit300, map_fn):
    o = orbit300
    assert o.ok and o.status_name == "successful" and int(o.period) == 1
    assert float(o.residual) < 1e-7
    assert 1 <= int(o.newton_iterations) <= 5
    # the map evaluated independently of Newton (plain solve, no sensitivities)
    r = np.max(np.abs(scaled(p300, map_fn(p300, o.y0) - o.y0)))
    assert r < 1e-7


def test_orbit_is_where_settling_goes(orbit300, settled300, p300):
    """The settled simulation approaches the orbit at the rate of the largest
    multiplier: d_k = ‖y_k − y*‖ falls like |m|^k until the solver's noise floor."""
    d = np.max(np.abs(scaled(p300, settled300 - orbit300.y0)), axis=1)
    assert d[-1] < 2e-6  # the noise floor of settling at Tsit5 1e-6 is ~3e-7
    assert d[0] > 1.0  # a real transient, not a start at the orbit
    k = np.arange(1, SETTLE + 1)
    use = d > 1e-5  # above the noise floor
    assert use.sum() >= 6
    rate = np.exp(np.polyfit(k[use], np.log(d[use]), 1)[0])
    m_max = float(np.max(np.abs(orbit300.multipliers)))
    assert 0.1 < m_max < 0.6
    assert abs(rate - m_max) < 0.25 * m_max, (rate, m_max)


def test_multipliers_match_finite_difference_jacobian(p300, orbit300, map_fn):
    n = orbit300.y0.shape[0]
    s = np.asarray(state_scale(SCENE, p300))
    h = 1e-3  # of the state scales: far above the map's noise (~1e-8), contact-linear
    J = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h * s[j]
        J[:, j] = (
            (np.asarray(map_fn(p300, orbit300.y0 + e)) - np.asarray(map_fn(p300, orbit300.y0 - e)))
            / (2 * h)
            / s
        )
    J_sens = np.asarray(
        jax.jit(jax.jacfwd(lambda y: per.revolution_map(p300, y, scene=SCENE, solver=SOLVER)[0]))(orbit300.y0)
    )
    J_sens = J_sens * s[None, :] / s[:, None]  # scaled, like J
    assert np.max(np.abs(J_sens - J)) < 1e-4 * max(1.0, np.max(np.abs(J)))
    m_fd = np.sort(np.abs(np.linalg.eigvals(J)))[::-1]
    m = np.sort(np.abs(np.asarray(orbit300.multipliers)))[::-1]
    np.testing.assert_allclose(m[:4], m_fd[:4], atol=1e-4)


def test_second_speed_stable_orbit(orbit183):
    """0.13 mm at 183 rpm: a stable orbit with a complex pair of multipliers."""
    o = orbit183
    assert o.ok and int(o.period) == 1 and float(o.residual) < 1e-7
    m = np.asarray(o.multipliers)
    assert 0.05 < abs(m[0]) < 0.9 and abs(m[0].imag) > 0 and np.isclose(m[0], np.conj(m[1]))


def test_sensitivities_match_finite_differences(p300, orbit300):
    """flow_with_sensitivities against central differences of plain solves, at Tsit5
    1e-9: there the flow is smooth to ~1e-11 of the state scales (at 1e-6 only to
    ~1e-8, as step decisions move with y: differences would measure that noise)."""
    ts = p300.period * jnp.arange(1, TS + 1) / TS
    wrt = ("K", "mu", "omega", "r0")
    ys, dy0, dp, status = jax.jit(
        lambda p, y: per.flow_with_sensitivities(p, y, ts, scene=SCENE, solver=TIGHT, wrt=wrt)
    )(p300, orbit300.y0)
    assert int(status) == 0
    flow_fn = jax.jit(lambda p, y: per.flow(p, y, ts, scene=SCENE, solver=TIGHT)[0])
    # error control on the primal only: the same steps, hence the same states, as a
    # plain solve (a norm over the sensitivities too would move them by ~1e-10)
    plain = np.asarray(flow_fn(p300, orbit300.y0))
    assert np.max(np.abs(scaled(p300, np.asarray(ys) - plain))) < 1e-12
    s = np.asarray(state_scale(SCENE, p300))
    n = s.size
    for j in (0, 1, 3, 4):  # θ2, α and their rates (β stays 0 by symmetry, ζ = 0)
        e = np.zeros(n)
        e[j] = 1e-3 * s[j]
        fd = (np.asarray(flow_fn(p300, orbit300.y0 + e)) - np.asarray(flow_fn(p300, orbit300.y0 - e))) / (
            2 * e[j]
        )
        err = np.max(np.abs((np.asarray(dy0)[:, :, j] - fd) / s))
        assert err < 1e-4 * np.max(np.abs(fd / s)), (j, err)
    for name, rel in (("K", 1e-5), ("mu", 1e-3), ("omega", 1e-6), ("r0", 1e-5)):
        v = float(getattr(p300, name))
        h = rel * v
        fd = (
            np.asarray(flow_fn(p300.replace(**{name: v + h}), orbit300.y0))
            - np.asarray(flow_fn(p300.replace(**{name: v - h}), orbit300.y0))
        ) / (2 * h)
        err = np.max(np.abs((np.asarray(dp[name]) - fd) / s))
        assert err < 1e-4 * np.max(np.abs(fd / s)), (name, err)


def test_orbit_derivative_matches_finite_differences(p300, orbit300):
    """dy*/d(log K, log μ) by the implicit function theorem (optimistix ImplicitAdjoint
    over the custom-JVP map) against central differences of fresh Newton solves from
    the same warm start (the compiled solve periodic_orbit itself uses)."""
    fixed = _orbit._compiled_fixed(SCENE, SOLVER, 1, per.default_tol(SOLVER), 10)
    y_guess = jnp.asarray(orbit300.y0)

    def y_star(log_k, log_mu):
        p = p300.replace(K=p300.K * jnp.exp(log_k), mu=p300.mu * jnp.exp(log_mu))
        return per.periodic_orbit_fixed(p, y_guess, scene=SCENE, solver=SOLVER).y0

    dk, dmu = jax.jit(jax.jacfwd(y_star, argnums=(0, 1)))(0.0, 0.0)
    s = np.asarray(state_scale(SCENE, p300))
    for d, name, h in ((dk, "K", 1e-3), (dmu, "mu", 1e-2)):
        v = float(getattr(p300, name))
        plus, minus = (fixed(p300.replace(**{name: v * np.exp(sign * h)}), y_guess) for sign in (1, -1))
        assert bool(plus.ok) and bool(minus.ok)
        fd = (np.asarray(plus.y0) - np.asarray(minus.y0)) / (2 * h) / s
        err = np.max(np.abs(np.asarray(d) / s - fd))
        assert err <= 1e-3 * np.max(np.abs(fd)), (name, err, np.max(np.abs(fd)))
        # the same by one sensitivity solve at the orbit (no differentiation of Newton)
        sens, jac, status = jax.jit(
            lambda p, y: per.orbit_sensitivities(p, y, scene=SCENE, solver=SOLVER, wrt=("K", "mu"))
        )(p300, y_guess)
        assert int(status) == 0
        err = np.max(np.abs(np.asarray(sens[name]) * v / s - fd))
        assert err <= 1e-3 * np.max(np.abs(fd)), (name, err, np.max(np.abs(fd)))
        m = np.sort(np.abs(np.linalg.eigvals(np.asarray(jac))))[::-1]
        np.testing.assert_allclose(m[:2], np.abs(orbit300.multipliers[:2]), atol=1e-6)


def test_tangents_along_given_directions_match_diffrax_forward_mode(p300, orbit300):
    """flow_with_tangents along two mixed directions (initial state and K, μ, ω) against
    jax.jvp through a plain diffrax solve in forward mode (diffrax differentiates its own
    steps: another implementation), and monodromy against jax.jacfwd of it."""
    ts = p300.period * jnp.arange(1, TS + 1) / TS
    rng = np.random.default_rng(0)
    s = np.asarray(state_scale(SCENE, p300))
    dy0 = rng.standard_normal((2, s.size)) * s
    dtheta = {"K": jnp.array([p300.K, 0.0]), "mu": jnp.array([0.0, p300.mu]), "omega": jnp.array([0.0, 1.0])}
    ys, dys, status = jax.jit(
        lambda p, y: per.flow_with_tangents(p, y, ts, dy0, dtheta, scene=SCENE, solver=SOLVER)
    )(p300, orbit300.y0)
    assert int(status) == 0 and dys.shape == (TS, 2, s.size)

    def plain(y, k, mu, omega):
        q = p300.replace(K=k, mu=mu, omega=omega)
        return tbsjax.solve_cycles(
            q, 1.0, scene=SCENE, solver=SOLVER, samples=2, t_save=ts, y0=y, adjoint="forward"
        ).y

    primals = (orbit300.y0, p300.K, p300.mu, p300.omega)
    for j in range(2):
        tangent = (dy0[j], dtheta["K"][j], dtheta["mu"][j], dtheta["omega"][j])
        want = jax.jit(lambda *a: jax.jvp(plain, primals, a)[1])(*tangent)
        err = np.max(np.abs((np.asarray(dys[:, j]) - np.asarray(want)) / s))
        assert err <= 1e-9 * np.max(np.abs(np.asarray(want) / s)), (j, err)
    y1, jac, dp, status = jax.jit(
        lambda p, y: per.monodromy(p, y, {"omega": jnp.ones(1)}, scene=SCENE, solver=SOLVER)
    )(p300, orbit300.y0)
    J_ad = jax.jit(jax.jacfwd(lambda y: plain(y, p300.K, p300.mu, p300.omega)[-1]))(orbit300.y0)
    assert np.max(np.abs((np.asarray(jac) - np.asarray(J_ad)) * s[None, :] / s[:, None])) < 1e-9
    # ∂P/∂ω includes the move of the revolution's end T = 2π/ω (central differences)
    h = 1e-4 * float(p300.omega)
    rev = jax.jit(lambda p: per.revolution_map(p, orbit300.y0, scene=SCENE, solver=SOLVER)[0])
    fd = (
        np.asarray(rev(p300.replace(omega=p300.omega + h)))
        - np.asarray(rev(p300.replace(omega=p300.omega - h)))
    ) / (2 * h)
    assert np.max(np.abs((np.asarray(dp[:, 0]) - fd) / s)) < 1e-3 * np.max(np.abs(fd / s))


def test_chord_with_the_callers_monodromy(p300, orbit300):
    """From a warm start off the orbit, the chord with the caller's monodromy (the orbit's)
    and with its own (at the start) converges to Newton's orbit; with a monodromy far off
    its steps overshoot and it stops as not_converged (a fresh Newton is due)."""
    _, jac, _, _ = jax.jit(lambda p, y: per.monodromy(p, y, scene=SCENE, solver=SOLVER))(p300, orbit300.y0)
    s = np.asarray(state_scale(SCENE, p300))
    start = jnp.asarray(orbit300.y0 + 1e-3 * s)
    kw = dict(scene=SCENE, solver=SOLVER, method="chord", multipliers=False)
    chord = jax.jit(lambda p, y, m: per.periodic_orbit_fixed(p, y, monodromy_guess=m, **kw))
    own = jax.jit(lambda p, y: per.periodic_orbit_fixed(p, y, **kw))(p300, start)
    for o in (chord(p300, start, jac), own):
        assert bool(o.ok) and int(o.period) == 1 and 1 <= int(o.newton_iterations) <= 5
        assert float(o.residual) <= 10 * per.default_tol(SOLVER)
        assert np.max(np.abs(scaled(p300, o.y0 - orbit300.y0))) < 1e-6
    bad = chord(p300, start, 0.9 * jnp.eye(jac.shape[0]))  # steps 10× too long: diverges
    assert not bool(bad.ok) and bad.status_name == "not_converged" and int(bad.period) == 0


def test_one_status_enumeration(p300):
    """Every status in tbsjax is a code of tbsjax.solve.STATUS_NAMES: diffrax's results
    by their own codes, then the fixed-point outcomes; names and codes one-to-one."""
    import diffrax

    from tbsjax.solve import NOT_CONVERGED, STATUS, STATUS_NAMES, UNSTABLE

    for name, item in diffrax.RESULTS._name_to_item.items():
        assert STATUS_NAMES[int(item._value)] == name
    assert STATUS_NAMES[0] == "successful"
    assert STATUS["not_converged"] == NOT_CONVERGED and STATUS["unstable"] == UNSTABLE
    assert len(STATUS) == len(STATUS_NAMES)
    # a solver failure inside the orbit search is reported by the solver's own name
    starved = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=10)
    o = tbsjax.periodic_orbit(p300, solver=starved, settle_cycles=0, max_period=1)
    assert not o.ok and o.status_name == "max_steps_reached"


def test_not_periodic_gets_a_status_not_an_exception():
    """The paper's μ = 2 at 429 rpm rattles (docs/model.md): no stable orbit."""
    p = tbsjax.Params.paper(rpm=429)  # μ = 2: practically undamped impacts
    o = tbsjax.periodic_orbit(p, max_period=1)
    assert not o.ok
    assert o.status_name in ("not_converged", "unstable")
    if o.status_name == "unstable":
        assert float(np.max(np.abs(o.multipliers))) > 1.0 and int(o.period) == 1
    else:
        assert int(o.period) == 0 and np.all(np.isnan(o.multipliers))


def test_vmap_two_parameter_sets(p300, p183, orbit300, orbit183):
    batch = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), p300, p183)
    guesses = jnp.stack([orbit300.y0, orbit183.y0])
    fn = jax.jit(jax.vmap(lambda p, y: per.periodic_orbit_fixed(p, y, scene=SCENE, solver=SOLVER)))
    out = fn(batch, guesses)
    assert np.all(np.asarray(out.ok))
    for i, (p, o) in enumerate(((p300, orbit300), (p183, orbit183))):
        assert np.max(np.abs(scaled(p, out.y0[i] - o.y0))) < 1e-7
        np.testing.assert_allclose(np.abs(out.multipliers[i]), np.abs(o.multipliers), atol=1e-5)


def test_changing_parameters_does_not_recompile(p300, orbit300):
    fixed = _orbit._compiled_fixed(SCENE, SOLVER, 1, per.default_tol(SOLVER), 10, "newton")
    settle = _orbit._compiled_settle(SCENE, SOLVER)
    before = fixed._cache_size(), settle._cache_size()
    o = tbsjax.periodic_orbit(
        p300.replace(K=1.5e9, mu=3e7, r0=0.071e-3), y_guess=orbit300.y0, settle_cycles=1
    )
    assert (fixed._cache_size(), settle._cache_size()) == before
    assert o.ok
    # a stiffer contact moves the orbit (the parameter is really used)
    assert np.max(np.abs(scaled(p300, o.y0 - orbit300.y0))) > 1e-3


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(scene=tbsjax.Scene(energy_audit=True)), "energy_audit"),
        (dict(scene=tbsjax.Scene(drive="motor")), "drive"),
        (dict(scene=tbsjax.Scene(joint="ideal")), "joint"),
        (dict(settle_cycles=-1), "settle_cycles"),
        (dict(max_period=0), "max_period"),
        (dict(tol=0.5), "tol"),
        (dict(y_guess=np.zeros(3)), "y_guess"),
    ],
)
def test_bad_input_names_the_field(p300, kwargs, field):
    with pytest.raises(tbsjax.InputError, match=f"^{field}:"):
        tbsjax.periodic_orbit(p300, **kwargs)


def test_sensitivities_refuse_implicit_solver_and_unknown_names(p300):
    y = initial_y(p300, SCENE)
    with pytest.raises(tbsjax.InputError, match="^solver:"):
        per.flow_with_sensitivities(p300, y, jnp.ones(2), solver=tbsjax.SolverConfig())
    with pytest.raises(tbsjax.InputError, match="^wrt:"):
        per.flow_with_sensitivities(p300, y, jnp.ones(2), wrt=("stiffness",))


# --- stress: tight tolerances, other solvers, period detection -----------------------------


@pytest.mark.stress
def test_orbit_gradient_matches_finite_differences(p300, orbit300):
    """d/d(log K, log μ) of a periodic-orbit residual (α's spread about its mean over
    the orbit) by the implicit function theorem, against central differences of the
    whole computation (each a fresh Newton from the same warm start). At Tsit5 1e-9:
    at 1e-6 the orbit is smooth in μ only to ~1e-3 of this loss's μ-dependence."""
    ts = p300.period * jnp.arange(36) / 36
    y_guess = orbit300.y0

    def loss(log_k, log_mu):
        p = p300.replace(K=p300.K * jnp.exp(log_k), mu=p300.mu * jnp.exp(log_mu))
        orbit = per.periodic_orbit_fixed(p, y_guess, scene=SCENE, solver=TIGHT)
        alpha = per.flow(p, orbit.y0, ts, scene=SCENE, solver=TIGHT)[0][:, 1]
        value = jnp.sum((alpha - jnp.mean(alpha)) ** 2) / (1e-4 / float(p300.l3)) ** 2
        return value, (value, orbit.ok)

    # one compiled function gives the value (for the differences) and the gradient
    f = jax.jit(jax.jacfwd(loss, argnums=(0, 1), has_aux=True))
    g, (value, ok) = f(0.0, 0.0)
    assert bool(ok)
    for i, h in ((0, 1e-4), (1, 1e-3)):
        args_p, args_m = [0.0, 0.0], [0.0, 0.0]
        args_p[i], args_m[i] = h, -h
        fd = (float(f(*args_p)[1][0]) - float(f(*args_m)[1][0])) / (2 * h)
        assert abs(float(g[i]) - fd) <= 1e-3 * abs(fd), (i, float(g[i]), fd)
        assert abs(fd) > 1e-6 * float(value)  # the loss does depend on it


@pytest.mark.stress
def test_orbit_equals_long_tight_settling(p300, orbit300):
    """Newton at Tsit5 1e-9 vs 40 revolutions of settling at Tsit5 1e-10."""
    tight = TIGHT
    ref_solver = tbsjax.SolverConfig(name="Tsit5", rtol=1e-10, atol=1e-10, max_steps=4_000_000)
    y_ref, st = jax.jit(lambda p, y: per.settle(p, y, 40.0, scene=SCENE, solver=ref_solver))(
        p300, initial_y(p300, SCENE)
    )
    assert int(st) == 0
    o = tbsjax.periodic_orbit(p300, solver=tight, y_guess=orbit300.y0, settle_cycles=0)
    assert o.ok
    assert np.max(np.abs(scaled(p300, o.y0 - y_ref))) < 1e-7
    # the default solver's orbit carries its own error (~solver tolerance)
    assert np.max(np.abs(scaled(p300, orbit300.y0 - y_ref))) < 1e-5


@pytest.mark.stress
def test_rattling_not_periodic_up_to_period_three():
    o = tbsjax.periodic_orbit(tbsjax.Params.paper(rpm=429), max_period=3)
    assert not o.ok
