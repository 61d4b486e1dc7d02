"""Trace files (docs/conventions.md): CSV with unit-suffixed headers plus a JSON sidecar.

Every writer is atomic: files are written under temporary names in the target
directory and renamed only when all of them are complete, so a failed command never
leaves a partial output behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .._errors import InputError
from ..model._scene import UNITS


def column_name(observable: str) -> str:
    """The trace-file column of an observable (docs/conventions.md's ``name_unit`` headers).

    Args:
        observable: a name of [`tbsjax.OBSERVABLES`][tbsjax.OBSERVABLES].

    Returns:
        str: e.g. ``'y3_ddot' -> 'y3_ddot_m_s2'``.
    """
    return f"{observable}_{UNITS[observable]}"


def check_writable(path, field: str) -> None:
    """Refuse, before any work, an output file that cannot be written.

    Missing folders below an existing writable one are fine:
    [`atomic_outputs`][tbsjax.io.atomic_outputs] creates them.

    Args:
        path: the output file.
        field: the option or argument that named it, for the message (``"--out"``).

    Raises:
        InputError: the path is a directory, or its nearest existing parent is not a
            directory (``notadir.csv/r.json``) or is not writable.
    """
    target = Path(path)
    if target.is_dir():
        raise InputError(f"{field}: {str(target)!r} is a directory; give a file path")
    parent = target.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{field}: cannot write {str(target)!r}: {str(parent)!r} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{field}: cannot write {str(target)!r}: {str(parent)!r} is not writable")


@contextlib.contextmanager
def atomic_outputs(*paths):
    """Write several files all or nothing (a context manager).

    Yields temporary paths in the targets' folders (missing folders are created); when
    the block ends without an error they are given the usual file mode and renamed onto
    the targets, else removed, so a failed command never leaves a partial output.

    Args:
        *paths: the target files.

    Yields:
        list[Path]: one temporary path per target, in order.
    """
    targets = [Path(p) for p in paths]
    temps = []
    try:
        for t in targets:
            if t.parent and not t.parent.exists():
                t.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp_name = tempfile.mkstemp(
                prefix=f".{t.name}.", suffix=".tmp" + t.suffix, dir=t.parent if str(t.parent) else "."
            )
            os.close(fd)
            temps.append(Path(tmp_name))
        yield temps
        # mkstemp creates files readable by the owner only; give outputs the usual mode
        umask = os.umask(0)
        os.umask(umask)
        for tmp in temps:
            os.chmod(tmp, 0o666 & ~umask)
        placed = []
        try:
            for tmp, t in zip(temps, targets):
                os.replace(tmp, t)
                placed.append(t)
        except OSError:
            # all or nothing: a set of outputs with one missing is a partial output
            for t in placed:
                with contextlib.suppress(OSError):
                    t.unlink()
            raise
        temps = []
    finally:
        for tmp in temps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


def write_csv(path, columns: dict[str, np.ndarray], *, digits: int = 17, time_digits: int | None = None):
    """Write named columns as CSV (header = the keys).

    Args:
        path: the file to write (not atomically: wrap in [`atomic_outputs`][tbsjax.io.atomic_outputs]).
        columns: header name -> (N,) numbers, all of one length.
        digits: significant digits (17: float64 exactly).
        time_digits: significant digits of the first two columns (time and crank
            angle: a rig clock and an unwrapped encoder angle need more than their
            channels), default `digits`.
    """
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    td = digits if time_digits is None else time_digits
    fmt = [f"%.{td}g"] * min(2, len(names)) + [f"%.{digits}g"] * max(0, len(names) - 2)
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt=fmt)


def write_record(csv_path, columns: dict[str, np.ndarray], sidecar: dict, *, extras=(), **csv_options):
    """Write a record: its CSV and its same-stem JSON sidecar, all or nothing.

    The one writer of the trace format (docs/conventions.md#records-csv-and-sidecar):
    simulated traces and identify's records both go through it.

    Args:
        csv_path: the CSV; the sidecar gets its stem with ``.json``.
        columns: header name -> (N,) numbers (``t_s`` first).
        sidecar: the JSON sidecar (JSON-serialisable).
        extras: (path, write(tmp_path)) pairs written in the same all-or-nothing step
            (a figure beside the record).
        **csv_options: ``digits`` and ``time_digits`` of [`write_csv`][tbsjax.io.write_csv].

    Returns:
        list[Path]: the CSV, the sidecar, then the extras' paths.
    """
    csv_path = Path(csv_path)
    paths = [csv_path, csv_path.with_suffix(".json"), *(Path(e[0]) for e in extras)]
    with atomic_outputs(*paths) as tmp:
        write_csv(tmp[0], columns, **csv_options)
        tmp[1].write_text(json.dumps(sidecar, indent=2) + "\n")
        for (_, write), t in zip(extras, tmp[2:]):
            write(t)
    return paths


def trace_columns(trace) -> dict[str, np.ndarray]:
    """The trace file's columns of a simulated trace (docs/conventions.md's trace format).

    Args:
        trace: a [`Trace`][tbsjax.Trace].

    Returns:
        dict[str, numpy.ndarray]: ``t_s``, then each observable the trace has as
        ``name_unit``, in [`tbsjax.OBSERVABLES`][tbsjax.OBSERVABLES] order; (N,) each.
    """
    cols = {"t_s": trace.t}
    for name in UNITS:
        if name in trace.observables:
            cols[column_name(name)] = trace.observables[name]
    return cols


def trace_sidecar(trace) -> dict:
    """The JSON sidecar of a simulated trace: conditions, scene, parameters, figures, solver.

    Args:
        trace: a [`Trace`][tbsjax.Trace].

    Returns:
        dict: JSON-serialisable, with docs/conventions.md's ``clearance_mm`` and ``rpm`` at the top.
    """
    from dataclasses import asdict

    p = trace.params
    return {
        "clearance_mm": float(p.clearance_mm),
        "rpm": float(p.rpm),
        "cycles": trace.cycles,
        "samples": int(len(trace.t)),
        "scene": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(trace.scene).items()},
        "params": p.to_dict(),
        "figures_of_merit": {"delta_alpha_rad": trace.delta_alpha, "eta_Md_Nm": trace.eta_Md},
        "solver": trace.solver.to_dict(),
    }


def write_trace(trace, csv_path, *, plot: bool = True, extra_sidecar: dict | None = None):
    """Write a trace's CSV, its JSON sidecar and optionally a PNG, all or nothing.

    Args:
        trace: a [`Trace`][tbsjax.Trace].
        csv_path: the CSV; the sidecar and the PNG get its stem with ``.json`` and ``.png``.
        plot: also draw the PNG ([`plot_trace`][tbsjax.io.plot_trace]).
        extra_sidecar: keys added to (or replacing) the sidecar's.

    Returns:
        list[Path]: the paths written.
    """
    csv_path = Path(csv_path)
    side = trace_sidecar(trace)
    if extra_sidecar:
        side.update(extra_sidecar)
    extras = []
    if plot:
        from ._plots import plot_trace

        extras.append((csv_path.with_suffix(".png"), lambda tmp: plot_trace(trace, tmp)))
    return write_record(csv_path, trace_columns(trace), side, extras=extras)
