"""What a reader understood of a record (``identify inspect``): the first look at a new file.

Per record: its format (a text table's dialect with it) and where its time came from, each source channel with the
observable it feeds and its unit, samples, sample rate, duration, revolutions, the
crank speed θ1 gives against the sidecar's, a noise estimate per channel (beside the
sidecar's, if it states one), masked samples, and the faults found and repaired (encoder
slips undone, missing rows put back, spikes the pre-fit screen finds).
"""

from __future__ import annotations

import math

import numpy as np

import tbsjax

from ._format import CHANNELS, MeasuredTrace
from ._prepare import estimate_noise, screen

__all__ = [
    "describe",
]


def describe(trace: MeasuredTrace) -> dict:
    """What the reader understood of one record, JSON-ready (SI unless a key says so).

    Args:
        trace: the record as read (`identify.records.read_trace`).

    Returns:
        {"file", "format", "dialect" (a text table's: "delimiter", "decimal",
        "header_row", "units_row", "stated", "words"; None for other formats), "time", "kind", "clearance_mm", "channels": [{"observable",
        "name", "group", "unit", "file_unit", "si_unit", "factor"}], "samples",
        "sample_rate_hz", "duration_s" (first to last sample), "t_first_s",
        "revolutions" (θ1's advance first to last sample / 2π), "rpm_measured" (θ1's
        least-squares slope), "rpm_sidecar", "rpm_difference" (relative),
        "noise_std": {channel: {"estimated", "sidecar"}}, "masked_samples": {channel:
        n}, "faults": {"encoder_slips", "encoder_counts_per_rev", "slips",
        "missing_rows", "gaps", "spikes"}, "sensors"}.
    """
    t, th = trace.t, trace.theta1
    rpm = float(np.polyfit(t - t[0], th, 1)[0] / tbsjax.RPM)
    est = estimate_noise(trace)
    stated = trace.noise_std or {}
    _, report = screen(trace, {**est, **stated})
    faults = report.to_dict()
    src = trace.source or {}
    return {
        "file": str(trace.path),
        "format": src.get("format", "CSV"),
        "dialect": src.get("dialect"),
        "time": src.get("time"),
        "kind": trace.kind,
        "clearance_mm": trace.clearance_mm,
        "channels": [{"observable": o, **d} for o, d in src.get("channels", {}).items()],
        "samples": trace.n,
        "sample_rate_hz": trace.sample_rate_hz,
        "duration_s": float(t[-1] - t[0]),
        "t_first_s": float(t[0]),
        "revolutions": float((th[-1] - th[0]) / (2.0 * math.pi)),
        "rpm_measured": rpm,
        "rpm_sidecar": trace.rpm,
        "rpm_difference": rpm / trace.rpm - 1.0,
        "noise_std": {c: {"estimated": est[c], "sidecar": stated.get(c)} for c in trace.present},
        "masked_samples": {
            c: int(np.isnan(trace.channels[c]).sum()) for c in CHANNELS if c in trace.channels
        },
        "faults": {
            "encoder_slips": faults["encoder_slips"],
            "encoder_counts_per_rev": faults["encoder_counts_per_rev"],
            "slips": faults["slips"],
            "missing_rows": faults["missing_rows"],
            "gaps": faults["gaps"],
            "spikes": faults["spikes_before_fit"],
        },
        "sensors": "declared" if trace.sidecar.get("sensors") else "ideal (no sensors block)",
    }
