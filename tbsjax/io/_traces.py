"""Trace files (MODEL.md): CSV with unit-suffixed headers plus a JSON sidecar.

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

from ..model._scene import UNITS


def column_name(observable: str) -> str:
    """'y3_ddot' -> 'y3_ddot_m_s2' (MODEL.md's name_unit headers)."""
    return f"{observable}_{UNITS[observable]}"


@contextlib.contextmanager
def atomic_outputs(*paths):
    """Yield temporary paths for `paths`; rename them all on success, remove on error."""
    targets = [Path(p) for p in paths]
    temps = []
    try:
        for t in targets:
            if t.parent and not t.parent.exists():
                t.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(
                prefix=f".{t.name}.", suffix=".tmp" + t.suffix, dir=t.parent if str(t.parent) else "."
            )
            os.close(fd)
            temps.append(Path(tmp))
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


def write_csv(path, columns: dict[str, np.ndarray]):
    """Write named columns (header = keys) as CSV with full float64 precision."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")


def trace_columns(trace) -> dict[str, np.ndarray]:
    cols = {"t_s": trace.t}
    for name in UNITS:
        if name in trace.observables:
            cols[column_name(name)] = trace.observables[name]
    return cols


def trace_sidecar(trace) -> dict:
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
    """Write trace CSV, its JSON sidecar (same stem) and optionally a PNG (same stem)."""
    csv_path = Path(csv_path)
    json_path = csv_path.with_suffix(".json")
    png_path = csv_path.with_suffix(".png")
    paths = [csv_path, json_path] + ([png_path] if plot else [])
    side = trace_sidecar(trace)
    if extra_sidecar:
        side.update(extra_sidecar)
    with atomic_outputs(*paths) as tmp:
        write_csv(tmp[0], trace_columns(trace))
        tmp[1].write_text(json.dumps(side, indent=2) + "\n")
        if plot:
            from ._plots import plot_trace

            plot_trace(trace, tmp[2])
    return paths
