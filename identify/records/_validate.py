"""The checks every reader shares once a record's columns are in SI: one copy.

Our CSV (`identify.records`'s ``_format``) and the readers of the rig's own files
(``_native``) hand `build_trace` the same thing, ``{header: (N,) SI array}`` under
our headers (``t_s``, ``theta1_rad``, ``alpha_rad``, ``y3_ddot_m_s2``, ``Md_Nm``), and a
`Where` that says how the file names its rows and columns. Everything after that
is here: time strictly increasing and evenly sampled (gaps of whole steps put back as
masked samples), the sidecar's numbers, encoder slips undone, θ1 increasing, the crank
speed per cycle and over the record against the sidecar's rpm, ``samples`` and
``sample_rate_hz`` against the file, ``noise_std`` and ``sensors``, at least one cycle
(without ``start``) and no channel NaN everywhere.

The time axis is kept as the file gives it (any origin: a rig's or a logger's clock),
exactly as the CSV's ``t_s``: a quasi-steady fit uses t − t[0], a run-up (sidecar
``start``) takes t = 0 as its known start.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

import tbsjax
from tbsjax import InputError

from ._format import (
    CHANNELS,
    GAP_FACTOR,
    MIN_ROWS,
    REQUIRED,
    RPM_DRIFT_RTOL,
    RPM_RTOL,
    SPACING_RTOL,
    MeasuredTrace,
    TraceError,
    Where,
    restore_encoder,
    sidecar_path,
)

__all__ = [
    "build_trace",
    "load_sidecar",
]


def _check_time(path, t, where: Where) -> list[tuple[int, int]]:
    """Strictly increasing, evenly sampled t.

    A step of a whole number m ≥ 2 of the usual steps (within SPACING_RTOL of one step)
    is m − 1 missing rows. Missing rows in all more than the rows recorded, or a step off
    the grid, is an error.

    Returns:
        The gaps [(sample index k, rows missing before it)].
    """
    col = where.col("t_s")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = bad[0] + 1
        what = "duplicated time" if dt[bad[0]] == 0 else "time not increasing"
        raise TraceError(
            f"{path}: {where.row(k)}, {col}: {what} ({t[k]:.9g} s after "
            f"{t[k - 1]:.9g} s); time must be strictly increasing"
        )
    step = float(np.median(dt))  # the rate most samples follow; the odd one is named
    m = np.maximum(np.round(dt / step), 1.0)
    uneven = np.flatnonzero(np.abs(dt - m * step) > SPACING_RTOL * step)
    if uneven.size:
        k = uneven[0] + 1
        what = "a gap that is not a whole number of steps" if m[k - 1] > 1 else "uneven sampling"
        raise TraceError(
            f"{path}: {where.row(k)}, {col}: {what} (step "
            f"{dt[k - 1]:.6g} s, usual step {step:.6g} s); one sampling rate is required"
        )
    gaps = [(int(i) + 1, int(m[i]) - 1) for i in np.flatnonzero(dt > GAP_FACTOR * step)]
    missing = sum(g for _, g in gaps)
    if missing > len(t):
        k = gaps[0][0]
        raise TraceError(
            f"{path}: {where.row(k)}, {col}: gap in time: {dt[k - 1]:.6g} s after "
            f"{t[k - 1]:.9g} s; {missing} rows missing in all at the usual step {step:.6g} s, "
            f"more than the {len(t)} recorded (two records, not one)"
        )
    return gaps


def _fill_gaps(t, theta1, cols: dict, gaps):
    """Arrays on the full grid: each gap's missing rows put back.

    t and θ1 are interpolated linearly between the rows around a gap, every other column
    is NaN there.

    Returns:
        (t, θ1, {name: column}, index in the full grid of each recorded row).
    """
    n = len(t)
    shift = np.zeros(n, int)
    for k, m in gaps:
        shift[k:] += m
    where = np.arange(n) + shift
    full = n + int(shift[-1]) if n else 0
    grid = np.arange(full, dtype=float)
    t_full = np.interp(grid, where, t)
    th_full = np.interp(grid, where, theta1)
    out = {}
    for name, x in cols.items():
        y = np.full(full, np.nan)
        y[where] = x
        out[name] = y
    return t_full, th_full, out, where


def _check_speed(path, t, theta1, rpm, where: Where):
    """The crank speed over each whole cycle within RPM_DRIFT_RTOL of the sidecar's rpm.

    The speed is θ1's least-squares slope over the cycle's rows; the last window ends at
    the last row.
    """
    step = float(np.median(np.diff(t)))
    per_cycle = int(round(60.0 / rpm / step))
    n = len(t)
    if per_cycle < 4 or n < per_cycle:
        return  # shorter than a cycle (a run-up): the whole-record slope check applies
    starts = list(range(0, n - per_cycle + 1, per_cycle))
    if starts[-1] != n - per_cycle:
        starts.append(n - per_cycle)
    for a in starts:
        sl = slice(a, a + per_cycle)
        local = np.polyfit(t[sl] - t[a], theta1[sl], 1)[0] / tbsjax.RPM
        if abs(local / rpm - 1.0) > RPM_DRIFT_RTOL:
            raise TraceError(
                f"{path}: {where.span(a, a + per_cycle - 1)}, {where.col('theta1_rad')}: "
                f"crank speed {local:.5g} rpm over this cycle drifts "
                f"{100 * (local / rpm - 1):+.2f}% from the sidecar's {rpm:g} rpm "
                f"(tolerance ±{100 * RPM_DRIFT_RTOL:g}% per cycle)"
            )


def _number(path, side, key, lo, hi, unit):
    """The sidecar's number `key`, finite and in (lo, hi]."""
    v = side.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TraceError(
            f"{path}: key {key!r}: must be a finite number in ({lo:g}, {hi:g}] {unit}, got {v!r}"
        )
    if not (lo < v <= hi):
        raise TraceError(f"{path}: key {key!r}: must be in ({lo:g}, {hi:g}] {unit}, got {v:g}")
    return float(v)


def load_sidecar(path) -> dict:
    """The JSON sidecar of a record's file, a JSON object.

    Args:
        path: the record's file (its sidecar is the same stem's ``.json``).

    Returns:
        The sidecar.

    Raises:
        TraceError: the sidecar is missing, not valid JSON or not an object.
    """
    jpath = sidecar_path(path)
    try:
        side = json.loads(jpath.read_text())
    except FileNotFoundError:
        raise TraceError(f"{jpath}: sidecar missing (needs the keys 'clearance_mm' and 'rpm')") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TraceError(f"{jpath}: not valid JSON ({str(exc).splitlines()[0]})") from None
    if not isinstance(side, dict):
        raise TraceError(f"{jpath}: must be a JSON object with keys 'clearance_mm' and 'rpm'")
    return side


def build_trace(
    path, col: dict, where: Where, side: dict | None = None, source: dict | None = None
) -> MeasuredTrace:
    """A validated MeasuredTrace from a record's columns in SI (the readers' shared part).

    Args:
        path: the record's file (for messages and its sidecar).
        col: our header -> (N,) float array in SI: ``t_s`` and ``theta1_rad`` complete,
            measured channels with NaN for a masked sample, other ``name_unit`` columns
            kept as ``extra``.
        where: how messages name the file's rows and columns.
        side: the sidecar, when the reader has read it (None: read here, after the time
            checks, as our CSV always has).
        source: what the reader read (MeasuredTrace.source).

    Returns:
        MeasuredTrace.

    Raises:
        TraceError: each check of the module docstring, naming the file, the row or
            sample and the column or channel.
    """
    path = Path(path)
    t = col["t_s"]
    if len(t) < MIN_ROWS:
        raise TraceError(f"{path}: has {len(t)} {where.what}, needs at least {MIN_ROWS}")
    gaps = _check_time(path, t, where)

    jpath = sidecar_path(path)
    if side is None:
        side = load_sidecar(path)
    clearance_mm = _number(jpath, side, "clearance_mm", 0.0, 100.0, "mm")
    rpm = _number(jpath, side, "rpm", 0.0, 1.0e5, "rpm")

    # Encoder slips undone first: a slip larger than one sample's advance makes θ1 step
    # back, and the checks below are about the crank, not the encoder's lost counts.
    theta1, slips, counts = restore_encoder(path, t, col["theta1_rad"], side, where=where)
    back = np.flatnonzero(np.diff(theta1) < 0)
    if back.size:
        k = back[0] + 1
        raise TraceError(
            f"{path}: {where.row(k)}, {where.col('theta1_rad')}: crank angle decreases "
            f"({col['theta1_rad'][k]:.9g} rad after {col['theta1_rad'][k - 1]:.9g} rad); the "
            f"encoder's angle must be unwrapped and increasing"
        )
    # The crank-angle column must turn at the sidecar's speed (constant-speed drive).
    _check_speed(path, t, theta1, rpm, where)  # per cycle, when it spans one (names rows)
    slope = np.polyfit(t - t[0], theta1, 1)[0] / tbsjax.RPM
    if not abs(slope - rpm) <= RPM_RTOL * rpm:
        raise TraceError(
            f"{jpath}: key 'rpm' = {rpm:g} does not match {path.name} "
            f"{where.col('theta1_rad')}, whose slope gives {slope:.6g} rpm"
        )
    n = len(t)
    n_full = n + sum(m for _, m in gaps)
    if "samples" in side and side["samples"] not in (n, n_full):
        raise TraceError(
            f"{jpath}: key 'samples' = {side['samples']!r} does not match "
            f"{path.name}, which has {n} {where.what}"
        )
    fs = (n_full - 1) / (t[-1] - t[0])
    rate = side.get("sample_rate_hz")
    if rate is not None and not (isinstance(rate, (int, float)) and abs(rate - fs) <= RPM_RTOL * fs):
        raise TraceError(
            f"{jpath}: key 'sample_rate_hz' = {rate!r} does not match {path.name} "
            f"{where.col('t_s')}, whose spacing gives {fs:.6g} Hz"
        )
    ns = side.get("noise_std")
    if ns is not None:
        if not isinstance(ns, dict):
            raise TraceError(f"{jpath}: key 'noise_std': must be an object column -> std")
        for c in CHANNELS:
            v = ns.get(REQUIRED[c])
            if v is not None and (
                isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0
            ):
                raise TraceError(f"{jpath}: key 'noise_std.{REQUIRED[c]}': must be a number > 0, got {v!r}")
    if side.get("sensors") is not None:
        from ._sensors import SensorChain

        try:
            SensorChain.from_dict(side["sensors"])
        except InputError as exc:
            raise TraceError(f"{jpath}: key 'sensors': {exc}") from None
    step = float(np.median(np.diff(t)))
    cycles = n * step * rpm / 60.0  # n recorded samples cover n sampling intervals
    if "start" not in side and cycles < 1.0 - 1e-6:
        missing = f", {n_full - n} rows missing" if n_full > n else ""
        raise TraceError(
            f"{path}: {where.row(n - 1)}, {where.col('t_s')}: too short: the record covers "
            f"{cycles:.3g} crank cycles ({n} samples at {1 / step:.6g} Hz, {rpm:g} rpm{missing}); "
            f"a quasi-steady record needs at least one whole cycle (a run-up from a "
            f"known state says so with a sidecar 'start')"
        )
    for c in CHANNELS:
        name = REQUIRED[c]
        if name in col and not np.any(np.isfinite(col[name])):
            raise TraceError(
                f"{path}: {where.span(0, n - 1)}, {where.col(name)}: every "
                f"sample is NaN or empty (no data in this channel: drop the column)"
            )
    others = {h: v for h, v in col.items() if h not in ("t_s", "theta1_rad")}
    t, theta1, others, full = _fill_gaps(t, theta1, others, gaps)
    channels = {c: others[REQUIRED[c]] for c in CHANNELS if REQUIRED[c] in others}
    extra = {h: v for h, v in others.items() if h not in REQUIRED.values()}
    return MeasuredTrace(
        path,
        t,
        theta1,
        channels,
        clearance_mm,
        rpm,
        side,
        extra,
        encoder_slips=[(int(full[k]), a) for k, a in slips],
        encoder_counts=counts,
        gaps=[(int(full[k]) - m, m) for k, m in gaps],
        source=dict(source or {}),
    )
