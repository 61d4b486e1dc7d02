"""The paper's results section (§5, Figs 5–15) reproduced with our model, claim by claim.

:func:`build_report` runs the model at the paper's conditions, draws the analogues of
Figs 5–15 and judges the paper's eight claims (``CLAIMS``) with numbers. Everything
that judges a claim is a small pure function of numpy arrays (tested on synthetic
signals in tests/test_paper_claims.py), so a verdict can be traced to a formula.

Two contact dampings are run everywhere, because the paper's μ = 2 N·s/m (n = 1) is
essentially elastic at K = 1e9 (an impact loses ~1e-7 of its energy): then the shaft
rattles and the quasi-steady cycle need not be unique, while the paper's figures look
like settled contact. ``damped`` (μ = 3.5e7: an impact at 1 cm/s loses ~20 % of its
energy) settles; ``elastic`` is the paper's μ. Each claim says which run judges it.

The tripod geometry (l3, R_d, b, ζg, ζo) is not in the paper. MODEL.md's defaults are
used throughout; :func:`tune_change_angle` finds, with gradients of the closed-form
load model below, a geometry whose sudden change falls at the paper's 113°.

The sudden-change detector. The sleeve must carry the shaft B3's load: a y-force N
and a z-moment about the tripod centre A. Their ratio is where the sleeve's resultant
acts along the shaft axis, ``x_F = M_A / N`` (m from A). The two bearing stations at
s = ±b can carry it with the shaft lying flat on one side while |x_F| < b; beyond,
one station unloads and the shaft tilts across the clearance (α ≈ ±r0/b). So the
crank angles where x_F(θ1) of the *nominal* mechanism crosses ±b predict where the
motion changes suddenly (:func:`load_line`, :func:`predicted_change_angles`); it
depends on the linkage and tripod geometry and speed but not on the clearance. In a
simulation the detector is the crank angle of the largest |α̇| over the quasi-steady
cycle (:func:`change_angle`), α̇ taken from the saved states.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import kane, nominal
from .equations import evaluate
from .kinematics import bodies as body_kinematics
from .params import Params
from .scene import Scene, SolverConfig
from .solve import solve_cycles

PAPER_CHANGE_ANGLE_DEG = 113.0
MU_PAPER = 2.0
#: impacts at 1 cm/s lose ~20 % of their energy (tests/conftest.py: MU_DAMPED)
MU_DAMPED = 3.5e7
DAMPINGS = {"damped": MU_DAMPED, "elastic": MU_PAPER}
#: explicit solver: ~10x cheaper than Kvaerno5 on these non-stiff-in-practice runs
REPORT_SOLVER = SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7, max_steps=6_000_000)
SWEEP_RPM = (60, 75, 100, 130, 183, 250, 300, 350, 380, 429, 500, 700, 1000, 1500)
OBS_EXTRA = ("alpha_dot", "alpha_ddot")

CLAIMS = {
    1: "the dynamic parameters change suddenly at one crank angle (113° in the paper), "
       "set by the linkage geometry and nearly independent of clearance",
    2: "at 0.07 mm and 75 rpm at least two roller groups are in contact at every crank "
       "angle, and complete breakaway never occurs",
    3: "with clearance, the torque's phase leads the nominal one; the waveforms are alike",
    4: "δ_α falls as the speed rises",
    5: "η_Md falls steeply at low speed, levels off, then rises beyond ~380–400 rpm",
    6: "larger clearance gives a moderate growth of Md, a larger α amplitude and a "
       "stronger impact at the change angle",
    7: "F1y and Fy look like the nominal mechanism's, with small high-frequency ripple "
       "and no shock",
    8: "the contact forces stay within limited angular regions (where wear concentrates)",
}


# --- running the model -------------------------------------------------------------------

@dataclass
class Cycle:
    """One simulated quasi-steady crank cycle (numpy, SI) and its nominal counterpart."""

    label: str
    params: Params
    angle_deg: np.ndarray  # (N,) crank angle in [0, 360), increasing
    obs: dict  # name -> (N,): observables, 'alpha_dot', 'alpha_ddot'
    nominal: dict  # 'Md0', 'F1y', 'Fy', 'y3', 'y3_ddot' of the ideal mechanism, (N,)
    cycles: float
    steps: int
    ok: bool

    def __getitem__(self, name):
        return self.obs[name]


def _one_cycle(p, cycles, scene, solver, samples):
    raw = solve_cycles(p, cycles, scene=scene, solver=solver, samples=samples)
    # α̇ and α̈ from the equations of motion at the saved states (not by differencing)
    ev = jax.vmap(lambda t, y: evaluate(t, y, p, scene))(raw.t, raw.y)
    extra = {"alpha_dot": ev.u[:, 2], "alpha_ddot": ev.u_dot[:, 2]}
    th1 = p.theta10 + p.omega * raw.t
    nom = jax.vmap(lambda a: nominal_loads(a, p, scene.gravity))(th1)
    return raw, extra, nom


@lru_cache(maxsize=None)
def _compiled(scene: Scene, solver: SolverConfig, samples: int, batched: bool):
    fn = lambda p, c: _one_cycle(p, c, scene, solver, samples)  # noqa: E731
    return jax.jit(jax.vmap(fn) if batched else fn)


def stack_params(params: list[Params]) -> Params:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *params)


def solve_batch(params: list[Params], cycles, labels=None, *, scene: Scene = Scene(),
                solver: SolverConfig = REPORT_SOLVER, samples: int = 1440,
                batched: bool = False) -> list[Cycle]:
    """Solve several parameter sets with one compiled function.

    params   list of B Params; cycles: number or (B,) revolutions (the last is observed)
    batched  True: one jax.vmap call (members step in lockstep, so it costs
             B × the slowest member's steps); False (default): a loop over one jitted
             solve, which costs the sum of the members' steps. On the shared 2-core CPU
             the loop measured ~3x cheaper for these runs, whose step counts differ by 10x
             (docs/notes/issue-8.md); on an accelerator the batch wins.
    Returns B :class:`Cycle`, each sorted by crank angle over the last cycle."""
    B = len(params)
    cyc = np.broadcast_to(np.asarray(cycles, np.float64), (B,))
    fn = _compiled(scene, solver, samples, batched)
    if batched:
        res = jax.block_until_ready(fn(stack_params(params), jnp.asarray(cyc)))
        members = [jax.tree.map(lambda x: x[i], res) for i in range(B)]
    else:
        members = [jax.block_until_ready(fn(p, jnp.asarray(c))) for p, c in zip(params, cyc)]
    out = []
    for i, (raw, extra, nom) in enumerate(members):
        ang = np.degrees(np.mod(np.asarray(raw.observables["theta1"]), 2 * np.pi))
        order = np.argsort(ang)
        obs = {k: np.asarray(v)[order] for k, v in raw.observables.items()}
        obs.update({k: np.asarray(v)[order] for k, v in extra.items()})
        nm = {k: np.asarray(v)[order] for k, v in nom.items()}
        out.append(Cycle(labels[i] if labels else str(i), params[i], ang[order], obs, nm,
                         float(cyc[i]), int(raw.steps), bool(raw.ok)))
    return out


# --- the closed-form load model and the sudden-change predictor --------------------------

def nominal_loads(theta1, p, gravity: bool = True) -> dict:
    """Nominal (no-clearance) quantities at crank angle θ1 (scalars, SI).

    Md0 (N·m), F1y (crank on link at O2, N), Fy (sleeve on shaft, N), y3, y3_ddot of C3,
    and x_F: where the sleeve's resultant acts along the shaft axis, measured from the
    tripod centre A toward the sleeve (m) — the moment of everything else on B3 about A
    (link force at O3, gravity and d'Alembert force at C3) divided by the sleeve's force."""
    q, u, ud = nominal.motion(theta1, p)
    _, _, slider, _ = body_kinematics(q, u, p)
    a3 = kane.mass_centre_acceleration(slider, ud)
    F12, F23y, N = nominal.joint_forces(theta1, p, gravity)
    g = p.g if gravity else 0.0
    o3 = jnp.stack([p.l1 * jnp.cos(q[0]) + p.l2 * jnp.cos(q[1]),
                    p.l1 * jnp.sin(q[0]) - p.l2 * jnp.sin(q[1])])
    a_centre = o3 + p.l3 * jnp.stack([jnp.cos(p.zeta_o), jnp.sin(p.zeta_o)])

    def moment_z(r, f):
        return r[0] * f[1] - r[1] * f[0]

    f_link = jnp.stack([p.m3 * a3[0], F23y])  # the frictionless sleeve takes no x-force
    f_c3 = jnp.stack([0.0, -p.m3 * g]) - p.m3 * a3
    m_others = moment_z(slider.position - a_centre, f_c3) + moment_z(o3 - a_centre, f_link)
    # the sleeve's force N at x_F along the axis balances it: x_F·N + m_others = 0
    return {"Md0": nominal.input_torque(theta1, p, gravity), "F1y": F12[1], "Fy": N,
            "y3": slider.position[1], "y3_ddot": a3[1], "x_F": -m_others / N}


def load_line(p: Params, angles_deg) -> np.ndarray:
    """x_F(θ1) of the nominal mechanism (m), (N,) for crank angles in degrees."""
    th = jnp.deg2rad(jnp.asarray(angles_deg, jnp.float64))
    return np.asarray(jax.vmap(lambda a: nominal_loads(a, p)["x_F"])(th))


def crossings_deg(angles_deg, values, level) -> list[float]:
    """Crank angles (deg) where a periodic sampled signal crosses `level` (linear interp.)."""
    a = np.asarray(angles_deg, float)
    v = np.asarray(values, float) - level
    v2 = np.roll(v, -1)
    a2 = np.roll(a, -1)
    a2 = np.where(a2 < a, a2 + 360.0, a2)
    idx = np.nonzero((np.sign(v) != np.sign(v2)) & (v != v2))[0]
    return [float(np.mod(a[i] + (a2[i] - a[i]) * v[i] / (v[i] - v2[i]), 360.0)) for i in idx]


def predicted_change_angles(p: Params, n: int = 1440) -> list[float]:
    """Crank angles (deg) where the sleeve's load line x_F crosses a bearing station ±b."""
    ang = np.arange(n) * 360.0 / n
    x = load_line(p, ang)
    b = float(p.b)
    return sorted(crossings_deg(ang, x, b) + crossings_deg(ang, x, -b))


def change_angle(angle_deg, alpha_dot) -> float:
    """Simulated sudden-change angle: the crank angle (deg) of the largest |α̇|."""
    return float(np.asarray(angle_deg)[np.argmax(np.abs(alpha_dot))])


def tune_change_angle(p: Params, target_deg: float = PAPER_CHANGE_ANGLE_DEG,
                      field: str = "l3", station: float = -1.0, iterations: int = 20):
    """Newton on one geometry field so that x_F(target) = station·b (the load line reaches
    a bearing station at the target crank angle), with d x_F/d field from jax.grad.

    Returns (Params, history of (value, x_F(target) − station·b))."""
    th = math.radians(target_deg)

    def residual(v):
        pp = p.replace(**{field: v})
        return nominal_loads(th, pp)["x_F"] - station * pp.b

    r_and_g = jax.jit(jax.value_and_grad(residual))
    v = jnp.asarray(getattr(p, field), jnp.float64)
    hist = []
    for _ in range(iterations):
        r, g = r_and_g(v)
        hist.append((float(v), float(r)))
        if abs(float(r)) < 1e-9:
            break
        v = v - r / g
    return p.replace(**{field: v}), hist


# --- claim metrics (pure numpy) ------------------------------------------------------------

def groups_in_contact(lams) -> dict:
    """Σ λ_i over the cycle: minimum, fraction of the cycle with < 2 groups and with none."""
    n = np.sum(np.stack(lams), axis=0)
    return {"min_groups": int(n.min()), "frac_below_two": float(np.mean(n < 2)),
            "frac_breakaway": float(np.mean(n == 0))}


def harmonic_phase_lead_deg(signal, reference, harmonic: int = 1) -> float:
    """How far (crank degrees) `signal`'s k-th harmonic leads `reference`'s (>0: earlier)."""
    s = np.fft.rfft(np.asarray(signal, float))[harmonic]
    r = np.fft.rfft(np.asarray(reference, float))[harmonic]
    d = np.angle(s / r)  # a lead shifts the waveform to smaller angles: phase grows
    return float(np.degrees(d) / harmonic)


def xcorr_lead_deg(signal, reference) -> tuple[float, float]:
    """(lead in crank degrees, peak correlation) from the circular cross-correlation of
    two uniformly sampled periodic signals; lead > 0 when `signal` happens earlier."""
    s = np.asarray(signal, float) - np.mean(signal)
    r = np.asarray(reference, float) - np.mean(reference)
    c = np.fft.irfft(np.fft.rfft(s) * np.conj(np.fft.rfft(r)), n=len(s))
    c /= np.linalg.norm(s) * np.linalg.norm(r) + 1e-300
    k = int(np.argmax(c))
    lag = k if k <= len(s) // 2 else k - len(s)  # s(θ) ≈ r(θ + lead): c peaks at −lead
    return float(-lag * 360.0 / len(s)), float(c[k])


def lowpass(x, harmonics: int):
    """Keep the mean and the first `harmonics` harmonics of a periodic sampled signal."""
    X = np.fft.rfft(np.asarray(x, float))
    X[harmonics + 1:] = 0.0
    return np.fft.irfft(X, n=len(x))


def ripple(signal, reference) -> dict:
    """Deviation of a force from its nominal counterpart, relative to the nominal's range:
    rms (ripple) and max (shock)."""
    d = np.asarray(signal, float) - np.asarray(reference, float)
    rng = float(np.ptp(reference)) or 1.0
    return {"rms_rel": float(np.sqrt(np.mean(d**2)) / rng), "max_rel": float(np.max(np.abs(d)) / rng),
            "range_nominal": rng}


def angular_extent_deg(phi, force, mass: float = 0.95) -> float:
    """Smallest arc (deg) holding `mass` of the force-weighted directions φ (rad)."""
    phi = np.mod(np.asarray(phi, float), 2 * np.pi)
    w = np.clip(np.asarray(force, float), 0.0, None)
    if w.sum() <= 0:
        return float("nan")
    bins = 720
    hist = np.bincount((phi / (2 * np.pi) * bins).astype(int) % bins, weights=w, minlength=bins)
    hist /= hist.sum()
    c = np.concatenate([np.zeros(1), np.cumsum(np.concatenate([hist, hist]))])
    best = bins
    for width in range(1, bins + 1):  # smallest window reaching the mass
        if np.max(c[width:width + bins] - c[:bins]) >= mass - 1e-12:
            best = width
            break
    return best * 360.0 / bins


def trend(x, y) -> dict:
    """Monotonicity of y(x): Spearman rank correlation and the share of falling steps."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    o = np.argsort(x)
    y = y[o]
    rx = np.arange(len(y))
    ry = np.argsort(np.argsort(y))
    rho = float(np.corrcoef(rx, ry)[0, 1]) if len(y) > 2 else float("nan")
    return {"spearman": rho, "frac_falling": float(np.mean(np.diff(y) < 0))}


def eta_shape(rpm, eta) -> dict:
    """Where η_Md(speed) has its minimum, and the ratios that test 'steep fall, level, rise'."""
    rpm = np.asarray(rpm, float)
    eta = np.asarray(eta, float)
    k = int(np.nanargmin(eta))
    return {"rpm_min": float(rpm[k]), "eta_min": float(eta[k]),
            "fall_ratio": float(eta[0] / eta[k]), "rise_ratio": float(eta[-1] / eta[k])}


def impact_near(angle_deg, x, centre_deg, half_width_deg=10.0) -> float:
    """max |x| within ±half_width of a crank angle (periodic)."""
    d = np.abs((np.asarray(angle_deg) - centre_deg + 180.0) % 360.0 - 180.0)
    sel = d <= half_width_deg
    return float(np.max(np.abs(np.asarray(x)[sel]))) if sel.any() else float("nan")


# --- the report ------------------------------------------------------------------------------

@dataclass
class Report:
    runs: dict = field(default_factory=dict)  # name -> Cycle
    sweep: dict = field(default_factory=dict)  # damping -> {'rpm','delta_alpha','eta_Md',...}
    geometry: dict = field(default_factory=dict)
    claims: list = field(default_factory=list)
    timing: dict = field(default_factory=dict)


def paper_params(damping: str, **kw) -> Params:
    return Params.paper(mu=DAMPINGS[damping], **kw)


def _metrics(c: Cycle) -> dict:
    o, nm = c.obs, c.nominal
    ang = c.angle_deg
    out = {"delta_alpha_rad": float(np.ptp(o["alpha"])),
           "eta_Md_Nm": float(np.max(np.abs(o["Md"] - o["Md0"]))),
           "alpha_mean_rad": float(np.mean(o["alpha"])),
           "change_angle_deg": change_angle(ang, o["alpha_dot"]),
           "max_abs_alpha_dot": float(np.max(np.abs(o["alpha_dot"]))),
           "max_abs_alpha_ddot": float(np.max(np.abs(o["alpha_ddot"]))),
           "max_abs_y3_ddot": float(np.max(np.abs(o["y3_ddot"]))),
           "Md_rms_Nm": float(np.sqrt(np.mean(o["Md"] ** 2))),
           "Md_max_Nm": float(np.max(np.abs(o["Md"]))),
           "steps": c.steps, "cycles": c.cycles, "ok": c.ok}
    out.update(groups_in_contact([o["lam_1"], o["lam_2"], o["lam_3"]]))
    md_s = lowpass(o["Md"], 20)
    out["Md_lead_h1_deg"] = harmonic_phase_lead_deg(o["Md"], o["Md0"])
    out["Md_lead_xcorr_deg"], out["Md_corr"] = xcorr_lead_deg(md_s, o["Md0"])
    out["F1y"] = ripple(o["F1y"], nm["F1y"])
    out["Fy"] = ripple(o["Fy"], nm["Fy"])
    out["extent_deg"] = [angular_extent_deg(o[f"phi_{i}"], o[f"Fa_{i}"]) for i in (1, 2, 3)]
    out["Fa1_max_N"] = float(np.max(o["Fa_1"]))
    out["predicted_change_deg"] = predicted_change_angles(c.params)
    return out


def main_runs(geometries: dict, cycles: float, samples: int) -> dict[str, Cycle]:
    """Runs of Figs 5–14: each geometry × damping × (0.07 mm 75 rpm, 0.07/0.13 mm 183 rpm,
    0.13 mm 75 rpm), one vmapped batch."""
    conds = [(0.07, 75.0), (0.13, 75.0), (0.07, 183.0), (0.13, 183.0)]
    params, labels = [], []
    for gname, geo in geometries.items():
        for d in DAMPINGS:
            for r0, rpm in conds:
                params.append(paper_params(d, clearance_mm=r0, rpm=rpm, **geo))
                labels.append(f"{gname}/{d}/{r0:g}mm/{rpm:g}rpm")
    cyc = solve_batch(params, cycles, labels, samples=samples)
    return {c.label: c for c in cyc}


def speed_sweep(rpms, geo: dict, samples: int, min_cycles: float = 6.0,
                clearance_mm: float = 0.13) -> dict:
    """δ_α and η_Md against speed (Fig. 15), both dampings, one vmapped batch. Faster runs
    get more revolutions so that every member integrates ≥ ~2.4 s... of settling time."""
    params, cycles, keys = [], [], []
    for d in DAMPINGS:
        for rpm in rpms:
            params.append(paper_params(d, clearance_mm=clearance_mm, rpm=float(rpm), **geo))
            cycles.append(float(np.clip(np.ceil(min_cycles * math.sqrt(rpm / 75.0)), min_cycles, 30)))
            keys.append((d, rpm))
    res = solve_batch(params, cycles, [f"{d}/{r}" for d, r in keys], samples=samples)
    out = {d: {"rpm": [], "delta_alpha": [], "eta_Md": [], "cycles": [], "steps": [], "ok": [],
               "min_groups": []} for d in DAMPINGS}
    for (d, rpm), c in zip(keys, res):
        m = _metrics(c)
        s = out[d]
        s["rpm"].append(float(rpm))
        s["delta_alpha"].append(m["delta_alpha_rad"])
        s["eta_Md"].append(m["eta_Md_Nm"])
        s["cycles"].append(c.cycles)
        s["steps"].append(c.steps)
        s["ok"].append(c.ok)
        s["min_groups"].append(m["min_groups"])
    return out
