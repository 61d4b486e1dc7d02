"""The default solver against references it did not make.

* `simulate` with the default fused Kvaerno5 (rtol = atol = 1e-6) on the damped contact
  case against Dopri8 at 1e-10 (conftest `damped_reference`), asserting docs/accuracy.md's
  accuracy claim; in the stress run also against scipy's DOP853 on tbsjax's vector field.
* `FusedKvaerno` on a nonlinear stiff problem (Van der Pol) against scipy's Radau, where
  the Jacobian changes along the solution, so its refresh runs; and one step from a stale
  Jacobian, where the stage retry must rescue the step.
* the restitution of one impact (the energy-loss rule of identify relies on it) against
  scipy's solve_ivp of the same contact law written out here.
"""

import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import tbsjax
from tbsjax.solve import FusedKvaerno

#: docs/accuracy.md, "The default": rtol = 1e-6 keeps each signal within ~1e-3 of its
#: range (settled 1.5e-3). Measured on this case (2026-12-16): α 3.7e-4, ÿ3 4.9e-4, Md 1e-5.
DOC_SIGNAL_ERROR = 1.5e-3
SIGNALS = ("alpha", "y3_ddot", "Md")


def _errors(obs, ref_obs):
    return {
        k: float(np.max(np.abs(np.asarray(obs[k]) - np.asarray(ref_obs[k]))) / np.ptp(np.asarray(ref_obs[k])))
        for k in SIGNALS
    }


def test_default_simulate_matches_a_tight_dopri8_reference(damped_trace, damped_reference):
    assert damped_trace.solver.name == "Kvaerno5" and damped_trace.solver.rtol == 1e-6
    # the saved times: N evenly spaced crank angles over the last cycle, from 0° (closed form)
    T = 60.0 / 75.0
    np.testing.assert_allclose(damped_trace.t, T + T * np.arange(360) / 360, rtol=1e-13)
    assert damped_trace.crank_angle_deg[0] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(damped_trace.t, np.asarray(damped_reference.t), rtol=0, atol=1e-15)
    err = _errors(damped_trace.observables, damped_reference.observables)
    for k, e in err.items():
        assert e <= DOC_SIGNAL_ERROR, f"{k}: {e:.2e} of its range"
    # the figures of merit (eq. 20-21): measured 4e-5 and 5e-5 relative
    assert damped_trace.delta_alpha == pytest.approx(float(damped_reference.merit["delta_alpha"]), rel=3e-4)
    assert damped_trace.eta_Md == pytest.approx(float(damped_reference.merit["eta_Md"]), rel=3e-4)


@pytest.mark.stress
def test_reference_and_default_against_scipy_dop853(damped_params, damped_trace, damped_reference):
    """scipy's DOP853 at 1e-10 on tbsjax's jitted vector field (~80 s on a loaded CPU):
    confirms the Dopri8 reference (measured 2.6e-7 of the range) and the default."""
    from tbsjax.model import observe, state_scale, vector_field
    from tbsjax.solve import initial_y

    p, sc = damped_params, tbsjax.Scene()
    f = jax.jit(lambda t, y: vector_field(t, y, (p, sc)))
    ts = np.asarray(damped_reference.t)
    sol = solve_ivp(
        lambda t, y: np.asarray(f(t, y)),
        (0.0, ts[-1]),
        np.asarray(initial_y(p, sc)),
        method="DOP853",
        rtol=1e-10,
        atol=1e-10 * np.asarray(state_scale(sc, p)),
        t_eval=ts,
    )
    assert sol.status == 0
    obs = jax.jit(jax.vmap(lambda t, y: observe(t, y, p, sc)))(jnp.asarray(sol.t), jnp.asarray(sol.y.T))
    for k, e in _errors(damped_reference.observables, obs).items():
        assert e < 2e-6, f"reference vs scipy, {k}: {e:.2e}"
    for k, e in _errors(damped_trace.observables, obs).items():
        assert e <= DOC_SIGNAL_ERROR, f"default vs scipy, {k}: {e:.2e}"


# --- FusedKvaerno on a nonlinear stiff problem ----------------------------------------------

VDP_MU = 10.0
VDP_T = 20.0  # about one relaxation period (≈ (3 − 2 ln 2) μ = 16.1)


def _vdp(t, y, mu=VDP_MU):
    return [y[1], mu * ((1.0 - y[0] ** 2) * y[1] - y[0])]


def _vdp_jac(t, y, mu=VDP_MU):
    return [[0.0, 1.0], [mu * (-2.0 * y[0] * y[1] - 1.0), mu * (1.0 - y[0] ** 2)]]


VDP_TERM = diffrax.ODETerm(lambda t, y, args: jnp.stack([y[1], VDP_MU * ((1.0 - y[0] ** 2) * y[1] - y[0])]))


@pytest.fixture(scope="module")
def vdp_scipy():
    ts = np.linspace(0.0, VDP_T, 41)
    ref = solve_ivp(
        _vdp, (0.0, VDP_T), [2.0, 0.0], method="Radau", rtol=1e-11, atol=1e-11, jac=_vdp_jac, t_eval=ts
    )
    assert ref.status == 0
    return ts, ref.y.T


def test_fused_kvaerno_on_van_der_pol_matches_scipy_radau(vdp_scipy):
    ts, ref = vdp_scipy
    rtol = 1e-7
    solver = FusedKvaerno(rtol=rtol, atol=rtol)
    sol = jax.jit(
        lambda: diffrax.diffeqsolve(
            VDP_TERM,
            solver,
            0.0,
            VDP_T,
            1e-4,
            jnp.array([2.0, 0.0]),
            saveat=diffrax.SaveAt(ts=jnp.asarray(ts), solver_state=True),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=rtol, pcoeff=0.3, icoeff=0.4),
            max_steps=100_000,
            throw=False,
        )
    )()
    assert sol.result == diffrax.RESULTS.successful
    ys = np.asarray(sol.ys)
    scale = np.ptp(ref, axis=0)  # y ∈ [−2, 2], y' up to ~±13 in the jumps
    err = np.max(np.abs(ys - ref), axis=0) / scale
    assert np.all(err < 1e-4), err
    st = sol.solver_state
    accepted = int(sol.stats["num_accepted_steps"])
    # the Jacobian is refreshed as the solution moves (nonlinear), and re-used in between
    assert 1 < int(st.jacobians) < 0.8 * accepted, (int(st.jacobians), accepted)
    assert 2.0 < int(st.iterations) / accepted < 6 * 6


def _one_step(state, h=0.05, y0=(2.0, 0.0)):
    solver = FusedKvaerno(rtol=1e-6, atol=1e-6)
    y0 = jnp.asarray(y0)
    return jax.jit(lambda s: solver.step(VDP_TERM, 0.0, h, y0, None, s, False))(state)


def test_fused_kvaerno_stage_retry_rescues_a_stale_jacobian():
    """A zero Jacobian (W = I: fixed-point iteration, which diverges for γh|∂f/∂y| ≈ 0.4 at
    h = 0.05) must be re-linearised inside the step (the retry), giving the step a fresh
    Jacobian would give; the next step is then told to refresh."""
    import equinox as eqx

    y0 = jnp.array([2.0, 0.0])
    fresh = FusedKvaerno(rtol=1e-6, atol=1e-6).init(VDP_TERM, 0.0, 0.05, y0, None)
    assert bool(fresh.refresh)  # init: no Jacobian yet, the first step computes one
    stale = eqx.tree_at(lambda s: (s.jac, s.refresh), fresh, (jnp.zeros((2, 2)), jnp.zeros((), bool)))
    y_s, err_s, _, st_s, _ = _one_step(stale)
    y_f, err_f, _, st_f, _ = _one_step(fresh)
    assert int(st_f.jacobians) == 1  # refresh: one Jacobian at the start of the step
    assert np.all(np.isfinite(np.asarray(err_s))), "the stale step was not rescued"
    assert int(st_s.jacobians) >= 1 and bool(st_s.refresh)
    if hasattr(st_s, "retries"):  # the fused Kvaerno's retry counter
        assert int(st_s.retries) >= 1 and int(st_f.retries) == 0
    # both converge to the same stage values (to the iteration's tolerance, κ·weights)
    np.testing.assert_allclose(np.asarray(y_s), np.asarray(y_f), rtol=0, atol=1e-6)
    # and it is a Kvaerno5 step: against scipy over the same (large: hλ ≈ −1.5) step the
    # local error is 5e-4 of y' (which moves by 0.52), as the embedded estimate says (~1e-3)
    ref = solve_ivp(_vdp, (0.0, 0.05), [2.0, 0.0], method="Radau", rtol=1e-12, atol=1e-12, jac=_vdp_jac)
    local = np.abs(np.asarray(y_f) - ref.y[:, -1])
    assert np.all(local < 2e-3), local
    assert np.max(local) < 10 * np.max(np.abs(np.asarray(err_f))) + 1e-12


# --- the impact law that identify's energy-loss rule relies on -------------------------------


@pytest.mark.parametrize("mu", [2.0, 7.83e7, 3.0e8])
def test_restitution_against_scipy_of_the_hertz_damped_impact(mu):
    """m δ̈ = −K δ^1.5 − μ δ δ̇ (paper law, n = 1, docs/conventions.md) from δ = 0, δ̇ = v, until the
    force vanishes (scipy event); e = −δ̇_exit/v."""
    from tbsjax.model import restitution

    K, m, v = 2.0e9, 1.05, 0.01

    def rhs(t, y):
        d = max(y[0], 0.0)
        return [y[1], -(K * d**1.5 + mu * d * y[1]) / m]

    def force_zero(t, y):
        return K * max(y[0], 0.0) ** 1.5 + mu * max(y[0], 0.0) * y[1] if t > 0 else 1.0

    force_zero.terminal, force_zero.direction = True, -1
    tH = 2.87 * (m**2 / (K**2 * v)) ** 0.2
    sol = solve_ivp(
        rhs,
        (0.0, 4 * tH),
        [0.0, v],
        method="DOP853",
        rtol=1e-11,
        atol=1e-16,
        events=force_zero,
        max_step=tH / 200,
    )
    e_scipy = -sol.y_events[0][0][1] / v if sol.t_events[0].size else -sol.y[1, -1] / v
    e = float(restitution(tbsjax.Params(K=K, mu=mu), m_eff=m, v_impact=v))
    assert e == pytest.approx(e_scipy, abs=2e-4)
    if mu == 7.83e7:  # data/README.md: this μ makes the impact lose 25% of its energy
        assert 1 - e**2 == pytest.approx(0.25, abs=0.01)
    assert math.isfinite(e) and 0 < e <= 1.0 + 1e-6


def test_rig_units_are_converted_at_the_edge():
    """clearance in mm and speed in rpm become SI once, in Params.from_rig (numbers typed
    here: 0.07 mm = 7e-5 m, 75 rpm = 2.5π rad/s, 183 rpm = 6.1π rad/s)."""
    p = tbsjax.Params.from_rig(clearance_mm=0.07, rpm=75.0)
    assert float(p.r0) == pytest.approx(7.0e-5, rel=1e-15)
    assert float(p.omega) == pytest.approx(7.853981633974483, rel=1e-15)
    q = tbsjax.Params.paper(clearance_mm=0.13, rpm=183.0)
    assert float(q.r0) == pytest.approx(1.3e-4, rel=1e-15)
    assert float(q.omega) == pytest.approx(6.1 * math.pi, rel=1e-15)
    assert q.rpm == pytest.approx(183.0, rel=1e-15) and q.clearance_mm == pytest.approx(0.13)
