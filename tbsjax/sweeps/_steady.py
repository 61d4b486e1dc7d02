"""Settled behaviour by shooting: ``sweep(..., steady="periodic")``.

Each member's settled motion comes from the periodic-orbit solver
([`tbsjax.periodic_orbit`][tbsjax.periodic.periodic_orbit]: Newton on the N-revolution map P^N(y) = y, Floquet
multipliers from its Jacobian), warm-started from the orbit of its neighbour along the
continuation axis (natural-parameter continuation: speed, clearance or any swept
field; default the grid's last key). A warm start that fails is retried from the
paper's centred start with settling. Where no stable orbit exists (rattling, chaos,
an unstable orbit) the member is settled by simulation instead.

Either way the figures are then observed over the `last` revolutions that follow
(one compiled solve from the orbit's, or the settled, state): δ_α and η_Md per
revolution, reported as their mean with the spread (max − min) over those
revolutions (zero for a period-1 orbit, up to rounding), and the stroboscopic samples
α and Md − Md0 at the start of each revolution (crank angle θ10) for the bifurcation
diagram. The CSV column ``steady`` says which: ``periodic``, ``period-N`` or
``not periodic``.

Members of one continuation line run one after another (each warm start needs the
previous orbit); the Dask engine and the chunk store do not apply to this mode.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model._params import Params
from ..model._scene import OBSERVABLES, Scene
from ..periodic import periodic_orbit, settle
from ..solve._config import SolverConfig
from ..solve._simulate import solve_cycles
from ._grid import check_members, expand_grid, member_fields
from ._progress import Progress
from ._result import SweepResult

STEADY = ("settle", "periodic")
"""The allowed ``sweep(steady=...)`` values: simulate and observe the last cycles, or
shoot each member's periodic orbit."""
#: revolutions settled from the neighbour's orbit before Newton (the warm start)
WARM_SETTLE = 2


#: strobe samples of a shot orbit repeat to this (relative to their largest magnitude)
SHOT_RTOL = 1e-6
#: ... and of a member settled by simulation, to call it periodic
SETTLED_RTOL = 1e-4


def period_label(n: int) -> str:
    return "periodic" if n == 1 else (f"period-{n}" if n > 1 else "not periodic")


def minimal_period(strobe_alpha, strobe_dev, max_period: int, rtol: float, found: int = 0) -> int:
    """The smallest p ≤ max_period (a divisor of `found` when an orbit of `found`
    revolutions was shot) with x[j + p] = x[j] for every observed revolution j, for α and
    Md − Md0 at the strobe angle, to rtol of their largest magnitude; 0 when none
    (or when fewer than 2p revolutions were observed to tell)."""
    xs = [np.asarray(strobe_alpha, float), np.asarray(strobe_dev, float)]
    if not all(np.all(np.isfinite(x)) for x in xs):
        return 0
    n = len(xs[0])
    candidates = [p for p in range(1, max_period + 1) if not found or found % p == 0]
    for p in candidates:
        if 2 * p > n:  # a period p is believed only over p comparisons at least
            break
        if all(np.max(np.abs(x[p:] - x[:-p])) <= rtol * max(np.max(np.abs(x)), 1e-300) for x in xs):
            return p
    return found  # a shot orbit observed too briefly keeps its own period


@functools.cache
def _observe_fn(scene: Scene, solver: SolverConfig, samples: int, last: int):
    """jit: (params, y0) -> per-revolution figures over `last` revolutions from y0."""

    def run(p, y0):
        ts = p.period * jnp.arange(last * samples) / samples
        raw = solve_cycles(
            p, float(last), scene=scene, solver=solver, samples=samples, t_save=ts, y0=y0, adjoint="forward"
        )
        obs = {k: v.reshape(last, samples) for k, v in raw.observables.items()}
        alpha, dev = obs["alpha"], obs["Md"] - obs["Md0"]
        force = jnp.stack([obs[f"Fa_{i}"] for i in (1, 2, 3)])  # (3, last, samples)
        lam = jnp.stack([obs[f"lam_{i}"] for i in (1, 2, 3)])
        return {
            "delta_alpha": jnp.max(alpha, -1) - jnp.min(alpha, -1),  # (last,)
            "eta_Md": jnp.max(jnp.abs(dev), -1),
            "strobe_alpha": alpha[:, 0],
            "strobe_Md_dev": dev[:, 0],
            "max_abs_y3_ddot": jnp.max(jnp.abs(obs["y3_ddot"])),
            "max_contact_force": jnp.max(force),
            "contact_fraction": jnp.mean(lam, axis=(1, 2)),
            "steps": raw.steps,
            "rejected_steps": raw.rejected_steps,
            "status": raw.status,
            "ok": raw.ok,
        }

    return jax.jit(run)


@functools.cache
def _settle_fn(scene: Scene, solver: SolverConfig):
    return jax.jit(lambda p, y, c: settle(p, y, c, scene=scene, solver=solver))


def continuation_lines(shape: tuple, axis: int) -> list[np.ndarray]:
    """Member indices (grid order, C layout) of every line along `axis` of the grid."""
    idx = np.arange(int(np.prod(shape))).reshape(shape)
    idx = np.moveaxis(idx, axis, -1)
    return [row for row in idx.reshape(-1, shape[axis])]


def steady_sweep(
    base: Params,
    grid: dict,
    *,
    scene: Scene,
    solver: SolverConfig,
    samples: int,
    last: int = 4,
    along: str | None = None,
    max_period: int = 4,
    settle_cycles: int = 5,
    max_newton: int = 10,
    progress=False,
) -> SweepResult:
    """The settled behaviour of every member by shooting with continuation (see the
    module docstring). scene must already list SWEEP_OUTPUTS among its outputs."""
    if isinstance(last, bool) or not isinstance(last, (int, np.integer)) or not 1 <= last <= 1000:
        raise InputError(f"last: must be an integer in [1, 1000], got {last!r}")
    if solver.implicit:
        raise InputError(
            "solver: steady='periodic' needs an explicit solver (e.g. Tsit5): "
            "the orbit's Jacobian comes from forward sensitivities"
        )
    names, values, shape = expand_grid(grid)
    fields_si = member_fields(base, names, values)
    check_members(names, values, fields_si)
    if along is None:
        along = names[-1]
    if along not in names:
        raise InputError(f"along: must be one of the swept names ({', '.join(names)}), got {along!r}")
    m = values.shape[0]
    observe = _observe_fn(scene, solver, int(samples), int(last))
    # the orbit search computes no observables: with the default outputs its compiled
    # Newton is the one tbsjax.periodic_orbit(p) uses (one cache entry, not two)
    scene_orbit = scene.replace(outputs=OBSERVABLES)
    settle_fn = _settle_fn(scene_orbit, solver)
    rows: list = [None] * m
    orbit_info = {
        "period": np.zeros(m, np.int64),
        "max_multiplier": np.full(m, np.nan),
        "orbit_status": np.empty(m, object),
        "warm": np.zeros(m, bool),
    }
    bar = Progress(progress, total=m, chunks=int(np.prod(shape) // shape[names.index(along)]))
    t0 = time.perf_counter()
    for line in continuation_lines(shape, names.index(along)):
        prev = None
        for i in line:
            p = Params(**{k: float(v[i]) for k, v in fields_si.items()})
            orbit = None
            if prev is not None:  # natural-parameter continuation from the neighbour
                # Newton straight from the neighbour's orbit diverged in every case tried
                # (0.07 mm, 300 -> 310 and 330 rpm); WARM_SETTLE revolutions from it first
                # converged at 310 rpm (docs/sweeps.md)
                orbit = periodic_orbit(
                    p,
                    scene=scene_orbit,
                    solver=solver,
                    y_guess=prev,
                    settle_cycles=WARM_SETTLE,
                    max_period=max_period,
                    max_newton=max_newton,
                )
                orbit_info["warm"][i] = bool(orbit.ok)
            if orbit is None or not bool(orbit.ok):
                orbit = periodic_orbit(
                    p,
                    scene=scene_orbit,
                    solver=solver,
                    settle_cycles=settle_cycles,
                    max_period=max_period,
                    max_newton=max_newton,
                )
            orbit_info["orbit_status"][i] = orbit.status_name
            if bool(orbit.ok):
                y0 = orbit.y0
                orbit_info["period"][i] = int(orbit.period)
                orbit_info["max_multiplier"][i] = float(np.max(np.abs(orbit.multipliers)))
                prev = np.asarray(orbit.y0)
            else:  # no stable orbit: settle by simulation from where the search ended
                y0, _ = settle_fn(p, jnp.asarray(orbit.y0), float(settle_cycles))
                prev = None
            rows[i] = jax.tree.map(np.asarray, observe(p, jnp.asarray(y0)))
        bar.update(len(line))
    bar.close()
    run_s = time.perf_counter() - t0
    out = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    # the period the observed revolutions show: a period-2 orbit whose two revolutions
    # are the same is period 1 (found when Newton on P failed but on P² converged), and a
    # member settled by simulation whose revolutions repeat is periodic too (its source
    # column says 'settling': no multipliers)
    period = np.array(
        [
            minimal_period(
                out["strobe_alpha"][i],
                out["strobe_Md_dev"][i],
                max_period,
                SHOT_RTOL if orbit_info["period"][i] else SETTLED_RTOL,
                orbit_info["period"][i],
            )
            for i in range(m)
        ],
        np.int64,
    )
    source = np.where(orbit_info["period"] > 0, "shooting", "settling").astype(object)
    label = np.array([period_label(n) for n in period], dtype=object)
    swept = {n: values[:, j].copy() for j, n in enumerate(names)}
    res = SweepResult(
        swept=swept,
        grid_shape=shape,
        delta_alpha=out["delta_alpha"].mean(-1),
        eta_Md=out["eta_Md"].mean(-1),
        max_abs_y3_ddot=out["max_abs_y3_ddot"],
        max_contact_force=out["max_contact_force"],
        contact_fraction=out["contact_fraction"],
        steps=out["steps"].astype(np.int64),
        rejected_steps=out["rejected_steps"].astype(np.int64),
        status=out["status"].astype(np.int64),
        ok=out["ok"].astype(bool),
        base=base,
        scene=scene,
        solver=solver,
        cycles=int(last),
        samples=int(samples),
        timing={
            "compile_s": None,
            "run_s": round(run_s, 3),
            "members": m,
            "engine": "local",
            "steady": "periodic",
            "along": along,
            "last": int(last),
            "max_period": int(max_period),
            "settle_cycles": int(settle_cycles),
            "max_newton": int(max_newton),
            "warm_starts": int(orbit_info["warm"].sum()),
        },
        steady={
            "label": label,
            "period": period,
            "source": source,
            "max_multiplier": orbit_info["max_multiplier"],
            "orbit_status": orbit_info["orbit_status"],
            "delta_alpha_spread": np.ptp(out["delta_alpha"], axis=-1),
            "eta_Md_spread": np.ptp(out["eta_Md"], axis=-1),
            "strobe_alpha": out["strobe_alpha"],
            "strobe_Md_dev": out["strobe_Md_dev"],
        },
    )
    return res
