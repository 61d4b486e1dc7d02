"""Observables (docs/conventions.md's table) and figures of merit (paper eq. 20–21).

Every observable is computed from the state and the equations of motion at the saved
time: ÿ3 from u̇ (Kane's equations), never by differencing samples. Only the names in
``scene.outputs`` are computed (plus what they need).
"""

from __future__ import annotations

import jax.numpy as jnp

from . import _kane as kane
from . import _nominal as nominal
from ._effects import tbs_contact
from ._equations import evaluate, unpack
from ._kinematics import bodies as body_kinematics
from ._scene import CONTACT_OBSERVABLES, Scene

DYNAMIC_OBSERVABLES = ("y3_ddot", "Md", "F1y")
"""The observables that need the equations of motion solved at the saved time (u̇ or M_d)."""


def observe(t, y, p, scene: Scene) -> dict[str, jnp.ndarray]:
    """Observables at one saved time (scalars), only those in scene.outputs.

    Three tiers, each computed only when a wanted name needs it, so the traced graph
    holds nothing else: the coordinates alone (θ1, α, β), the body kinematics (y3),
    the contact state (Fy, Fa_i, φ_i, λ_i) and the full equations of motion
    (ÿ3, M_d, F1y: a linear solve of Kane's equations). M_d0 is the nominal closed
    form at the same crank angle.

    Args:
        t: () time (s).
        y: (n_states,) the state.
        p: the [`Params`][tbsjax.Params].
        scene: the [`Scene`][tbsjax.Scene]; ``scene.outputs`` names what to compute.

    Returns:
        dict[str, jax.Array]: observable name -> () value in SI units
        ([`tbsjax.OBSERVABLES`][tbsjax.OBSERVABLES], [`tbsjax.UNITS`][tbsjax.UNITS]).
    """
    want = set(scene.outputs)
    q, u = unpack(t, y, p, scene)
    out = {}
    if "theta1" in want:
        out["theta1"] = q[0]
    if "alpha" in want:
        out["alpha"] = q[2]
    if "beta" in want:
        out["beta"] = q[3]
    ev = evaluate(t, y, p, scene) if want & set(DYNAMIC_OBSERVABLES) else None
    if "y3" in want:
        bs = ev.bodies if ev is not None else body_kinematics(q, u, p)
        out["y3"] = bs[2].position[1]
    if ev is not None:
        _, link, slider, _ = ev.bodies
        a3 = kane.mass_centre_acceleration(slider, ev.u_dot)
        if "y3_ddot" in want:
            out["y3_ddot"] = a3[1]
        if "Md" in want:
            out["Md"] = ev.Md
    if "Md0" in want:
        out["Md0"] = nominal.input_torque(q[0], p, scene.gravity)
    if not want & (set(CONTACT_OBSERVABLES) | {"F1y"}):
        return out
    c = ev.contact if ev is not None and ev.contact is not None else tbs_contact(q, u, p, scene.damping)
    # force of the groove on the shaft: −Σ p n per station, (y, z) components
    f_station = -c.force[:, None] * c.normal  # (6, 2)
    fy_total = jnp.sum(f_station[:, 0])
    if "Fy" in want:
        out["Fy"] = fy_total
    for i in range(3):
        grp = f_station[2 * i : 2 * i + 2].sum(axis=0)
        if f"Fa_{i + 1}" in want:
            out[f"Fa_{i + 1}"] = c.force[2 * i] + c.force[2 * i + 1]
        if f"phi_{i + 1}" in want:
            out[f"phi_{i + 1}"] = jnp.arctan2(grp[0], grp[1])
        if f"lam_{i + 1}" in want:
            out[f"lam_{i + 1}"] = jnp.maximum(c.lam[2 * i], c.lam[2 * i + 1])
    if "F1y" in want:
        assert ev is not None  # F1y is a dynamic observable: the equations were evaluated
        # Newton on link + slider: F12 + F_contact + gravity = m2 a2 + m3 a3
        a2 = kane.mass_centre_acceleration(link, ev.u_dot)
        g = p.g if scene.gravity else 0.0
        out["F1y"] = p.m2 * a2[1] + p.m3 * a3[1] + (p.m2 + p.m3) * g - fy_total
    return out


def observe_ideal(theta1, p, scene: Scene) -> dict[str, jnp.ndarray]:
    """Observables of the ideal (no-clearance) mechanism, in closed form.

    Args:
        theta1: () crank angle (rad).
        p: the [`Params`][tbsjax.Params].
        scene: the [`Scene`][tbsjax.Scene] (``joint="ideal"``); ``scene.outputs`` names
            what to compute (M_d equals M_d0 here).

    Returns:
        dict[str, jax.Array]: observable name -> () value in SI units.
    """
    want = set(scene.outputs)
    q, u, ud = nominal.motion(theta1, p)
    _, link, slider, _ = body_kinematics(q, u, p)
    out = {}
    if "theta1" in want:
        out["theta1"] = theta1
    if "alpha" in want:
        out["alpha"] = q[2]
    if "beta" in want:
        out["beta"] = q[3]
    if "y3" in want:
        out["y3"] = slider.position[1]
    if "y3_ddot" in want:
        out["y3_ddot"] = kane.mass_centre_acceleration(slider, ud)[1]
    if want & {"Md", "Md0"}:
        md0 = nominal.input_torque(theta1, p, scene.gravity)
        if "Md" in want:
            out["Md"] = md0
        if "Md0" in want:
            out["Md0"] = md0
    if "F1y" in want:
        out["F1y"] = nominal.joint_forces(theta1, p, scene.gravity)[0][1]
    return out


def figures_of_merit(obs: dict[str, jnp.ndarray]) -> dict[str, jnp.ndarray]:
    """The paper's figures of merit over the saved cycle (eq. 20–21).

    Args:
        obs: observable name -> (..., N) samples of one cycle (last axis).

    Returns:
        dict[str, jax.Array]: ``delta_alpha`` = α_max − α_min (rad) when ``alpha`` is
        there, ``eta_Md`` = max |M_d − M_d0| (N·m) when both torques are; shape (...).
    """
    out = {}
    if "alpha" in obs:
        out["delta_alpha"] = jnp.max(obs["alpha"], axis=-1) - jnp.min(obs["alpha"], axis=-1)
    if "Md" in obs and "Md0" in obs:
        out["eta_Md"] = jnp.max(jnp.abs(obs["Md"] - obs["Md0"]), axis=-1)
    return out
