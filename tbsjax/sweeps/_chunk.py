"""The compiled chunk of a sweep (the *run* phase's unit of work).

One jit(shard_map(pool or vmap(solve))) executable per static set-up, run on one chunk of
members at a time. Everything a chunk needs travels in a ``ChunkSpec`` (static,
hashable, picklable) plus the chunk's SI field arrays, so the same function runs a
chunk in this process or as a task on a Dask worker (``_cluster.py``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._errors import InputError
from ..model._params import Params
from ..model._scene import Scene
from ..solve._config import SolverConfig
from ..solve._pool import default_budget, run_pool
from ..solve._simulate import solve_cycles
from ._members import MESH_AXIS, member_arrays, member_figures, shard_members

if TYPE_CHECKING:
    from ._steady import SteadySettings

SWEEP_OUTPUTS = ("alpha", "y3_ddot", "Md", "Md0", "Fa_1", "Fa_2", "Fa_3", "lam_1", "lam_2", "lam_3")
"""The observables every sweep computes: what its per-member figures are made of."""
DIFFERENTIABLE = ("delta_alpha", "eta_Md", "max_abs_y3_ddot", "max_contact_force")
"""The per-member figures a sweep can differentiate (``of=``); contact fractions are
piecewise constant and have no useful gradient."""
SCHEDULES = ("pool", "lockstep")
"""The allowed ``sweep(schedule=...)`` values: the re-batching pool, or one vmapped solve
per chunk (needed for gradients)."""


@dataclass(frozen=True)
class ChunkSpec:
    """The static set-up of every chunk of one sweep.

    One compiled executable per spec and device set. `wrt` are SI fields; `of` is empty
    without `wrt`; `slots` is None
    for the lockstep. `budget`: the pool's batched steps per device per chunk (None: the
    pool's default, which only a bug reaches); passed to the executable, not compiled
    in. `steady`: the settings of a steady sweep (tbsjax.sweeps (steady)), None for a
    settling sweep.
    """

    scene: Scene
    solver: SolverConfig
    samples: int
    cycles: int
    chunk: int
    schedule: str
    slots: int | None
    keep: tuple = ()
    wrt: tuple = ()
    of: tuple = ()
    budget: int | None = None
    steady: SteadySettings | None = None

    @property
    def pool(self) -> bool:
        return self.schedule == "pool"


def kept_figures(raw, keep: tuple = ()) -> dict:
    """member_figures plus the kept traces (and their times when any are kept)."""
    figs: dict[str, Any] = dict(member_figures(raw))
    figs["traces"] = {k: raw.observables[k] for k in keep}
    if keep:
        figs["t"] = raw.t
    return figs


def member_solve(
    p: Params,
    cycles,
    *,
    scene: Scene,
    solver: SolverConfig,
    samples: int,
    keep: tuple = (),
    wrt: tuple = (),
    of: tuple = (),
):
    """One sweep member's figures, kept traces and derivatives: pure, vmap-able.

    Always runs as under ``jax.vmap`` (the fused Kvaerno's batched branch-free mode).

    Args:
        p: the member's [`Params`][tbsjax.Params].
        cycles: () revolutions (the last is observed).
        scene: the [`Scene`][tbsjax.Scene]; it must compute [`SWEEP_OUTPUTS`][tbsjax.sweeps.SWEEP_OUTPUTS].
        solver: the [`SolverConfig`][tbsjax.SolverConfig].
        samples: saved samples over the last cycle.
        keep: observable names whose (samples,) traces to keep (under ``"traces"``,
            with their times under ``"t"``).
        wrt: SI Params fields to differentiate by: forward mode through the solve
            (diffrax ``ForwardMode``, one JVP per field).
        of: the figures to differentiate ([`DIFFERENTIABLE`][tbsjax.sweeps.DIFFERENTIABLE]).

    Returns:
        dict: [`member_figures`][tbsjax.sweeps.member_figures] plus the kept traces, and with ``wrt`` a
        ``"jacobian"`` (len(of), len(wrt)) of d figure / d field (SI).
    """

    def run(theta):
        pp = p.replace(**dict(zip(wrt, theta))) if wrt else p
        raw = solve_cycles(
            pp,
            cycles,
            scene=scene,
            solver=solver,
            samples=samples,
            adjoint="forward",  # no reverse mode here: the fast loops
            batched=True,
        )  # always run under vmap
        figs = kept_figures(raw, keep)
        return jnp.stack([figs[k] for k in of]) if of else jnp.zeros(0), figs

    theta0 = jnp.stack([getattr(p, k) for k in wrt]) if wrt else jnp.zeros(0)
    if not wrt:
        return run(theta0)[1]
    jac, figs = jax.jacfwd(run, has_aux=True)(theta0)
    figs["jacobian"] = jac  # (len(of), len(wrt))
    return figs


_COMPILED: dict = {}


def make_mesh(devices=None) -> Mesh:
    """1-D mesh over `devices` (default all visible devices, every host's)."""
    devs = list(jax.devices() if devices is None else devices)
    if not devs:
        raise InputError("devices: need at least one device")
    return Mesh(np.array(devs), (MESH_AXIS,))


def _chunk_function(mesh: Mesh, *, scene, solver, samples, keep, wrt, of):
    """jit(shard_map(vmap(member_solve))) over the mesh's member axis."""
    batched = jax.vmap(
        lambda p, c: member_solve(
            p, c, scene=scene, solver=solver, samples=samples, keep=keep, wrt=wrt, of=of
        ),
        in_axes=(0, None),
    )
    if mesh.devices.size == 1:
        return jax.jit(batched)
    if solver.implicit and solver.newton != "fused":
        # diffrax's own implicit stages (lineax) fail inside shard_map ("pytree does not
        # match out_structure"), so they are partitioned by XLA from the sharded member
        # axis instead: correct, but the devices' loops then advance in lockstep. The
        # fused Kvaerno (the default) has no lineax call and takes the shard_map path.
        member = NamedSharding(mesh, PartitionSpec(MESH_AXIS))
        return jax.jit(
            batched, in_shardings=(member, NamedSharding(mesh, PartitionSpec())), out_shardings=member
        )
    # Each device runs its own while-loop over its own members (no per-step collective);
    # check_vma is off because diffrax's internals carry unannotated loop state.
    sharded = jax.shard_map(
        batched,
        mesh=mesh,
        in_specs=(PartitionSpec(MESH_AXIS), PartitionSpec()),
        out_specs=PartitionSpec(MESH_AXIS),
        check_vma=False,
    )
    return jax.jit(sharded)


def _pool_function(mesh: Mesh, *, scene, solver, samples, keep, slots, cycles):
    """jit(shard_map(run_pool)): each device re-batches its own share of the queue.

    `cycles` is compiled in (a constant): measured 15-20% faster per sweep than passing
    it as an argument, for a recompile when it changes.
    """

    def run(p, valid, budget):
        out, stats = run_pool(
            p,
            valid,
            float(cycles),
            scene=scene,
            solver=solver,
            samples=samples,
            slots=slots,
            figures=lambda raw: kept_figures(raw, keep),
            budget=budget[0],
        )
        return out, jax.tree.map(lambda x: x[None], stats)  # (1,) per device

    return shard_members(mesh, solver, run, 3)


def _to_host(tree):
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.tree.map(np.asarray, tree)


def compiled_chunk(spec: ChunkSpec, mesh: Mesh, fields_chunk: dict, valid) -> tuple:
    """(executable, compile seconds) for `spec` on `mesh`; 0 s when already compiled.

    Compiled once per process. The chunk's arrays only give the shapes (every chunk has
    the same).
    """
    # the lockstep takes the cycles as an argument: one executable serves any count;
    # the budget is an argument of the pool's
    key = (replace(spec, budget=None) if spec.pool else replace(spec, cycles=0), tuple(mesh.devices.flat))
    fn = _COMPILED.get(key)
    if fn is not None:
        return fn, 0.0
    t0 = time.perf_counter()
    if spec.pool:
        jitted = _pool_function(
            mesh,
            scene=spec.scene,
            solver=spec.solver,
            samples=spec.samples,
            keep=spec.keep,
            slots=spec.slots,
            cycles=spec.cycles,
        )
    else:
        jitted = _chunk_function(
            mesh,
            scene=spec.scene,
            solver=spec.solver,
            samples=spec.samples,
            keep=spec.keep,
            wrt=spec.wrt,
            of=spec.of,
        )
    fn = jitted.lower(*_call_args(spec, mesh, fields_chunk, valid)).compile()
    _COMPILED[key] = fn
    return fn, time.perf_counter() - t0


def chunk_budget(spec: ChunkSpec, n_dev: int) -> np.ndarray:
    """(n_dev,) int32: the pool's batched steps each device may take in one chunk."""
    per_dev = spec.chunk // n_dev
    b = (
        spec.budget
        if spec.budget is not None
        else default_budget(per_dev, spec.slots or 1, spec.solver.max_steps)
    )
    return np.full(n_dev, min(int(b), 2**31 - 1), np.int32)


def _call_args(spec: ChunkSpec, mesh: Mesh, fields_chunk: dict, valid):
    if spec.pool:
        return member_arrays(
            mesh, Params(**fields_chunk), np.asarray(valid), chunk_budget(spec, mesh.devices.size)
        )
    return member_arrays(mesh, Params(**fields_chunk))[0], jnp.asarray(float(spec.cycles))


def run_chunk(spec: ChunkSpec, mesh: Mesh, fields_chunk: dict, valid) -> dict:
    """Solve one chunk: {figure: (chunk, ...) numpy} in the chunk's slot order.

    Plus "_capacity" (the pool's slot-steps; 0 for the lockstep) and "_compile_s". A steady
    sweep's chunk is run by tbsjax.sweeps (steady).
    """
    if spec.steady is not None:
        from ._steady import run_steady_chunk

        return run_steady_chunk(spec, mesh, fields_chunk, valid)
    fn, compile_s = compiled_chunk(spec, mesh, fields_chunk, valid)
    res = _to_host(jax.block_until_ready(fn(*_call_args(spec, mesh, fields_chunk, valid))))
    capacity = 0
    if spec.pool:
        assert spec.slots is not None  # a pool spec always names its slots (plan_sweep)
        res, stats = res
        capacity = int(np.sum(stats["iterations"])) * spec.slots
    res = dict(res)
    res["_capacity"] = np.asarray(capacity, np.int64)
    res["_compile_s"] = np.asarray(compile_s)
    return res
