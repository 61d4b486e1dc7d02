"""Solver performance contracts (issue 4): no recompiles, compile-time sanity, the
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

import tbsjax
from tbsjax.linalg import solve_spd
from tbsjax.solve import solve_cycles

from conftest import MU_DAMPED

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
    p = damped_trace.params.replace(K=2.0e9, mu=2.0 * MU_DAMPED, r0=0.1e-3,
                                    omega=2 * np.pi * 90 / 60)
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


def test_compile_time_of_default_simulate(damped_params):
    """Issue 4 target: ≤ 10 s on an idle CPU. Wall time on a shared CPU measures the
    other jobs, so the bound is on this process's CPU time (all its threads), with
    head-room for XLA's parallel passes (the persistent cache may make it shorter)."""
    fn = jax.jit(lambda pp: solve_cycles(pp, 2.0, solver=tbsjax.SolverConfig(), samples=360))
    cpu0, wall0 = time.process_time(), time.perf_counter()
    fn.lower(damped_params).compile()
    cpu_s, wall_s = time.process_time() - cpu0, time.perf_counter() - wall0
    assert cpu_s <= 20.0, f"compile took {cpu_s:.1f} s CPU ({wall_s:.1f} s wall)"


@pytest.fixture(scope="module")
def side_by_side():
    """Default (Kvaerno5 + Newton) and Tsit5 at the default tolerances on a quarter
    cycle of the settled case, the default's old root finder VeryChord on the same."""
    p = tbsjax.Params.paper(mu=MU_DAMPED)
    out = {}
    for label, cfg in (("default", tbsjax.SolverConfig()),
                       ("tsit5", tbsjax.SolverConfig(name="Tsit5")),
                       ("chord", tbsjax.SolverConfig(newton="chord")),
                       ("verychord", tbsjax.SolverConfig(newton="verychord"))):
        fn = jax.jit(lambda pp, cfg=cfg: solve_cycles(pp, 1.0, solver=cfg, samples=90,
                                                      t_save=short_window(pp)))
        c = fn.lower(p).compile()
        jax.block_until_ready(c(p))
        t0 = time.perf_counter()
        raw = jax.block_until_ready(c(p))
        out[label] = (raw, time.perf_counter() - t0)
    return out


@pytest.mark.stress
def test_default_against_alternatives(side_by_side):
    raw, t = side_by_side["default"]
    raw_t, t_t = side_by_side["tsit5"]
    raw_v, t_v = side_by_side["verychord"]
    assert bool(raw.ok) and bool(raw_t.ok) and bool(raw_v.ok)
    # the three agree on the physics (the solvers, not the model, differ)
    a, at = np.asarray(raw.observables["alpha"]), np.asarray(raw_t.observables["alpha"])
    assert np.max(np.abs(a - at)) < 1e-3 * np.ptp(at)
    # Newton: fewer steps than the explicit solver and than VeryChord
    assert int(raw.steps) < int(raw_t.steps)
    assert int(raw.steps) < int(raw_v.steps) / 3
    assert t < t_v
    # Kvaerno5 costs 8–24x Tsit5 per step here (docs/accuracy.md): this guards against a
    # regression to the old VeryChord regime without being a flaky timing test
    assert t < 60 * t_t


@pytest.mark.stress
def test_chord_converges_with_stage_tolerances(side_by_side):
    """With the root finder's tolerance stated for stage derivatives (root_tol_factor)
    a Chord iteration, Jacobian kept over the step, needs about Newton's steps; with the
    controller's y-tolerances (diffrax's with_stepsize_controller_tols) it stalled
    (~200,000 steps per cycle, nearly all rejected)."""
    raw, _ = side_by_side["default"]
    raw_c, _ = side_by_side["chord"]
    assert bool(raw_c.ok)
    assert int(raw_c.steps) < 1.3 * int(raw.steps)
    a, ac = np.asarray(raw.observables["alpha"]), np.asarray(raw_c.observables["alpha"])
    assert np.max(np.abs(a - ac)) < 1e-3 * np.ptp(a)


@pytest.mark.stress
def test_gradient_cost_against_forward_solve():
    """∂loss/∂(log K, log μ) by reverse (checkpointed) mode over a quarter cycle costs at
    most a few forward solves (issue 4 target: ≤ 4×; asserted ≤ 10× on a shared CPU)."""
    p0 = tbsjax.Params.paper(mu=MU_DAMPED)
    cfg = tbsjax.SolverConfig()

    def loss(theta):
        p = p0.replace(K=jnp.exp(theta[0]), mu=jnp.exp(theta[1]))
        sol = solve_cycles(p, 1.0, solver=cfg, samples=90, t_save=short_window(p))
        return jnp.mean((sol.observables["alpha"] / 1e-3) ** 2)

    theta = jnp.log(jnp.array([p0.K, p0.mu]))
    fwd = jax.jit(loss).lower(theta).compile()
    grad = jax.jit(jax.value_and_grad(loss)).lower(theta).compile()
    jax.block_until_ready(fwd(theta))
    jax.block_until_ready(grad(theta))
    t_f, t_g = [], []
    for _ in range(2):  # interleaved, so both see the same load
        t0 = time.perf_counter(); jax.block_until_ready(fwd(theta)); t_f.append(time.perf_counter() - t0)
        t0 = time.perf_counter(); _, g = jax.block_until_ready(grad(theta)); t_g.append(time.perf_counter() - t0)
    assert np.all(np.isfinite(np.asarray(g)))
    # the gradient is the one finite differences give (central, in log K)
    h = 1e-3
    fd = (float(fwd(theta + jnp.array([h, 0.0]))) - float(fwd(theta - jnp.array([h, 0.0])))) / (2 * h)
    assert abs(float(g[0]) - fd) < 0.05 * abs(fd) + 1e-12
    assert min(t_g) < 10 * min(t_f)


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
