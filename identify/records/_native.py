"""Readers of the rig's own files, chosen by the file's suffix.

Each reads through its format's own library: TDMS (npTDMS), MDF (asammdf: ``.mf4``,
``.mdf``, ``.dat``), MATLAB (``.mat``: scipy.io for v4/v5, h5py for v7.3, which is
HDF5), HDF5 (h5py: ``.h5``, ``.hdf5``) and a CSV/TSV with any headers (the CSV reader of
``_format``).

Each reader finds the channels the sidecar's ``channels`` block names
(`identify.records`'s ``_channels``) and returns them in the file's units with the
file's own unit and timing; `read_columns` checks their lengths and clocks, takes
the time (the ``t`` channel, else the file's timing: TDMS ``wf_start_offset`` +
k·``wf_increment``, MDF's master channel), converts every column to SI and hands the
columns under our CSV headers to the checks every reader shares (``_validate``). The
libraries are imported when a file needs them; a missing one is a one-line error naming
``pip install "tbsjax[rig]"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._channels import SI_UNITS, Source, channel_map, need, si_factor
from ._format import (
    CHANNELS,
    REQUIRED,
    TraceError,
    Where,
    _csv_cells,
    _csv_rows,
    sidecar_path,
    stated_dialect,
)

__all__ = [
    "FORMATS",
    "read_columns",
]

#: suffix -> format (the reader)
FORMATS = {
    ".tdms": "TDMS",
    ".mf4": "MDF",
    ".mdf": "MDF",
    ".dat": "MDF",
    ".mat": "MATLAB",
    ".h5": "HDF5",
    ".hdf5": "HDF5",
    ".hdf": "HDF5",
    ".csv": "CSV",
    ".tsv": "TSV",
}
#: names a message lists of what a file has, at most
_LIST = 40


@dataclass
class _Column:
    """One channel as read, in the file's units."""

    values: np.ndarray
    label: str  # how messages name it: 'Rig/Crank angle'
    unit: str | None = None  # the file's own unit
    time: np.ndarray | None = None  # the channel's own time axis (s), if the file gives one
    timing: str | None = None  # where that time axis comes from, in words


def _missing(path, src: Source, names) -> TraceError:
    """A channel the file lacks: the error lists what it has."""
    names = list(names)
    more = f", ... ({len(names)} in all)" if len(names) > _LIST else ""
    has = ", ".join(repr(n) for n in names[:_LIST]) + more if names else "nothing"
    where = f" in group {src.group!r}" if src.group is not None else ""
    return TraceError(f"{path}: no channel {src.name!r}{where} ({src.observable}); the file has: {has}")


def _vector(path, label, values) -> np.ndarray:
    """A channel's values as a float vector ((1, N) and (N, 1) squeezed)."""
    try:
        x = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise TraceError(f"{path}: channel {label}: not numbers") from None
    x = x.squeeze()
    if x.ndim != 1:
        raise TraceError(f"{path}: channel {label}: has shape {np.shape(values)}, not one channel (a vector)")
    return x


def _tdms(path, sources, fmt):
    """TDMS: channels by group and name; a waveform channel's time from its properties."""
    nptdms = need("nptdms", path, "reading TDMS files")
    try:
        f = nptdms.TdmsFile.read(str(path))
    except Exception as exc:  # npTDMS raises several types for a file it cannot parse
        raise TraceError(f"{path}: not a readable TDMS file ({str(exc).splitlines()[0]})") from None
    groups = {g.name: g for g in f.groups()}
    every = [f"{g.name}/{c.name}" for g in groups.values() for c in g.channels()]
    out = {}
    for obs, src in sources.items():
        if src.group is not None and src.group not in groups:
            raise TraceError(
                f"{path}: no group {src.group!r} ({obs}); the file has: {', '.join(map(repr, groups))}"
            )
        look = [groups[src.group]] if src.group is not None else list(groups.values())
        hits = [g for g in look if src.name in {c.name for c in g.channels()}]
        if not hits:
            if src.required:
                raise _missing(path, src, every)
            continue
        if len(hits) > 1:
            raise TraceError(
                f"{path}: channel {src.name!r} ({obs}) is in groups "
                f"{', '.join(repr(g.name) for g in hits)}: give its 'group'"
            )
        ch = hits[0][src.name]
        label = repr(f"{hits[0].name}/{ch.name}")
        x = _vector(path, label, ch[:])
        props = ch.properties
        time = timing = None
        if "wf_increment" in props:
            dt, t0 = float(props["wf_increment"]), float(props.get("wf_start_offset", 0.0))
            time = t0 + dt * np.arange(len(x))
            timing = f"waveform wf_start_offset {t0:.9g} s + k·wf_increment {dt:.6g} s"
        unit = props.get("unit_string") or None
        out[obs] = _Column(x, label, unit, time, timing)
    return out, "TDMS"


def _mdf(path, sources, fmt):
    """MDF (3 and 4): channels by name (and channel-group index); time from the master."""
    asammdf = need("asammdf", path, "reading MDF files")
    try:
        mdf = asammdf.MDF(str(path))
    except Exception as exc:  # asammdf raises several types for a file it cannot parse
        raise TraceError(f"{path}: not a readable MDF file ({str(exc).splitlines()[0]})") from None
    out = {}
    with mdf:
        db = mdf.channels_db
        for obs, src in sources.items():
            occ = list(db.get(src.name, ()))
            if src.group is not None:
                try:
                    occ = [o for o in occ if o[0] == int(src.group)]
                except ValueError:
                    raise TraceError(
                        f"{path}: 'group' {src.group!r} ({obs}): an MDF channel group is its index (0, 1, ...)"
                    ) from None
            if not occ:
                if src.required:
                    raise _missing(path, src, db)
                continue
            if len(occ) > 1:
                raise TraceError(
                    f"{path}: channel {src.name!r} ({obs}) is in channel groups "
                    f"{', '.join(str(g) for g, _ in occ)}: give its 'group' (the index)"
                )
            gp, ix = occ[0]
            sig = mdf.get(src.name, group=gp, index=ix)
            label = repr(src.name)
            x = _vector(path, label, sig.samples).copy()
            if sig.invalidation_bits is not None:  # MDF4's invalid samples: masked
                x[np.asarray(sig.invalidation_bits, bool)] = np.nan
            time = np.asarray(sig.timestamps, float)
            out[obs] = _Column(x, label, sig.unit or None, time, f"master channel of channel group {gp}")
        version = str(mdf.version)
    return out, f"MDF {version}"


def _paths(tree, prefix=""):
    """Every leaf path of nested dicts (a MATLAB v5 file's variables and struct fields)."""
    for k, v in tree.items():
        if isinstance(v, dict):
            yield from _paths(v, f"{prefix}{k}/")
        else:
            yield f"{prefix}{k}"


def _mat(path, sources, fmt):
    """MATLAB: v7.3 is HDF5 (h5py); v4/v5 through scipy.io (structs as groups)."""
    with open(path, "rb") as fh:
        head = fh.read(128)
    if head.startswith(b"MATLAB 7.3"):
        return _hdf5(path, sources, "MATLAB v7.3")
    sio = need("scipy.io", path, "reading MATLAB v5 files")
    try:
        data = sio.loadmat(str(path), simplify_cells=True)
    except Exception as exc:  # scipy raises several types for a file it cannot parse
        raise TraceError(f"{path}: not a readable MATLAB file ({str(exc).splitlines()[0]})") from None
    tree = {k: v for k, v in data.items() if not k.startswith("__")}
    out = {}
    for obs, src in sources.items():
        parts = [p for p in f"{src.group or ''}/{src.name}".replace(".", "/").split("/") if p]
        node = tree
        for p in parts:
            node = node.get(p) if isinstance(node, dict) else None
        if node is None or isinstance(node, dict):
            if src.required:
                raise _missing(path, src, _paths(tree))
            continue
        label = repr("/".join(parts))
        out[obs] = _Column(_vector(path, label, node), label)
    return out, "MATLAB v5"


def _hdf5(path, sources, fmt):
    """HDF5 (and MATLAB v7.3): datasets by path, under the group if one is given."""
    h5py = need("h5py", path, f"reading {fmt} files")
    try:
        f = h5py.File(str(path), "r")
    except OSError as exc:
        raise TraceError(f"{path}: not a readable HDF5 file ({str(exc).splitlines()[0]})") from None
    out = {}
    with f:
        for obs, src in sources.items():
            name = src.name.replace(".", "/") if fmt.startswith("MATLAB") else src.name
            key = "/".join(p.strip("/") for p in (src.group, name) if p)
            obj = f.get(key)
            if not isinstance(obj, h5py.Dataset):
                if src.required:
                    found: list[str] = []
                    f.visititems(lambda n, o: found.append(n) if isinstance(o, h5py.Dataset) else None)
                    raise _missing(path, src, found)
                continue
            unit = obj.attrs.get("unit", obj.attrs.get("units"))
            if isinstance(unit, bytes):
                unit = unit.decode("utf-8", "replace")
            out[obs] = _Column(
                _vector(path, repr(key), obj[()]), repr(key), None if unit is None else str(unit)
            )
    return out, fmt


def _table(path, sources, fmt, side):
    """A CSV or TSV with any headers, in its own dialect (our CSV reader's parser).

    A header's ``[ms]`` or ``(ms)`` is its unit, else the units line's cell under it.
    The samples keep their file rows for messages. Returns (columns, file rows, Dialect).
    """
    names = [src.name for src in sources.values()]
    stated = stated_dialect(sidecar_path(path), side)
    header, body, dialect, units = _csv_rows(path, names, "\t" if fmt == "TSV" else ",", stated)
    cols, out = {}, {}
    for obs, src in sources.items():
        if src.name in header:
            cols[obs] = header.index(src.name)
        elif src.required:
            raise _missing(path, src, header)
    masked = {sources[o].name for o in cols if o in CHANNELS}
    data = _csv_cells(path, header, body, list(cols.values()), masked, dialect)
    for i, (obs, j) in enumerate(cols.items()):
        name = header[j]
        unit = None
        for a, b in ("[]", "()"):
            if name.endswith(b) and a in name:
                unit = name[name.rindex(a) + 1 : -1].strip() or None
                break
        if unit is None and units is not None and j < len(units):
            unit = units[j] or None
        out[obs] = _Column(data[:, i], repr(name), unit)
    return out, [r for r, _ in body], dialect


_READERS = {"TDMS": _tdms, "MDF": _mdf, "MATLAB": _mat, "HDF5": _hdf5}


def read_columns(path, side: dict):
    """A rig file's channels, in SI under our CSV headers, for the shared checks.

    Args:
        path: the record (its suffix chooses the reader: FORMATS).
        side: its sidecar (the ``channels`` block, ``group``).

    Returns:
        ({header: (N,) SI array}, Where (how messages name its samples and channels),
        source: {"format", "time", "channels": {observable: {"name", "unit",
        "file_unit", "si_unit", "factor"}}, and a text table's "dialect"}).

    Raises:
        TraceError: a malformed channels block, a missing library (naming the extra), a
            file the library cannot read, a channel or group the file lacks (listing
            what it has), a channel that is not a numeric vector, channels of different
            lengths or clocks, no time (neither ``t`` nor the file's own timing), a
            unit that is missing, unknown or of the wrong dimension, a value that is
            not finite (NaN only in a measured channel: a masked sample).
    """
    path = Path(path)
    jpath = sidecar_path(path)
    fmt = FORMATS[path.suffix.lower()]
    if not path.is_file():
        raise TraceError(f"{path}: file not found" if not path.exists() else f"{path}: not a file")
    sources = channel_map(jpath, side)
    dialect = None
    if fmt in ("CSV", "TSV"):
        cols, rows, dialect = _table(path, sources, fmt, side)
    else:
        (cols, fmt), rows = _READERS[fmt](path, sources, fmt), None
    if "theta1" not in cols or not any(c in cols for c in CHANNELS):
        raise TraceError(
            f"{path}: no measured channel under our names ({', '.join(REQUIRED[c] for c in CHANNELS)}) "
            f"and no 'channels' block in {jpath.name} to say which of its channels are which"
        )
    lengths = {o: len(c.values) for o, c in cols.items()}
    if len(set(lengths.values())) > 1:
        raise TraceError(
            f"{path}: channels of different lengths: "
            + ", ".join(f"{cols[o].label} ({o}) {n} samples" for o, n in lengths.items())
            + " (one record needs one clock)"
        )
    clocks = [(o, c) for o, c in cols.items() if c.time is not None and o != "t"]
    for o, c in clocks[1:]:
        ref_o, ref = clocks[0]
        if not np.array_equal(c.time, ref.time):
            raise TraceError(
                f"{path}: channels on different clocks: {ref.label} ({ref_o}) "
                f"{_clock(ref.time)}, {c.label} ({o}) {_clock(c.time)} (one record needs one clock)"
            )
    if "t" in cols:
        t_raw, timing = cols["t"].values, f"channel {cols['t'].label}"
    elif clocks:
        t_raw, timing = clocks[0][1].time, clocks[0][1].timing
    else:
        raise TraceError(
            f"{path}: no time: map 't' in the channels block of {jpath.name} ({fmt} channels "
            f"carry no timing of their own)"
        )
    out, described, names = {}, {}, {}
    for obs, c in cols.items():
        src = sources[obs]
        unit = src.unit or c.unit
        if unit is None:
            raise TraceError(
                f"{jpath}: key '{src.key}': no 'unit', and the file states none for {c.label}; give its unit"
            )
        stated = (
            f"{jpath}: key '{src.key}.unit'"
            if src.unit
            else f"{path}: channel {c.label} (its unit in the file)"
        )
        factor = si_factor(stated, src, unit, path)
        out[REQUIRED[obs]] = c.values * factor
        names[REQUIRED[obs]] = f"channel {c.label} ({obs})"
        described[obs] = {
            "name": src.name,
            "group": src.group,
            "unit": unit,
            "file_unit": c.unit,
            "si_unit": SI_UNITS[obs],
            "factor": factor,
        }
    if "t" not in cols:
        out["t_s"] = np.asarray(t_raw, float)
        names["t_s"] = f"the time of {clocks[0][1].label} ({timing})"
        described = {
            "t": {"name": None, "unit": "s", "si_unit": "s", "factor": 1.0, "timing": timing},
            **described,
        }
    where = Where(rows, names, "data rows" if rows is not None else "samples")
    for h in ("t_s", "theta1_rad") + tuple(REQUIRED[c] for c in CHANNELS):
        x = out.get(h)
        if x is None:
            continue
        bad = np.flatnonzero(~np.isfinite(x) if h in ("t_s", "theta1_rad") else np.isinf(x))
        if bad.size:
            raise TraceError(
                f"{path}: {where.row(int(bad[0]))}, {where.col(h)}: must be finite, got {x[bad[0]]}"
            )
    source = {"format": fmt, "time": timing, "channels": described}
    if dialect is not None:
        source["dialect"] = dialect.to_dict()
    return out, where, source


def _clock(t) -> str:
    """A clock in words: its samples, first time and step."""
    step = f" every {t[1] - t[0]:.6g} s" if len(t) > 1 else ""
    return f"{len(t)} samples from {t[0]:.9g} s{step}" if len(t) else "no samples"
