"""Reading a record: our CSV, or the rig's own file by its suffix, then the shared checks."""

from __future__ import annotations

import json
from pathlib import Path

from ._channels import SI_UNITS
from ._format import (
    CHANNELS,
    REQUIRED,
    MeasuredTrace,
    TraceError,
    Where,
    _read_csv,
    sidecar_path,
    stated_dialect,
)
from ._native import FORMATS, read_columns
from ._validate import build_trace, load_sidecar

__all__ = [
    "FORMATS",
    "read_trace",
]


def _sidecar_if_readable(path: Path) -> dict | None:
    """A record's sidecar before the checks, or None where it cannot be read.

    Its ``channels`` block chooses the reader and its ``csv`` block states a table's
    dialect; a sidecar that cannot be read has neither, and the shared checks report it
    as they always have.
    """
    try:
        side = json.loads(sidecar_path(path).read_text())
    except (OSError, ValueError):
        return None
    return side if isinstance(side, dict) else None


def read_trace(csv_path) -> MeasuredTrace:
    """Read and validate one record (our CSV, or a rig's file) and its JSON sidecar.

    The file's suffix chooses the reader: ``.csv`` without a ``channels`` block in its
    sidecar (and any suffix not below) is docs/conventions.md's CSV; ``.tdms``
    (npTDMS), ``.mf4``/``.mdf``/``.dat`` (asammdf), ``.mat`` (scipy.io for v5, h5py for
    v7.3), ``.h5``/``.hdf5`` (h5py), ``.tsv`` and ``.csv`` with a ``channels`` block are
    the rig's own files, whose channels the sidecar's ``channels`` block maps to the
    observables with their units (converted to SI here). Every reader then hands its
    columns in SI to the same checks and repairs. A text table (CSV, TSV) is read in its
    own dialect: a logger's delimiter (``,``, ``;``, tab), decimal comma, metadata lines
    above the header and a units line under it are found from the file, or stated by the
    sidecar's ``csv`` block (docs/conventions.md).

    Single NaN or empty cells of a measured channel are masked samples (not fitted);
    missing rows are put back as masked samples and encoder slips undone (the module
    docstring), both recorded in the MeasuredTrace. The time keeps the file's clock (any
    origin, as ``t_s``).

    Args:
        csv_path: the record's file.

    Returns:
        MeasuredTrace (its ``source`` says what was read: format, a text table's
        dialect, time, channels).

    Raises:
        TraceError: naming the file, row (or sample) and column (or channel), for a
            missing or empty file, missing t_s/theta1_rad or no
            measured channel, a wrong unit in the header (e.g. ``alpha_deg``),
            non-numeric or infinite cells, NaN in t_s or theta1_rad, a channel NaN
            everywhere, time that is not strictly increasing, not evenly spaced, or with
            more rows missing than recorded, a θ1 that decreases where no encoder slip
            explains it, a broken encoder, a missing or malformed sidecar (``sensors``,
            ``encoder_counts_per_rev`` and ``csv`` included), a sidecar that does not match the
            CSV (rpm against the slope of θ1, ``samples``, ``sample_rate_hz``), a record
            without ``start`` whose rows span less than one crank cycle, and a crank
            speed over any cycle more than RPM_DRIFT_RTOL off the sidecar's rpm; for a
            rig's file also a missing reader library (naming ``pip install
            "tbsjax[rig]"``), a channel the file lacks (listing those it has), channels
            of different lengths or clocks, and a unit that is unknown or of the wrong
            dimension (``g`` is the gram: ``standard_gravity``).
    """
    path = Path(csv_path)
    suffix = path.suffix.lower()
    early = _sidecar_if_readable(path)
    if suffix not in FORMATS or (suffix == ".csv" and (early or {}).get("channels") is None):
        header, data, row_nos, dialect = _read_csv(path, stated_dialect(sidecar_path(path), early))
        col = {h: data[:, j] for j, h in enumerate(header)}
        source = {
            "format": "CSV",
            "dialect": dialect.to_dict(),
            "time": "column 't_s'",
            "channels": {
                o: {"name": REQUIRED[o], "unit": SI_UNITS[o], "si_unit": SI_UNITS[o], "factor": 1.0}
                for o in ("t", "theta1", *CHANNELS)
                if REQUIRED[o] in col
            },
        }
        return build_trace(path, col, Where(row_nos), source=source)
    if not path.exists():
        raise TraceError(f"{path}: file not found")
    side = load_sidecar(path)
    col, where, source = read_columns(path, side)
    return build_trace(path, col, where, side=side, source=source)
