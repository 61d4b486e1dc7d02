"""Measured traces: MODEL.md's CSV + JSON sidecar format, read with validation.

A trace is a CSV with one row per sample and unit-suffixed headers
(``t_s, theta1_rad, alpha_rad, y3_ddot_m_s2, Md_Nm`` at least; other ``name_unit``
columns are kept but not used) plus a JSON sidecar with the same stem that has at
least the top-level numbers ``clearance_mm`` and ``rpm``. A synthetic stand-in's
sidecar may add ``noise_std`` (per column, SI), ``sensors`` (the signal chain of
:mod:`identify.sensors`), ``start`` and ``truth`` ({"K": ..., "mu": ...}).

Every problem is a :class:`TraceError` (an :class:`tbsjax.InputError`) whose one-line
message names the file, and the row (1 = header line) and column where it applies.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import tbsjax
from tbsjax import InputError
from tbsjax.io import atomic_outputs

#: the columns a fit needs: observable -> header name (MODEL.md, SI unit suffixes)
REQUIRED = {"t": "t_s", "theta1": "theta1_rad", "alpha": "alpha_rad",
            "y3_ddot": "y3_ddot_m_s2", "Md": "Md_Nm"}
#: the measured channels that enter the residuals, in this order everywhere
CHANNELS = ("alpha", "y3_ddot", "Md")
MIN_ROWS = 8
#: relative tolerance on equal spacing of t and on sidecar/CSV agreement
SPACING_RTOL = 1e-3
RPM_RTOL = 0.01


class TraceError(InputError):
    """A trace file (CSV or sidecar) is malformed; the message names file, row, column."""


@dataclass
class MeasuredTrace:
    """One measured (or synthetic) trace, SI units, numpy arrays of shape (N,)."""

    path: Path
    t: np.ndarray  # s, strictly increasing, evenly spaced
    theta1: np.ndarray  # rad, unwrapped crank angle
    channels: dict[str, np.ndarray]  # 'alpha' rad, 'y3_ddot' m/s², 'Md' N·m
    clearance_mm: float
    rpm: float
    sidecar: dict = field(repr=False, default_factory=dict)
    extra: dict[str, np.ndarray] = field(repr=False, default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def dt(self) -> float:
        """Sampling interval (s)."""
        return float((self.t[-1] - self.t[0]) / (len(self.t) - 1))

    @property
    def sample_rate_hz(self) -> float:
        return 1.0 / self.dt

    @property
    def theta10(self) -> float:
        """Crank angle at t = 0 (rad), from the crank-angle column."""
        omega = self.rpm * tbsjax.RPM
        return float(np.mean(self.theta1 - omega * self.t))

    @property
    def noise_std(self) -> dict[str, float] | None:
        """Per-channel noise standard deviation (SI) from the sidecar, or None."""
        ns = self.sidecar.get("noise_std")
        if not isinstance(ns, dict):
            return None
        try:
            return {c: float(ns[REQUIRED[c]]) for c in CHANNELS}
        except (KeyError, TypeError, ValueError):
            return None

    @property
    def present(self) -> tuple[str, ...]:
        """The measured channels this record has (at least one), in CHANNELS order."""
        return tuple(c for c in CHANNELS if c in self.channels)

    @property
    def chain(self):
        """The sensor chain the fit applies to this record: the sidecar's ``sensors``
        block, or ideal sensors (identify.sensors.IDEAL) when there is none."""
        from .sensors import IDEAL, SensorChain

        if "sensors" not in self.sidecar or self.sidecar["sensors"] is None:
            return IDEAL
        return SensorChain.from_dict(self.sidecar["sensors"])

    @property
    def truth(self) -> dict[str, float] | None:
        tr = self.sidecar.get("truth")
        if isinstance(tr, dict) and all(isinstance(tr.get(k), (int, float)) for k in ("K", "mu")):
            return {"K": float(tr["K"]), "mu": float(tr["mu"])}
        return None

    @property
    def label(self) -> str:
        return f"{self.path.name} ({self.clearance_mm:g} mm, {self.rpm:g} rpm)"


def _unit_mismatch(name: str, header: list[str]) -> str | None:
    """If `name` is a required observable with a wrong unit suffix (``alpha_deg``) and
    the right column is absent, the header it should have (``alpha_rad``)."""
    for obs, right in REQUIRED.items():
        if name != right and name.startswith(obs + "_") and right not in header:
            return right
    return None


def _read_csv(path: Path):
    try:
        text = path.read_text()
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
        raise TraceError(f"{path}: row 1 (header), column {j + 1} {header[j]!r}: "
                         f"duplicated column name")
    for j, name in enumerate(header):
        right = _unit_mismatch(name, header)
        if right is not None:
            raise TraceError(f"{path}: row 1 (header), column {j + 1} {name!r}: wrong unit, "
                             f"expected {right!r} (SI units)")
    missing = [h for h in REQUIRED.values() if h not in header]
    if missing:
        raise TraceError(f"{path}: row 1 (header): missing column {missing[0]!r} "
                         f"(found: {', '.join(header) or 'nothing'})")
    body = [(i + 1, r) for i, r in enumerate(rows) if i > 0 and any(c.strip() for c in r)]
    if len(body) < MIN_ROWS:
        raise TraceError(f"{path}: has {len(body)} data rows, needs at least {MIN_ROWS}")
    data = np.empty((len(body), len(header)))
    for k, (row_no, cells) in enumerate(body):
        if len(cells) != len(header):
            raise TraceError(f"{path}: row {row_no}: has {len(cells)} cells, the header has "
                             f"{len(header)}")
        for j, cell in enumerate(cells):
            try:
                x = float(cell)
            except ValueError:
                raise TraceError(f"{path}: row {row_no}, column {header[j]!r}: not a number: "
                                 f"{cell.strip()!r}") from None
            if not math.isfinite(x):
                raise TraceError(f"{path}: row {row_no}, column {header[j]!r}: must be finite, "
                                 f"got {cell.strip()}")
            data[k, j] = x
    return header, data, [r for r, _ in body]


def _check_time(path, t, row_nos):
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = bad[0] + 1
        what = "duplicated time" if dt[bad[0]] == 0 else "time not increasing"
        raise TraceError(f"{path}: row {row_nos[k]}, column 't_s': {what} ({t[k]:.9g} s after "
                         f"{t[k - 1]:.9g} s); time must be strictly increasing")
    step = float(np.median(dt))  # the rate most samples follow; the odd one is named
    uneven = np.flatnonzero(np.abs(dt - step) > SPACING_RTOL * step)
    if uneven.size:
        k = uneven[0] + 1
        raise TraceError(f"{path}: row {row_nos[k]}, column 't_s': uneven sampling (step "
                         f"{dt[k - 1]:.6g} s, usual step {step:.6g} s); one sampling rate is required")


def _number(path, side, key, lo, hi, unit):
    v = side.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TraceError(f"{path}: key {key!r}: must be a finite number in ({lo:g}, {hi:g}] "
                         f"{unit}, got {v!r}")
    if not (lo < v <= hi):
        raise TraceError(f"{path}: key {key!r}: must be in ({lo:g}, {hi:g}] {unit}, got {v:g}")
    return float(v)


def sidecar_path(csv_path) -> Path:
    return Path(csv_path).with_suffix(".json")


def read_trace(csv_path) -> MeasuredTrace:
    """Read and validate one trace CSV and its same-stem JSON sidecar.

    Raises TraceError naming the file, row and column for: a missing or empty file,
    missing columns, a wrong unit in the header (e.g. ``alpha_deg``), non-numeric,
    NaN or infinite cells, time that is not strictly increasing or not evenly
    spaced, a missing or malformed sidecar, and a sidecar that does not match the
    CSV (rpm against the slope of θ1, ``samples``, ``sample_rate_hz``).
    """
    path = Path(csv_path)
    header, data, row_nos = _read_csv(path)
    col = {h: data[:, j] for j, h in enumerate(header)}
    t = col["t_s"]
    _check_time(path, t, row_nos)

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

    # The crank-angle column must turn at the sidecar's speed (constant-speed drive).
    theta1 = col["theta1_rad"]
    slope = np.polyfit(t - t[0], theta1, 1)[0] / tbsjax.RPM
    if not abs(slope - rpm) <= RPM_RTOL * rpm:
        raise TraceError(f"{jpath}: key 'rpm' = {rpm:g} does not match {path.name} column "
                         f"'theta1_rad', whose slope gives {slope:.6g} rpm")
    n = len(t)
    if "samples" in side and side["samples"] != n:
        raise TraceError(f"{jpath}: key 'samples' = {side['samples']!r} does not match "
                         f"{path.name}, which has {n} data rows")
    fs = (n - 1) / (t[-1] - t[0])
    rate = side.get("sample_rate_hz")
    if rate is not None and not (isinstance(rate, (int, float)) and abs(rate - fs) <= RPM_RTOL * fs):
        raise TraceError(f"{jpath}: key 'sample_rate_hz' = {rate!r} does not match {path.name} "
                         f"column 't_s', whose spacing gives {fs:.6g} Hz")
    ns = side.get("noise_std")
    if ns is not None:
        if not isinstance(ns, dict):
            raise TraceError(f"{jpath}: key 'noise_std': must be an object column -> std")
        for c in CHANNELS:
            v = ns.get(REQUIRED[c])
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                                  or not math.isfinite(v) or v <= 0):
                raise TraceError(f"{jpath}: key 'noise_std.{REQUIRED[c]}': must be a number > 0, "
                                 f"got {v!r}")
    channels = {c: col[REQUIRED[c]] for c in CHANNELS}
    extra = {h: v for h, v in col.items() if h not in REQUIRED.values()}
    return MeasuredTrace(path, t, theta1, channels, clearance_mm, rpm, side, extra)


def write_trace(path, *, t, theta1, channels: dict, clearance_mm: float, rpm: float,
                sidecar: dict | None = None, digits: int = 7) -> list[Path]:
    """Write a trace CSV and its JSON sidecar atomically (both or neither).

    t, theta1 (N,) SI; channels: observable name -> (N,) (at least alpha, y3_ddot, Md);
    sidecar: extra keys merged into {"clearance_mm", "rpm", "samples", "sample_rate_hz"}.
    `digits` significant digits keep the files small (noise is far above 1e-7).
    """
    path = Path(path)
    if path.suffix != ".csv":
        raise InputError(f"path: must end in .csv, got {str(path)!r}")
    cols = {"t_s": np.asarray(t, float), "theta1_rad": np.asarray(theta1, float)}
    for name, values in channels.items():
        cols[tbsjax.io.column_name(name)] = np.asarray(values, float)
    for h in REQUIRED.values():
        if h not in cols:
            raise InputError(f"channels: missing {h!r}")
    n = len(cols["t_s"])
    side = {"clearance_mm": float(clearance_mm), "rpm": float(rpm), "samples": n,
            "sample_rate_hz": float((n - 1) / (cols["t_s"][-1] - cols["t_s"][0]))}
    side.update(sidecar or {})
    names = list(cols)
    data = np.column_stack([cols[k] for k in names])
    jpath = sidecar_path(path)
    with atomic_outputs(path, jpath) as (tmp_csv, tmp_json):
        np.savetxt(tmp_csv, data, delimiter=",", header=",".join(names), comments="",
                   fmt=f"%.{digits}g")
        tmp_json.write_text(json.dumps(side, indent=2) + "\n")
    for p in (path, jpath):  # temp files are created private; data files are for sharing
        os.chmod(p, 0o644)
    return [path, jpath]
