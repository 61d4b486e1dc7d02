"""The closed-form load model of the nominal mechanism and the sudden-change predictor.

The sleeve must carry the shaft B3's load: a y-force N and a z-moment about the tripod
centre A. Their ratio is where the sleeve's resultant acts along the shaft axis,
``x_F = M_A / N`` (m from A). The two bearing stations at s = ±b can carry it with the
shaft lying flat on one side while |x_F| < b; beyond, one station unloads and the shaft
tilts across the clearance (α ≈ ±r0/b). So the crank angles where x_F(θ1) of the
*nominal* mechanism crosses ±b predict where the motion changes suddenly
(`load_line`, `predicted_change_angles`); it depends on the linkage and
tripod geometry and speed but not on the clearance.

The tripod geometry (l3, R_d, b, ζg, ζo) is not in the paper. `tune_change_angle`
finds, with gradients of this closed-form model, a geometry whose sudden change falls
at the paper's 113°.
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from tbsjax.model import Params, kane, nominal
from tbsjax.model import bodies as body_kinematics

PAPER_CHANGE_ANGLE_DEG = 113.0
"""The crank angle of the paper's sudden change (deg)."""

#: Geometry variants. 'model': the conventions' defaults (the project's). 'tuned': the mass
#: centre 17° off the shaft axis (ζg = 0.3 rad, the paper lists ξg among its parameters
#: but gives no value) and l3 solved by `tune_change_angle` so that the sleeve's
#: load line reaches the rear bearing station at 113° at 75 rpm.
TUNED_ZETA_G = 0.3


def nominal_loads(theta1, p, gravity: bool = True) -> dict:
    """Nominal (no-clearance) quantities at crank angle θ1 (scalars, SI).

    Md0 (N·m), F1y (crank on link at O2, N), Fy (sleeve on shaft, N), y3, y3_ddot of C3,
    and x_F: where the sleeve's resultant acts along the shaft axis, measured from the
    tripod centre A toward the sleeve (m) — the moment of everything else on B3 about A
    (link force at O3, gravity and d'Alembert force at C3) divided by the sleeve's force.

    Args:
        theta1: the crank angle θ1, rad (traced: jit-, vmap- and grad-able).
        p: the mechanism's parameters (the crank speed ω among them).
        gravity: whether gravity acts.

    Returns:
        dict: "Md0", "F1y", "Fy", "y3", "y3_ddot", "x_F", each a () array.
    """
    q, u, ud = nominal.motion(theta1, p)
    _, _, slider, _ = body_kinematics(q, u, p)
    a3 = kane.mass_centre_acceleration(slider, ud)
    F12, F23y, N = nominal.joint_forces(theta1, p, gravity)
    g = p.g if gravity else 0.0
    o3 = jnp.stack([p.l1 * jnp.cos(q[0]) + p.l2 * jnp.cos(q[1]), p.l1 * jnp.sin(q[0]) - p.l2 * jnp.sin(q[1])])
    a_centre = o3 + p.l3 * jnp.stack([jnp.cos(p.zeta_o), jnp.sin(p.zeta_o)])

    def moment_z(r, f):
        return r[0] * f[1] - r[1] * f[0]

    f_link = jnp.stack([p.m3 * a3[0], F23y])  # the frictionless sleeve takes no x-force
    f_c3 = jnp.stack([0.0, -p.m3 * g]) - p.m3 * a3
    m_others = moment_z(slider.position - a_centre, f_c3) + moment_z(o3 - a_centre, f_link)
    # the sleeve's force N at x_F along the axis balances it: x_F·N + m_others = 0
    return {
        "Md0": nominal.input_torque(theta1, p, gravity),
        "F1y": F12[1],
        "Fy": N,
        "y3": slider.position[1],
        "y3_ddot": a3[1],
        "x_F": -m_others / N,
    }


@jax.jit
def _load_line(p, theta):
    return jax.vmap(lambda a: nominal_loads(a, p)["x_F"])(theta)


def load_line(p: Params, angles_deg) -> np.ndarray:
    """x_F(θ1) of the nominal mechanism (m), (N,) for crank angles in degrees.

    Args:
        p: the mechanism's parameters.
        angles_deg: (N,) crank angles, deg.

    Returns:
        np.ndarray: (N,) x_F, m from the tripod centre A.
    """
    return np.asarray(_load_line(p, jnp.deg2rad(jnp.asarray(angles_deg, jnp.float64))))


def crossings_deg(angles_deg, values, level) -> list[float]:
    """Crank angles (deg) where a periodic sampled signal crosses `level` (linear interp.).

    Args:
        angles_deg: (N,) increasing crank angles over one cycle, deg.
        values: (N,) the signal at those angles.
        level: the level crossed, in the signal's unit.

    Returns:
        list[float]: the crossing angles in [0, 360), deg, in sample order.
    """
    a = np.asarray(angles_deg, float)
    v = np.asarray(values, float) - level
    v2 = np.roll(v, -1)
    a2 = np.roll(a, -1)
    a2 = np.where(a2 < a, a2 + 360.0, a2)
    idx = np.nonzero((np.sign(v) != np.sign(v2)) & (v != v2))[0]
    return [float(np.mod(a[i] + (a2[i] - a[i]) * v[i] / (v[i] - v2[i]), 360.0)) for i in idx]


def predicted_change_angles(p: Params, n: int = 1440) -> list[float]:
    """Crank angles (deg) where the sleeve's load line x_F crosses a bearing station ±b.

    Args:
        p: the mechanism's parameters.
        n: samples of the load line over one cycle.

    Returns:
        list[float]: the crossing angles, deg, sorted.
    """
    ang = np.arange(n) * 360.0 / n
    x = load_line(p, ang)
    b = float(p.b)
    return sorted(crossings_deg(ang, x, b) + crossings_deg(ang, x, -b))


@jax.jit
def _angle_gradients(p, theta):
    def residual(th, pp):
        x = nominal_loads(th, pp)["x_F"]
        return x - jnp.sign(jax.lax.stop_gradient(x)) * pp.b  # the station it sits at

    return jax.grad(residual, argnums=(0, 1))(theta, p)


def change_angle_sensitivity(
    p: Params, angle_deg: float, fields=("l3", "zeta_g", "b", "rho3", "l1", "l2")
) -> dict:
    """The sensitivities dθ*/d(field) (deg per SI unit) of a predicted change angle θ*.

    θ* is where x_F = ±b; by the implicit-function theorem on x_F(θ*, p) ∓ b = 0 with
    jax.grad.

    Args:
        p: the mechanism's parameters.
        angle_deg: θ*, a predicted change angle, deg.
        fields: the Params fields to differentiate by.

    Returns:
        dict: field -> dθ*/d(field), deg per SI unit of the field.
    """
    d_theta, d_p = _angle_gradients(p, jnp.deg2rad(jnp.asarray(angle_deg, jnp.float64)))
    return {f: float(-getattr(d_p, f) / d_theta * 180.0 / np.pi) for f in fields}


@partial(jax.jit, static_argnames="name")
def _tune_residual(p, v, theta, station, name):
    def residual(value):
        pp = p.replace(**{name: value})
        return nominal_loads(theta, pp)["x_F"] - station * pp.b

    return jax.value_and_grad(residual)(v)


def tune_change_angle(
    p: Params,
    target_deg: float = PAPER_CHANGE_ANGLE_DEG,
    name: str = "l3",
    station: float = -1.0,
    iterations: int = 20,
):
    """Newton on one geometry field `name` so that x_F(target) = station·b.

    The load line then reaches a bearing station at the target crank angle; d x_F/d(name)
    from jax.grad.

    Args:
        p: the mechanism's parameters (the start of the Newton iteration).
        target_deg: the target crank angle, deg.
        name: the Params field solved for.
        station: which bearing station, in units of b (−1: the rear one, +1: the front).
        iterations: at most this many Newton steps (stops at |residual| < 1e-12 m).

    Returns:
        tuple: (Params with the solved field, history of (value, x_F(target) − station·b)).
    """
    th = jnp.asarray(math.radians(target_deg))
    v = jnp.asarray(getattr(p, name), jnp.float64)
    hist = []
    for _ in range(iterations):
        r, g = _tune_residual(p, v, th, jnp.asarray(station, jnp.float64), name)
        hist.append((float(v), float(r)))
        if abs(float(r)) < 1e-12:
            break
        v = v - r / g
    return p.replace(**{name: v}), hist


def tuned_geometry() -> tuple[dict, list]:
    """The tuned geometry: ζg = TUNED_ZETA_G and the l3 that puts a change at 113°.

    Returns (the geometry as Params keywords, tune_change_angle's Newton history).
    """
    p, hist = tune_change_angle(Params.paper(zeta_g=TUNED_ZETA_G))
    return {"zeta_g": TUNED_ZETA_G, "l3": float(p.l3)}, hist


def geometry_scan(zeta_gs=(0.0, 0.15, 0.3, 0.5), l3_offsets_mm=(-3.0, 0.0, 3.0)) -> list[dict]:
    """Closed-form scan: for each ζg, the l3 that puts a change at 113° (75 rpm), and more.

    Also the other predicted change angles, their sensitivities, and what the l3 offsets
    do.

    Args:
        zeta_gs: the mass-centre angles ζg scanned, rad.
        l3_offsets_mm: offsets of the tuned l3 whose predicted change angles are listed,
            mm.

    Returns:
        list[dict]: one row per ζg (the tuned l3 in m, predicted angles in deg, ...).
    """
    rows = []
    for zg in zeta_gs:
        p, _ = tune_change_angle(Params.paper(zeta_g=zg))
        l3 = float(p.l3)
        sens = change_angle_sensitivity(p, PAPER_CHANGE_ANGLE_DEG)
        x = load_line(p, np.arange(0.0, 360.0, 0.5))
        row = {
            "zeta_g": zg,
            "l3": l3,
            "predicted_deg": predicted_change_angles(p),
            "x_F_range_mm": [float(x.min() * 1e3), float(x.max() * 1e3)],
            "dtheta_dl3_deg_per_mm": sens["l3"] * 1e-3,
            "dtheta_dzeta_g_deg_per_deg": sens["zeta_g"] * np.pi / 180.0,
            "dtheta_db_deg_per_mm": sens["b"] * 1e-3,
            "offsets": {},
        }
        for off in l3_offsets_mm:
            row["offsets"][f"{off:+g}mm"] = predicted_change_angles(p.replace(l3=l3 + off * 1e-3))
        for rpm in (183.0, 429.0):
            row[f"predicted_deg_{rpm:g}rpm"] = predicted_change_angles(p.replace(omega=rpm * 2 * np.pi / 60))
        rows.append(row)
    return rows
