"""Parameter sweeps: one vmapped, jit-compiled solve per chunk, sharded over devices.

Contract
--------
``sweep(base, grid={"clearance_mm": "0.06:1.5:16", "rpm": [60, 75, 183]}, ...)`` runs
the Cartesian product of the grid (M members, the first key varying slowest) with
:func:`tbsjax.solve_cycles` under ``jax.vmap`` and returns a :class:`SweepResult` of
numpy arrays of shape (M,) (contact fractions (M, 3)) in the grid's order:

* ``delta_alpha`` (rad) and ``eta_Md`` (N·m): the paper's figures of merit (eq. 20–21);
* ``max_abs_y3_ddot`` (m/s²): max |ÿ3| over the saved samples of the last cycle;
* ``max_contact_force`` (N): max over roller groups and samples of Fa_i;
* ``contact_fraction`` (M, 3): mean of λ_i over the saved samples (fraction of the
  cycle with roller group i in contact);
* ``steps``, ``rejected_steps``, ``status`` (diffrax RESULTS codes), ``ok``.

A member that fails (step budget, Newton divergence…) keeps its status and NaN
observables; the other members are unaffected (solve_cycles never raises).

Grid keys are any :class:`tbsjax.Params` field in SI units (``K``, ``mu``, ``r0``…)
or the rig units ``clearance_mm`` (→ r0) and ``rpm`` (→ ω).

Scheduling
----------
By default (``schedule="pool"``, :mod:`tbsjax.solve` (the pool)) each device steps ``slots``
members together and hands a finished member's slot to the next member of its share
of the chunk at once, so the batch stays full until the chunk runs dry: members whose
step counts differ 20× (60 against 1500 rpm) no longer wait for each other. Its
members take exactly the steps of single solves (the same diffrax solver and
controller calls, in the same order).

``schedule="lockstep"`` (needed for gradients, ``wrt``) is one vmapped diffrax solve
per chunk: one ``while_loop`` for the whole batch that iterates until the slowest
member has finished, every iteration evaluating the vector field of every member
(finished ones are masked, not skipped). A chunk therefore costs about
``chunk_size × max(steps in chunk)`` member-steps.

Either way, by default (``order="cost"``) members are sorted by expected cost (steps
per cycle grow with the period — 60 rpm needs ~8× the steps of 1500 rpm — and with
contact stiffness, and fall with the clearance) before they are cut into chunks, and
within a chunk they are dealt to the devices round-robin so every device gets the same
mix; the pool then starts the costliest first and ends on the cheapest. Results are
returned in grid order whatever the execution order. ``SweepResult.lockstep_efficiency``
is Σ steps / Σ (slot capacity used): for the lockstep, capacity is members × the
slowest member of their device block; for the pool, slots × the batch's steps.

Devices
-------
Each chunk is laid out along a 1-D ``jax.sharding.Mesh`` over ``devices`` (default:
all of ``jax.devices()``, every host's after ``jax.distributed.initialize()``) with a
``NamedSharding`` of the member axis; the chunk is padded to a multiple of the device
count with copies of its last member. The solve runs under ``jax.shard_map`` so each
device runs its own while-loop over its own members: no cross-device reduction per
step, and a device whose members finish early stops early.

Nothing lost, many machines
---------------------------
With ``store=PATH`` every finished chunk is written to an append-only store
(:mod:`tbsjax.sweeps` (the store)) as it lands; ``resume=True`` computes only the chunks the
store lacks, and the result equals an uninterrupted run's bit for bit. ``workers=N``
runs the chunks as tasks on a Dask ``LocalCluster`` of N worker processes,
``scheduler=ADDRESS`` on an existing Dask cluster (:mod:`tbsjax.sweeps` (Dask)); each worker
compiles once and shards its chunks over its own devices as above.

Layout
------
``sweep()`` reads validate → plan → run → assemble: :mod:`tbsjax.sweeps (grid)` (grid
specs, members, cost order, the chunk plan), :mod:`tbsjax.sweeps (chunk)` (the compiled
chunk), :mod:`tbsjax.sweeps` (Dask) (Dask), :mod:`tbsjax.sweeps` (the store) (the store),
:mod:`tbsjax.sweeps (result)` (SweepResult, CSV).
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from .._errors import InputError
from ..model._params import Params
from ..model._scene import OBSERVABLES, Scene
from ..solve._config import SolverConfig
from ..solve._simulate import check_run_args
from ._chunk import (
    DIFFERENTIABLE,
    SCHEDULES,
    SWEEP_OUTPUTS,
    ChunkSpec,
    make_mesh,
    run_chunk,
)
from ._grid import (
    ORDERS,
    RIG_UNITS,
    check_members,
    check_name,
    execution_plan,
    expand_grid,
    expected_cost,
    member_fields,
)
from ._progress import Progress
from ._result import SweepResult
from ._steady import PATHS, STEADY, SteadySettings, orbit_status_names, period_label
from ._store import ChunkStore, digest, refuse_unfinished

DEFAULT_SLOTS = 32


@dataclass
class SweepPlan:
    """What the run phase needs: the members, their chunks and the static set-up."""

    base: Params
    names: list
    values: np.ndarray  # (M, len(names)) in the grid's units
    shape: tuple
    fields_si: dict  # SI field -> (M,)
    plan: np.ndarray  # (chunks, chunk) member index of every slot
    valid: np.ndarray  # (chunks, chunk) False on padding
    n_dev: int
    order: str
    spec: ChunkSpec
    wrt: tuple  # as the user named them
    wrt_field: list  # their SI fields

    @property
    def members(self) -> int:
        return self.values.shape[0]

    def chunk_fields(self, c: int) -> dict:
        return {k: v[self.plan[c]] for k, v in self.fields_si.items()}

    def chunk_members(self, c: int) -> int:
        return int(self.valid[c].sum())

    def store_parts(self) -> dict:
        """Hashes of what a chunk's results depend on (tbsjax.sweeps._store.PARTS)."""
        import diffrax
        import equinox
        import jax
        import jaxlib

        from .. import __version__

        s = self.spec
        return {
            "grid": digest(
                list(self.names), self.values, *(self.fields_si[k] for k in sorted(self.fields_si))
            ),
            "chunking": digest(self.order, s.chunk, self.n_dev, self.plan, self.valid),
            "scene": digest(asdict(s.scene)),
            "solver": digest(
                asdict(s.solver),
                s.samples,
                s.cycles,
                s.schedule,
                s.slots,
                list(s.keep),
                list(s.wrt),
                list(s.of),
                s.budget,
                None if s.steady is None else asdict(s.steady),
            ),
            "code": digest(
                __version__,
                jax.__version__,
                jaxlib.__version__,
                diffrax.__version__,
                equinox.__version__,
                np.__version__,
            ),
        }


# --- 1. validate ---------------------------------------------------------------------------


def _validate(
    base,
    scene,
    solver,
    cycles,
    samples,
    chunk_size,
    order,
    schedule,
    slots,
    keep_traces,
    wrt,
    of,
    workers,
    scheduler,
    devices,
    steady,
    chunk_steps,
):
    """Check every argument; return the normalised ones (InputError names the field)."""
    base = Params.paper() if base is None else base
    if not isinstance(base, Params):
        raise InputError(f"base: must be a tbsjax.Params, got {type(base).__name__}")
    scene = Scene() if scene is None else scene
    solver = SolverConfig() if solver is None else solver
    if scene.joint != "clearance":
        raise InputError("scene.joint: a sweep needs joint = 'clearance' (contact figures)")
    check_run_args(cycles, samples)
    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1
    ):
        raise InputError(f"chunk_size: must be an integer >= 1, got {chunk_size!r}")
    if order not in ORDERS:
        raise InputError(f"order: must be one of {', '.join(map(repr, ORDERS))}, got {order!r}")
    if schedule is not None and schedule not in SCHEDULES:
        raise InputError(f"schedule: must be one of {', '.join(map(repr, SCHEDULES))}, got {schedule!r}")
    if slots is not None and (
        isinstance(slots, bool) or not isinstance(slots, (int, np.integer)) or not 1 <= slots <= 4096
    ):
        raise InputError(f"slots: must be an integer in [1, 4096], got {slots!r}")
    keep = tuple(keep_traces)
    for k in keep:
        if k not in OBSERVABLES:
            raise InputError(f"keep_traces: unknown observable {k!r}")
    wrt = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    of = (of,) if isinstance(of, str) else tuple(of)
    for k in of:
        if k not in DIFFERENTIABLE:
            raise InputError(f"of: must be among {', '.join(DIFFERENTIABLE)}, got {k!r}")
    # SI fields to differentiate by, each once (r0 and clearance_mm share one JVP)
    wrt_field = [RIG_UNITS[w][0] if w in RIG_UNITS else check_name(w) for w in wrt]
    wrt_si = tuple(dict.fromkeys(wrt_field))
    if steady is not None:
        for name, v in (("wrt", wrt_si), ("keep_traces", keep)):
            if v:
                raise InputError(f"{name}: not available with steady='periodic'")
        if schedule == "lockstep":
            raise InputError("schedule: steady='periodic' settles in the pool; leave schedule unset")
        if solver.implicit:
            raise InputError(
                "solver: steady='periodic' needs an explicit solver (e.g. Tsit5): "
                "the orbit's Jacobian comes from forward sensitivities"
            )
    if schedule is None:
        schedule = "lockstep" if wrt_si else "pool"
    if chunk_steps is not None:
        if isinstance(chunk_steps, bool) or not isinstance(chunk_steps, (int, np.integer)):
            raise InputError(f"chunk_steps: must be an integer in [1, 2147483647], got {chunk_steps!r}")
        if not 1 <= chunk_steps <= 2**31 - 1:
            raise InputError(f"chunk_steps: must be an integer in [1, 2147483647], got {chunk_steps!r}")
        if schedule != "pool":
            raise InputError(
                "chunk_steps: the chunk budget is the pool's; the lockstep is bounded by "
                "solver.max_steps per member"
            )
    if schedule == "pool" and wrt_si:
        raise InputError(
            "schedule: 'pool' computes no derivatives; use schedule='lockstep' "
            "(the default when wrt is given)"
        )
    if chunk_size is None:
        chunk_size = 256 if schedule == "pool" else 64
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or not 1 <= workers <= 1024
    ):
        raise InputError(f"workers: must be an integer in [1, 1024], got {workers!r}")
    if workers is not None and scheduler is not None:
        raise InputError(
            "workers: give either workers (a local Dask cluster) or scheduler (an existing one), not both"
        )
    if (workers is not None or scheduler is not None) and devices is not None:
        raise InputError("devices: with Dask each worker uses its own devices; leave devices unset")
    # only what the sweep keeps: each further observable costs at every harvest (measured
    # with all 18 of the default scene: the 80-member grid 1.11 s against 0.80 s)
    scene = scene.replace(outputs=tuple(set(SWEEP_OUTPUTS) | set(keep)))
    return dict(
        base=base,
        scene=scene,
        solver=solver,
        chunk_size=int(chunk_size),
        schedule=schedule,
        keep=keep,
        wrt=wrt,
        of=of,
        wrt_field=wrt_field,
        wrt_si=wrt_si,
        steady=steady,
        chunk_steps=None if chunk_steps is None else int(chunk_steps),
    )


# --- 2. plan -------------------------------------------------------------------------------


def grid_members(base, grid) -> tuple:
    """(names, values (M, k), grid shape, SI fields {name: (M,)}) of the grid, every
    member validated (InputError names the field and the first bad value)."""
    names, values, shape = expand_grid(grid)
    fields_si = member_fields(base, names, values)
    check_members(names, values, fields_si)
    return names, values, shape, fields_si


def plan_sweep(
    base,
    members,
    *,
    scene,
    solver,
    cycles,
    samples,
    chunk_size,
    order,
    schedule,
    slots,
    keep,
    wrt,
    of,
    wrt_field,
    wrt_si,
    n_dev,
    steady=None,
    chunk_steps=None,
) -> SweepPlan:
    """The members (grid_members) cost-ordered into chunks of a multiple of n_dev."""
    names, values, shape, fields_si = members
    m = values.shape[0]
    chunk = min(int(chunk_size), m)
    chunk = -(-chunk // n_dev) * n_dev
    if steady is not None:  # revolutions from a start, one at a time: the count is the pool's
        cycles = 1
    cost = expected_cost(fields_si, float(cycles)) if order == "cost" else None
    plan, valid = execution_plan(cost, m, chunk, n_dev, return_valid=True)
    pool = schedule == "pool"
    if pool:
        per_dev = chunk // n_dev
        if slots is None:  # members per slot ≈ 2.5: the fastest on this CPU (docs/sweeps.md)
            slots = min(DEFAULT_SLOTS, max(1, math.ceil(per_dev / 2.5)))
        slots = min(int(slots), per_dev)  # run_pool uses no more slots than a device has members
    spec = ChunkSpec(
        scene=scene,
        solver=solver,
        samples=int(samples),
        cycles=int(cycles),
        chunk=chunk,
        schedule=schedule,
        slots=slots if pool else None,
        keep=keep,
        wrt=wrt_si,
        of=of if wrt_si else (),
        budget=chunk_steps,
        steady=steady,
    )
    return SweepPlan(
        base=base,
        names=names,
        values=values,
        shape=shape,
        fields_si=fields_si,
        plan=plan,
        valid=valid,
        n_dev=n_dev,
        order=order,
        spec=spec,
        wrt=wrt,
        wrt_field=wrt_field,
    )


# --- 3. run --------------------------------------------------------------------------------


class LocalEngine:
    """Every chunk in this process, one after another, on a mesh over `devices`."""

    def __init__(self, devices=None):
        self.mesh = make_mesh(devices)
        self.devices_per_worker = self.mesh.devices.size

    def run(self, plan: SweepPlan, todo, on_result) -> None:
        for c in todo:
            on_result(c, run_chunk(plan.spec, self.mesh, plan.chunk_fields(c), plan.valid[c]))

    def close(self) -> None:
        pass


@contextlib.contextmanager
def _engine(workers, scheduler, devices):
    """LocalEngine, or with workers/scheduler a tbsjax.sweeps._cluster.DaskEngine (closed after)."""
    if workers is None and scheduler is None:
        engine = LocalEngine(devices)
    else:
        from ._cluster import DaskEngine

        engine = DaskEngine(workers=workers, scheduler=scheduler)
    try:
        yield engine
    finally:
        engine.close()


def run_sweep(plan: SweepPlan, engine, *, store=None, resume=False, progress=False):
    """Solve every chunk the store lacks on `engine`, each result into the store as it
    lands: ({chunk: result}, timing)."""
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


# --- 4. assemble ---------------------------------------------------------------------------


def assemble(plan: SweepPlan, results: dict[int, dict], timing: dict) -> SweepResult:
    """Grid-ordered SweepResult from every chunk's result (slot order)."""
    m, spec = plan.members, plan.spec
    out = None
    for c in range(len(plan.plan)):
        res = {k: v for k, v in results[c].items() if not k.startswith("_")}
        if out is None:
            out = _empty_like(res, m)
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
    steady = {}
    if spec.steady is not None:
        steady, extra = _steady_columns(spec.steady, out["steady"], out["ok"])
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


def _steady_columns(settings, st: dict, ok) -> tuple[dict, dict]:
    """SweepResult.steady and the timing entries of a steady sweep from its chunks'
    "steady" outputs (grid order)."""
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


# --- the entry point -----------------------------------------------------------------------


def sweep(
    base: Params | None = None,
    *,
    grid: dict,
    scene: Scene | None = None,
    solver: SolverConfig | None = None,
    cycles: int = 3,
    samples: int = 360,
    chunk_size: int | None = None,
    order: str = "cost",
    devices=None,
    keep_traces=(),
    wrt=(),
    of=("delta_alpha", "eta_Md"),
    progress=False,
    schedule: str | None = None,
    slots: int | None = None,
    store=None,
    resume: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_steps: int | None = None,
    steady: str = "settle",
    last: int = 2,
    max_period: int = 4,
    settle_cycles: int = 20,
    settle_tol: float = 1e-4,
    max_newton: int = 10,
) -> SweepResult:
    """Run the Cartesian grid of parameters as vmapped, chunked, sharded solves.

    base         Params every member starts from (default: the paper's, Params.paper())
    grid         {name: spec}: name a Params field (SI) or 'clearance_mm' / 'rpm'; spec a
                 number, a list, "start:stop:count[:log]" or "a,b,c" (parse_values)
    scene        Scene (default Scene()); the sweep adds the observables it needs
    solver       SolverConfig (default tbsjax's, Kvaerno5); Tsit5 is ~10× cheaper per
                 cycle on CPU for damped contact (docs/sweeps.md)
    cycles       crank revolutions per member (the last is observed); samples per cycle
    chunk_size   members per compiled call (bounds memory; rounded up to a multiple of
                 the device count; one compile serves every chunk). Default 256 for
                 the pool, 64 for lockstep
    order        'cost' (sort members by expected step count to limit lockstep waste) or
                 'given' (grid order)
    schedule     'pool' (default without `wrt`): `slots` members per device stepped
                 together, a finished member's slot refilled at once from the chunk
                 (tbsjax.solve (the pool)); 'lockstep': one vmapped diffeqsolve per chunk, which
                 runs until its slowest member is done (needed for `wrt`)
    slots        members stepped together per device by the pool; default: a chunk's
                 members per device / 2.5, at most 32 (the fastest on this 2-core CPU,
                 docs/sweeps.md: 32 for the issue's 80 members on one device, 16 on two)
    devices      devices of the 1-D mesh (default jax.devices())
    keep_traces  observable names whose (M, samples) traces to keep (for Fig. 14 plots)
    wrt          parameters to differentiate by (SI Params fields or clearance_mm/rpm);
                 adds gradients[(figure, name)] (M,) for each figure in `of`
    progress     True (stderr) or a file object: a tqdm bar on a terminal (members done,
                 rate, ETA), else one line per finished chunk
    store        folder of the append-only store (tbsjax.sweeps (store)): every finished
                 chunk is written there as it lands. Default: none (results in memory)
    resume       with `store`: keep the store's finished chunks and compute only the
                 others (a store made for another grid/scene/solver raises InputError);
                 without, a store holding finished chunks raises InputError
    workers      run the chunks as tasks on a Dask LocalCluster of this many worker
                 processes (tbsjax.sweeps (Dask); needs the `cluster` extra). Default: none,
                 every chunk in this process
    scheduler    address of an existing Dask scheduler ('tcp://host:8786') to run on
    chunk_steps  the chunk budget (pool only): at most this many batched steps (each
                 advances every busy slot by one step) per device per chunk, over all of
                 a steady chunk's revolutions; members it stops are reported with status
                 'budget_exhausted' and NaN figures, and the sweep goes on with the next
                 chunk. Default: (⌈members per device / slots⌉ + 1) × max_steps per pool
                 call, which only a bug reaches (a pool always ends)
    steady       'settle' (default): simulate `cycles` revolutions from the centred start
                 and observe the last; 'periodic': each member's settled motion, found by
                 settling in the pool until its state repeats (period ≤ `max_period`, to
                 `settle_tol` in state scales) and, where that does not pay (not settled
                 within `settle_cycles` revolutions, or a contraction per revolution near
                 1), by batched Newton on the N-revolution map (tbsjax.periodic_orbit_fixed)
                 with Floquet multipliers; a `steady` label (periodic / period-N / not
                 periodic), figures as mean and spread over the `last` reported
                 revolutions (tbsjax.sweeps (steady)). Needs an explicit solver; no
                 wrt/keep_traces. Runs on the store, --resume and Dask like any sweep
    max_newton   Newton iterations per period tried (steady='periodic')

    Raises InputError for a bad grid or bad values; never raises for a member that
    fails to solve (see SweepResult.status / ok).
    """
    if steady not in STEADY:
        raise InputError(f"steady: must be one of {', '.join(map(repr, STEADY))}, got {steady!r}")
    settings = None
    if steady == "periodic":
        settings = SteadySettings(
            last=last,
            max_period=max_period,
            settle_cycles=settle_cycles,
            settle_tol=settle_tol,
            max_newton=max_newton,
        ).check()
    kw = _validate(
        base,
        scene,
        solver,
        cycles,
        samples,
        chunk_size,
        order,
        schedule,
        slots,
        keep_traces,
        wrt,
        of,
        workers,
        scheduler,
        devices,
        settings,
        chunk_steps,
    )
    members = grid_members(kw["base"], grid)  # every member valid before an engine starts
    if store:
        refuse_unfinished(store, resume)
    with _engine(workers, scheduler, devices) as engine:
        plan = plan_sweep(
            kw["base"],
            members,
            scene=kw["scene"],
            solver=kw["solver"],
            cycles=cycles,
            samples=samples,
            chunk_size=kw["chunk_size"],
            order=order,
            schedule=kw["schedule"],
            slots=slots,
            keep=kw["keep"],
            wrt=kw["wrt"],
            of=kw["of"],
            wrt_field=kw["wrt_field"],
            wrt_si=kw["wrt_si"],
            n_dev=engine.devices_per_worker,
            steady=kw["steady"],
            chunk_steps=kw["chunk_steps"],
        )
        results, timing = run_sweep(plan, engine, store=store, resume=resume, progress=progress)
    return assemble(plan, results, timing)
