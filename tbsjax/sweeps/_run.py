"""The *run* and *assemble* phases of [`tbsjax.sweep`][tbsjax.sweep].

An engine solves the chunks the store lacks (in this process, or as tasks on a Dask
cluster), every result goes to
the store as it lands, and the chunks' results are put back in grid order as a
[`SweepResult`][tbsjax.SweepResult].
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict
from typing import Protocol

import numpy as np

from ._chunk import make_mesh, run_chunk
from ._grid import RIG_UNITS
from ._plan import SweepPlan
from ._progress import Progress
from ._result import SweepResult
from ._steady import PATHS, orbit_status_names, period_label
from ._store import ChunkStore


class Engine(Protocol):
    """Where chunks run: in this process (``LocalEngine``) or on a Dask cluster (``DaskEngine``).

    ``devices_per_worker`` is how many devices each chunk is sharded over.
    """

    devices_per_worker: int
    n_workers: int

    def run(self, plan: SweepPlan, todo: list[int], on_result: Callable[[int, dict], None]) -> None: ...

    def close(self) -> None: ...


class LocalEngine:
    """Every chunk in this process, one after another, on a mesh over `devices`."""

    def __init__(self, devices=None):
        self.mesh = make_mesh(devices)
        self.devices_per_worker = self.mesh.devices.size
        self.n_workers = 1

    def run(self, plan: SweepPlan, todo: list[int], on_result: Callable[[int, dict], None]) -> None:
        for c in todo:
            on_result(c, run_chunk(plan.spec, self.mesh, plan.chunk_fields(c), plan.valid[c]))

    def close(self) -> None:
        pass


@contextlib.contextmanager
def engine(workers, scheduler, devices) -> Iterator[Engine]:
    """LocalEngine, or with workers/scheduler a DaskEngine (closed after)."""
    eng: Engine
    if workers is None and scheduler is None:
        eng = LocalEngine(devices)
    else:
        from ._cluster import DaskEngine

        eng = DaskEngine(workers=workers, scheduler=scheduler)
    try:
        yield eng
    finally:
        eng.close()


def run_sweep(plan: SweepPlan, engine: Engine, *, store=None, resume=False, progress=False):
    """Solve every chunk the store lacks on `engine`: ({chunk: result}, timing).

    Each result goes into the store as it lands.
    """
    n_chunks = len(plan.plan)
    box = ChunkStore(store, plan.store_parts(), n_chunks, resume=resume) if store else None
    results = box.load() if (box is not None and resume) else {}
    todo = [c for c in range(n_chunks) if c not in results]
    bar = Progress(
        progress,
        total=plan.members,
        chunks=n_chunks,
        initial=sum(plan.chunk_members(c) for c in results),
        initial_chunks=len(results),
    )
    compile_s = []

    def on_result(c, res):
        if box is not None:
            box.put(c, res)
        results[c] = res
        compile_s.append(float(res["_compile_s"]))
        bar.update(plan.chunk_members(c))

    t_run = time.perf_counter()
    try:
        engine.run(plan, todo, on_result)
    finally:
        bar.close()
    elapsed = time.perf_counter() - t_run
    local = isinstance(engine, LocalEngine)
    timing = {
        "compile_s": round(sum(compile_s), 3),  # summed over workers with Dask
        "run_s": round(max(0.0, elapsed - (sum(compile_s) if local else 0.0)), 3),
        "chunks_run": len(todo),
        "chunks_resumed": n_chunks - len(todo),
        "corrupt_chunks": list(box.corrupt) if box is not None else [],
        "engine": "local" if local else "dask",
    }
    if not local:
        timing["workers"] = engine.n_workers
    return results, timing


def assemble(plan: SweepPlan, results: dict[int, dict], timing: dict) -> SweepResult:
    """Grid-ordered SweepResult from every chunk's result (slot order)."""
    m, spec = plan.members, plan.spec
    figures = [{k: v for k, v in results[c].items() if not k.startswith("_")} for c in range(len(plan.plan))]
    out = _empty_like(figures[0], m)  # every chunk's result has the same layout
    for c, res in enumerate(figures):
        # padding: the lockstep repeats a real member (writing it twice stores the same
        # value); the pool's padding rows are not solved and are dropped here
        rows = plan.valid[c]
        _scatter(out, res, plan.plan[c][rows], rows)
    steps = out["steps"].astype(np.int64)
    if spec.pool:  # the members' steps over the slots' capacity
        capacity = sum(int(r["_capacity"]) for r in results.values())
        efficiency = float(steps.sum() / capacity) if capacity else 1.0
    else:  # each device block runs until its slowest member is done
        per_dev = spec.chunk // plan.n_dev
        block_max = steps[plan.plan].reshape(len(plan.plan), plan.n_dev, per_dev).max(axis=-1)
        efficiency = float(steps.sum() / (block_max.sum() * per_dev))
    timing = dict(
        timing,
        members=m,
        chunks=len(plan.plan),
        chunk_size=spec.chunk,
        devices=plan.n_dev,
        order=plan.order,
        solver=spec.solver.name,
        schedule=spec.schedule,
        slots=spec.slots,
        lockstep_efficiency=efficiency,
    )
    gradients = {}
    if spec.wrt:
        jac = out["jacobian"]  # (M, len(of), len(wrt))
        for i, fig in enumerate(spec.of):
            for w, fld in zip(plan.wrt, plan.wrt_field):
                scale = RIG_UNITS[w][1] if w in RIG_UNITS else 1.0  # chain rule to rig units
                gradients[(fig, w)] = jac[:, i, spec.wrt.index(fld)] * scale
    steady: dict = {}
    if spec.steady is not None:
        steady, extra = _steady_columns(spec.steady, out["steady"])
        timing.update(extra)
    swept = {n: plan.values[:, j].copy() for j, n in enumerate(plan.names)}
    return SweepResult(
        swept=swept,
        grid_shape=plan.shape,
        delta_alpha=out["delta_alpha"],
        eta_Md=out["eta_Md"],
        max_abs_y3_ddot=out["max_abs_y3_ddot"],
        max_contact_force=out["max_contact_force"],
        contact_fraction=out["contact_fraction"],
        steps=steps,
        rejected_steps=out["rejected_steps"].astype(np.int64),
        status=out["status"].astype(np.int64),
        ok=out["ok"].astype(bool),
        base=plan.base,
        scene=spec.scene,
        solver=spec.solver,
        cycles=spec.cycles,
        samples=spec.samples,
        gradients=gradients,
        traces=out["traces"],
        t=out.get("t"),
        timing=timing,
        steady=steady,
    )


def _steady_columns(settings, st: dict) -> tuple[dict, dict]:
    """SweepResult.steady and the timing entries of a steady sweep.

    From its chunks' "steady" outputs (grid order).
    """
    path = np.array([PATHS[i] for i in st["path"]], dtype=object)
    source = np.where(path == "newton", "shooting", np.where(path == "failed", "", "settling")).astype(object)
    steady = {
        "label": np.array([period_label(int(n)) for n in st["period"]], dtype=object),
        "period": st["period"].astype(np.int64),
        "source": source,
        "path": path,
        "max_multiplier": st["max_multiplier"],
        "contraction": st["contraction"],
        "orbit_status": orbit_status_names(st["orbit_status"]),
        "newton_iterations": st["newton_iterations"].astype(np.int64),
        "revolutions": st["revolutions"].astype(np.int64),
        "delta_alpha_spread": st["delta_alpha_spread"],
        "eta_Md_spread": st["eta_Md_spread"],
        "strobe_alpha": st["strobe_alpha"],
        "strobe_Md_dev": st["strobe_Md_dev"],
    }
    timing = {
        "steady": "periodic",
        **asdict(settings),
        "paths": {name: int(np.sum(path == name)) for name in PATHS},
        "newton_tried": int(np.sum(st["orbit_status"] >= 0)),
        "settling_revolutions": int(st["revolutions"].sum()),
    }
    return steady, timing


def _empty_like(res, m):
    if isinstance(res, dict):
        return {k: _empty_like(v, m) for k, v in res.items()}
    a = np.asarray(res)
    return np.empty((m,) + a.shape[1:], a.dtype)


def _scatter(dst, src, idx, rows):
    for k, v in src.items():
        if isinstance(v, dict):
            _scatter(dst[k], v, idx, rows)
        else:
            dst[k][idx] = np.asarray(v)[rows]
