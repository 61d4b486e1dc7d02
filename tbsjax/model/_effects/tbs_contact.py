"""The tripod-ball sliding (TBS) joint with clearance (docs/conventions.md, paper eq. 5–6, 15–18).

Six roller stations ik (group i = 1..3 at γ_i = 120°(i−1), station k at s = ∓b along
the shaft axis from the tripod plane). Station index j = 2(i−1) + k.

Eccentricity of station ik in the y–z plane:
    e_y = O3_y + l3 sin(θ3+ζo) + s_k sin θ3 + R_d cos γ_i cos θ3 − R_d cos(γ_i+θ4)
    e_z = R_d sin γ_i − R_d sin(γ_i+θ4)
r = |e|, δ = r − r0, λ = [δ > 0] (eq. 17), n = e/r, δ̇ = n·ė.
Contact force p = λ·max(0, K δ^{3/2} + damping) acts on the shaft along −n; its
generalized force is Q = −Σ p ∂r/∂q.

Every power and norm uses the double-`where` form so values *and* gradients stay
finite at e = 0 (the initial state) and at δ = 0 (contact onset, where δ^{1/2}
and δ^{-1/2} appear in first and second derivatives).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .._kinematics import Trig, shifted, trig

N_STATIONS = 6
# numpy, not jnp: a jnp constant made at import time is float32 (x64 is switched on later)
SIDE = np.tile(np.array([-1.0, 1.0]), 3)  # s_k / b  (6,)
# cos γ_i, sin γ_i of the three groups (float64 numpy constants, as jnp.cos(GAMMA) gives)
_GAMMA3 = np.deg2rad(np.array([0.0, 120.0, 240.0]))
_COS_G3, _SIN_G3 = np.cos(_GAMMA3), np.sin(_GAMMA3)


class ContactState(NamedTuple):
    """The TBS joint's contact quantities at one state (made by [`tbs_contact`][tbsjax.model.tbs_contact]).

    Station j = 2(i−1) + k is roller group i's station k; (y, z) is the last axis.

    Attributes:
        ecc: (6, 2) eccentricity e_ik of each station (m).
        r: (6,) its length |e_ik| (m).
        delta: (6,) penetration r − r0 (m; negative in free flight).
        delta_dot: (6,) penetration rate n·ė (m/s).
        lam: (6,) contact state, 0 or 1 (eq. 17).
        force: (6,) normal force p_ik ≥ 0 (N).
        normal: (6, 2) unit normal n_ik = e/r.
        Q: (4,) generalized force of the contact (N·m).
        dissipation: () power lost in contact damping (W; ≥ 0 up to the clipping).
        potential: () elastic energy Σ (2/5) K δ₊^(5/2) (J).
    """

    ecc: jnp.ndarray
    r: jnp.ndarray
    delta: jnp.ndarray
    delta_dot: jnp.ndarray
    lam: jnp.ndarray
    force: jnp.ndarray
    normal: jnp.ndarray
    Q: jnp.ndarray
    dissipation: jnp.ndarray
    potential: jnp.ndarray


def safe_pow(x, a):
    """x₊**a with finite values and derivatives everywhere (0 for x ≤ 0)."""
    pos = x > 0
    return jnp.where(pos, jnp.where(pos, x, 1.0) ** a, 0.0)


def safe_pow_half(x, k: int):
    """The power x₊**(k + 1/2) for a static integer k ≥ 0, computed as x₊ᵏ·√x₊.

    The value of ``safe_pow(x, k + 0.5)`` to rounding, with one square root instead of a power
    (exp and log), and the same double `where` (finite derivatives, 0 for x ≤ 0).
    """
    pos = x > 0
    xs = jnp.where(pos, x, 1.0)
    return jnp.where(pos, xs**k * jnp.sqrt(xs), 0.0)


def safe_norm(e):
    """|e| along the last axis with a finite gradient at e = 0."""
    r2 = jnp.sum(e**2, axis=-1)
    pos = r2 > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, r2, 1.0)), 0.0)


def eccentricity(q, p, tr: Trig | None = None):
    """The stations' eccentricities e_ik and their Jacobian ∂e/∂q, in closed form.

    sin/cos(θ3+ζo) and sin/cos(γ_i+θ4) come from sin/cos θ3, θ4 by the angle-addition
    formula, the latter for the three groups, then repeated to the six stations.

    Args:
        q: (4,) generalized coordinates (rad).
        p: the [`Params`][tbsjax.Params].
        tr: the state's [`tbsjax.model.trig`][tbsjax.model.trig] if the caller already has it.

    Returns:
        tuple: e (6, 2) (m) and ∂e/∂q (6, 2, 4) (m/rad).
    """
    if tr is None:
        tr = trig(q)
    s1, s2, s3, s4 = tr.s[0], tr.s[1], tr.s[2], tr.s[3]
    c1, c2, c3, c4 = tr.c[0], tr.c[1], tr.c[2], tr.c[3]
    s3o, c3o = shifted(tr, 2, p.zeta_o)  # θ3 + ζo
    s = SIDE * p.b
    cg, sg = jnp.repeat(_COS_G3, 2), jnp.repeat(_SIN_G3, 2)
    cgb = jnp.repeat(_COS_G3 * c4 - _SIN_G3 * s4, 2)  # cos(γ+θ4)
    sgb = jnp.repeat(_SIN_G3 * c4 + _COS_G3 * s4, 2)  # sin(γ+θ4)
    o3y = p.l1 * s1 - p.l2 * s2
    ey = o3y + p.l3 * s3o + s * s3 + p.R_d * cg * c3 - p.R_d * cgb
    ez = p.R_d * (sg - sgb)
    ecc = jnp.stack([ey, ez], axis=-1)
    ones = jnp.ones(N_STATIONS)
    zeros = jnp.zeros(N_STATIONS)
    dey = jnp.stack(
        [
            p.l1 * c1 * ones,
            -p.l2 * c2 * ones,
            p.l3 * c3o + s * c3 - p.R_d * cg * s3,
            p.R_d * sgb,
        ],
        axis=-1,
    )
    dez = jnp.stack([zeros, zeros, zeros, -p.R_d * cgb], axis=-1)
    return ecc, jnp.stack([dey, dez], axis=1)


def contact_force(delta, delta_dot, p, damping: str):
    """The normal force of the contact law at each station (paper eq. 6).

    - ``'none'``: K δ^(3/2) (Hertz, no loss: e = 1);
    - ``'paper'``: K δ^(3/2) + μ δ^n δ̇ (eq. 5–6, docs/conventions.md; n = 1 in the paper);
    - ``'hunt_crossley'``, ``'lankarani_nikravesh'``: K δ^(3/2) (1 + χ δ̇).

    The last two are one force law. Lankarani–Nikravesh write χ = 3(1−e²)/(4 v⁻) with
    v⁻ the approach speed of the current impact; without storing v⁻ (which would need
    event detection and a state per station) χ is a constant, i.e. the law is
    calibrated at one reference speed. The names differ only in how χ is chosen from
    a target restitution e ([`damping_factor`][tbsjax.model.damping_factor]). Every law is clipped at p ≥ 0 so
    a separating roller is not pulled back (this is what makes e(χv) saturate).

    Args:
        delta: penetration δ (m), any shape.
        delta_dot: penetration rate δ̇ (m/s), delta's shape.
        p: the [`Params`][tbsjax.Params] (K, mu, n, chi).
        damping: the law ([`tbsjax.model.DAMPINGS`][tbsjax.model.DAMPINGS]).

    Returns:
        tuple: the force p ≥ 0 (N), its elastic part K δ₊^(3/2) (N) and the contact
        state λ (0/1), each of delta's shape.

    Raises:
        ValueError: an unknown law (a Scene never passes one).
    """
    elastic = p.K * safe_pow_half(delta, 1)
    if damping == "none":
        total = elastic
    elif damping == "paper":
        total = elastic + p.mu * safe_pow(delta, p.n) * delta_dot
    elif damping in ("hunt_crossley", "lankarani_nikravesh"):
        total = elastic * (1.0 + p.chi * delta_dot)
    else:
        raise ValueError(damping)
    lam = (delta > 0).astype(delta.dtype)
    return lam * jnp.maximum(total, 0.0), elastic, lam


def damping_factor(e, v_ref, law: str = "hunt_crossley"):
    """The damping factor χ of p = K δ^(3/2) (1 + χ δ̇) for a restitution e at v_ref.

    - ``'hunt_crossley'``: χ = 3(1 − e) / (2 v_ref) (Hunt & Crossley 1975);
    - ``'lankarani_nikravesh'``: χ = 3(1 − e²) / (4 v_ref) (Lankarani & Nikravesh 1990).

    Both are first order in 1 − e (they agree as e → 1 and under-damp for e ≲ 0.9);
    [`tbsjax.model.restitution`][tbsjax.model.restitution] gives the exact e of any χ (docs/effects.md).
    For this law e depends on χ·v only, so a χ chosen at v_ref gives a larger e at
    slower impacts and a smaller one at faster impacts.

    Args:
        e: target coefficient of restitution, in (0, 1].
        v_ref: approach speed the factor is calibrated at (m/s).
        law: ``'hunt_crossley'`` or ``'lankarani_nikravesh'``.

    Returns:
        χ (s/m), of e's shape.

    Raises:
        ValueError: another law.
    """
    if law == "hunt_crossley":
        return 1.5 * (1.0 - e) / v_ref
    if law == "lankarani_nikravesh":
        return 0.75 * (1.0 - e**2) / v_ref
    raise ValueError(f"damping_factor: law must be 'hunt_crossley' or 'lankarani_nikravesh', got {law!r}")


def tbs_contact(q, u, p, damping: str, tr: Trig | None = None) -> ContactState:
    """All contact quantities of the TBS joint at state (q, u) (paper eq. 15–18).

    The small contractions are written as products and sums, which XLA fuses (a dot
    would be a separate library call each).

    Args:
        q: (4,) generalized coordinates (rad).
        u: (4,) generalized speeds (rad/s).
        p: the [`Params`][tbsjax.Params].
        damping: the contact damping law ([`tbsjax.model.DAMPINGS`][tbsjax.model.DAMPINGS]).
        tr: the state's [`tbsjax.model.trig`][tbsjax.model.trig] if the caller already has it.

    Returns:
        ContactState: per-station geometry, forces, the generalized force Q, the
        damping's power and the elastic energy.
    """
    ecc, jac = eccentricity(q, p, tr)
    r = safe_norm(ecc)
    pos = r > 0
    normal = jnp.where(pos[:, None], ecc / jnp.where(pos, r, 1.0)[:, None], 0.0)
    dr_dq = jnp.sum(normal[:, :, None] * jac, axis=1)  # ∂r/∂q (6, 4)
    delta = r - p.r0
    delta_dot = jnp.sum(dr_dq * u, axis=1)
    force, elastic, lam = contact_force(delta, delta_dot, p, damping)
    Q = -jnp.sum(force[:, None] * dr_dq, axis=0)
    dissipation = jnp.sum(lam * (force - elastic) * delta_dot)
    potential = jnp.sum(0.4 * p.K * safe_pow_half(delta, 2))
    return ContactState(ecc, r, delta, delta_dot, lam, force, normal, Q, dissipation, potential)
