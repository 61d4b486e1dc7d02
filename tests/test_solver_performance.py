"""Solver performance contracts: no recompiles, compile-time sanity, the
default implicit solver against named alternatives, and the cost of gradients.

Timings on a shared CPU are noisy, so time bounds are generous ratios measured side
by side; step counts (deterministic) carry the sharp assertions. The full
work-precision study is benchmarks/accuracy.py (docs/accuracy.md).
"""

import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU_DAMPED

import tbsjax
from tbsjax.model._linalg import solve_spd
from tbsjax.solve import solve_cycles

SHORT = 0.25  # crank cycles: the shaft falls from the centre into contact and settles


def short_window(p, samples=90):
    """(samples,) save times over the first SHORT cycle from the nominal start, s."""
    return SHORT * p.period * jnp.arange(1, samples + 1) / samples


class CompileCounter:
    """Counts XLA backend compilations (JAX's monitoring events) while active."""

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __init__(self):
        self.count = 0
        self.active = False
        jax.monitoring.register_event_duration_secs_listener(self._listen)

    def _listen(self, event, duration, **kwargs):
        if self.active and event == self.EVENT:
            self.count += 1

    def __enter__(self):
        self.count, self.active = 0, True
        return self

    def __exit__(self, *exc):
        self.active = False


@pytest.fixture(scope="module")
def compile_counter():
    return CompileCounter()


def test_new_parameter_values_do_not_recompile(damped_trace, compile_counter):
    """A second simulate with other K, μ, r0 and ω reuses the compiled solve."""
    p = damped_trace.params.replace(K=2.0e9, mu=2.0 * MU_DAMPED, r0=0.1e-3, omega=2 * np.pi * 90 / 60)
    with compile_counter as cc:
        tr = tbsjax.simulate(p, cycles=2, samples=360)
    assert cc.count == 0
    assert tr.solver.compile_s == 0.0
    # and the new values did take effect (different physics, not a stale result)
    assert abs(tr.delta_alpha - damped_trace.delta_alpha) > 1e-3 * damped_trace.delta_alpha


def test_compile_counter_sees_compiles(compile_counter):
    """The counter used above is not blind: a fresh function compiles once."""
    with compile_counter as cc:
        jax.jit(lambda x: jnp.sin(x) * 3.0 + 1.234567)(jnp.arange(3.0)).block_until_ready()
    assert cc.count >= 1


@pytest.mark.timing
def test_compile_time_of_default_simulate(damped_params):
    """The target: ≤ 10 s on an idle CPU. Wall time on a shared CPU measures the other
    jobs, so the bound is on this process's CPU time (all its threads), with head-room
    for XLA's parallel passes and a cold cache on a busy machine (the measured figure is
    in docs/accuracy.md; the persistent cache may make it shorter)."""
    fn = jax.jit(lambda pp: solve_cycles(pp, 2.0, solver=tbsjax.SolverConfig(), samples=360))
    cpu0, wall0 = time.process_time(), time.perf_counter()
    fn.lower(damped_params).compile()
    cpu_s, wall_s = time.process_time() - cpu0, time.perf_counter() - wall0
    assert cpu_s <= 60.0, f"compile took {cpu_s:.1f} s CPU ({wall_s:.1f} s wall)"


@pytest.fixture(scope="module")
def side_by_side():
    """The default (Kvaerno5, fused stage solve), diffrax's own Kvaerno5 with the
    optimistix Newton and Chord root finders and its default VeryChord, and Tsit5, at
    the default tolerances on a quarter cycle of the settled case (primal runs: the
    forward-mode adjoint, as simulate uses).

    Times are this process's CPU seconds (another job on the machine does not count),
    best of ROUNDS rounds that run every solver once in turn, so a slow spell of the
    machine hits all of them alike (the CI run of a741ec9 timed each solver twice in a
    row and measured 1.67x where the idle ratio is 3-4x)."""
    p = tbsjax.Params.paper(mu=MU_DAMPED)
    compiled, raws = {}, {}
    for label, cfg in SOLVERS:
        fn = jax.jit(
            lambda pp, cfg=cfg: solve_cycles(
                pp, 1.0, solver=cfg, samples=90, t_save=short_window(pp), adjoint="forward"
            )
        )
        compiled[label] = fn.lower(p).compile()
        raws[label] = jax.block_until_ready(compiled[label](p))
    times = {label: [] for label in compiled}
    for _ in range(ROUNDS):
        for label, c in compiled.items():
            t0 = time.process_time()
            jax.block_until_ready(c(p))
            times[label].append(time.process_time() - t0)
    return {label: (raws[label], min(times[label])) for label in compiled}


ROUNDS = 5
SOLVERS = (
    ("default", tbsjax.SolverConfig()),
    ("tsit5", tbsjax.SolverConfig(name="Tsit5")),
    ("newton", tbsjax.SolverConfig(newton="newton")),
    ("chord", tbsjax.SolverConfig(newton="chord")),
    ("verychord", tbsjax.SolverConfig(newton="verychord")),
)


@pytest.mark.stress
@pytest.mark.timing
def test_default_against_alternatives(side_by_side):
    raw, t = side_by_side["default"]
    raw_t, t_t = side_by_side["tsit5"]
    raw_n, t_n = side_by_side["newton"]
    raw_v, t_v = side_by_side["verychord"]
    assert bool(raw.ok) and bool(raw_t.ok) and bool(raw_n.ok) and bool(raw_v.ok)
    # they agree on the physics (the solvers, not the model, differ)
    a, at = np.asarray(raw.observables["alpha"]), np.asarray(raw_t.observables["alpha"])
    an = np.asarray(raw_n.observables["alpha"])
    assert np.max(np.abs(a - at)) < 1e-3 * np.ptp(at)
    assert np.max(np.abs(a - an)) < 1e-3 * np.ptp(at)
    # the same method as diffrax's Kvaerno5 takes about its steps (same tableau and
    # error estimate; measured 1567 vs 1533), fewer than the explicit solver and far
    # fewer than VeryChord
    assert abs(int(raw.steps) - int(raw_n.steps)) < 0.15 * int(raw_n.steps)
    assert int(raw.steps) < int(raw_t.steps)
    assert int(raw.steps) < int(raw_v.steps) / 3
    # the fused stage solve is what makes Kvaerno5 affordable: measured 3-4x faster than
    # diffrax's Newton per solve and 1.5-3x Tsit5's time (docs/accuracy.md); bounds
    # leave room for a shared CPU
    msg = f"CPU s: default {t:.3f}, diffrax Newton {t_n:.3f} ({t_n / t:.2f}x), Tsit5 {t_t:.3f}"
    assert t < t_n / 1.8, msg  # idle: 3.98x (0.060 vs 0.239 s)
    assert t < 6 * t_t, msg


@pytest.mark.stress
def test_chord_converges_with_stage_tolerances(side_by_side):
    """With the root finder's tolerance stated for stage derivatives (root_tol_factor)
    diffrax's Kvaerno5 with a Chord iteration, Jacobian kept over the step, needs about
    Newton's steps; with the controller's y-tolerances (diffrax's
    with_stepsize_controller_tols) it stalled (~200,000 steps per cycle, nearly all
    rejected)."""
    raw, _ = side_by_side["newton"]
    raw_c, _ = side_by_side["chord"]
    assert bool(raw_c.ok)
    assert int(raw_c.steps) < 1.3 * int(raw.steps)
    a, ac = np.asarray(raw.observables["alpha"]), np.asarray(raw_c.observables["alpha"])
    assert np.max(np.abs(a - ac)) < 1e-3 * np.ptp(a)


@pytest.mark.stress
@pytest.mark.timing
def test_gradient_cost_against_forward_solve():
    """∂loss/∂(log K, log μ) over a quarter cycle with the default solver. Forward mode
    (two tangents) costs ≤ 4× the forward solve (the target; measured 1.2-1.4×);
    reverse (checkpointed) mode gives the same gradient (the two compiled programs round
    differently, which moves the adaptive steps: measured 0.5-2.3% apart) and both are
    within 5% of central differences (the derivative of an adaptive solve at rtol 1e-6)."""
    p0 = tbsjax.Params.paper(mu=MU_DAMPED)
    cfg = tbsjax.SolverConfig()

    def loss(theta, adjoint):
        p = p0.replace(K=jnp.exp(theta[0]), mu=jnp.exp(theta[1]))
        sol = solve_cycles(p, 1.0, solver=cfg, samples=90, t_save=short_window(p), adjoint=adjoint)
        return jnp.mean((sol.observables["alpha"] / 1e-3) ** 2)

    theta = jnp.log(jnp.array([p0.K, p0.mu]))
    fwd = jax.jit(lambda th: loss(th, "forward")).lower(theta).compile()
    jac = jax.jit(jax.jacfwd(lambda th: loss(th, "forward"))).lower(theta).compile()
    rev = jax.jit(jax.grad(lambda th: loss(th, "recursive"))).lower(theta).compile()
    jax.block_until_ready(fwd(theta))
    jax.block_until_ready(jac(theta))
    t_f, t_g = [], []
    for _ in range(5):  # interleaved, so both see the same load
        # CPU time of this process: other jobs on the machine do not count
        t0 = time.process_time()
        jax.block_until_ready(fwd(theta))
        t_f.append(time.process_time() - t0)
        t0 = time.process_time()
        g = jax.block_until_ready(jac(theta))
        t_g.append(time.process_time() - t0)
    g_rev = np.asarray(rev(theta))
    g = np.asarray(g)
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(g_rev))
    np.testing.assert_allclose(g_rev, g, rtol=0.05)
    h = 1e-2  # a 1% change: smaller steps see the adaptive step sequence's jitter
    fd = np.array([(float(fwd(theta + h * e)) - float(fwd(theta - h * e))) / (2 * h) for e in jnp.eye(2)])
    np.testing.assert_allclose(g, fd, rtol=0.05)
    # the ratio within a round: a fastest solve and a fastest gradient from different rounds
    # compare different loads (the other test process idle in one, busy in the other)
    ratios = [g_ / f_ for g_, f_ in zip(t_g, t_f)]
    assert min(ratios) < 4, f"forward-mode gradient / solve CPU time per round: {np.round(ratios, 2)}"


def _linear_stiff(order, lam, rtol):
    """y' = λ(y − cos t) − sin t, y(0) = 1 (exact y = cos t, a stiff relaxation onto it)
    stepped by FusedKvaerno and by Tsit5; returns (error, steps) of each."""
    import diffrax

    from tbsjax.solve import FusedKvaerno

    term = diffrax.ODETerm(lambda t, y, args: args * (y - jnp.cos(t)) - jnp.sin(t))
    out = {}
    for name, solver in (
        ("fused", FusedKvaerno(rtol=rtol, atol=rtol, order_=order)),
        ("tsit5", diffrax.Tsit5()),
    ):
        sol = diffrax.diffeqsolve(
            term,
            solver,
            0.0,
            3.0,
            1e-3,
            jnp.ones(2),
            args=lam,
            saveat=diffrax.SaveAt(t1=True),
            max_steps=200_000,
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=rtol),
        )
        out[name] = (float(jnp.max(jnp.abs(sol.ys[-1] - jnp.cos(3.0)))), int(sol.stats["num_steps"]))
    return out


def test_make_solver_picks_the_stage_solver():
    """'fused' (the default) steps the Kvaernos with FusedKvaerno (bounded loops only for
    reverse mode, no branches under vmap); other implicit solvers keep optimistix Newton."""
    import diffrax

    from tbsjax.solve import FusedKvaerno, make_solver

    s = make_solver(tbsjax.SolverConfig(name="Kvaerno4"), reverse=False)
    assert isinstance(s, FusedKvaerno) and s.order_ == 4 and s.loop == "lax" and not s.batched
    s = make_solver(tbsjax.SolverConfig(), reverse=True, batched=True)
    assert s.order_ == 5 and s.loop == "bounded" and s.batched
    s = make_solver(tbsjax.SolverConfig(name="ImplicitEuler"))
    assert isinstance(s, diffrax.ImplicitEuler)
    s = make_solver(tbsjax.SolverConfig(newton="newton"))
    assert isinstance(s, diffrax.Kvaerno5)


@pytest.mark.parametrize("order", [3, 4, 5])
def test_fused_kvaerno_on_a_stiff_linear_problem(order):
    """The fused solver is the Kvaerno method (tableau from diffrax): accurate to the
    tolerance, and stable where an explicit solver is step-limited (λ = −1e5)."""
    res = _linear_stiff(order, -1e5, 1e-6)
    err, steps = res["fused"]
    assert err < 1e-5
    assert steps < 200
    assert res["tsit5"][1] > 50 * steps  # Tsit5 needs ~λ·T/3 ≈ 1e5 steps


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6])
def test_solve_spd_matches_lapack(n):
    rng = np.random.default_rng(n)
    X = rng.normal(size=(n, n))
    A = X @ X.T + 0.1 * np.eye(n)
    b = rng.normal(size=n)
    x = np.asarray(solve_spd(jnp.asarray(A), jnp.asarray(b)))
    np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-12 * np.linalg.cond(A))
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10 * np.linalg.cond(A))


def test_solve_spd_derivative_and_bad_matrix():
    A = jnp.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
    b = jnp.array([1.0, -2.0, 0.5])
    # d x / d A against the closed form −A⁻¹ (dA) x
    dA = jnp.array([[0.1, 0.0, 0.3], [0.0, -0.2, 0.1], [0.3, 0.1, 0.0]])
    _, dx = jax.jvp(lambda M: solve_spd(M, b), (A,), (dA,))
    x = np.linalg.solve(np.asarray(A), np.asarray(b))
    np.testing.assert_allclose(dx, -np.linalg.solve(np.asarray(A), np.asarray(dA) @ x), atol=1e-14)
    # not positive definite: NaN (so the ODE solver rejects), never a wrong finite answer
    assert np.all(np.isnan(np.asarray(solve_spd(jnp.array([[1.0, 2.0], [2.0, 1.0]]), jnp.ones(2)))))
