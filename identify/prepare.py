"""A record prepared for a fit, the one path every record model takes: its noise std
(the sidecar's, else estimated), screening for rig faults, the measured channels as
arrays with a mask, and, after a fit, the rejection of outlying samples.

A channel the record lacks, and a sample that is NaN (a dropout, or a spike rejected
by :mod:`identify.faults`), has weight 0: it is not fitted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import faults as FA
from .records import CHANNELS, MeasuredTrace

__all__ = [
    "ESTIMATED",
    "SIDECAR",
    "PreparedRecord",
    "estimate_noise",
    "noise_std",
    "prepare",
    "reject_outliers",
    "screen_records",
]

#: where a record's noise std came from (FitResult.noise_source)
SIDECAR = "sidecar"
ESTIMATED = "estimated from the data (sidecar has no noise_std)"


def estimate_noise(trace: MeasuredTrace) -> dict:
    """Noise std per channel from second differences (robust, MAD): for white noise of
    std σ on a smooth signal, Δ²x has std √6 σ. Masked (NaN) samples are skipped.

    Args:
        trace: the record.

    Returns:
        {channel: σ (SI)} for every channel of CHANNELS; 1.0 for one the record lacks
        (unused).
    """
    out = {}
    for c in CHANNELS:
        x = trace.channels.get(c)
        if x is None:
            out[c] = 1.0
            continue
        d2 = np.diff(x, 2)
        d2 = d2[np.isfinite(d2)]
        out[c] = float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0)) or 1e-12
    return out


def noise_std(trace: MeasuredTrace, given: dict | None = None) -> tuple[dict, str]:
    """The noise std a fit uses for a record, and where it came from.

    Args:
        trace: the record.
        given: {channel: σ} that overrides the sidecar's (None: the sidecar's).

    Returns:
        ({channel: σ}, SIDECAR or ESTIMATED): a channel the record has but neither
        states is estimated from the data (:func:`estimate_noise`).
    """
    std = dict(given or trace.noise_std or {})
    if any(c not in std for c in trace.present):
        return {**estimate_noise(trace), **std}, ESTIMATED
    return std, SIDECAR


@dataclass
class PreparedRecord:
    """A record's measured channels as the residuals use them (host arrays).

    Attributes:
        trace: the record.
        measured: (3, N) channels in CHANNELS order, 0 where not fitted.
        mask: (3, N) bool, True where a sample is fitted (present channel, not NaN);
            outlier rejection clears entries.
        sigma: (3,) noise std per channel (1.0 for an absent one).
        noise_source: SIDECAR or ESTIMATED.
    """

    trace: MeasuredTrace
    measured: np.ndarray
    mask: np.ndarray
    sigma: np.ndarray
    noise_source: str

    @property
    def weight(self) -> np.ndarray:
        """(3, N) mask/σ: r = weight·(measured − model)."""
        return self.mask / self.sigma[:, None]

    @property
    def label(self) -> str:
        return self.trace.label

    def masked_counts(self) -> dict:
        """{channel: samples not fitted} for the channels the record has."""
        return {c: int((~self.mask[i]).sum()) for i, c in enumerate(CHANNELS) if c in self.trace.channels}


def prepare(trace: MeasuredTrace, given_noise: dict | None = None) -> PreparedRecord:
    """The record's arrays for its residuals (see :class:`PreparedRecord`).

    Args:
        trace: the record (screened already, if it is to be).
        given_noise: {channel: σ} overriding the sidecar's.

    Returns:
        PreparedRecord.
    """
    std, source = noise_std(trace, given_noise)
    raw = np.stack(
        [
            np.asarray(trace.channels[c], float) if c in trace.channels else np.full(trace.n, np.nan)
            for c in CHANNELS
        ]
    )
    mask = np.isfinite(raw)
    sigma = np.array([std.get(c, 1.0) for c in CHANNELS])
    return PreparedRecord(trace, np.where(mask, raw, 0.0), mask, sigma, source)


def screen_records(traces, given_noise: dict | None = None):
    """:func:`identify.faults.screen` on every record with its noise std (the sidecar's,
    else estimated): encoder slips undone, data spikes in α and M_d masked.

    Args:
        traces: records.
        given_noise: {channel: σ} overriding the sidecars'.

    Returns:
        ([screened records], [FaultReport]).
    """
    out, reports = [], []
    for tr in traces:
        std = {**estimate_noise(tr), **dict(given_noise or tr.noise_std or {})}
        tr, rep = FA.screen(tr, std)
        out.append(tr)
        reports.append(rep)
    return out, reports


def reject_outliers(records: list[PreparedRecord], r, reports) -> bool:
    """Mask the samples whose weighted residual is an outlier
    (:func:`identify.faults.residual_outliers`) and count them in each record's report.

    Args:
        records: the prepared records of a run-up fit (their masks are updated).
        r: all records' (3, N) residuals flattened and stacked, as Problem.evaluate
            returns them.
        reports: one FaultReport per record.

    Returns:
        True if any sample was masked (the caller refits).
    """
    found = False
    start = 0
    for rec, rep in zip(records, reports):
        size = rec.mask.size
        flag = FA.residual_outliers(r[start : start + size].reshape(rec.mask.shape), rec.mask)
        start += size
        if flag.any():
            found = True
            rec.mask &= ~flag
            for i, ch in enumerate(CHANNELS):
                if flag[i].any():
                    rep.outliers_fit[ch] = rep.outliers_fit.get(ch, 0) + int(flag[i].sum())
    return found
