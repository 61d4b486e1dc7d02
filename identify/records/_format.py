"""Measured records: docs/conventions.md's CSV + JSON sidecar format, read with validation and
written atomically. (One module: the format's checks, each with a one-line message
that names the file, row and column, are most of it; preparing a record for a fit is
:mod:`identify.records`.)

A record is a CSV with one row per sample and unit-suffixed headers: ``t_s`` (the
rig's clock, any origin) and ``theta1_rad`` (the encoder's unwrapped crank angle, any
starting value, increasing) and at least one of the measured channels ``alpha_rad``,
``y3_ddot_m_s2``, ``Md_Nm`` (a channel the record lacks is not fitted); other
``name_unit`` columns are kept but not used. A JSON sidecar with the same stem has at
least the top-level numbers ``clearance_mm`` and ``rpm``; it may add ``noise_std``
(per column, SI), ``sensors`` (the signal chain of :mod:`identify.records`; **no
``sensors`` block means ideal sensors**: point samples of the physical quantities),
``start`` (the record is a run-up from a known state) and ``truth``.

Spreadsheet exports read like numpy's: a UTF-8 byte-order mark and CRLF line ends are
accepted. A measured cell that is empty or ``nan`` is a **masked sample** (a dropout):
it is not fitted; a channel that is masked everywhere is an error. ``t_s`` and
``theta1_rad`` must be complete.

Rig faults the reader repairs (docs/conventions.md; :mod:`identify.records` finds them, the
:class:`MeasuredTrace` records what was done): **missing rows** (a step in t of a whole
number k ≥ 2 of sampling intervals) are put back as masked samples (θ1 interpolated), so
the record stays on one even grid; **encoder slips** (θ1 shifted by whole counts,
forwards or backwards; the optional sidecar integer ``encoder_counts_per_rev`` gives
the count, else the column's quantisation) are undone *before* θ1 is checked.

Checks (each a :class:`TraceError`, an :class:`tbsjax.InputError`, whose one-line
message names the file, and the row (1 = header line) and column where it applies):
columns and units; numbers; t strictly increasing and evenly sampled (jitter within
SPACING_RTOL of the step; a gap a whole number of steps, shorter than the rows recorded);
θ1 never decreasing once slips are undone; a record without ``start`` whose recorded rows
span at least one crank cycle; the crank speed over each cycle within RPM_DRIFT_RTOL of
the sidecar's rpm.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import tbsjax
from tbsjax import InputError
from tbsjax.io import column_name, write_record

from . import _faults as FA

__all__ = [
    "CHANNELS",
    "REQUIRED",
    "MeasuredTrace",
    "TraceError",
    "read_trace",
    "restore_encoder",
    "sidecar_path",
    "write_trace",
]

#: observable -> header name (docs/conventions.md, SI unit suffixes): t and θ1 always, and the
#: measured channels (at least one)
REQUIRED = {
    "t": "t_s",
    "theta1": "theta1_rad",
    "alpha": "alpha_rad",
    "y3_ddot": "y3_ddot_m_s2",
    "Md": "Md_Nm",
}
#: the measured channels that enter the residuals, in this order everywhere
CHANNELS = ("alpha", "y3_ddot", "Md")
ALWAYS = ("t_s", "theta1_rad")
MIN_ROWS = 8
#: relative tolerance on equal spacing of t and on sidecar/CSV agreement
SPACING_RTOL = 1e-3
RPM_RTOL = 0.01
#: a step in t longer than this many sampling intervals is a gap (missing rows)
GAP_FACTOR = 1.5
#: the crank speed over any one cycle (least-squares slope of θ1 over that cycle's rows)
#: may differ from the sidecar's rpm by at most this fraction: a rig at constant speed
#: behind a flywheel holds its mean speed per cycle far tighter; a record that drifts
#: more is not at the quasi-steady condition it claims
RPM_DRIFT_RTOL = 0.01
#: cells read as a masked sample in a measured channel
MASKED_CELLS = ("", "nan", "NaN", "NAN", "#N/A", "NA")


class TraceError(InputError):
    """A trace file (CSV or sidecar) is malformed; the message names file, row, column."""


@dataclass
class MeasuredTrace:
    """One measured (or synthetic) record, SI units, numpy arrays of shape (N,).

    Attributes:
        path: the CSV file.
        t: (N,) s, strictly increasing, evenly spaced (any origin).
        theta1: (N,) rad, the encoder's unwrapped crank angle.
        channels: 'alpha' rad, 'y3_ddot' m/s², 'Md' N·m: the channels present (NaN: a
            masked sample).
        clearance_mm: the joint's clearance, mm (the sidecar's).
        rpm: the crank speed, rpm (the sidecar's).
        sidecar: the JSON sidecar.
        extra: other ``name_unit`` columns (kept, not used).
        encoder_slips: [(sample k, angle added to θ1[k:], rad)]: the slips undone.
        encoder_counts: the encoder's counts per revolution those were counted in (None:
            an unquantised θ1 without ``encoder_counts_per_rev``).
        gaps: [(first missing sample k, rows missing)]: missing rows put back as masked
            samples (NaN in every channel, θ1 and t interpolated).
        held_out: {channel: (N,) bool}: samples a screen holds out of the fit until the
            fitted model judges them (identify.records.screen; empty when unscreened).
    """

    path: Path
    t: np.ndarray
    theta1: np.ndarray
    channels: dict[str, np.ndarray]
    clearance_mm: float
    rpm: float
    sidecar: dict = field(repr=False, default_factory=dict)
    extra: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    encoder_slips: list[tuple[int, float]] = field(repr=False, default_factory=list)
    encoder_counts: int | None = field(repr=False, default=None)
    gaps: list[tuple[int, int]] = field(repr=False, default_factory=list)
    held_out: dict[str, np.ndarray] = field(repr=False, default_factory=dict)

    @property
    def n(self) -> int:
        """Number of samples N."""
        return len(self.t)

    @property
    def dt(self) -> float:
        """Sampling interval (s)."""
        return float((self.t[-1] - self.t[0]) / (len(self.t) - 1))

    @property
    def sample_rate_hz(self) -> float:
        """Sampling rate (Hz)."""
        return 1.0 / self.dt

    @property
    def theta10(self) -> float:
        """Crank angle at t = 0 of the record's clock (rad, wrapped to (−π, π]), from the
        crank-angle column at the sidecar's speed (median: robust to a slipped count)."""
        omega = self.rpm * tbsjax.RPM
        x = float(np.median(self.theta1 - omega * self.t))
        return float(math.atan2(math.sin(x), math.cos(x)))

    @property
    def noise_std(self) -> dict[str, float] | None:
        """Per-channel noise standard deviation (SI) from the sidecar, or None."""
        ns = self.sidecar.get("noise_std")
        if not isinstance(ns, dict):
            return None
        try:
            return {c: float(ns[REQUIRED[c]]) for c in CHANNELS if c in self.channels}
        except (KeyError, TypeError, ValueError):
            return None

    @property
    def present(self) -> tuple[str, ...]:
        """The measured channels this record has (at least one), in CHANNELS order."""
        return tuple(c for c in CHANNELS if c in self.channels)

    @property
    def chain(self):
        """The sensor chain the fit applies to this record: the sidecar's ``sensors``
        block, or ideal sensors (identify.records.IDEAL) when there is none."""
        from ._sensors import IDEAL, SensorChain

        if "sensors" not in self.sidecar or self.sidecar["sensors"] is None:
            return IDEAL
        return SensorChain.from_dict(self.sidecar["sensors"])

    @property
    def truth(self) -> dict[str, float] | None:
        """{"K", "mu"} the sidecar states as the truth (synthetic records), or None."""
        tr = self.sidecar.get("truth")
        if isinstance(tr, dict) and all(isinstance(tr.get(k), (int, float)) for k in ("K", "mu")):
            return {"K": float(tr["K"]), "mu": float(tr["mu"])}
        return None

    @property
    def label(self) -> str:
        """The file name with its condition, for messages and tables."""
        return f"{self.path.name} ({self.clearance_mm:g} mm, {self.rpm:g} rpm)"

    @property
    def kind(self) -> str:
        """``"runup"`` for a record from a known start (its sidecar has ``start``), else
        ``"quasi_steady"`` (settled motion from an unknown state)."""
        return "runup" if "start" in self.sidecar else "quasi_steady"


def _unit_mismatch(name: str, header: list[str]) -> str | None:
    """If `name` is a required observable with a wrong unit suffix (``alpha_deg``) and
    the right column is absent, the header it should have (``alpha_rad``)."""
    for obs, right in REQUIRED.items():
        if name != right and name.startswith(obs + "_") and right not in header:
            return right
    return None


def _read_csv(path: Path):
    try:
        text = path.read_text(encoding="utf-8-sig")  # a spreadsheet's byte-order mark
    except FileNotFoundError:
        raise TraceError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise TraceError(f"{path}: is a directory, expected a .csv trace") from None
    except UnicodeDecodeError:
        raise TraceError(f"{path}: not a text CSV file") from None
    lines = [ln for ln in text.splitlines()]
    if not any(ln.strip() for ln in lines):
        raise TraceError(f"{path}: empty file (expected a header {', '.join(REQUIRED.values())})")
    rows = list(csv.reader(lines))
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        j = next(j for j, h in enumerate(header) if h in header[:j])
        raise TraceError(f"{path}: row 1 (header), column {j + 1} {header[j]!r}: duplicated column name")
    for j, name in enumerate(header):
        right = _unit_mismatch(name, header)
        if right is not None:
            raise TraceError(
                f"{path}: row 1 (header), column {j + 1} {name!r}: wrong unit, expected {right!r} (SI units)"
            )
    missing = [h for h in ALWAYS if h not in header]
    if missing:
        raise TraceError(
            f"{path}: row 1 (header): missing column {missing[0]!r} (found: {', '.join(header) or 'nothing'})"
        )
    if not any(REQUIRED[c] in header for c in CHANNELS):
        raise TraceError(
            f"{path}: row 1 (header): no measured channel (needs at least one of "
            f"{', '.join(REQUIRED[c] for c in CHANNELS)}; found: {', '.join(header)})"
        )
    measured = {REQUIRED[c] for c in CHANNELS}
    body = [(i + 1, r) for i, r in enumerate(rows) if i > 0 and any(c.strip() for c in r)]
    if len(body) < MIN_ROWS:
        raise TraceError(f"{path}: has {len(body)} data rows, needs at least {MIN_ROWS}")
    data = np.empty((len(body), len(header)))
    for k, (row_no, cells) in enumerate(body):
        if len(cells) != len(header):
            raise TraceError(f"{path}: row {row_no}: has {len(cells)} cells, the header has {len(header)}")
        for j, cell in enumerate(cells):
            if header[j] in measured and cell.strip() in MASKED_CELLS:
                data[k, j] = math.nan  # a masked sample (dropout): not fitted
                continue
            try:
                x = float(cell)
            except ValueError:
                raise TraceError(
                    f"{path}: row {row_no}, column {header[j]!r}: not a number: {cell.strip()!r}"
                ) from None
            if not math.isfinite(x):
                raise TraceError(
                    f"{path}: row {row_no}, column {header[j]!r}: must be finite, got {cell.strip()}"
                )
            data[k, j] = x
    return header, data, [r for r, _ in body]


def _check_time(path, t, row_nos) -> list[tuple[int, int]]:
    """Strictly increasing, evenly sampled t; returns the gaps [(row index k, rows
    missing before it)]: a step of a whole number m ≥ 2 of the usual steps (within
    SPACING_RTOL of one step) is m − 1 missing rows. Missing rows in all more than the
    rows recorded, or a step off the grid, is an error."""
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = bad[0] + 1
        what = "duplicated time" if dt[bad[0]] == 0 else "time not increasing"
        raise TraceError(
            f"{path}: row {row_nos[k]}, column 't_s': {what} ({t[k]:.9g} s after "
            f"{t[k - 1]:.9g} s); time must be strictly increasing"
        )
    step = float(np.median(dt))  # the rate most samples follow; the odd one is named
    m = np.maximum(np.round(dt / step), 1.0)
    uneven = np.flatnonzero(np.abs(dt - m * step) > SPACING_RTOL * step)
    if uneven.size:
        k = uneven[0] + 1
        what = "a gap that is not a whole number of steps" if m[k - 1] > 1 else "uneven sampling"
        raise TraceError(
            f"{path}: row {row_nos[k]}, column 't_s': {what} (step "
            f"{dt[k - 1]:.6g} s, usual step {step:.6g} s); one sampling rate is required"
        )
    gaps = [(int(i) + 1, int(m[i]) - 1) for i in np.flatnonzero(dt > GAP_FACTOR * step)]
    missing = sum(g for _, g in gaps)
    if missing > len(t):
        k = gaps[0][0]
        raise TraceError(
            f"{path}: row {row_nos[k]}, column 't_s': gap in time: {dt[k - 1]:.6g} s after "
            f"{t[k - 1]:.9g} s; {missing} rows missing in all at the usual step {step:.6g} s, "
            f"more than the {len(t)} recorded (two records, not one)"
        )
    return gaps


def _counts_per_rev(jpath, side) -> int | None:
    """The sidecar's ``encoder_counts_per_rev`` (an integer ≥ 2), or None."""
    v = side.get("encoder_counts_per_rev")
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or not 2 <= v <= 1e9:
        raise TraceError(
            f"{jpath}: key 'encoder_counts_per_rev': must be an integer in [2, 1e9] (the "
            f"encoder's counts per revolution), got {v!r}"
        )
    return int(v)


def restore_encoder(path, t, theta1, sidecar: dict, row_nos=None):
    """θ1 with its encoder slips undone (:func:`identify.records.encoder_slips`).

    Args:
        path: the record's file (for messages).
        t: (N,) sample times, s (gaps allowed).
        theta1: (N,) the encoder's angle, rad.
        sidecar: the record's sidecar (its ``encoder_counts_per_rev``, if any).
        row_nos: the CSV row of each sample (None: sample k is row k + 2).

    Returns:
        (θ1 (N,), slips [(k, angle)], counts per revolution or None).

    Raises:
        TraceError: a malformed ``encoder_counts_per_rev``, or slips at more than
            MAX_SLIPS_ANY and MAX_SLIP_FRACTION of the increments (a broken encoder),
            naming the row of the first.
    """
    counts = _counts_per_rev(sidecar_path(path), sidecar)
    slips, counts = FA.encoder_slips(theta1, t, counts_per_rev=counts)
    n = len(theta1)
    if FA.too_many_slips(len(slips), n):
        k = slips[0][0]
        row = row_nos[k] if row_nos is not None else k + 2
        raise TraceError(
            f"{path}: row {row}, column 'theta1_rad': the encoder slips at "
            f"{len(slips)} of {n - 1} samples (more than {FA.MAX_SLIPS_ANY} and "
            f"{100 * FA.MAX_SLIP_FRACTION:g}%): the crank angle is not usable"
        )
    return FA.undo_slips(theta1, slips), slips, counts


def _fill_gaps(t, theta1, cols: dict, gaps):
    """Arrays on the full grid: each gap's missing rows put back, t and θ1 interpolated
    linearly between the rows around it, every other column NaN there. Returns
    (t, θ1, {name: column}, index in the full grid of each recorded row)."""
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


def _check_speed(path, t, theta1, rpm, row_nos):
    """The crank speed over each whole cycle (θ1's least-squares slope over its rows; the
    last window ends at the last row) within RPM_DRIFT_RTOL of the sidecar's rpm."""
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
                f"{path}: rows {row_nos[a]}-{row_nos[a + per_cycle - 1]}, column "
                f"'theta1_rad': crank speed {local:.5g} rpm over this cycle drifts "
                f"{100 * (local / rpm - 1):+.2f}% from the sidecar's {rpm:g} rpm "
                f"(tolerance ±{100 * RPM_DRIFT_RTOL:g}% per cycle)"
            )


def _number(path, side, key, lo, hi, unit):
    v = side.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TraceError(
            f"{path}: key {key!r}: must be a finite number in ({lo:g}, {hi:g}] {unit}, got {v!r}"
        )
    if not (lo < v <= hi):
        raise TraceError(f"{path}: key {key!r}: must be in ({lo:g}, {hi:g}] {unit}, got {v:g}")
    return float(v)


def sidecar_path(csv_path) -> Path:
    """The JSON sidecar of a record's CSV (same stem)."""
    return Path(csv_path).with_suffix(".json")


def read_trace(csv_path) -> MeasuredTrace:
    """Read and validate one trace CSV and its same-stem JSON sidecar.

    Single NaN or empty cells of a measured channel are masked samples (not fitted);
    missing rows are put back as masked samples and encoder slips undone (the module
    docstring), both recorded in the MeasuredTrace.

    Args:
        csv_path: the CSV file.

    Returns:
        MeasuredTrace.

    Raises:
        TraceError: naming the file, row and column, for a missing or empty file,
            missing t_s/theta1_rad or no measured channel, a wrong unit in the header
            (e.g. ``alpha_deg``), non-numeric or infinite cells, NaN in t_s or
            theta1_rad, a channel NaN everywhere, time that is not strictly increasing,
            not evenly spaced, or with more rows missing than recorded, a θ1 that
            decreases where no encoder slip explains it, a broken encoder, a missing or
            malformed sidecar (``sensors`` and ``encoder_counts_per_rev`` included), a
            sidecar that does not match the CSV (rpm against the slope of θ1,
            ``samples``, ``sample_rate_hz``), a record without ``start`` whose rows span
            less than one crank cycle, and a crank speed over any cycle more than
            RPM_DRIFT_RTOL off the sidecar's rpm.
    """
    path = Path(csv_path)
    header, data, row_nos = _read_csv(path)
    col = {h: data[:, j] for j, h in enumerate(header)}
    t = col["t_s"]
    gaps = _check_time(path, t, row_nos)

    jpath = sidecar_path(path)
    try:
        side = json.loads(jpath.read_text())
    except FileNotFoundError:
        raise TraceError(f"{jpath}: sidecar missing (needs the keys 'clearance_mm' and 'rpm')") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TraceError(f"{jpath}: not valid JSON ({str(exc).splitlines()[0]})") from None
    if not isinstance(side, dict):
        raise TraceError(f"{jpath}: must be a JSON object with keys 'clearance_mm' and 'rpm'")
    clearance_mm = _number(jpath, side, "clearance_mm", 0.0, 100.0, "mm")
    rpm = _number(jpath, side, "rpm", 0.0, 1.0e5, "rpm")

    # Encoder slips undone first: a slip larger than one sample's advance makes θ1 step
    # back, and the checks below are about the crank, not the encoder's lost counts.
    theta1, slips, counts = restore_encoder(path, t, col["theta1_rad"], side, row_nos)
    back = np.flatnonzero(np.diff(theta1) < 0)
    if back.size:
        k = back[0] + 1
        raise TraceError(
            f"{path}: row {row_nos[k]}, column 'theta1_rad': crank angle decreases "
            f"({col['theta1_rad'][k]:.9g} rad after {col['theta1_rad'][k - 1]:.9g} rad); the "
            f"encoder's angle must be unwrapped and increasing"
        )
    # The crank-angle column must turn at the sidecar's speed (constant-speed drive).
    _check_speed(path, t, theta1, rpm, row_nos)  # per cycle, when it spans one (names rows)
    slope = np.polyfit(t - t[0], theta1, 1)[0] / tbsjax.RPM
    if not abs(slope - rpm) <= RPM_RTOL * rpm:
        raise TraceError(
            f"{jpath}: key 'rpm' = {rpm:g} does not match {path.name} column "
            f"'theta1_rad', whose slope gives {slope:.6g} rpm"
        )
    n = len(t)
    n_full = n + sum(m for _, m in gaps)
    if "samples" in side and side["samples"] not in (n, n_full):
        raise TraceError(
            f"{jpath}: key 'samples' = {side['samples']!r} does not match "
            f"{path.name}, which has {n} data rows"
        )
    fs = (n_full - 1) / (t[-1] - t[0])
    rate = side.get("sample_rate_hz")
    if rate is not None and not (isinstance(rate, (int, float)) and abs(rate - fs) <= RPM_RTOL * fs):
        raise TraceError(
            f"{jpath}: key 'sample_rate_hz' = {rate!r} does not match {path.name} "
            f"column 't_s', whose spacing gives {fs:.6g} Hz"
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
            f"{path}: row {row_nos[-1]}, column 't_s': too short: the record covers "
            f"{cycles:.3g} crank cycles ({n} samples at {1 / step:.6g} Hz, {rpm:g} rpm{missing}); "
            f"a quasi-steady record needs at least one whole cycle (a run-up from a "
            f"known state says so with a sidecar 'start')"
        )
    for c in CHANNELS:
        name = REQUIRED[c]
        if name in col and not np.any(np.isfinite(col[name])):
            raise TraceError(
                f"{path}: rows {row_nos[0]}-{row_nos[-1]}, column {name!r}: every "
                f"sample is NaN or empty (no data in this channel: drop the column)"
            )
    others = {h: v for h, v in col.items() if h not in ALWAYS}
    t, theta1, others, where = _fill_gaps(t, theta1, others, gaps)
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
        encoder_slips=[(int(where[k]), a) for k, a in slips],
        encoder_counts=counts,
        gaps=[(int(where[k]) - m, m) for k, m in gaps],
    )


def write_trace(
    path,
    *,
    t,
    theta1,
    channels: dict,
    clearance_mm: float,
    rpm: float,
    sidecar: dict | None = None,
    digits: int = 7,
    digits_time: int | None = None,
) -> list[Path]:
    """Write a trace CSV and its JSON sidecar atomically (both or neither).

    Args:
        path: the CSV file (``.csv``).
        t: (N,) sample times, s.
        theta1: (N,) crank angle, rad.
        channels: observable name -> (N,) (at least alpha, y3_ddot, Md).
        clearance_mm: the clearance, mm.
        rpm: the crank speed, rpm.
        sidecar: extra keys merged into {"clearance_mm", "rpm", "samples",
            "sample_rate_hz"}.
        digits: significant digits of the channels (noise is far above 1e-7).
        digits_time: for t_s and theta1_rad (default `digits`; a rig clock and an
            unwrapped encoder angle need more: 1234.567 s, 6283.185 rad).

    Returns:
        [csv path, sidecar path].

    Raises:
        InputError: a path that does not end in .csv or a missing channel.
    """
    path = Path(path)
    if path.suffix != ".csv":
        raise InputError(f"path: must end in .csv, got {str(path)!r}")
    cols = {"t_s": np.asarray(t, float), "theta1_rad": np.asarray(theta1, float)}
    for name, values in channels.items():
        cols[column_name(name)] = np.asarray(values, float)
    for h in REQUIRED.values():
        if h not in cols:
            raise InputError(f"channels: missing {h!r}")
    n = len(cols["t_s"])
    side = {
        "clearance_mm": float(clearance_mm),
        "rpm": float(rpm),
        "samples": n,
        # the usual step, not the span: a record with missing rows keeps its rate
        "sample_rate_hz": float(1.0 / np.median(np.diff(cols["t_s"]))),
    }
    side.update(sidecar or {})
    return write_record(path, cols, side, digits=digits, time_digits=digits_time)
