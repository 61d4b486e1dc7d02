"""Parameter sweeps: one vmapped, jit-compiled solve per chunk, sharded over devices.

Contract
--------
``sweep(base, grid={"clearance_mm": "0.06:1.5:16", "rpm": [60, 75, 183]}, ...)`` runs
the Cartesian product of the grid (M members, the first key varying slowest) with
[`tbsjax.solve_cycles`][tbsjax.solve_cycles] under ``jax.vmap`` and returns a [`SweepResult`][tbsjax.SweepResult] of
numpy arrays of shape (M,) (contact fractions (M, 3)) in the grid's order:

* ``delta_alpha`` (rad) and ``eta_Md`` (N·m): the paper's figures of merit (eq. 20–21);
* ``max_abs_y3_ddot`` (m/s²): max |ÿ3| over the saved samples of the last cycle;
* ``max_contact_force`` (N): max over roller groups and samples of Fa_i;
* ``contact_fraction`` (M, 3): mean of λ_i over the saved samples (fraction of the
  cycle with roller group i in contact);
* ``steps``, ``rejected_steps``, ``status`` (diffrax RESULTS codes), ``ok``.

A member that fails (step budget, Newton divergence…) keeps its status and NaN
observables; the other members are unaffected (solve_cycles never raises).

Grid keys are any [`tbsjax.Params`][tbsjax.Params] field in SI units (``K``, ``mu``, ``r0``…)
or the rig units ``clearance_mm`` (→ r0) and ``rpm`` (→ ω).

Scheduling
----------
By default (``schedule="pool"``, [`tbsjax.solve.run_pool`][tbsjax.solve.run_pool]) each device steps
``slots`` members together and hands a finished member's slot to the next member of its
share of the chunk at once, so the batch stays full until the chunk runs dry: members
whose step counts differ by an order of magnitude (60 against 1500 rpm) no longer wait
for each other. Its
members take exactly the steps of single solves (the same diffrax solver and
controller calls, in the same order).

``schedule="lockstep"`` (needed for gradients, ``wrt``) is one vmapped diffrax solve
per chunk: one ``while_loop`` for the whole batch that iterates until the slowest
member has finished, every iteration evaluating the vector field of every member
(finished ones are masked, not skipped). A chunk therefore costs about
``chunk_size × max(steps in chunk)`` member-steps.

Either way, by default (``order="cost"``) members are sorted by expected cost (steps
per cycle grow with the period and with contact stiffness, and fall with the
clearance) before they are cut into chunks, and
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
(``_store.py``) as it lands; ``resume=True`` computes only the chunks the
store lacks, and the result equals an uninterrupted run's bit for bit. ``workers=N``
runs the chunks as tasks on a Dask ``LocalCluster`` of N worker processes,
``scheduler=ADDRESS`` on an existing Dask cluster (``_cluster.py``); each worker
compiles once and shards its chunks over its own devices as above.

Layout
------
``sweep()`` reads validate → plan → run → assemble, each phase a private module of
``tbsjax/sweeps/``: ``_plan.py`` (validate and plan) on ``_grid.py`` (grid specs,
members, cost order, the chunk plan); ``_run.py`` (engines, run, assemble) on
``_chunk.py`` (the compiled chunk), ``_cluster.py`` (Dask) and ``_store.py`` (the
store); ``_result.py`` (SweepResult, CSV); ``_steady.py`` (``steady="periodic"``).
"""

from __future__ import annotations

from .._errors import InputError
from ..model._params import Params
from ..model._scene import Scene
from ..solve._config import SolverConfig
from ._plan import grid_members, plan_sweep, validate
from ._result import SweepResult
from ._run import assemble, engine, run_sweep
from ._steady import STEADY, SteadySettings
from ._store import refuse_unfinished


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
    """Run the Cartesian grid of parameters as chunked, sharded, batched solves.

    Args:
        base: the [`Params`][tbsjax.Params] every member starts from (default
            ``Params.paper()``).
        grid: {name: spec}: a name is a Params field (SI) or ``'clearance_mm'`` /
            ``'rpm'``; a spec is a number, a list, ``"start:stop:count[:log]"`` or
            ``"a,b,c"`` ([`parse_values`][tbsjax.sweeps.parse_values]). The first key varies
            slowest.
        scene: the [`Scene`][tbsjax.Scene] (default ``Scene()``); the sweep adds the
            observables it needs. Needs ``joint="clearance"``.
        solver: the [`SolverConfig`][tbsjax.SolverConfig] (default Kvaerno5 with the fused stage
            solve); an explicit solver (Tsit5) is much cheaper per cycle for damped
            contact (measured in docs/sweeps.md).
        cycles: crank revolutions per member (the last is observed).
        samples: saved samples over the last cycle.
        chunk_size: members per compiled call (bounds memory; rounded up to a multiple
            of the device count; one compile serves every chunk). Default 256 for the
            pool, 64 for the lockstep.
        order: ``'cost'`` (members sorted by expected step count, so a batch holds
            members of similar cost) or ``'given'`` (grid order).
        devices: devices of the 1-D mesh (default ``jax.devices()``); not with Dask.
        keep_traces: observable names whose (M, samples) traces to keep.
        wrt: parameters to differentiate by (SI Params fields or
            ``clearance_mm``/``rpm``); adds ``gradients[(figure, name)]`` (M,) for each
            figure in ``of``. Needs the lockstep schedule.
        of: the figures to differentiate ([`DIFFERENTIABLE`][tbsjax.sweeps.DIFFERENTIABLE]).
        progress: True (stderr) or a file object: a tqdm bar on a terminal (members
            done, rate, ETA), else one line per finished chunk.
        schedule: ``'pool'`` (default without ``wrt``): ``slots`` members per device
            stepped together, a finished member's slot refilled at once from the chunk
            ([`tbsjax.solve.run_pool`][tbsjax.solve.run_pool]); ``'lockstep'``: one vmapped diffeqsolve per
            chunk, which runs until its slowest member is done (needed for ``wrt``).
        slots: members stepped together per device by the pool; default a chunk's
            members per device / 2.5, at most [`DEFAULT_SLOTS`][tbsjax.sweeps.DEFAULT_SLOTS] (the
            ratio measured fastest, docs/sweeps.md).
        store: folder of the append-only store: every finished chunk is written there
            as it lands. Default: none (results in memory).
        resume: with ``store``: keep the store's finished chunks and compute only the
            others; without, a store holding finished chunks is refused.
        workers: run the chunks as tasks on a Dask ``LocalCluster`` of this many worker
            processes (needs the ``cluster`` extra). Default: every chunk in this
            process.
        scheduler: address of an existing Dask scheduler (``'tcp://host:8786'``) to run
            on.
        chunk_steps: the chunk budget (pool only): at most this many batched steps
            (each advances every busy slot by one step) per device per chunk, over all
            of a steady chunk's revolutions; the members it stops are reported with
            status ``'budget_exhausted'`` and NaN figures, and the sweep goes on with
            the next chunk. Default: (⌈members per device / slots⌉ + 1) × max_steps
            per pool call, which only a bug reaches (a pool always ends).
        steady: ``'settle'`` (default): simulate ``cycles`` revolutions from the centred
            start and observe the last; ``'periodic'``: each member's settled motion,
            found by settling in the pool until its state repeats (period ≤
            ``max_period``, to ``settle_tol`` in state scales) and, where that does not
            pay (not settled within ``settle_cycles`` revolutions, or a contraction per
            revolution near 1), by batched Newton on the N-revolution map
            ([`tbsjax.periodic_orbit_fixed`][tbsjax.periodic.periodic_orbit_fixed]) with
            Floquet multipliers; a ``steady`` label (periodic / period-N / not
            periodic). Needs an explicit solver; no ``wrt`` or ``keep_traces``. Runs on
            the store, ``resume`` and Dask like any sweep.
        last: with ``steady='periodic'``: revolutions reported per member; the figures
            are their mean, with the spread.
        max_period: with ``steady='periodic'``: the longest period looked for
            (revolutions).
        settle_cycles: with ``steady='periodic'``: revolutions of settling before a
            member is shot.
        settle_tol: with ``steady='periodic'``: a member is settled when its state
            repeats to this (max norm in state scales).
        max_newton: with ``steady='periodic'``: Newton iterations per period tried.

    Returns:
        SweepResult: per-member figures, steps and status in grid order.

    Raises:
        InputError: a bad grid, a bad value, an option that does not apply, or a store
            made for another sweep. A member that fails to solve raises nothing: see
            ``SweepResult.status`` / ``ok``.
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
    kw = validate(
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
    with engine(workers, scheduler, devices) as eng:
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
            n_dev=eng.devices_per_worker,
            steady=kw["steady"],
            chunk_steps=kw["chunk_steps"],
        )
        results, timing = run_sweep(plan, eng, store=store, resume=resume, progress=progress)
    return assemble(plan, results, timing)
