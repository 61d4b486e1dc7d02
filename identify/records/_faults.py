"""Rig faults in a record: what is found, from the arrays alone.

The reader and the fit's preparation (`identify.records`) call these and act on
what they return.

* **Encoder slips** (`encoder_slips`): an encoder that drops or gains a few counts
  shifts every later θ1 by whole counts, forwards or backwards (a drop larger than one
  sample's advance makes θ1 step back). The crank turns at constant speed, so
  φ = θ1 − ω̂t follows a smooth trend and a slip is a step in it. A candidate is an
  increment of θ1 that differs from the advance the local speed gives (the slope of θ1
  over ±SLIP_WINDOW samples) by more than ENCODER_SLIP_COUNTS counts; its size is the
  step of a straight line with a jump fitted to φ over up to SLIP_WINDOW samples on each
  side (one slope: the trend), rounded to whole counts. It is a slip when that is not
  zero, at most MAX_SLIP_REV of a revolution, each side has at least SLIP_MIN_SIDE
  samples (θ1 off at one sample and back is a glitch, not a slip) and, for a quantised
  column, θ1 after it is still on the count grid of θ1 before it (within SLIP_GRID_TOL
  counts: a step of 3.5 counts is no encoder's). The count is 2π / the sidecar's
  ``encoder_counts_per_rev``, else the θ1 column's quantum (`encoder_quantum`).
  Found: every slip of ≥ 3 counts, most of the 2-count ones; a 1-count slip is within
  the encoder's own resolution (0.09° at 4096 counts/rev) and left alone. An
  unquantised θ1 without a stated count: a step above ENCODER_SLIP_SIGMA robust sd of
  the increments' deviations (and ENCODER_SLIP_MIN_RAD) is undone as measured.
* **Spikes** (`data_spikes`): a sample whose distance from the mean of its two
  neighbours exceeds SPIKE_SIGMA_DATA noise sd while the neighbours agree with each
  other. In α (the shaft's tilt) and M_d (a drive torque) that is physically impossible,
  so the sample is masked. In ÿ3 a real impact can be one sample wide and look the same,
  so there it is only *held out* (SUSPECT_CHANNELS): not fitted, and judged after the fit
  by the model, which knows where the impacts are.
* **Residual outliers** (`residual_outliers`): after the fit, a sample whose
  weighted residual exceeds OUTLIER_SIGMA (and OUTLIER_SIGMA robust sd of all residuals)
  is a spike; a held-out sample within it is real and goes back into the fit. For
  Gaussian noise P(|r| > 8) ≈ 1e-15 per sample, so a good fit rejects nothing real.

Masked samples (NaN) carry weight 0 in the residuals (`identify.records`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "DATA_SCREENED",
    "SUSPECT_CHANNELS",
    "FaultReport",
    "data_spikes",
    "encoder_quantum",
    "encoder_slips",
    "residual_outliers",
    "too_many_slips",
    "undo_slips",
]

ENCODER_SLIP_COUNTS = 1.5
ENCODER_SLIP_SIGMA = 8.0
#: a step smaller than this is left alone in an unquantised θ1 (0.006°: a phase error
#: far below anything a fit sees; above the printing noise of a θ1 written with 7 digits)
ENCODER_SLIP_MIN_RAD = 1e-4
#: samples on each side of a candidate that the step's line fit uses, at most / at least
SLIP_WINDOW = 32
SLIP_MIN_SIDE = 4
#: a quantised θ1 stays on its count grid across a slip of whole counts: the samples
#: after it must lie within this many counts of the grid of the samples before it
SLIP_GRID_TOL = 0.1
#: the largest slip: 1/64 revolution (64 counts of 4096); more is not an encoder that
#: lost counts (a wrapped angle drops by a whole revolution and is refused)
MAX_SLIP_REV = 1.0 / 64.0
#: a level of θ1's increments is one of the encoder's counts when at least this share
#: of the increments take it; as many may be off the count lattice (slips, gaps)
QUANTUM_MIN_SHARE = 0.01
MAX_SLIP_FRACTION = 0.01
MAX_SLIPS_ANY = 5  # a few slips are fine in any record, however short
SPIKE_SIGMA_DATA = 20.0
OUTLIER_SIGMA = 8.0
#: the post-fit outlier pass judges a record only when the fit reproduces the samples it
#: would keep: their reduced χ² at most this (a fit that reproduces a record is ≈ 1; the
#: shipped stand-ins fit at 1.0–1.1). Above it the misfit is the model's, and masking the
#: samples it cannot reproduce would edit the data to suit a wrong model.
GOOD_FIT_CHI2 = 1.5
#: and it never masks more than this fraction of a channel's fitted samples (a few are
#: fine in any record, however short): that many outliers is a model that does not fit,
#: not a sensor fault. The rig stand-ins' injected spikes are 1–2 % of a channel; a wrong
#: model's fit of a 300 rpm record flagged 14 % of α.
MAX_OUTLIER_FRACTION = 0.05
MAX_OUTLIERS_ANY = 5
#: channels screened from the data alone (smooth by physics or by their filter): a spike
#: found there is masked
DATA_SCREENED = ("alpha", "Md")
#: channels where a spike and a real impact look alike in the data: held out of the fit
#: and judged by the fitted model
SUSPECT_CHANNELS = ("y3_ddot",)


@dataclass
class FaultReport:
    """What screening and the fit found in one record.

    Attributes:
        encoder_slips: [(sample k, angle added to θ1[k:], rad)].
        counts_per_rev: the encoder's counts per revolution used (None: unquantised θ1).
        slip_times_s: t_s of each slip's sample.
        missing_rows: [(first missing sample k, rows missing)]: gaps in t_s, filled with
            masked samples.
        spikes_data: channel -> samples masked as spikes before the fit (and, for the
            held-out channels, confirmed by the fit).
        outliers_fit: channel -> samples masked as outliers after the fit.
        kept_after_fit: channel -> held-out samples the fitted model explains (real
            impacts: fitted again).
        not_judged: why the fit did not judge the samples (the model does not reproduce
            the record: nothing masked after the fit, the held-out samples stay out), or
            None.
    """

    encoder_slips: list[tuple[int, float]] = field(default_factory=list)
    counts_per_rev: int | None = None
    slip_times_s: list[float] = field(default_factory=list)
    missing_rows: list[tuple[int, int]] = field(default_factory=list)
    spikes_data: dict[str, int] = field(default_factory=dict)
    outliers_fit: dict[str, int] = field(default_factory=dict)
    kept_after_fit: dict[str, int] = field(default_factory=dict)
    not_judged: str | None = None

    @property
    def rejected(self) -> int:
        """Samples not fitted because of a fault (spikes and outliers)."""
        return sum(self.spikes_data.values()) + sum(self.outliers_fit.values())

    def to_dict(self) -> dict:
        """JSON-ready: counts per channel, the slips (sample, t_s, counts) and gaps."""
        q = None if self.counts_per_rev is None else 2.0 * math.pi / self.counts_per_rev
        return {
            "encoder_slips": len(self.encoder_slips),
            "encoder_angle_restored_rad": float(sum(a for _, a in self.encoder_slips)),
            "encoder_counts_per_rev": self.counts_per_rev,
            "slips": [
                {
                    "sample": int(k),
                    "t_s": float(t),
                    "angle_rad": float(a),
                    "counts": None if q is None else int(round(a / q)),
                }
                for (k, a), t in zip(self.encoder_slips, self.slip_times_s)
            ],
            "missing_rows": int(sum(m for _, m in self.missing_rows)),
            "gaps": [{"sample": int(k), "rows": int(m)} for k, m in self.missing_rows],
            "spikes_before_fit": dict(self.spikes_data),
            "outliers_after_fit": dict(self.outliers_fit),
            "kept_after_fit": dict(self.kept_after_fit),
            "not_judged": self.not_judged,
            "rejected_samples": self.rejected,
        }


def encoder_quantum(theta1) -> float:
    """The θ1 column's resolution (rad), 0 if it is not quantised.

    The common spacing of its increments' values if it is quantised (an encoder's
    counts). Increments within 1e-4 of the median increment of each other are one value
    (a CSV's printed digits); levels taken by fewer than QUANTUM_MIN_SHARE of the
    increments do not count, and all but that share must lie on the lattice of the
    spacing.
    """
    d = np.sort(np.diff(np.asarray(theta1, float)))
    if d.size < 4:
        return 0.0
    tol = 1e-4 * abs(float(np.median(d)))
    breaks = np.flatnonzero(np.diff(d) > tol)
    if breaks.size == 0 or breaks.size + 1 > 0.5 * d.size:
        return 0.0
    # a level few increments take is a slip, a glitch or a gap's interpolated rows, not
    # the encoder's counts; the counts are a lattice every other increment sits on
    few = max(2, int(QUANTUM_MIN_SHARE * d.size))
    levels = np.array([c.mean() for c in np.split(d, breaks + 1) if c.size >= few])
    if levels.size < 2:
        return 0.0
    q = float(np.min(np.diff(levels)))
    off = np.abs(d / q - np.round(d / q))
    return q if np.mean(off <= 0.05) >= 1.0 - QUANTUM_MIN_SHARE else 0.0


def _count(theta1, counts_per_rev) -> tuple[float, int | None]:
    """(one count in rad, counts per revolution or None).

    The stated count, else the column's quantum (snapped to 2π/N when within 1e-3 of a
    whole N).
    """
    if counts_per_rev:
        return 2.0 * math.pi / counts_per_rev, int(counts_per_rev)
    q = encoder_quantum(theta1)
    if q <= 0:
        return 0.0, None
    n = 2.0 * math.pi / q
    if abs(n - round(n)) <= 1e-3 * n:
        return 2.0 * math.pi / round(n), int(round(n))
    return q, None


def _step_at(phi, t, k, lo, hi) -> float | None:
    """The jump of φ at sample k (None when a side has fewer than SLIP_MIN_SIDE samples).

    A line with one slope and a step fitted to φ[lo:hi] (k in (lo, hi)).
    """
    if k - lo < SLIP_MIN_SIDE or hi - k < SLIP_MIN_SIDE:
        return None
    tt = t[lo:hi] - t[k]
    after = (np.arange(lo, hi) >= k).astype(float)
    A = np.stack([np.ones_like(tt), tt, after], axis=1)
    coef = np.linalg.lstsq(A, phi[lo:hi], rcond=None)[0]
    return float(coef[2])


def _on_grid(th, k, hi, q) -> bool:
    """θ1[k:hi] on the count grid (spacing q) through θ1[k − 1], within SLIP_GRID_TOL."""
    r = (th[k:hi] - th[k - 1]) / q
    return bool(np.all(np.abs(r - np.round(r)) <= SLIP_GRID_TOL))


def encoder_slips(theta1, t=None, *, counts_per_rev: int | None = None):
    """The encoder slips of a θ1 column (see the module docstring).

    Args:
        theta1: (N,) the encoder's unwrapped crank angle, rad.
        t: (N,) sample times, s (may have gaps); None: evenly spaced.
        counts_per_rev: the encoder's counts per revolution (None: from the column).

    Returns:
        (slips, counts): slips [(k, angle)]: sample k follows a slip; `angle` rad (> 0:
        counts were lost) must be added to θ1[k:]; counts: the counts per revolution
        used, or None (unquantised θ1).
    """
    th = np.asarray(theta1, float)
    n = th.size
    t = np.arange(n, dtype=float) if t is None else np.asarray(t, float)
    q, counts = _count(th, counts_per_rev)
    quantised = encoder_quantum(th) > 0
    if n < 2 * SLIP_MIN_SIDE:
        return [], counts
    dt = np.diff(t)
    d = np.diff(th)
    # the local speed: θ1's slope over ±SLIP_WINDOW samples (a slip inside moves it by
    # its size / the window: a tenth of a count for 3 counts)
    idx = np.arange(n - 1)
    a = np.clip(idx - SLIP_WINDOW, 0, n - 1)
    b = np.clip(idx + 1 + SLIP_WINDOW, 0, n - 1)
    speed = (th[b] - th[a]) / (t[b] - t[a])
    dev = d - speed * dt
    if q > 0:
        thr = ENCODER_SLIP_COUNTS * q
    else:
        s = 1.4826 * float(np.median(np.abs(dev - np.median(dev))))
        thr = max(ENCODER_SLIP_SIGMA * s, ENCODER_SLIP_MIN_RAD)
    cand = [int(i) + 1 for i in np.flatnonzero(np.abs(dev) > thr)]
    if not cand:
        return [], counts
    normal = np.ones(n - 1, bool)
    normal[[k - 1 for k in cand]] = False
    omega = float(np.median(d[normal] / dt[normal])) if normal.any() else 0.0
    phi = th - omega * (t - t[0])
    edges = [0] + cand + [n]
    out = []
    for j, k in enumerate(cand):
        lo, hi = max(edges[j], k - SLIP_WINDOW), min(edges[j + 2], k + SLIP_WINDOW)
        step = _step_at(phi, t, k, lo, hi)
        if step is None or abs(step) > MAX_SLIP_REV * 2.0 * math.pi:
            continue
        if q > 0:
            # the size: the fitted step to the nearest count (a least-squares step over
            # ±SLIP_WINDOW samples of a quantised θ1 is good to a few tenths of a count);
            # whole: θ1 after it is still on the count grid of θ1 before it
            m = round(-step / q)
            if m != 0 and (not quantised or _on_grid(th, k, hi, q)):
                out.append((k, m * q))
        elif abs(step) > thr:
            out.append((k, -step))
    return out, counts


def undo_slips(theta1, slips) -> np.ndarray:
    """θ1 (N,) with each slip's angle added back to every later sample."""
    th = np.array(theta1, float)
    for k, angle in slips:
        th[k:] += angle
    return th


def too_many_slips(n_slips: int, n: int) -> bool:
    """Whether the encoder is broken, the crank angle not usable.

    More than MAX_SLIPS_ANY slips and more than MAX_SLIP_FRACTION of the n − 1
    increments.
    """
    return n_slips > max(MAX_SLIPS_ANY, MAX_SLIP_FRACTION * (n - 1))


def data_spikes(x, sigma, threshold=SPIKE_SIGMA_DATA) -> np.ndarray:
    """(N,) bool: isolated single-sample excursions of x (noise sd sigma).

    See the module docstring. NaN samples are never flagged (already masked).
    """
    x = np.asarray(x, float)
    flag = np.zeros(x.size, bool)
    if x.size < 3:
        return flag
    mid = 0.5 * (x[:-2] + x[2:])
    dev = x[1:-1] - mid
    agree = np.abs(x[2:] - x[:-2]) < 0.5 * np.abs(dev)
    flag[1:-1] = (np.abs(dev) > threshold * sigma) & agree
    # the end samples: against the next two (linear extrapolation)
    for i, (a, b) in ((0, (1, 2)), (x.size - 1, (x.size - 2, x.size - 3))):
        ext = 2 * x[a] - x[b]
        flag[i] = abs(x[i] - ext) > threshold * sigma * 1.5 and abs(x[a] - x[b]) < 0.5 * abs(x[i] - ext)
    return flag & np.isfinite(x)


def residual_outliers(r, mask, threshold=OUTLIER_SIGMA) -> np.ndarray:
    """(3, N) bool: the outliers among the samples fitted (mask True).

    Those whose weighted residual exceeds `threshold` and `threshold` robust sd of the
    fitted residuals.

    Args:
        r: (3, N) weighted residuals at the fit.
        mask: (3, N) bool, the samples fitted.
        threshold: the limit, in noise sd (and in robust sd of the residuals).

    Returns:
        (3, N) bool, True at an outlier.
    """
    r = np.asarray(r, float).reshape(np.shape(mask))
    used = np.asarray(mask, bool)
    if not used.any():
        return np.zeros_like(used)
    ru = r[used]
    s = 1.4826 * float(np.median(np.abs(ru - np.median(ru))))
    lim = threshold * max(1.0, s)
    return used & (np.abs(r) > lim)


def misfit_reason(r, mask, flag) -> str | None:
    """Why a fit may not judge a record's samples, or None where it may.

    It may when the samples it would keep (mask and not flag) have a reduced χ² of at
    most GOOD_FIT_CHI2 and no channel would lose more than MAX_OUTLIER_FRACTION of its
    fitted samples (MAX_OUTLIERS_ANY are allowed in any channel).

    Args:
        r: (3, N) weighted residuals at the fit.
        mask: (3, N) bool, the samples fitted.
        flag: (3, N) bool, the outliers `residual_outliers` found.

    Returns:
        A one-line reason ("the model does not fit: ...") or None.
    """
    r = np.asarray(r, float).reshape(np.shape(mask))
    keep = np.asarray(mask, bool) & ~np.asarray(flag, bool)
    if not keep.any():
        return None
    chi2 = float(np.sum(r[keep] ** 2) / keep.sum())
    if chi2 > GOOD_FIT_CHI2:
        return (
            f"the model does not fit this record (reduced chi2 {chi2:.3g} of the samples it would "
            f"keep, above {GOOD_FIT_CHI2:g}): no sample judged or masked after the fit"
        )
    fitted = np.asarray(mask, bool).sum(axis=1)
    flagged = np.asarray(flag, bool).sum(axis=1)
    share = flagged / np.maximum(fitted, 1)
    if ((share > MAX_OUTLIER_FRACTION) & (flagged > MAX_OUTLIERS_ANY)).any():
        i = int(np.argmax(share))
        return (
            f"the model does not fit this record ({share[i]:.1%} of channel {i} would be outliers, "
            f"more than {MAX_OUTLIER_FRACTION:.0%}): no sample judged or masked after the fit"
        )
    return None
