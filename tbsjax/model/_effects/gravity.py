"""Gravity, g along −y (MODEL.md). Generalized force Q_r = Σ_i (−m_i g ŷ)·v_i^(r) (eq. 11)."""

import jax.numpy as jnp


def gravity_force(bodies, p):
    """Q (N,) of gravity on all bodies."""
    return -p.g * sum(b.mass * b.v[1] for b in bodies)


def gravity_potential(bodies, p):
    """V = Σ m g y_C (J)."""
    return p.g * sum(b.mass * b.position[1] for b in bodies)


__all__ = ["gravity_force", "gravity_potential", "jnp"]
