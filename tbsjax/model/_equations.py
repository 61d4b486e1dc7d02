"""The consistent equations of motion (paper eq. 19): one vector field for every mode.

    M(q) u̇ = Q_gravity + Q_contact(λ) + Q_friction + Q_drive − h(q, u)

The contact term is gated by λ_ik, decided from the state at every evaluation, so
free flight and contact share one smooth-enough field and no event switching is
needed. Which terms exist is decided in Python from the static [`Scene`][tbsjax.Scene].

State layout (all float64), for the scene's free coordinates F ⊂ {θ1, θ2, θ3, θ4}:
    y = [q_F, u_F, (W_drive, E_dissipated) if scene.energy_audit]
With the constant-speed drive θ1 = θ10 + ωt is not a state.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from . import _kane as kane
from ._effects import crank_motion, gravity_force, groove_friction_force, motor_torque, tbs_contact
from ._effects.tbs_contact import ContactState
from ._kinematics import bodies as body_kinematics
from ._kinematics import trig
from ._linalg import solve_spd  # unrolled Cholesky: a LAPACK call's fixed cost dwarfs a 3×3 solve
from ._scene import Scene

# Characteristic magnitudes of the states, used to make one absolute tolerance mean
# the same thing for every component (see SolverConfig.atol): a 0.1 mm displacement
# at each coordinate's lever arm, and that displacement at 100 rad/s for the rates.
LENGTH_SCALE = 1e-4
"""The displacement (m) at each coordinate's lever arm that [`state_scale`][tbsjax.model.state_scale] calls
one unit of an angle state."""
RATE_SCALE = 100.0
"""The rate (1/s) at which that displacement makes one unit of a speed state."""
ENERGY_SCALE = 1e-3  # J: one unit of the energy-audit states


class Evaluation(NamedTuple):
    """Everything the equations compute at one (t, y) (made by [`evaluate`][tbsjax.model.evaluate]).

    Attributes:
        q: (4,) generalized coordinates [θ1, θ2, θ3, θ4] (rad).
        u: (4,) generalized speeds (rad/s).
        u_dot: (4,) generalized accelerations (rad/s²).
        Md: () input torque on the crank about +z (N·m).
        bodies: the four bodies' kinematics ([`tbsjax.model.bodies`][tbsjax.model.bodies]).
        contact: the TBS joint's [`ContactState`][tbsjax.model.ContactState]; None for an ideal joint.
    """

    q: jnp.ndarray
    u: jnp.ndarray
    u_dot: jnp.ndarray
    Md: jnp.ndarray
    bodies: tuple
    contact: ContactState | None


def n_states(scene: Scene) -> int:
    """The length of the state vector y of a scene.

    Args:
        scene: the [`Scene`][tbsjax.Scene].

    Returns:
        int: 2 per free coordinate, plus 2 energy-audit states when the scene has them.
    """
    return 2 * len(scene.free_coordinates) + (2 if scene.energy_audit else 0)


def state_scale(scene: Scene, p) -> jnp.ndarray:
    """Characteristic magnitude of each state component, in the layout of y.

    One absolute tolerance then means the same for every component: an angle's unit is
    [`LENGTH_SCALE`][tbsjax.model.LENGTH_SCALE] at its lever arm, a speed's that at [`RATE_SCALE`][tbsjax.model.RATE_SCALE].

    Args:
        scene: the [`Scene`][tbsjax.Scene] (which coordinates are free).
        p: the [`Params`][tbsjax.Params] (the lever arms l1, l2, l3, R_d).

    Returns:
        jax.Array: (n_states,) positive scales (rad, rad/s, J).
    """
    lever = jnp.stack([p.l1, p.l2, p.l3, p.R_d])
    idx = jnp.array(scene.free_coordinates)
    ang = LENGTH_SCALE / lever[idx]
    parts = [ang, ang * RATE_SCALE]
    if scene.energy_audit:
        parts.append(jnp.full(2, ENERGY_SCALE))
    return jnp.concatenate(parts)


def _place(values, idx, n=4):
    """Length-n vector with values[k] at static index idx[k] and zeros elsewhere.

    Built from static slices and a stack: a scatter (``.at[idx].set``) or a gather with
    an index array costs more than the arithmetic of this small model on CPU, and
    batched (vmap, jacfwd) it is slower still.
    """
    pos = {i: k for k, i in enumerate(idx)}
    zero = jnp.zeros((), values.dtype)
    return jnp.stack([values[pos[i]] if i in pos else zero for i in range(n)])


def _take(x, idx):
    """x[idx] for a static index tuple, without a gather."""
    return jnp.stack([x[i] for i in idx])


def _take2(A, idx):
    """A[idx][:, idx] for a static index tuple, without a gather."""
    return jnp.stack([jnp.stack([A[i, j] for j in idx]) for i in idx])


def unpack(t, y, p, scene: Scene):
    """The full coordinates and speeds from a state vector.

    With the constant-speed drive θ1 = θ10 + ωt and θ̇1 = ω come from t; coordinates that
    are not free (a fixed groove's θ4) are zero.

    Args:
        t: () time (s).
        y: (n_states,) the state (layout of the module docstring).
        p: the [`Params`][tbsjax.Params].
        scene: the [`Scene`][tbsjax.Scene].

    Returns:
        tuple: q (4,) (rad) and u (4,) (rad/s).
    """
    free = tuple(scene.free_coordinates)
    nf = len(free)
    q = _place(y[:nf], free)
    u = _place(y[nf : 2 * nf], free)
    if scene.drive == "constant_speed":
        th1, w1 = crank_motion(t, p)
        q = jnp.concatenate([th1[None], q[1:]])
        u = jnp.concatenate([w1[None], u[1:]])
    return q, u


def evaluate(t, y, p, scene: Scene) -> Evaluation:
    """Solve Kane's equations at (t, y): accelerations, input torque, contact state.

    Args:
        t: () time (s).
        y: (n_states,) the state.
        p: the [`Params`][tbsjax.Params].
        scene: the [`Scene`][tbsjax.Scene]; its switched-on effects make the sum Q.

    Returns:
        Evaluation: q, u, u̇, M_d, the bodies and the contact state.
    """
    q, u = unpack(t, y, p, scene)
    tr = trig(q)  # sin q, cos q once, shared by the bodies and the contact
    bs = body_kinematics(q, u, p, tr)
    M = kane.mass_matrix(bs)
    # generalized active force without the drive torque (eq. 11): a sum of effects
    Q = -kane.velocity_forces(bs)
    if scene.gravity:
        Q = Q + gravity_force(bs, p)
    contact = None
    if scene.joint == "clearance":
        contact = tbs_contact(q, u, p, scene.damping, tr)
        Q = Q + contact.Q
    if scene.groove_friction != "off":
        Q = Q + groove_friction_force(u, p, scene.groove_friction)

    free = tuple(scene.free_coordinates)
    if scene.drive == "constant_speed":
        # u̇1 = 0: solve the free rows; the first Kane equation then yields M_d.
        u_dot_f = solve_spd(_take2(M, free), _take(Q, free))
        u_dot = _place(u_dot_f, free)
        Md = M[0] @ u_dot - Q[0]
    else:  # motor through a flywheel
        Md = motor_torque(u[0], p)
        e1 = jnp.eye(4)[0]  # (an update by .at[0] would be a scatter)
        M = M + p.flywheel_inertia * jnp.outer(e1, e1)
        Q = Q + Md * e1
        u_dot_f = solve_spd(_take2(M, free), _take(Q, free))
        u_dot = _place(u_dot_f, free)
    return Evaluation(q, u, u_dot, Md, bs, contact)


def vector_field(t, y, args):
    """dy/dt of the consistent model (paper eq. 19), in diffrax's signature.

    Args:
        t: () time (s).
        y: (n_states,) the state.
        args: ``(params, scene)``: the traced [`Params`][tbsjax.Params] and the static
            [`Scene`][tbsjax.Scene].

    Returns:
        jax.Array: (n_states,) the time derivative of y.
    """
    p, scene = args
    ev = evaluate(t, y, p, scene)
    free = tuple(scene.free_coordinates)
    parts = [_take(ev.u, free), _take(ev.u_dot, free)]
    if scene.energy_audit:
        w_rate = ev.Md * ev.u[0]  # power of the drive torque
        diss = ev.contact.dissipation if ev.contact is not None else jnp.zeros(())
        if scene.groove_friction != "off":
            diss = diss - groove_friction_force(ev.u, p, scene.groove_friction)[3] * ev.u[3]
        parts.append(jnp.stack([w_rate, diss]))
    return jnp.concatenate(parts)


def mechanical_energy(ev: Evaluation, p, scene: Scene):
    """Mechanical energy T + V_gravity + V_contact (+ the flywheel's) at one evaluation.

    Args:
        ev: an [`Evaluation`][tbsjax.model.Evaluation].
        p: the [`Params`][tbsjax.Params].
        scene: the [`Scene`][tbsjax.Scene] it was evaluated with.

    Returns:
        jax.Array: () energy (J).
    """
    from ._effects import gravity_potential

    T = kane.kinetic_energy(ev.bodies, ev.u)
    if scene.drive == "motor":
        T = T + 0.5 * p.flywheel_inertia * ev.u[0] ** 2
    V = gravity_potential(ev.bodies, p) if scene.gravity else 0.0
    if ev.contact is not None:
        V = V + ev.contact.potential
    return T + V
