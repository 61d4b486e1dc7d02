"""A record prepared for a fit, the one path every record model takes.

Its noise std (the sidecar's, else estimated), screening for rig faults, the measured
channels as arrays with a mask, and, after a fit, the judgement of held-out samples and
the rejection of outlying ones.

A channel the record lacks, a sample that is NaN (a dropout, a missing row put back by
the reader, or a spike masked by `screen`) and a held-out sample (a possible spike
in ÿ3, where a real impact looks the same) have weight 0: they are not fitted. After the
fit, `reject_outliers` puts back the held-out samples the fitted model explains,
masks the ones it does not and any other outlier, and says whether to refit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import _faults as FA
from ._format import CHANNELS, MeasuredTrace, restore_encoder

__all__ = [
    "ESTIMATED",
    "SIDECAR",
    "PreparedRecord",
    "estimate_noise",
    "noise_std",
    "prepare",
    "reject_outliers",
    "screen",
    "screen_records",
]

#: where a record's noise std came from (FitResult.noise_source)
SIDECAR = "sidecar"
ESTIMATED = "estimated from the data (sidecar has no noise_std)"


def estimate_noise(trace: MeasuredTrace) -> dict:
    """Noise std per channel from second differences (robust, MAD).

    For white noise of std σ on a smooth signal, Δ²x has std √6 σ. Masked (NaN) samples
    are skipped.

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
        states is estimated from the data (`estimate_noise`).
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
        mask: (3, N) bool, True where a sample is fitted (present channel, not NaN,
            not held out); outlier rejection clears entries.
        sigma: (3,) noise std per channel (1.0 for an absent one).
        noise_source: SIDECAR or ESTIMATED.
        held_out: (3, N) bool, samples kept in `measured` but not fitted until the
            fitted model judges them (`reject_outliers`).
    """

    trace: MeasuredTrace
    measured: np.ndarray
    mask: np.ndarray
    sigma: np.ndarray
    noise_source: str
    held_out: np.ndarray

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
    """The record's arrays for its residuals (see `PreparedRecord`).

    Args:
        trace: the record (screened already, if it is to be: its ``held_out``).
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
    finite = np.isfinite(raw)
    held = np.stack([np.asarray(trace.held_out.get(c, np.zeros(trace.n, bool)), bool) for c in CHANNELS])
    held &= finite
    sigma = np.array([std.get(c, 1.0) for c in CHANNELS])
    return PreparedRecord(trace, np.where(finite, raw, 0.0), finite & ~held, sigma, source, held)


def screen(
    trace: MeasuredTrace, noise_std: dict, *, hold_suspects: bool = True
) -> tuple[MeasuredTrace, FA.FaultReport]:
    """Before the fit: encoder slips undone, spikes masked, possible spikes held out.

    A record read from a file had its slips undone by the reader; both are reported.
    Spikes in α and M_d are masked (NaN), possible spikes in ÿ3 held out
    (`identify.records`).

    Args:
        trace: the record.
        noise_std: channel -> sd (SI) for the channels the record has.
        hold_suspects: hold out possible ÿ3 spikes; False leaves ÿ3 to the post-fit
            outlier pass alone (the run-up fit: holding them out and putting them back
            moves its L-BFGS path, measured to an interval that missed K).

    Returns:
        (the screened record, its FaultReport).

    Raises:
        TraceError: the encoder slips too often to be usable.
    """
    theta1, slips, counts = restore_encoder(trace.path, trace.t, trace.theta1, trace.sidecar)
    slips = list(trace.encoder_slips) + slips
    counts = trace.encoder_counts if counts is None else counts
    report = FA.FaultReport(
        encoder_slips=slips,
        counts_per_rev=counts,
        slip_times_s=[float(trace.t[k]) for k, _ in slips],
        missing_rows=list(trace.gaps),
    )
    channels = dict(trace.channels)
    held = {}
    for c in FA.DATA_SCREENED + (FA.SUSPECT_CHANNELS if hold_suspects else ()):
        if c not in channels or c not in noise_std:
            continue
        flag = FA.data_spikes(channels[c], noise_std[c])
        report.spikes_data[c] = int(flag.sum())
        if c in FA.SUSPECT_CHANNELS:
            held[c] = flag
        elif flag.any():
            x = np.array(channels[c], float)
            x[flag] = np.nan
            channels[c] = x
    screened = replace(
        trace, theta1=theta1, channels=channels, encoder_slips=slips, encoder_counts=counts, held_out=held
    )
    return screened, report


def screen_records(traces, given_noise: dict | None = None, *, hold_suspects: bool = True):
    """`screen` on every record with its noise std (the sidecar's, else estimated).

    Args:
        traces: records.
        given_noise: {channel: σ} overriding the sidecars'.
        hold_suspects: passed to `screen`.

    Returns:
        ([screened records], [FaultReport]).
    """
    out, reports = [], []
    for tr in traces:
        std = {**estimate_noise(tr), **dict(given_noise or tr.noise_std or {})}
        tr, rep = screen(tr, std, hold_suspects=hold_suspects)
        out.append(tr)
        reports.append(rep)
    return out, reports


def reject_outliers(problem, z, r, reports) -> bool:
    """After a fit at z: judge the held-out samples and reject outliers, per record.

    A record model with pointwise residuals is evaluated once more with its held-out
    samples included (only when it has any). Only a fit that reproduces the record judges
    it (`identify.records.misfit_reason`: the kept samples' reduced χ² and the
    share of a channel it would mask); otherwise nothing is masked, the held-out samples
    stay out and the record's report says why. A held-out sample whose weighted residual
    is not an outlier (`identify.records.residual_outliers`) is real (an impact the
    model has) and is fitted again (``kept_after_fit``), one that is stays masked
    (``spikes_before_fit``), and any other outlier is masked (``outliers_after_fit``).
    A model without pointwise residuals (cycle statistics, which use every sample)
    keeps its held-out samples.

    Args:
        problem: the fitted Problem (its records' masks are updated).
        z: (2,) the optimum.
        r: the stacked residuals at z (Problem.evaluate).
        reports: one FaultReport per record.

    Returns:
        True if the fitted samples changed (the caller refits).
    """
    changed = False
    for m, (a, b), rep in zip(problem.models, problem.blocks(), reports):
        rec = m.record
        held = rec.held_out.copy()
        rec.held_out[:] = False
        rec.mask |= held
        if b - a != rec.mask.size:  # no pointwise residuals: nothing judges a sample
            _move(rep.spikes_data, rep.kept_after_fit, held)
            continue
        rr = np.asarray(m.residuals(z) if held.any() else r[a:b]).reshape(rec.mask.shape)
        flag = FA.residual_outliers(rr, rec.mask)
        rep.not_judged = FA.misfit_reason(rr, rec.mask, flag)
        if rep.not_judged is not None:  # a fit that does not reproduce the record judges nothing
            rec.mask &= ~held
            rec.held_out[:] = held
            continue
        rec.mask &= ~flag
        _move(rep.spikes_data, rep.kept_after_fit, held & ~flag)
        for i, ch in enumerate(CHANNELS):
            if (flag[i] & ~held[i]).any():
                rep.outliers_fit[ch] = rep.outliers_fit.get(ch, 0) + int((flag[i] & ~held[i]).sum())
        changed = changed or bool((held & ~flag).any() or (flag & ~held).any())
    return changed


def _move(found: dict, kept: dict, flags) -> None:
    """Count flagged samples per channel out of `found` and into `kept`."""
    for i, ch in enumerate(CHANNELS):
        k = int(flags[i].sum())
        if k:
            found[ch] -= k
            kept[ch] = kept.get(ch, 0) + k
