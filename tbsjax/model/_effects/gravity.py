"""Gravity, g along −y (docs/conventions.md). Generalized force Q_r = Σ_i (−m_i g ŷ)·v_i^(r) (eq. 11)."""


def gravity_force(bodies, p):
    """The generalized force of gravity on all bodies, Q_r = −g Σ m_i v_i,y^(r) (eq. 11).

    Args:
        bodies: the bodies' kinematics ([`tbsjax.model.bodies`][tbsjax.model.bodies]), N speeds each.
        p: the [`Params`][tbsjax.Params] (g).

    Returns:
        jax.Array: (N,) generalized forces (N·m).
    """
    return -p.g * sum(b.mass * b.v[1] for b in bodies)


def gravity_potential(bodies, p):
    """The potential energy of gravity, V = g Σ m_i y_C,i.

    Args:
        bodies: the bodies' kinematics.
        p: the [`Params`][tbsjax.Params] (g).

    Returns:
        jax.Array: () V (J).
    """
    return p.g * sum(b.mass * b.position[1] for b in bodies)


__all__ = ["gravity_force", "gravity_potential"]
