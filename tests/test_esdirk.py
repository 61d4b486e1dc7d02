"""tbsjax.solve.FusedKvaerno as a general diffrax solver, held to diffrax's own tests.

Against things it did not make: scipy's Radau at rtol 1e-12 and diffrax's Kvaerno5 on
classic stiff problems (tests/stiff_problems.py holds the problems and the reference),
closed-form solutions (convergence order of the step and of the dense output, the
derivative of a linear stiff relaxation) and central finite differences (adjoints).

Default run: Van der Pol (fused and Kvaerno5) and Robertson (fused), the order and
dense-output fits, adjoints on a one-state problem. Stress: Robertson against Kvaerno5,
HIRES and OREGO.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import stiff_problems as stiff  # the problems and their references, also a script

from tbsjax.solve import FusedKvaerno

RTOL = 1e-6


@pytest.fixture(scope="module")
def vdpol():
    p = stiff.PROBLEMS["VDPOL"]
    ts = stiff.save_times(p)
    fused = stiff.make_solve(p, "fused", ts, saveat_state=True)(RTOL)
    return p, stiff.reference(p, ts), fused


# --- stiff problems no one here wrote ------------------------------------------------------


def test_van_der_pol_against_radau_and_kvaerno5(vdpol):
    """ε = 1e-3 on [0, 2]: the error at t1 follows rtol (measured 2.6e-6 at 1e-6), the
    dense output holds to 1e-3 across the fast transitions (measured 6.4e-4, at
    t = 1.66), and it takes far fewer steps than diffrax's Kvaerno5 with the same
    tableau and controller (measured 331 vs 2674)."""
    p, ref, fused = vdpol
    assert bool(fused.result == diffrax.RESULTS.successful)
    ys = np.asarray(fused.ys)
    assert stiff.error(ys, ref, end=True) < 10 * RTOL
    assert stiff.error(ys, ref) < 2e-3
    k5_ys, k5_steps, _, k5_ok = stiff.solve(p, "kvaerno5", RTOL)
    assert k5_ok and stiff.error(k5_ys, ref, end=True) < 10 * RTOL
    assert int(fused.stats["num_steps"]) < k5_steps / 4


def test_jacobian_reuse_refresh_and_stage_retry_run(vdpol):
    """The counters of the final solver state: the Jacobian is re-used over steps
    (fewer evaluations than steps) but refreshed (more than one), and some stages
    failed their first iteration and were re-linearised (retries) — on Van der Pol's
    fast transitions."""
    _, _, fused = vdpol
    st = fused.solver_state
    accepted = int(fused.stats["num_accepted_steps"])
    jac, retries, iters = int(st.jacobians), int(st.retries), int(st.iterations)
    assert 1 < jac < accepted / 2, (jac, accepted)
    assert retries > 0
    assert iters > 6 * accepted  # at least one iteration per implicit stage (6 per step)


def test_robertson_against_radau():
    p = stiff.PROBLEMS["ROBER"]
    ys, steps, _, ok = stiff.solve(p, "fused", RTOL)
    ref = stiff.reference(p)
    assert ok and stiff.error(ys, ref, end=True) < 10 * RTOL
    assert stiff.error(ys, ref) < 100 * RTOL
    assert np.all(np.isclose(ys.sum(axis=1), 1.0, rtol=0, atol=1e-9))  # mass conserved
    assert steps < 400


@pytest.mark.stress
@pytest.mark.parametrize("name", ["ROBER", "HIRES", "OREGO"])
def test_stiff_set_against_radau_and_kvaerno5(name):
    """Error at t1 within 50× rtol for both (the global error of a locally controlled
    solve; measured for fused: ROBER 3.2e-7, HIRES 2.9e-5, OREGO 2.6e-7 at rtol 1e-6;
    diffrax's Kvaerno5 over-solves ROBER and HIRES and is the less accurate on OREGO,
    1.9e-6), and fewer steps than Kvaerno5."""
    p = stiff.PROBLEMS[name]
    ref = stiff.reference(p)
    ys, steps, _, ok = stiff.solve(p, "fused", RTOL)
    k5_ys, k5_steps, _, k5_ok = stiff.solve(p, "kvaerno5", RTOL)
    assert ok and k5_ok
    assert stiff.error(ys, ref, end=True) < 50 * RTOL
    assert stiff.error(k5_ys, ref, end=True) < 50 * RTOL
    assert steps < k5_steps


# --- convergence order and dense output (fixed steps, closed form) --------------------------


def _logistic(t, y, args):
    return y * (1.0 - y)


def _logistic_exact(t):
    return 1.0 / (1.0 + 9.0 * jnp.exp(-t))


#: save times inside steps at varying positions (no step size of the fit hits them), and t1
_TS = jnp.concatenate(
    [jnp.sort(jnp.asarray(np.random.default_rng(1).uniform(0.05, 1.95, 24))), jnp.asarray([2.0])]
)


@pytest.mark.parametrize("order", [3, 4, 5])
def test_convergence_order_of_step_and_dense_output(order):
    """Fixed steps h = 2/N on the logistic equation: the error at t1 falls as h^order
    (Kvaerno's order), the dense output's (cubic Hermite) inside steps as h^4 at least
    where the step's own error is smaller (slopes from a least-squares fit)."""
    solver = FusedKvaerno(rtol=1e-14, atol=1e-14, order_=order, max_iters=12)

    @jax.jit
    def run(dt):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(_logistic),
            solver,
            0.0,
            2.0,
            dt,
            jnp.asarray([0.1]),
            saveat=diffrax.SaveAt(ts=_TS),
            stepsize_controller=diffrax.ConstantStepSize(),
            max_steps=256,
        )
        return sol.ys[:, 0]

    ns = np.array([8, 16, 32, 64])
    exact = np.asarray(_logistic_exact(_TS))
    err_end, err_dense = [], []
    for n in ns:
        ys = np.asarray(run(2.0 / n))
        err_end.append(abs(ys[-1] - exact[-1]))
        err_dense.append(np.max(np.abs(ys[:-1] - exact[:-1])))
    h = 2.0 / ns
    slope_end = np.polyfit(np.log(h), np.log(err_end), 1)[0]
    slope_dense = np.polyfit(np.log(h), np.log(err_dense), 1)[0]
    assert order - 0.3 < slope_end < order + 0.8, (slope_end, err_end)
    assert min(order, 4) - 0.5 < slope_dense < 5.8, (slope_dense, err_dense)
    assert err_end[-1] < 1e-6 and err_dense[-1] < 1e-6


def test_dense_output_between_adaptive_steps():
    """Adaptive steps at rtol 1e-9, against the closed form: the steps' ends follow rtol
    (measured 5.7e-9 at t1); SaveAt(ts) values inside steps are read from the cubic
    Hermite interpolant (diffrax's for every Kvaerno), one order below the step: measured
    up to 1.6e-7."""
    solver = FusedKvaerno(rtol=1e-9, atol=1e-9)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_logistic),
        solver,
        0.0,
        2.0,
        0.01,
        jnp.asarray([0.1]),
        saveat=diffrax.SaveAt(ts=_TS),
        max_steps=4096,
        stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-9),
    )
    err = np.abs(np.asarray(sol.ys[:, 0]) - np.asarray(_logistic_exact(_TS)))
    assert int(sol.stats["num_steps"]) < 100
    assert err[-1] < 2e-8 and np.max(err[:-1]) < 5e-7


# --- adjoints ----------------------------------------------------------------------------


def _relaxation(lam, adjoint, loop):
    """y' = λ(y − cos t) − sin t, y(0) = 2: y = cos t + e^{λt}, stiff for λ ≪ 0;
    the loss is y(1) + y(0.5) (a dense-output save time and t1)."""

    def f(t, y, args):
        return args * (y - jnp.cos(t)) - jnp.sin(t)

    solver = FusedKvaerno(rtol=1e-9, atol=1e-9, loop=loop)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(f),
        solver,
        0.0,
        1.0,
        1e-3,
        jnp.asarray([2.0]),
        args=lam,
        saveat=diffrax.SaveAt(ts=jnp.asarray([0.5, 1.0])),
        stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-9),
        max_steps=4096,
        adjoint=adjoint,
    )
    return jnp.sum(sol.ys)


def test_adjoints_agree_with_closed_form_and_finite_differences():
    """d/dλ [y(0.5) + y(1)] = 0.5 e^{λ/2} + e^{λ}: reverse mode (checkpointed, the
    bounded loop) and forward mode (the plain loop) agree to rounding (the same discrete
    program), and both and central differences agree with the closed form. The
    derivative is that of a finite Newton iteration (the tangent is iterated as often as
    the primal, not to convergence): measured 1.6e-5 relative off at rtol 1e-9, central
    differences (through the adaptive steps) 5.8e-5."""
    lam = jnp.asarray(-8.0)
    exact = 0.5 * np.exp(0.5 * float(lam)) + np.exp(float(lam))
    g_rev = jax.jit(jax.grad(lambda a: _relaxation(a, diffrax.RecursiveCheckpointAdjoint(), "bounded")))(lam)
    g_fwd = jax.jit(jax.jacfwd(lambda a: _relaxation(a, diffrax.ForwardMode(), "lax")))(lam)
    primal = jax.jit(lambda a: _relaxation(a, diffrax.ForwardMode(), "lax"))
    h = 1e-4
    fd = (float(primal(lam + h)) - float(primal(lam - h))) / (2 * h)
    for g in (float(g_rev), float(g_fwd), fd):
        assert g == pytest.approx(exact, rel=2e-4), (float(g_rev), float(g_fwd), fd, exact)
    assert float(g_rev) == pytest.approx(float(g_fwd), rel=1e-10)
    with pytest.raises(Exception):  # the plain loop has no reverse mode: 'bounded' is needed
        jax.grad(lambda a: _relaxation(a, diffrax.RecursiveCheckpointAdjoint(), "lax"))(lam)
