"""The claim metrics: small pure functions of numpy arrays (tested on synthetic signals
in tests/test_paper_claims.py), so a verdict can be traced to a formula, and
:func:`cycle_metrics`, every metric of one simulated cycle.

The simulated sudden-change detector is the crank angle where α, low-passed to 6 crank
harmonics (which removes rocking and rattling between impacts), rises fastest
(:func:`change_angle` with direction=+1: a load line entering x_F < −b tilts α up);
:func:`fastest_tilt_angle` (largest raw |α̇|) is reported beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsjax.model import Params

from .loads import predicted_change_angles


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


def change_angle(angle_deg, alpha, harmonics: int = 6, direction: int = 0) -> float:
    """Simulated sudden-change angle (deg): where α, low-passed to its first `harmonics`
    crank harmonics (which removes the rocking and rattling between impacts), changes
    fastest: rising (direction = +1), falling (−1) or either (0). Uniformly sampled,
    sorted crank angles.

    A load line entering x_F < −b (behind the rear station) tilts the shaft to α > 0,
    so the onset the predictor marks there is a rise (direction = +1)."""
    smooth = lowpass(alpha, harmonics)
    slope = np.gradient(np.concatenate([smooth[-1:], smooth, smooth[:1]]))[1:-1]
    score = np.abs(slope) if direction == 0 else direction * slope
    return float(np.asarray(angle_deg)[np.argmax(score)])


def fastest_tilt_angle(angle_deg, alpha_dot) -> float:
    """The crank angle (deg) of the largest |α̇| (a raw, rattling-sensitive detector)."""
    return float(np.asarray(angle_deg)[np.argmax(np.abs(alpha_dot))])


def groups_in_contact(lams) -> dict:
    """Σ λ_i over the cycle: minimum, fraction of the cycle with < 2 groups and with none."""
    n = np.sum(np.stack(lams), axis=0)
    return {
        "min_groups": int(n.min()),
        "frac_below_two": float(np.mean(n < 2)),
        "frac_breakaway": float(np.mean(n == 0)),
    }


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
    X[harmonics + 1 :] = 0.0
    return np.fft.irfft(X, n=len(x))


def ripple(signal, reference) -> dict:
    """Deviation of a force from its nominal counterpart relative to the nominal's peak
    magnitude: rms (the ripple) and max (a shock); plus the correlation of the two."""
    x = np.asarray(signal, float)
    r = np.asarray(reference, float)
    d = x - r
    peak = float(np.max(np.abs(r))) or 1.0
    corr = float(np.corrcoef(x, r)[0, 1]) if np.ptp(x) > 0 and np.ptp(r) > 0 else float("nan")
    return {
        "rms_rel": float(np.sqrt(np.mean(d**2)) / peak),
        "max_rel": float(np.max(np.abs(d)) / peak),
        "peak_nominal": peak,
        "corr": corr,
    }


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
        if np.max(c[width : width + bins] - c[:bins]) >= mass - 1e-12:
            best = width
            break
    return best * 360.0 / bins


def angular_support_deg(phi, force, mass: float = 0.95, bin_deg: float = 2.0) -> float:
    """Total angle (deg) of the fewest `bin_deg` direction bins that hold `mass` of the
    force-weighted directions φ (rad): small when the force acts in a few narrow regions,
    even if they are far apart (e.g. straight up and straight down)."""
    phi = np.mod(np.asarray(phi, float), 2 * np.pi)
    w = np.clip(np.asarray(force, float), 0.0, None)
    if w.sum() <= 0:
        return float("nan")
    bins = int(round(360.0 / bin_deg))
    hist = np.bincount((phi / (2 * np.pi) * bins).astype(int) % bins, weights=w, minlength=bins)
    c = np.cumsum(np.sort(hist)[::-1]) / hist.sum()
    return float((np.searchsorted(c, mass - 1e-12) + 1) * bin_deg)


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
    return {
        "rpm_min": float(rpm[k]),
        "eta_min": float(eta[k]),
        "fall_ratio": float(eta[0] / eta[k]),
        "rise_ratio": float(eta[-1] / eta[k]),
    }


def impact_near(angle_deg, x, centre_deg, half_width_deg=10.0) -> float:
    """max |x| within ±half_width of a crank angle (periodic)."""
    d = np.abs((np.asarray(angle_deg) - centre_deg + 180.0) % 360.0 - 180.0)
    sel = d <= half_width_deg
    return float(np.max(np.abs(np.asarray(x)[sel]))) if sel.any() else float("nan")


def cycle_metrics(c: Cycle) -> dict:
    """Every metric of one simulated cycle the claims and the report use (plain floats)."""
    o, nm = c.obs, c.nominal
    ang = c.angle_deg
    out = {
        "delta_alpha_rad": float(np.ptp(o["alpha"])),
        "eta_Md_Nm": float(np.max(np.abs(o["Md"] - o["Md0"]))),
        "alpha_mean_rad": float(np.mean(o["alpha"])),
        "change_angle_deg": change_angle(ang, o["alpha"]),
        "tilt_onset_deg": change_angle(ang, o["alpha"], direction=+1),
        "fastest_tilt_deg": fastest_tilt_angle(ang, o["alpha_dot"]),
        "max_abs_alpha_dot": float(np.max(np.abs(o["alpha_dot"]))),
        "max_abs_alpha_ddot": float(np.max(np.abs(o["alpha_ddot"]))),
        "max_abs_y3_ddot": float(np.max(np.abs(o["y3_ddot"]))),
        "Md_rms_Nm": float(np.sqrt(np.mean(o["Md"] ** 2))),
        "Md_max_Nm": float(np.max(np.abs(o["Md"]))),
        "steps": c.steps,
        "cycles": c.cycles,
        "ok": c.ok,
    }
    out.update(groups_in_contact([o["lam_1"], o["lam_2"], o["lam_3"]]))
    md_s = lowpass(o["Md"], 20)
    out["Md_lead_h1_deg"] = harmonic_phase_lead_deg(o["Md"], o["Md0"])
    out["Md_lead_xcorr_deg"], out["Md_corr"] = xcorr_lead_deg(md_s, o["Md0"])
    out["F1y"] = ripple(o["F1y"], nm["F1y"])
    out["Fy"] = ripple(o["Fy"], nm["Fy"])
    out["arc_deg"] = [angular_extent_deg(o[f"phi_{i}"], o[f"Fa_{i}"]) for i in (1, 2, 3)]
    out["support_deg"] = [angular_support_deg(o[f"phi_{i}"], o[f"Fa_{i}"]) for i in (1, 2, 3)]
    out["Fa1_max_N"] = float(np.max(o["Fa_1"]))
    out["predicted_change_deg"] = predicted_change_angles(c.params)
    return out
