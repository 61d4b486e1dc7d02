"""Measured records: docs/conventions.md's CSV + JSON sidecar format, parsed and written.

This module holds the format (the record type, the CSV's cells, the atomic writer); the
checks every reader shares after its columns are in SI are `identify.records`'s
``_validate``, the readers of the rig's own files (TDMS, MDF, MATLAB, HDF5, CSV with any
headers) its ``_native``, and `identify.records.read_trace` chooses between them.

A record is a CSV with one row per sample and unit-suffixed headers: ``t_s`` (the
rig's clock, any origin) and ``theta1_rad`` (the encoder's unwrapped crank angle, any
starting value, increasing) and at least one of the measured channels ``alpha_rad``,
``y3_ddot_m_s2``, ``Md_Nm`` (a channel the record lacks is not fitted); other
``name_unit`` columns are kept but not used. A JSON sidecar with the same stem has at
least the top-level numbers ``clearance_mm`` and ``rpm``; it may add ``noise_std``
(per column, SI), ``sensors`` (the signal chain of `identify.records`; **no
``sensors`` block means ideal sensors**: point samples of the physical quantities),
``start`` (the record is a run-up from a known state) and ``truth``.

Spreadsheet exports read like numpy's: a UTF-8 byte-order mark and CRLF line ends are
accepted. A logger's dialect is read too (identify.records' ``_dialect``): metadata lines
above the header, ``;`` or tab delimiters, decimal commas, a units line under the
header, found from the file or stated by the sidecar's ``csv`` block. A measured cell that is empty or ``nan`` is a **masked sample** (a dropout):
it is not fitted; a channel that is masked everywhere is an error. ``t_s`` and
``theta1_rad`` must be complete.

Rig faults the reader repairs (docs/conventions.md; `identify.records` finds them, the
`MeasuredTrace` records what was done): **missing rows** (a step in t of a whole
number k ≥ 2 of sampling intervals) are put back as masked samples (θ1 interpolated), so
the record stays on one even grid; **encoder slips** (θ1 shifted by whole counts,
forwards or backwards; the optional sidecar integer ``encoder_counts_per_rev`` gives
the count, else the column's quantisation) are undone *before* θ1 is checked.

Checks (each a `TraceError`, an `tbsjax.InputError`, whose one-line
message names the file, and the row (the file's line: 1 = the first, our CSV's header)
and column where it applies):
columns and units; numbers; t strictly increasing and evenly sampled (jitter within
SPACING_RTOL of the step; a gap a whole number of steps, shorter than the rows recorded);
θ1 never decreasing once slips are undone; a record without ``start`` whose recorded rows
span at least one crank cycle; the crank speed over each cycle within RPM_DRIFT_RTOL of
the sidecar's rpm.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import tbsjax
from tbsjax import InputError
from tbsjax.io import column_name, write_record

from . import _faults as FA
from ._dialect import CSV_KEYS, Dialect, find_dialect

__all__ = [
    "CHANNELS",
    "REQUIRED",
    "MeasuredTrace",
    "TraceError",
    "Where",
    "restore_encoder",
    "sidecar_path",
    "stated_dialect",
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


@dataclass(frozen=True)
class Where:
    """How a reader's messages name a sample and a column.

    Attributes:
        rows: the file row of each sample (a CSV's, 1 = the header line); None: samples
            are numbered from 0 (a rig file without rows).
        names: our header (``t_s``, ``theta1_rad``, ...) -> how the file names it
            (``"channel 'Crank angle' (theta1)"``); a header not here is ``column 'h'``.
        what: what the samples are called in counts (``data rows``, ``samples``).
    """

    rows: list[int] | None = None
    names: dict[str, str] = field(default_factory=dict)
    what: str = "data rows"

    def row(self, k: int) -> str:
        """The sample k as ``row 12`` (CSV) or ``sample 11``."""
        return f"row {self.rows[k]}" if self.rows is not None else f"sample {k}"

    def span(self, a: int, b: int) -> str:
        """Samples a..b as ``rows 2-50`` or ``samples 0-48``."""
        return f"rows {self.rows[a]}-{self.rows[b]}" if self.rows is not None else f"samples {a}-{b}"

    def col(self, header: str) -> str:
        """The column of our `header` as the file names it."""
        return self.names.get(header, f"column {header!r}")


@dataclass
class MeasuredTrace:
    """One measured (or synthetic) record, SI units, numpy arrays of shape (N,).

    Attributes:
        path: the record's file (the CSV, or the rig's own file).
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
        source: what the reader read: ``format``, ``time`` and per observable its
            ``channels`` entry (the file's name, unit, factor to SI).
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
    source: dict = field(repr=False, default_factory=dict)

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
        """Crank angle at t = 0 of the record's clock (rad, wrapped to (−π, π]).

        From the crank-angle column at the sidecar's speed (median: robust to a slipped
        count).
        """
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
        """The sensor chain the fit applies to this record.

        The sidecar's ``sensors`` block, or ideal sensors (identify.records.IDEAL) when
        there is none.
        """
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
        """``"runup"`` or ``"quasi_steady"``.

        ``"runup"`` for a record from a known start (its sidecar has ``start``), else
        ``"quasi_steady"`` (settled motion from an unknown state).
        """
        return "runup" if "start" in self.sidecar else "quasi_steady"


def _unit_mismatch(name: str, header: list[str]) -> str | None:
    """The header `name` should have (``alpha_rad``), or None.

    When `name` is a required observable with a wrong unit suffix (``alpha_deg``) and
    the right column is absent.
    """
    for obs, right in REQUIRED.items():
        if name != right and name.startswith(obs + "_") and right not in header:
            return right
    return None


def stated_dialect(jpath, side: dict | None) -> dict:
    """The keys a sidecar's ``csv`` block states, checked ({} without one).

    Args:
        jpath: the sidecar's path (for messages).
        side: the sidecar (None: none could be read).

    Raises:
        TraceError: a block that is not an object, an unknown key, or a value of the
            wrong kind (the message names ``csv.<key>``).
    """
    block = (side or {}).get("csv")
    if block is None:
        return {}
    if not isinstance(block, dict):
        raise TraceError(f"{jpath}: key 'csv': must be an object with keys {', '.join(CSV_KEYS)}")
    for key, value in block.items():
        if key not in CSV_KEYS:
            raise TraceError(f"{jpath}: key 'csv.{key}': unknown (known: {', '.join(CSV_KEYS)})")
        ok = {
            "delimiter": isinstance(value, str) and len(value) == 1 and value not in '\r\n"',
            "decimal": value in (".", ","),
            "header_row": isinstance(value, int) and not isinstance(value, bool) and value >= 1,
            "units_row": isinstance(value, bool),
        }[key]
        if not ok:
            raise TraceError(f"{jpath}: key 'csv.{key}': must be {CSV_KEYS[key]}, got {value!r}")
    if block.get("delimiter") == block.get("decimal") == ",":
        raise TraceError(f"{jpath}: key 'csv.decimal': ',' is also the delimiter; give csv.delimiter ';'")
    return dict(block)


def _csv_rows(path: Path, names, default: str = ",", stated: dict | None = None):
    """A text table in its own dialect (identify.records' ``_dialect``).

    Args:
        path: the file.
        names: the column names the reader looks for (they locate the header).
        default: the delimiter where no header is found.
        stated: the sidecar's ``csv`` keys.

    Returns:
        (header (stripped), data rows [(file line, cells)], Dialect, the units line's
        cells or None).
    """
    try:
        text = path.read_text(encoding="utf-8-sig")  # a spreadsheet's byte-order mark
    except FileNotFoundError:
        raise TraceError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise TraceError(f"{path}: is a directory, expected a .csv trace") from None
    except UnicodeDecodeError:
        raise TraceError(f"{path}: not a text CSV file") from None
    lines = text.splitlines()
    if not any(ln.strip() for ln in lines):
        raise TraceError(f"{path}: empty file (expected a header {', '.join(REQUIRED.values())})")
    dialect = find_dialect(lines, names, default=default, stated=stated)
    first = dialect.header_row
    if "header_row" in dialect.stated and (first > len(lines) or not lines[first - 1].strip()):
        raise TraceError(
            f"{path}: line {first}, the header by its sidecar's csv.header_row, is "
            + ("past the file's end" if first > len(lines) else "empty")
        )
    rows = list(csv.reader(lines[first - 1 :], delimiter=dialect.delimiter))
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        j = next(j for j, h in enumerate(header) if h in header[:j])
        raise TraceError(
            f"{path}: row {first} (header), column {j + 1} {header[j]!r}: duplicated column name"
        )
    body = [(first + i, r) for i, r in enumerate(rows) if i > 0 and any(c.strip() for c in r)]
    units = None
    if dialect.units_row and body:
        units, body = [c.strip() for c in body[0][1]], body[1:]
    return header, body, dialect, units


def _read_csv(path: Path, stated: dict | None = None):
    """Our CSV, in any dialect: its header checked, then its cells.

    Args:
        path: the file.
        stated: the sidecar's ``csv`` keys (its dialect, where it states one).

    Returns:
        (header, (N, columns), file rows, Dialect).
    """
    header, body, dialect, _ = _csv_rows(path, REQUIRED.values(), ",", stated)
    at = f"row {dialect.header_row} (header)"
    for j, name in enumerate(header):
        right = _unit_mismatch(name, header)
        if right is not None:
            raise TraceError(
                f"{path}: {at}, column {j + 1} {name!r}: wrong unit, expected {right!r} (SI units)"
            )
    missing = [h for h in ALWAYS if h not in header]
    if missing:
        raise TraceError(
            f"{path}: {at}: missing column {missing[0]!r} (found: {', '.join(header) or 'nothing'})"
        )
    if not any(REQUIRED[c] in header for c in CHANNELS):
        raise TraceError(
            f"{path}: {at}: no measured channel (needs at least one of "
            f"{', '.join(REQUIRED[c] for c in CHANNELS)}; found: {', '.join(header)})"
        )
    if len(body) < MIN_ROWS:
        raise TraceError(f"{path}: has {len(body)} data rows, needs at least {MIN_ROWS}")
    data = _csv_cells(path, header, body, range(len(header)), {REQUIRED[c] for c in CHANNELS}, dialect)
    return header, data, [r for r, _ in body], dialect


def _csv_cells(path, header, body, columns, masked, dialect: Dialect = Dialect()) -> np.ndarray:
    """The numbers of `columns` (indices) of every row, (N, len(columns)).

    An empty or ``nan`` cell of a column in `masked` (names) is NaN, any other
    non-number an error; numbers are read in the table's dialect (its decimal mark).
    """
    data = np.empty((len(body), len(columns)))
    for k, (row_no, cells) in enumerate(body):
        if len(cells) != len(header):
            raise TraceError(f"{path}: row {row_no}: has {len(cells)} cells, the header has {len(header)}")
        for i, j in enumerate(columns):
            cell = cells[j]
            if header[j] in masked and cell.strip() in MASKED_CELLS:
                data[k, i] = math.nan  # a masked sample (dropout): not fitted
                continue
            try:
                x = dialect.number(cell)
            except ValueError:
                raise TraceError(
                    f"{path}: row {row_no}, column {header[j]!r}: not a number: {cell.strip()!r}"
                ) from None
            if not math.isfinite(x):
                raise TraceError(
                    f"{path}: row {row_no}, column {header[j]!r}: must be finite, got {cell.strip()}"
                )
            data[k, i] = x
    return data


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


def restore_encoder(path, t, theta1, sidecar: dict, row_nos=None, *, where: Where | None = None):
    """θ1 with its encoder slips undone (`identify.records._faults.encoder_slips`).

    Args:
        path: the record's file (for messages).
        t: (N,) sample times, s (gaps allowed).
        theta1: (N,) the encoder's angle, rad.
        sidecar: the record's sidecar (its ``encoder_counts_per_rev``, if any).
        row_nos: the CSV row of each sample (None: sample k is row k + 2).
        where: how messages name samples and θ1 (a rig file's; overrides `row_nos`).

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
        where = where or Where(list(row_nos) if row_nos is not None else [j + 2 for j in range(n)])
        raise TraceError(
            f"{path}: {where.row(k)}, {where.col('theta1_rad')}: the encoder slips at "
            f"{len(slips)} of {n - 1} samples (more than {FA.MAX_SLIPS_ANY} and "
            f"{100 * FA.MAX_SLIP_FRACTION:g}%): the crank angle is not usable"
        )
    return FA.undo_slips(theta1, slips), slips, counts


def sidecar_path(csv_path) -> Path:
    """The JSON sidecar of a record's file (same stem, ``.json``)."""
    return Path(csv_path).with_suffix(".json")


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
