"""Coefficient of restitution of one roller impact under a contact law.

A roller of effective mass m hitting its groove at normal speed v obeys
m δ̈ = −p(δ, δ̇) with p from [`tbsjax.model.contact_force`][tbsjax.model.contact_force]. After separation
the force is zero, so δ̇ at a time well past the Hertz contact duration
t_H = 2.87 (m² / (K² v))^{1/5} is the exit speed, and e = −δ̇_exit / v.

This is how damping parameters are related to the energy an impact loses
(1 − e²) throughout the project: to choose a μ for synthetic data, to start the
fit from a physical guess, and to document each damping law (docs/effects.md).
Differentiable in every argument.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp

from .._compat import traced_without_callbacks
from ._effects.tbs_contact import contact_force
from ._params import Params


def hertz_duration(K, m, v):
    """Contact duration of an undamped Hertz impact, t_H = 2.87 (m² / (K² v))^(1/5).

    Args:
        K: contact stiffness (N/m^1.5).
        m: effective mass of the impact (kg).
        v: normal impact speed (m/s).

    Returns:
        The duration (s), of the arguments' shape.
    """
    return 2.87 * (m**2 / (K**2 * v)) ** 0.2


@traced_without_callbacks
def restitution(p: Params, *, m_eff=1.05, v_impact=0.01, damping: str = "paper"):
    """Coefficient of restitution of one roller impact under the contact law.

    Integrates m δ̈ = −p(δ, δ̇) through 4 Hertz durations and reads the exit speed.

    Args:
        p: the [`Params`][tbsjax.Params] (K, mu, n, chi are used).
        m_eff: effective mass of the impact (kg).
        v_impact: normal impact speed (m/s).
        damping: the damping law ([`tbsjax.model.DAMPINGS`][tbsjax.model.DAMPINGS]).

    Returns:
        jax.Array: () e ∈ (0, 1]; differentiable in every argument; NaN where the impact
        solve did not finish.
    """
    v = jnp.asarray(v_impact, jnp.float64)
    tH = hertz_duration(p.K, m_eff, v)

    def field(t, y, args):
        d, dd = y[0], y[1]
        force, _, _ = contact_force(d[None], dd[None], p, damping)
        return jnp.stack([dd, -force[0] / m_eff])

    y0 = jnp.stack([jnp.zeros_like(v) + 1e-30, v])  # just inside contact
    # Not through tbsjax.solve.stepping: this one-DOF impact has no scene, no state scales
    # and none of the mechanism's solver options, and model/ may not import the layer
    # built on it. A fixed explicit pair at a tight tolerance is all it needs.
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        0.0,
        4.0 * tH,
        tH / 200,
        y0,
        stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-14 + 0.0 * v),
        max_steps=20_000,
        throw=False,
    )
    # throw=False leaves inf in an unfinished solve: a failed impact is NaN, never a
    # plausible-looking e
    ok = sol.result == diffrax.RESULTS.successful
    return jnp.where(ok, -sol.ys[-1, 1] / v, jnp.nan)


def energy_loss(p: Params, **kw):
    """Fraction of an impact's kinetic energy the contact law dissipates, 1 − e².

    Args:
        p: the [`Params`][tbsjax.Params].
        **kw: ``m_eff``, ``v_impact``, ``damping`` as for [`restitution`][tbsjax.model.restitution].

    Returns:
        jax.Array: () the fraction, in [0, 1).
    """
    return 1.0 - restitution(p, **kw) ** 2


def mu_for_restitution(e_target, p: Params, *, m_eff=1.05, v_impact=0.01, iterations=40):
    """The paper-law μ that gives a restitution, by bisection in log μ over [1e-3, 1e12].

    Args:
        e_target: the wanted coefficient of restitution, in (0, 1).
        p: the [`Params`][tbsjax.Params] (its K and n; its mu is replaced).
        m_eff: effective mass of the impact (kg).
        v_impact: normal impact speed (m/s).
        iterations: bisection steps (40 narrow log μ to ~3e-11 of its range).

    Returns:
        jax.Array: () μ (N·s/m^(1+n)).
    """
    lo, hi = jnp.log(1e-3), jnp.log(1e12)

    def body(_, bounds):
        a, b = bounds
        mid = 0.5 * (a + b)
        e = restitution(p.replace(mu=jnp.exp(mid)), m_eff=m_eff, v_impact=v_impact)
        return jax.lax.cond(e > e_target, lambda: (mid, b), lambda: (a, mid))

    a, b = jax.lax.fori_loop(0, iterations, body, (lo, hi))
    return jnp.exp(0.5 * (a + b))
