"""The *validate* and *plan* phases of [`tbsjax.sweep`][tbsjax.sweep].

Every argument checked and normalised, the grid expanded into validated members, and
the members cost-ordered into
chunks of a multiple of the device count with the static set-up of their compiled call
(``SweepPlan``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .._errors import InputError
from ..model._params import Params
from ..model._scene import OBSERVABLES, Scene
from ..solve._config import SolverConfig
from ..solve._simulate import check_run_args
from ._chunk import DIFFERENTIABLE, SCHEDULES, SWEEP_OUTPUTS, ChunkSpec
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
from ._store import digest

#: most members the pool steps together per device when `slots` is not given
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


def validate(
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
    steady=None,
    chunk_steps=None,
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
        if (
            isinstance(chunk_steps, bool)
            or not isinstance(chunk_steps, (int, np.integer))
            or not 1 <= chunk_steps <= 2**31 - 1
        ):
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
    # only what the sweep keeps: every further observable is computed at every harvest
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


def grid_members(base, grid) -> tuple:
    """(names, values (M, k), grid shape, SI fields {name: (M,)}) of the grid.

    Every member validated (InputError names the field and the first bad value).
    """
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
        if slots is None:  # ~2.5 members per slot measured fastest (docs/sweeps.md)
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
