"""Rig faults in a record, found and handled before and after a fit (functions the fit
loop calls on each record; the quasi-steady fit calls them too).

* **Encoder slips** (:func:`encoder_slips`, :func:`correct_encoder`): an encoder that
  drops (or gains) a few counts shifts every later θ1 by those counts. At constant
  speed each sampling interval advances θ1 by nearly the same increment, so a slip is a
  single increment that differs from the running median of its neighbours by more than
  ENCODER_SLIP_COUNTS encoder counts (the count is the spacing of the increments' values
  for a quantised θ1 column; for an unquantised one, ENCODER_SLIP_SIGMA robust sd): a
  slip of ≥ 3 counts is always found, of 2 counts about half the time (the increments
  themselves differ by one count), of 1 count never (it is within the encoder's own
  resolution, 0.09° at 4096 counts/rev). The lost angle is added back to every later
  sample; more than MAX_SLIPS_ANY slips and more than MAX_SLIP_FRACTION of the increments
  is an error (the encoder is broken, the record is not usable).
* **Electrical spikes** in a measured channel: single samples far off the signal.
  Before the fit (:func:`data_spikes`, α and M_d only): a sample whose distance from the
  mean of its two neighbours exceeds SPIKE_SIGMA_DATA noise sd while the neighbours agree
  with each other — physically impossible for the shaft's tilt and the 25 Hz-filtered
  torque. ÿ3 is not screened from the data (a real impact can be one sample wide). After
  the fit (:func:`residual_outliers`, all channels): a sample whose weighted residual
  exceeds OUTLIER_SIGMA (and OUTLIER_SIGMA robust sd of all residuals) is masked and the
  fit's last stage is repeated; for Gaussian noise P(|r| > 8) ≈ 1e-15 per sample, so a
  good fit rejects nothing real.

Masked samples (NaN) carry weight 0 in the residuals (identify.prepare).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .records import MeasuredTrace, TraceError

ENCODER_SLIP_COUNTS = 1.5
ENCODER_SLIP_SIGMA = 8.0
#: a slip smaller than this is left alone (0.006°: a phase error far below anything a fit
#: sees; also above the printing noise of a θ1 column written with 7 digits)
ENCODER_SLIP_MIN_RAD = 1e-4
MAX_SLIP_FRACTION = 0.01
MAX_SLIPS_ANY = 5  # a few slips are fine in any record, however short
SPIKE_SIGMA_DATA = 20.0
OUTLIER_SIGMA = 8.0
#: channels screened from the data alone (smooth by physics or by their filter)
DATA_SCREENED = ("alpha", "Md")


@dataclass
class FaultReport:
    """What screening found in one record."""

    encoder_slips: list[tuple[int, float]] = field(default_factory=list)  # (row, angle added, rad)
    spikes_data: dict[str, int] = field(default_factory=dict)  # channel -> samples masked
    outliers_fit: dict[str, int] = field(default_factory=dict)  # channel -> samples masked

    @property
    def rejected(self) -> int:
        return sum(self.spikes_data.values()) + sum(self.outliers_fit.values())

    def to_dict(self) -> dict:
        return {
            "encoder_slips": len(self.encoder_slips),
            "encoder_angle_restored_rad": float(sum(a for _, a in self.encoder_slips)),
            "spikes_before_fit": dict(self.spikes_data),
            "outliers_after_fit": dict(self.outliers_fit),
            "rejected_samples": self.rejected,
        }


def _running_median(x, half=4):
    n = len(x)
    pad = np.pad(x, half, mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1)
    return np.median(win, axis=1)[:n]


def encoder_quantum(theta1) -> float:
    """The θ1 column's resolution (rad): the common spacing of its increments' values
    if it is quantised (an encoder's counts), else 0. Increments within 1e-4 of the
    median increment of each other are one value (a CSV's printed digits)."""
    d = np.sort(np.diff(np.asarray(theta1, float)))
    if d.size < 4:
        return 0.0
    tol = 1e-4 * abs(float(np.median(d)))
    breaks = np.flatnonzero(np.diff(d) > tol)
    if breaks.size == 0 or breaks.size + 1 > 0.5 * d.size:
        return 0.0
    levels = np.array([c.mean() for c in np.split(d, breaks + 1)])
    return float(np.min(np.diff(levels)))


def encoder_slips(theta1) -> list[tuple[int, float]]:
    """[(k, angle)]: sample k (0-based) follows an increment off by `angle` rad (> 0:
    counts were lost, so `angle` must be added to θ1[k:]) — see the module docstring."""
    th = np.asarray(theta1, float)
    d = np.diff(th)
    if d.size < 5:
        return []
    dev = _running_median(d) - d
    q = encoder_quantum(th)
    s = 1.4826 * float(np.median(np.abs(dev - np.median(dev))))
    thr = max(ENCODER_SLIP_COUNTS * q, ENCODER_SLIP_SIGMA * s, ENCODER_SLIP_MIN_RAD)
    ks = [int(i) + 1 for i in np.flatnonzero(np.abs(dev) > thr)]
    # the angle lost at each slip: the step of φ = θ1 − (mean increment)·k between the
    # samples before and after it (means over up to 20 samples average the quantisation
    # out), rounded to whole counts
    normal = np.ones(d.size, bool)
    normal[[k - 1 for k in ks]] = False
    phi = th - float(np.mean(d[normal])) * np.arange(th.size)
    out = []
    edges = [0] + ks + [th.size]
    for j, k in enumerate(ks):
        w_before = min(20, k - edges[j])
        w_after = min(20, edges[j + 2] - k)
        step = float(np.mean(phi[k - w_before : k]) - np.mean(phi[k : k + w_after]))
        angle = float(np.round(step / q) * q) if q > 0 else step
        if angle != 0.0:
            out.append((k, angle))
    return out


def correct_encoder(trace: MeasuredTrace) -> tuple[MeasuredTrace, list[tuple[int, float]]]:
    """The record with its encoder slips undone (θ1 restored), and the slips. Raises
    TraceError (naming file, row, column) when more than MAX_SLIPS_ANY and more than
    MAX_SLIP_FRACTION of the increments slip."""
    slips = encoder_slips(trace.theta1)
    if not slips:
        return trace, []
    if len(slips) > max(MAX_SLIPS_ANY, MAX_SLIP_FRACTION * (trace.n - 1)):
        k = slips[0][0]
        raise TraceError(
            f"{trace.path}: row {k + 2}, column 'theta1_rad': the encoder slips at "
            f"{len(slips)} of {trace.n - 1} samples (more than "
            f"{MAX_SLIPS_ANY} and {100 * MAX_SLIP_FRACTION:g}%): the crank angle is not usable"
        )
    th = np.array(trace.theta1, float)
    for k, angle in slips:
        th[k:] += angle
    return replace(trace, theta1=th), slips


def data_spikes(x, sigma, threshold=SPIKE_SIGMA_DATA) -> np.ndarray:
    """(N,) bool: isolated single-sample excursions of x (noise sd sigma) — see the
    module docstring. NaN samples are never flagged (already masked)."""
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


def screen(trace: MeasuredTrace, noise_std: dict) -> tuple[MeasuredTrace, FaultReport]:
    """Before the fit: undo encoder slips, mask data spikes in α and M_d (set to NaN).

    Args:
        trace: the record.
        noise_std: channel -> sd (SI) for the channels the record has.

    Returns:
        (the screened record, its FaultReport).

    Raises:
        TraceError: the encoder slips too often to be usable.
    """
    trace, slips = correct_encoder(trace)
    report = FaultReport(encoder_slips=slips)
    channels = dict(trace.channels)
    for c in DATA_SCREENED:
        if c in channels and c in noise_std:
            flag = data_spikes(channels[c], noise_std[c])
            if flag.any():
                x = np.array(channels[c], float)
                x[flag] = np.nan
                channels[c] = x
            report.spikes_data[c] = int(flag.sum())
    return replace(trace, channels=channels), report


def residual_outliers(r, mask, threshold=OUTLIER_SIGMA) -> np.ndarray:
    """(3, N) bool: samples (currently fitted, mask True) whose weighted residual r (3, N)
    exceeds `threshold` and `threshold` robust sd of the fitted residuals."""
    r = np.asarray(r, float).reshape(np.shape(mask))
    used = np.asarray(mask, bool)
    if not used.any():
        return np.zeros_like(used)
    ru = r[used]
    s = 1.4826 * float(np.median(np.abs(ru - np.median(ru))))
    lim = threshold * max(1.0, s)
    return used & (np.abs(r) > lim)


__all__ = [
    "FaultReport",
    "correct_encoder",
    "data_spikes",
    "encoder_quantum",
    "encoder_slips",
    "residual_outliers",
    "screen",
]
