"""Positions and partial velocities of the bodies as functions of q (docs/conventions.md).

q = [θ1, θ2, θ3, θ4], u = q̇ (paper eq. 7–8). θ2 is measured clockwise (link
direction e2 = (cos θ2, −sin θ2)); θ3 = α tilts the shaft about +z; θ4 = β turns the
groove about +x.

Each body is described by a [`BodyKinematics`][tbsjax.model.BodyKinematics]: the mass centre, its partial
velocities v^(r) (paper eq. 9, Appendix A), the partial angular velocities ϖ^(r)
(eq. 10) and the velocity-product part of the mass-centre acceleration (what remains
of dV/dt when u̇ = 0). Kane's method ([`tbsjax.model.kane`][tbsjax.model.kane]) needs nothing else, so a
further body is one more entry in [`bodies`][tbsjax.model.bodies].
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np


class BodyKinematics(NamedTuple):
    """One rigid body's kinematics at (q, u), for N generalized speeds.

    Attributes:
        mass: () the body's mass (kg).
        inertia: () its inertia about its rotation axis through the mass centre (kg·m²).
        position: (2,) the mass centre (x, y) (m).
        v: (2, N) partial velocities of the mass centre (paper eq. 9) (m per unit speed).
        a_bias: (2,) the mass-centre acceleration at u̇ = 0 (m/s²).
        w: (N,) partial angular velocities about the body's axis (paper eq. 10).
    """

    mass: jnp.ndarray  # () kg
    inertia: jnp.ndarray  # () kg·m² about its rotation axis through the mass centre
    position: jnp.ndarray  # (2,) mass centre (x, y), m
    v: jnp.ndarray  # (2, N) partial velocities of the mass centre (paper eq. 9)
    a_bias: jnp.ndarray  # (2,) mass-centre acceleration at u̇ = 0, m/s²
    w: jnp.ndarray  # (N,) partial angular velocities about the body's axis (eq. 10)


class Trig(NamedTuple):
    """The sines and cosines of a state's q, computed once per evaluation.

    Shared by the bodies and the contact (made by [`trig`][tbsjax.model.trig]).

    Attributes:
        s: (4,) sin θ1..θ4.
        c: (4,) cos θ1..θ4.
    """

    s: jnp.ndarray  # (4,) sin θ1..θ4
    c: jnp.ndarray  # (4,) cos θ1..θ4


def _sin_cos_once(a):
    """The sine and cosine of a vector a (n,), evaluated once and stored.

    XLA fuses an elementwise producer into every kernel that consumes it, so without
    care sin q would be re-evaluated in each of the ~8 kernels using it (and there per
    output element where a value is broadcast over the six stations). An identity
    gather is a consumer that reuses its operand's elements; XLA does not fuse an
    expensive op (sin, cos) into such a consumer, so the two are computed in one kernel
    and the gather (exact, cheap) is what the other kernels fuse (the speed-up is in
    docs/accuracy.md, "Why diffrax's Kvaerno5 was slow here").
    """
    n = a.shape[-1]
    sc = jnp.concatenate([jnp.sin(a), jnp.cos(a)])[np.arange(2 * n)]
    return sc[:n], sc[n:]


def trig(q) -> Trig:
    """The sines and cosines of q: one vector sine and cosine for all four coordinates.

    Args:
        q: (4,) generalized coordinates [θ1, θ2, θ3, θ4] (rad).

    Returns:
        Trig: the sines and cosines, each (4,).
    """
    return Trig(*_sin_cos_once(q))


def shifted(tr: Trig, i: int, zeta):
    """(sin, cos)(q_i + ζ) by the angle-addition formula from sin/cos q_i and sin/cos ζ.

    sin/cos ζ depend on parameters only: a vmap over states does not batch them, and
    in a loop with fixed parameters XLA hoists them out (seen for lax.fori_loop).
    """
    sz, cz = _sin_cos_once(jnp.reshape(zeta, (1,)))
    s, c = tr.s[i], tr.c[i]
    return s * cz[0] + c * sz[0], c * cz[0] - s * sz[0]


def bodies(q, u, p, tr: Trig | None = None) -> tuple[BodyKinematics, ...]:
    """The kinematics of crank B1, link B2, slider B3 and groove B4 at state (q, u).

    Partial velocities as in Appendix A of the paper (with ζg kept general).

    Args:
        q: (4,) generalized coordinates [θ1, θ2, θ3, θ4] (rad).
        u: (4,) generalized speeds q̇ (rad/s).
        p: the [`Params`][tbsjax.Params].
        tr: the state's [`trig`][tbsjax.model.trig] if the caller already has it (computed otherwise).

    Returns:
        tuple[BodyKinematics, ...]: (crank, link, slider, groove), 4 speeds each.
    """
    if tr is None:
        tr = trig(q)
    u1, u2, u3 = u[0], u[1], u[2]
    s1, c1, s2, c2 = tr.s[0], tr.c[0], tr.s[1], tr.c[1]
    sg, cg = shifted(tr, 2, p.zeta_g)  # θ3 + ζg
    z = jnp.zeros(())
    zero2 = jnp.zeros(2)

    d1 = jnp.stack([-s1, c1])  # d(cos, sin)/dθ1
    d2 = jnp.stack([-s2, -c2])  # d e2/dθ2
    d3 = jnp.stack([-sg, cg])

    crank = BodyKinematics(
        mass=p.m1,
        inertia=p.J1,
        position=p.rho1 * jnp.stack([c1, s1]),
        v=jnp.stack([p.rho1 * d1, zero2, zero2, zero2], axis=1),
        a_bias=-p.rho1 * u1**2 * jnp.stack([c1, s1]),
        w=jnp.stack([1.0 + z, z, z, z]),
    )
    o2 = p.l1 * jnp.stack([c1, s1])
    e2 = jnp.stack([c2, -s2])
    link = BodyKinematics(
        mass=p.m2,
        inertia=p.J2,
        position=o2 + p.rho2 * e2,
        v=jnp.stack([p.l1 * d1, p.rho2 * d2, zero2, zero2], axis=1),
        a_bias=-p.l1 * u1**2 * jnp.stack([c1, s1]) - p.rho2 * u2**2 * e2,
        w=jnp.stack([z, -1.0 + z, z, z]),
    )
    slider = BodyKinematics(
        mass=p.m3,
        inertia=p.J3,
        position=o2 + p.l2 * e2 + p.rho3 * jnp.stack([cg, sg]),
        v=jnp.stack([p.l1 * d1, p.l2 * d2, p.rho3 * d3, zero2], axis=1),
        a_bias=(
            -p.l1 * u1**2 * jnp.stack([c1, s1]) - p.l2 * u2**2 * e2 - p.rho3 * u3**2 * jnp.stack([cg, sg])
        ),
        w=jnp.stack([z, z, 1.0 + z, z]),
    )
    # The groove turns about its own (fixed) axis through its mass centre: it has
    # rotational inertia J4 only (its rotation axis is x, the others' z; Kane's sum
    # never mixes them because each body contributes J·ϖϖᵀ about its own axis).
    groove = BodyKinematics(
        mass=p.m4,
        inertia=p.J4,
        position=zero2,
        v=jnp.zeros((2, 4)),
        a_bias=zero2,
        w=jnp.stack([z, z, z, 1.0 + z]),
    )
    return crank, link, slider, groove


def partial_velocity_matrix(q, p):
    """The paper's Appendix A matrix v, shape (4, 4, 2).

    Rows r = 1..4 (speeds), columns bodies 1..4, entries (x, y) components.
    """
    bs = bodies(q, jnp.zeros(4), p)
    return jnp.stack([jnp.transpose(b.v) for b in bs], axis=1)
