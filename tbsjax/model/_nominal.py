"""The nominal mechanism (no clearance): one degree of freedom, closed form, no ODE.

θ2 = asin((l1/l2) sin θ1), θ3 = θ4 = 0. With J(θ1) = ∂q/∂θ1 = [1, θ2′, 0, 0] the
generalized inertia is M_n(θ1) = Jᵀ M(q) J and, at constant speed ω,

    M_d0(θ1) = ½ M_n′(θ1) ω² + V′(θ1)

(docs/conventions.md). M_n′ and V′ are exact derivatives of the closed forms (autodiff, no
differencing). Also the initial state of the clearance model (paper §5) and the
nominal joint forces by Newton–Euler.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import _kane as kane
from ._effects import gravity_potential
from ._kinematics import bodies as body_kinematics


def link_angle(theta1, p):
    """θ2 = asin((l1/l2) sin θ1) of the nominal mechanism.

    Args:
        theta1: crank angle (rad).
        p: the [`Params`][tbsjax.Params].

    Returns:
        The link angle (rad), of theta1's shape.
    """
    return jnp.arcsin(p.l1 * jnp.sin(theta1) / p.l2)


def link_angle_rate_ratio(theta1, p):
    """dθ2/dθ1 of the nominal mechanism.

    Args:
        theta1: crank angle (rad).
        p: the [`Params`][tbsjax.Params].

    Returns:
        The ratio (dimensionless), of theta1's shape.
    """
    return p.l1 * jnp.cos(theta1) / (p.l2 * jnp.cos(link_angle(theta1, p)))


def nominal_q(theta1, p):
    """The nominal coordinates q = [θ1, θ2(θ1), 0, 0].

    Args:
        theta1: () crank angle (rad).
        p: the [`Params`][tbsjax.Params].

    Returns:
        jax.Array: (4,) q (rad).
    """
    return jnp.stack([theta1, link_angle(theta1, p), 0.0 * theta1, 0.0 * theta1])


def _jac(theta1, p):
    return jnp.stack([1.0 + 0.0 * theta1, link_angle_rate_ratio(theta1, p), 0.0 * theta1, 0.0 * theta1])


def generalized_inertia(theta1, p):
    """The nominal generalized inertia M_n(θ1) = Jᵀ M J.

    Args:
        theta1: () crank angle (rad).
        p: the [`Params`][tbsjax.Params].

    Returns:
        jax.Array: () M_n (kg·m²).
    """
    J = _jac(theta1, p)
    bs = body_kinematics(nominal_q(theta1, p), J, p)
    return J @ kane.mass_matrix(bs) @ J


def potential(theta1, p, gravity: bool = True):
    """The nominal potential energy V(θ1) = Σ m g y_C.

    Args:
        theta1: () crank angle (rad).
        p: the [`Params`][tbsjax.Params].
        gravity: False gives V = 0.

    Returns:
        jax.Array: () V (J).
    """
    if not gravity:
        return 0.0 * theta1
    bs = body_kinematics(nominal_q(theta1, p), jnp.zeros(4), p)
    return gravity_potential(bs, p)


def input_torque(theta1, p, gravity: bool = True):
    """The nominal input torque M_d0(θ1) = ½ M_n′ ω² + V′ at constant speed (docs/conventions.md).

    Args:
        theta1: () crank angle (rad).
        p: the [`Params`][tbsjax.Params] (ω is the speed).
        gravity: include the potential's V′.

    Returns:
        jax.Array: () M_d0 (N·m); M_n′ and V′ are exact (autodiff).
    """
    dM = jax.grad(generalized_inertia)(theta1, p)
    dV = jax.grad(potential)(theta1, p, gravity) if gravity else 0.0
    return 0.5 * dM * p.omega**2 + dV


def initial_state(p):
    """The initial state of paper §5: the nominal mechanism at θ10, shaft centred.

    Args:
        p: the [`Params`][tbsjax.Params] (θ10 and ω).

    Returns:
        tuple: q0 (4,) (rad) and u0 (4,) (rad/s), with θ̇3 = θ̇4 = 0.
    """
    th1 = p.theta10
    q0 = nominal_q(th1, p)
    u0 = jnp.stack([p.omega, link_angle_rate_ratio(th1, p) * p.omega, 0.0 * th1, 0.0 * th1])
    return q0, u0


def motion(theta1, p):
    """The nominal motion at a crank angle, at constant speed ω.

    Args:
        theta1: () crank angle (rad).
        p: the [`Params`][tbsjax.Params].

    Returns:
        tuple: q (4,) (rad), u (4,) (rad/s) and u̇ (4,) (rad/s²).
    """
    J = _jac(theta1, p)
    dJ = jax.jacfwd(_jac)(theta1, p)
    return nominal_q(theta1, p), J * p.omega, dJ * p.omega**2


def joint_forces(theta1, p, gravity: bool = True):
    """The nominal joint forces, by Newton–Euler on link B2 and slider B3.

    Args:
        theta1: () crank angle (rad).
        p: the [`Params`][tbsjax.Params].
        gravity: include gravity.

    Returns:
        tuple: F12 (2,), the force of the crank on the link at O2 (N); F23y (), the
        y-force of the link on the slider at O3 (N); N (), the sleeve's normal force on
        the slider (N).
    """
    q, u, ud = motion(theta1, p)
    bs = body_kinematics(q, u, p)
    _, link, slider, _ = bs
    a2 = kane.mass_centre_acceleration(link, ud)
    a3 = kane.mass_centre_acceleration(slider, ud)
    g = p.g if gravity else 0.0
    o2 = p.l1 * jnp.stack([jnp.cos(q[0]), jnp.sin(q[0])])
    o3 = o2 + p.l2 * jnp.stack([jnp.cos(q[1]), -jnp.sin(q[1])])
    c2 = link.position
    F23x = p.m3 * a3[0]
    # link: F12 − F23 + m2 g⃗ = m2 a2;  J2·(−θ̈2) = (O2−C2)×F12 + (O3−C2)×(−F23)
    # unknowns x = [F12x, F12y, F23y]
    r12 = o2 - c2
    r32 = o3 - c2
    A = jnp.array([[1.0, 0.0, 0.0], [0.0, 1.0, -1.0], [-r12[1], r12[0], -r32[0]]])
    rhs = jnp.stack(
        [
            p.m2 * a2[0] + F23x,
            p.m2 * a2[1] + p.m2 * g,
            p.J2 * (-ud[1]) - r32[1] * F23x,
        ]
    )
    x = jnp.linalg.solve(A, rhs)
    F12 = x[:2]
    N = p.m3 * a3[1] + p.m3 * g - x[2]
    return F12, x[2], N
