"""Bearing moment M_f on the sleeve about x (paper Appendix A, L = [.., M_f]).

'viscous':  M_f = −c·β̇                      (friction_viscous, N·m·s)
'coulomb':  M_f = −M_c·tanh(β̇ / ε)           (friction_coulomb N·m, friction_smoothing ε rad/s)
The tanh smoothing keeps the vector field differentiable; as ε → 0 it tends to
the sign law. Only scenes with groove_friction ≠ 'off' call this.
"""

import jax.numpy as jnp


def groove_friction_force(u, p, law: str):
    """The generalized force of the sleeve's bearing moment M_f.

    Args:
        u: (4,) generalized speeds (rad/s); u[3] = β̇.
        p: the [`Params`][tbsjax.Params] (friction_viscous, or friction_coulomb and
            friction_smoothing).
        law: ``"viscous"`` or ``"coulomb"`` ([`tbsjax.model.FRICTIONS`][tbsjax.model.FRICTIONS] except
            ``"off"``).

    Returns:
        jax.Array: (4,) Q (N·m); only the θ4 entry is non-zero.

    Raises:
        ValueError: another law (a Scene never passes one).
    """
    beta_dot = u[3]
    if law == "viscous":
        mf = -p.friction_viscous * beta_dot
    elif law == "coulomb":
        mf = -p.friction_coulomb * jnp.tanh(beta_dot / p.friction_smoothing)
    else:
        raise ValueError(law)
    return jnp.zeros(4).at[3].set(mf)
