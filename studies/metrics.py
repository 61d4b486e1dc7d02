"""The claim metrics: small pure functions of numpy arrays, and `cycle_metrics`.

The functions are tested on synthetic signals in tests/test_paper_claims.py, so a
verdict can be traced to a formula; `cycle_metrics` is every metric of one simulated
cycle.

The simulated sudden-change detector is the crank angle where α, low-passed to 6 crank
harmonics (which removes rocking and rattling between impacts), rises fastest
(`change_angle` with direction=+1: a load line entering x_F < −b tilts α up);
`fastest_tilt_angle` (largest raw |α̇|) is reported beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsjax.model import Params

from .loads import predicted_change_angles


@dataclass
class Cycle:
    """One simulated quasi-steady crank cycle (numpy, SI) and its nominal counterpart.

    Attributes:
        label: the run's name (figure legends, claims).
        params: the parameters it was simulated with.
        angle_deg: (N,) crank angle in [0, 360), increasing.
        obs: name -> (N,): the observables, and 'alpha_dot', 'alpha_ddot'.
        nominal: 'Md0', 'F1y', 'Fy', 'y3', 'y3_ddot' of the ideal mechanism, (N,) each.
        cycles: crank cycles simulated before this one was kept.
        steps: solver steps taken.
        ok: whether the solve succeeded.
    """

    label: str
    params: Params
    angle_deg: np.ndarray  # (N,) crank angle in [0, 360), increasing
    obs: dict  # name -> (N,): observables, 'alpha_dot', 'alpha_ddot'
    nominal: dict  # 'Md0', 'F1y', 'Fy', 'y3', 'y3_ddot' of the ideal mechanism, (N,)
    cycles: float
    steps: int
    ok: bool

    def __getitem__(self, name):
        """The observable `name`, (N,): ``cycle[name]`` is ``cycle.obs[name]``."""
        return self.obs[name]


def change_angle(angle_deg, alpha, harmonics: int = 6, direction: int = 0) -> float:
    """Simulated sudden-change angle (deg): where the low-passed α changes fastest.

    α is low-passed to its first `harmonics` crank harmonics (which removes the rocking
    and rattling between impacts). A load line entering x_F < −b (behind the rear
    station) tilts the shaft to α > 0, so the onset the predictor marks there is a rise
    (direction = +1).

    Args:
        angle_deg: (N,) uniformly sampled, sorted crank angles, deg.
        alpha: (N,) the shaft's tilt α over one cycle, rad.
        harmonics: crank harmonics kept by the low-pass.
        direction: +1 the fastest rise, −1 the fastest fall, 0 either.

    Returns:
        float: the crank angle, deg.
    """
    smooth = lowpass(alpha, harmonics)
    slope = np.gradient(np.concatenate([smooth[-1:], smooth, smooth[:1]]))[1:-1]
    score = np.abs(slope) if direction == 0 else direction * slope
    return float(np.asarray(angle_deg)[np.argmax(score)])


def fastest_tilt_angle(angle_deg, alpha_dot) -> float:
    """The crank angle (deg) of the largest |α̇| (a raw, rattling-sensitive detector).

    Args:
        angle_deg: (N,) crank angles, deg.
        alpha_dot: (N,) α̇ at those angles, rad/s.

    Returns:
        float: the crank angle, deg.
    """
    return float(np.asarray(angle_deg)[np.argmax(np.abs(alpha_dot))])


def groups_in_contact(lams) -> dict:
    """Σ λ_i over the cycle: minimum, fraction of the cycle with < 2 groups and with none.

    Args:
        lams: the roller groups' contact states λ_1, λ_2, λ_3, each (N,) of 0/1.

    Returns:
        dict: "min_groups", "frac_below_two", "frac_breakaway".
    """
    n = np.sum(np.stack(lams), axis=0)
    return {
        "min_groups": int(n.min()),
        "frac_below_two": float(np.mean(n < 2)),
        "frac_breakaway": float(np.mean(n == 0)),
    }


def harmonic_phase_lead_deg(signal, reference, harmonic: int = 1) -> float:
    """How far (crank degrees) `signal`'s k-th harmonic leads `reference`'s (>0: earlier).

    Args:
        signal: (N,) one uniformly sampled cycle.
        reference: (N,) the reference, on the same samples.
        harmonic: k, the crank harmonic compared.

    Returns:
        float: the lead, crank degrees.
    """
    s = np.fft.rfft(np.asarray(signal, float))[harmonic]
    r = np.fft.rfft(np.asarray(reference, float))[harmonic]
    d = np.angle(s / r)  # a lead shifts the waveform to smaller angles: phase grows
    return float(np.degrees(d) / harmonic)


def xcorr_lead_deg(signal, reference) -> tuple[float, float]:
    """(lead in crank degrees, peak correlation) of two periodic signals.

    From the circular cross-correlation of two uniformly sampled periodic signals.

    Args:
        signal: (N,) one uniformly sampled cycle.
        reference: (N,) the reference, on the same samples.

    Returns:
        tuple: (lead, deg: > 0 when `signal` happens earlier; the peak correlation).
    """
    s = np.asarray(signal, float) - np.mean(signal)
    r = np.asarray(reference, float) - np.mean(reference)
    c = np.fft.irfft(np.fft.rfft(s) * np.conj(np.fft.rfft(r)), n=len(s))
    c /= np.linalg.norm(s) * np.linalg.norm(r) + 1e-300
    k = int(np.argmax(c))
    lag = k if k <= len(s) // 2 else k - len(s)  # s(θ) ≈ r(θ + lead): c peaks at −lead
    return float(-lag * 360.0 / len(s)), float(c[k])


def lowpass(x, harmonics: int):
    """Keep the mean and the first `harmonics` harmonics of a periodic sampled signal.

    Args:
        x: (N,) one uniformly sampled period.
        harmonics: the harmonics kept.

    Returns:
        np.ndarray: (N,) the low-passed signal.
    """
    X = np.fft.rfft(np.asarray(x, float))
    X[harmonics + 1 :] = 0.0
    return np.fft.irfft(X, n=len(x))


def ripple(signal, reference) -> dict:
    """Deviation of a force from its nominal counterpart relative to the nominal's peak magnitude.

    Its rms (the ripple) and max (a shock); plus the correlation of the two.

    Args:
        signal: (N,) the force, N.
        reference: (N,) its nominal counterpart, N.

    Returns:
        dict: "rms_rel", "max_rel", "peak_nominal" (N) and "corr".
    """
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
    """Smallest arc (deg) holding `mass` of the force-weighted directions φ (rad).

    Args:
        phi: (N,) the force's directions, rad.
        force: (N,) its magnitudes, N (the weights; negative counts as 0).
        mass: the share of the weight the arc holds.

    Returns:
        float: the arc, deg (to 0.5°), NaN without any force.
    """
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
    """Total angle (deg) of the fewest `bin_deg` direction bins holding `mass` of the force.

    Of the force-weighted directions φ (rad): small when the force acts in a few narrow
    regions, even if they are far apart (e.g. straight up and straight down).

    Args:
        phi: (N,) the force's directions, rad.
        force: (N,) its magnitudes, N (the weights; negative counts as 0).
        mass: the share of the weight the bins hold.
        bin_deg: the bins' width, deg.

    Returns:
        float: the bins' total angle, deg, NaN without any force.
    """
    phi = np.mod(np.asarray(phi, float), 2 * np.pi)
    w = np.clip(np.asarray(force, float), 0.0, None)
    if w.sum() <= 0:
        return float("nan")
    bins = int(round(360.0 / bin_deg))
    hist = np.bincount((phi / (2 * np.pi) * bins).astype(int) % bins, weights=w, minlength=bins)
    c = np.cumsum(np.sort(hist)[::-1]) / hist.sum()
    return float((np.searchsorted(c, mass - 1e-12) + 1) * bin_deg)


def trend(x, y) -> dict:
    """Monotonicity of y(x): Spearman rank correlation and the share of falling steps.

    Args:
        x: (N,) abscissae (sorted here).
        y: (N,) values at x.

    Returns:
        dict: "spearman" (NaN for fewer than 3 points) and "frac_falling".
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    o = np.argsort(x)
    y = y[o]
    rx = np.arange(len(y))
    ry = np.argsort(np.argsort(y))
    rho = float(np.corrcoef(rx, ry)[0, 1]) if len(y) > 2 else float("nan")
    return {"spearman": rho, "frac_falling": float(np.mean(np.diff(y) < 0))}


def eta_shape(rpm, eta) -> dict:
    """Where η_Md(speed) has its minimum, and the ratios that test 'steep fall, level, rise'.

    Args:
        rpm: (N,) crank speeds, rpm, increasing.
        eta: (N,) η_Md at those speeds, N·m.

    Returns:
        dict: "rpm_min", "eta_min", "fall_ratio" (first / minimum) and "rise_ratio"
        (last / minimum).
    """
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
    """The largest |x| within ±half_width_deg of a crank angle (periodic).

    Args:
        angle_deg: (N,) crank angles, deg.
        x: (N,) values at those angles.
        centre_deg: the crank angle, deg.
        half_width_deg: the half width of the window, deg.

    Returns:
        float: max |x| in the window, NaN if no sample is in it.
    """
    d = np.abs((np.asarray(angle_deg) - centre_deg + 180.0) % 360.0 - 180.0)
    sel = d <= half_width_deg
    return float(np.max(np.abs(np.asarray(x)[sel]))) if sel.any() else float("nan")


def cycle_metrics(c: Cycle) -> dict:
    """Every metric of one simulated cycle the claims and the report use (plain floats).

    Args:
        c: the simulated cycle.

    Returns:
        dict: metric name -> value (floats, or lists and dicts of floats).
    """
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
