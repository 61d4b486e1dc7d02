"""Kane's method for the basal system (paper eq. 9–14) in mass-matrix form.

For bodies with mass-centre partial velocities v_i^(r) and partial angular velocities
ϖ_i^(r) the generalized inertia force is F*^(r) = −Σ_i [m_i v_i^(r)·a_i + J_i ϖ_i^(r) α_i]
(eq. 12). With a_i = v_i u̇ + a_bias,i and α_i = ϖ_i·u̇ this is −(M u̇ + h), so Kane's
equations F + F* = 0 (eq. 13) read

    M(q) u̇ = Q(q, u, t) − h(q, u),

M = Σ m_i v_iᵀ v_i + J_i ϖ_i ϖ_iᵀ and h = Σ m_i v_iᵀ a_bias,i. Q is the generalized
active force (eq. 11): the sum of the effects a scene switched on. Nothing here
depends on which bodies exist, so another body (or a second clearance joint's
generalized force) is one more term.
"""

from __future__ import annotations

import functools
import operator

import jax.numpy as jnp

from ._kinematics import BodyKinematics

# The contractions below are over the two in-plane components only; written as products
# and sums they fuse into a few elementwise kernels, where ``@`` would make each one a
# separate (on CPU, comparatively expensive) dot call, and more of them under jacfwd.


def mass_matrix(bodies: tuple[BodyKinematics, ...]) -> jnp.ndarray:
    """The mass matrix M(q) = Σ m vᵀv + J ϖϖᵀ (paper eq. 12).

    Args:
        bodies: the bodies' kinematics ([`tbsjax.model.bodies`][tbsjax.model.bodies]), N speeds each.

    Returns:
        jax.Array: (N, N) symmetric positive semi-definite (kg·m² in angle coordinates).
    """
    return functools.reduce(
        operator.add,
        (
            b.mass * jnp.sum(b.v[:, :, None] * b.v[:, None, :], axis=0) + b.inertia * jnp.outer(b.w, b.w)
            for b in bodies
        ),
    )


def velocity_forces(bodies: tuple[BodyKinematics, ...]) -> jnp.ndarray:
    """The velocity-product forces h(q, u) = Σ m vᵀ a_bias.

    They are the generalized inertia force at u̇ = 0, negated.

    Args:
        bodies: the bodies' kinematics at (q, u), N speeds each.

    Returns:
        jax.Array: (N,) generalized forces (N·m).
    """
    return functools.reduce(operator.add, (b.mass * jnp.sum(b.v * b.a_bias[:, None], axis=0) for b in bodies))


def kinetic_energy(bodies, u) -> jnp.ndarray:
    """The kinetic energy T = ½ uᵀ M u.

    Args:
        bodies: the bodies' kinematics at q, N speeds each.
        u: (N,) generalized speeds (rad/s).

    Returns:
        jax.Array: () kinetic energy (J).
    """
    return 0.5 * u @ mass_matrix(bodies) @ u


def mass_centre_acceleration(body: BodyKinematics, u_dot) -> jnp.ndarray:
    """A body's mass-centre acceleration a = v u̇ + a_bias.

    Args:
        body: the body's kinematics at (q, u), N speeds.
        u_dot: (N,) generalized accelerations (rad/s²).

    Returns:
        jax.Array: (2,) acceleration (x, y) (m/s²).
    """
    return body.v @ u_dot + body.a_bias
