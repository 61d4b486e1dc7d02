"""Continuous re-batching for sweeps: a fixed number of slots, refilled as members finish.

A vmapped ``diffeqsolve`` is one while loop for the whole batch: it runs until the
slowest member is done, and a finished member's slot idles (masked) until then. Across
a clearance × speed grid the members' step counts differ by an order of magnitude, so
that lockstep wastes a large part of the batch however members are grouped (measured in
docs/sweeps.md). diffeqsolve cannot hand a finished slot a new member; this module's
loop can:

* ``slots`` members are stepped together, one vmapped step (solver step, PID
  controller, saving by dense interpolation) per iteration — the same operations, in
  the same order, as diffrax's own loop (``diffrax._integrate.loop``), so a member takes
  the same steps and gives the same result as [`tbsjax.solve_cycles`][tbsjax.solve_cycles];
* the batch is stepped until some member reaches its end (or fails: step budget, a
  solver/controller error); then every finished member is *harvested* — observables of
  its saved states, its figures and status written to the output at its queue index —
  and the next member of the queue starts in each freed slot; then stepping resumes.
  (The stepping loop carries only the slots: the output buffers and the harvest stay
  out of the per-step work.)
* the loop ends when the queue is empty and every slot has been harvested.

So the batch stays full until the queue runs dry; only the last ``slots`` members run
with empty slots beside them, and with the queue sorted by descending expected cost
those are the cheapest. The stats' ``live / (iterations × slots)`` (the sweep's
``lockstep_efficiency``) is the fraction of useful slot work (docs/sweeps.md compares it
with the lockstep's).

A pool always ends: it takes at most ``budget`` batched steps (default more than a
correct pool can take, ``(⌈Q/slots⌉ + 1) × max_steps``) and harvests each queued member
at most once. What the budget stops is reported, not lost: a member still running has
status ``budget_exhausted`` (`tbsjax.solve.BUDGET_EXHAUSTED`) with its steps so
far and NaN figures, a member not yet started the same status with 0 steps.

Primal only (no derivatives: the gradients of a sweep take the vmapped path).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .._compat import (
    MAX_STEPS_REACHED,
    SUCCESSFUL,
    clip_to_end,
    merge_results,
    t1_clip_floor,
    traced_without_callbacks,
)
from ..model._equations import vector_field
from ..model._params import Params
from ..model._scene import Scene
from ._config import SolverConfig
from ._factory import stepping
from ._simulate import BUDGET_EXHAUSTED, finish, initial_y, sample_times


class Motion(eqx.Module):
    """The part of a member's state that every step changes."""

    tprev: jax.Array  # () s
    tnext: jax.Array  # () s
    y: jax.Array  # (n,)
    solver_state: object
    controller_state: object
    steps: jax.Array  # () int32: accepted + rejected
    accepted: jax.Array  # () int32
    result: jax.Array  # () int32 diffrax RESULTS code, 0 = successful


class Slot(eqx.Module):
    """One member in a slot (a leading slot axis when batched)."""

    member: jax.Array  # () int32: queue index of the member in this slot
    occupied: jax.Array  # () bool: holds a member not yet harvested
    p: Params
    ts: jax.Array  # (samples,) save times, s
    t_end: jax.Array  # () s
    t_floor: jax.Array  # () t_end − 100 ULP: a tnext beyond it is rounded to t_end
    y_start: jax.Array  # (n,)
    motion: Motion
    k: jax.Array  # () int32: next save index
    t_save: jax.Array  # () s: ts[k], +inf once every sample is saved
    ys: jax.Array  # (samples, n) saved states


def _machinery(p: Params, scene: Scene, solver: SolverConfig):
    controller, stepper = stepping(p, scene, solver, batched=True)
    return diffrax.ODETerm(vector_field), controller, stepper


def start(p: Params, member, cycles, *, scene: Scene, solver: SolverConfig, samples: int, y0=None) -> Slot:
    """Member `member` (parameters p) at t = 0 from y0, set up as diffeqsolve sets it up.

    y0 defaults to the paper's centred start.
    """
    terms, controller, stepper = _machinery(p, scene, solver)
    args = (p, scene)
    t_end = jnp.asarray(cycles * p.period, jnp.float64)
    y0 = initial_y(p, scene) if y0 is None else jnp.asarray(y0, jnp.float64)
    t0 = jnp.zeros((), jnp.float64)
    tnext, cstate = controller.init(
        terms, t0, t_end, y0, solver.dt0, args, stepper.func, stepper.error_order(terms)
    )
    tnext = jnp.minimum(tnext, t_end)
    sstate = stepper.init(terms, t0, tnext, y0, args)
    t_floor = t1_clip_floor(t_end)
    zero = jnp.zeros((), jnp.int32)
    motion = Motion(t0, tnext, y0, sstate, cstate, zero, zero, zero)
    return Slot(
        jnp.asarray(member, jnp.int32),
        jnp.ones((), bool),
        p,
        sample_times(p, cycles, samples),
        t_end,
        t_floor,
        y0,
        motion,
        zero,
        sample_times(p, cycles, samples)[0],
        jnp.zeros((samples, y0.shape[0]), jnp.float64),
    )


def running(m: Motion, t_end, max_steps: int):
    """The loop condition of diffrax: not at the end, no error, step budget left."""
    return (m.tprev < t_end) & (m.result == SUCCESSFUL) & (m.steps < max_steps)


def status(m: Motion, t_end, max_steps: int):
    """The final RESULTS code: diffrax's, or max_steps_reached short of the end."""
    return jnp.where((m.result == SUCCESSFUL) & (m.tprev < t_end), MAX_STEPS_REACHED, m.result).astype(
        jnp.int32
    )


def advance(p: Params, t_end, t_floor, m: Motion, *, scene: Scene, solver: SolverConfig):
    """One step of one member, diffrax's loop body (``diffrax._integrate.loop``).

    Returns the new Motion, whether the step was kept, and its dense output.
    """
    terms, controller, stepper = _machinery(p, scene, solver)
    args = (p, scene)
    y1, y_error, dense, sstate, sres = stepper.step(terms, m.tprev, m.tnext, m.y, args, m.solver_state, False)
    y_error = jnp.where(jnp.isnan(y_error), jnp.inf, y_error)
    keep, tprev, tnext, _, cstate, cres = controller.adapt_step_size(
        m.tprev, m.tnext, m.y, y1, args, y_error, stepper.error_order(terms), m.controller_state
    )
    tprev = jnp.minimum(tprev, t_end)
    tnext = clip_to_end(tprev, tnext, t_end, t_floor, keep)
    y = jnp.where(keep, y1, m.y)
    sstate = jax.tree.map(lambda a, b: jnp.where(keep, a, b), sstate, m.solver_state)
    result = merge_results(m.result, sres, cres, keep)
    new = Motion(tprev, tnext, y, sstate, cstate, m.steps + 1, m.accepted + keep.astype(jnp.int32), result)
    return new, keep, dense


def _where_rows(mask, new, old):
    """Per-slot select between two batched pytrees."""

    def one(a, b):
        return jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), a, b)

    return jax.tree.map(one, new, old)


def step_slots(sl: Slot, live, *, scene: Scene, solver: SolverConfig) -> Slot:
    """One step of every live slot (batched Slot), then its saves, row by row."""
    b, samples = sl.ys.shape[:2]
    rows = jnp.arange(b)
    interp_cls = _machinery(jax.tree.map(lambda a: a[0], sl.p), scene, solver)[2].interpolation_cls
    new, keep, dense = jax.vmap(lambda p, te, tf, m: advance(p, te, tf, m, scene=scene, solver=solver))(
        sl.p, sl.t_end, sl.t_floor, sl.motion
    )
    t0, t1 = sl.motion.tprev, sl.motion.tnext
    saving = live & keep

    def due(t_save):
        return saving & (t_save <= t1)

    def save(z):
        k, t_save, ys = z
        need, kc = due(t_save), jnp.minimum(k, samples - 1)
        y_k = jax.vmap(lambda a, b_, d, t: interp_cls(t0=a, t1=b_, **d).evaluate(t))(t0, t1, dense, t_save)
        ys = ys.at[rows, kc].set(jnp.where(need[:, None], y_k, ys[rows, kc]))
        k = k + need.astype(jnp.int32)
        t_next = jnp.where(k < samples, sl.ts[rows, jnp.minimum(k, samples - 1)], jnp.inf)
        return k, jnp.where(need, t_next, t_save), ys

    # the next save time is carried, so a step without a save pays one comparison
    k, t_save, ys = jax.lax.while_loop(lambda z: jnp.any(due(z[1])), save, (sl.k, sl.t_save, sl.ys))
    return eqx.tree_at(
        lambda s: (s.motion, s.k, s.t_save, s.ys), sl, (_where_rows(live, new, sl.motion), k, t_save, ys)
    )


def default_budget(members: int, slots: int, max_steps: int) -> int:
    """More batched steps than a correct pool of `members` in `slots` can take.

    While the queue lasts every slot steps a member (≤ members × max_steps / slots iterations), then
    the last members finish (≤ max_steps more). Clipped to int32.
    """
    b = max(1, min(int(slots), int(members)))
    return int(min((-(-int(members) // b) + 1) * int(max_steps), 2**31 - 1))


@traced_without_callbacks
def run_pool(
    queue: Params,
    valid,
    cycles,
    *,
    scene: Scene,
    solver: SolverConfig,
    samples: int,
    slots: int,
    figures,
    y0=None,
    budget=None,
    end_state: bool = False,
):
    """Solve every member of a queue with a fixed number of slots, refilled as members finish.

    Each member takes the steps a single [`solve_cycles`][tbsjax.solve_cycles] would. Pure and
    jit-able; Q and slots are static (shapes). Primal only.

    Args:
        queue: [`Params`][tbsjax.Params] with a leading axis Q, in the order to start them
            (costliest first keeps the batch full longest).
        valid: (Q,) bool; False marks padding (finished at once, no steps; its output
            row is garbage for the caller to drop).
        cycles: () revolutions per member (the last is observed).
        scene: the [`Scene`][tbsjax.Scene] (static).
        solver: the [`SolverConfig`][tbsjax.SolverConfig] (static).
        samples: saved samples over the last cycle (static).
        slots: members stepped together (static; at most Q are used).
        figures: ``RawSolution -> dict`` of per-member arrays: what the caller keeps.
        y0: (Q, n_states) start states (default: each member's centred start).
        budget: () int, traced: at most this many batched steps (default
            ``default_budget(Q, slots, max_steps)``, which a correct pool never
            reaches); members it stops get status ``BUDGET_EXHAUSTED`` (see the module
            docstring).
        end_state: static: also return each member's state at its end as
            ``out["y_end"]`` (Q, n_states), NaN unless it finished successfully.

    Returns:
        tuple: the figures with a leading axis Q in queue order, and stats:
        ``iterations`` (() steps of the batch), ``live`` (() Σ live slots over them,
        i.e. the members' steps) and ``harvests`` (() members harvested, Q unless the
        budget stopped the pool first).
    """
    q = jax.tree.leaves(queue)[0].shape[0]
    b = min(int(slots), q)
    max_steps = solver.max_steps
    budget = default_budget(q, b, max_steps) if budget is None else budget
    budget = jnp.asarray(budget, jnp.int32)
    rows = jnp.arange(b)
    take = lambda tree, i: jax.tree.map(lambda a: a[i], tree)  # noqa: E731

    def begin(j):
        sl = start(
            take(queue, j),
            j,
            cycles,
            scene=scene,
            solver=solver,
            samples=samples,
            y0=None if y0 is None else y0[j],
        )
        # padding: at its end already, so the next harvest frees the slot
        return eqx.tree_at(lambda s: s.motion.tprev, sl, jnp.where(valid[j], sl.motion.tprev, sl.t_end))

    def harvest_figures(sl, code, steps, accepted):
        raw = finish(sl.p, scene, sl.ts, sl.ys, sl.y_start, code, steps, accepted)
        out = figures(raw)
        if end_state:
            out = dict(out, y_end=jnp.where(code == SUCCESSFUL, sl.motion.y, jnp.nan))
        return out

    def member_figures(sl, stopped):
        """A harvested slot's figures; `stopped`: the budget ended it while it ran."""
        m = sl.motion
        code = jnp.where(stopped, BUDGET_EXHAUSTED, status(m, sl.t_end, max_steps))
        return harvest_figures(sl, code, m.steps, m.accepted)

    first = jax.vmap(begin)(rows.astype(jnp.int32))
    zero = jnp.zeros((), jnp.int32)
    # every row starts as "not started before the budget ran out" (0 steps, NaN figures);
    # a harvest overwrites it
    unstarted = harvest_figures(take(first, 0), jnp.asarray(BUDGET_EXHAUSTED, jnp.int32), zero, zero)
    out0 = jax.tree.map(lambda v: jnp.broadcast_to(v, (q,) + v.shape), unstarted)

    def harvest(sl, out, nxt, nh, fin):
        """Write the first finished slot's figures; start the next queued member there."""
        i = jnp.argmax(fin)
        done = take(sl, i)
        out = jax.tree.map(lambda o, v: o.at[done.member].set(v), out, member_figures(done, False))
        fresh = eqx.tree_at(lambda s: s.occupied, begin(jnp.minimum(nxt, q - 1)), nxt < q)
        sl = jax.tree.map(lambda a, v: a.at[i].set(v), sl, fresh)
        return sl, out, jnp.minimum(nxt + 1, q), nh + 1

    def finished(sl):
        return sl.occupied & ~running(sl.motion, sl.t_end, max_steps)

    def live_slots(sl):
        return sl.occupied & running(sl.motion, sl.t_end, max_steps)

    def stepping_phase(sl, iters, live_sum):
        """Step every live slot until some slot's member finishes or the budget is spent.

        This is the hot loop; its carry is the slots alone: carrying the output buffers
        and testing for a harvest in every step measured about as costly as the solve
        itself.
        """

        def body(z):
            sl, iters, live_sum = z
            live = live_slots(sl)
            sl = step_slots(sl, live, scene=scene, solver=solver)
            return sl, iters + 1, live_sum + jnp.sum(live).astype(jnp.int32)

        return jax.lax.while_loop(
            lambda z: jnp.any(live_slots(z[0])) & ~jnp.any(finished(z[0])) & (z[1] < budget),
            body,
            (sl, iters, live_sum),
        )

    def outer(c):
        sl, out, nxt, nh, iters, live_sum = c
        # harvest every finished slot (refilling each from the queue), then step; no member
        # is harvested twice, so at most q harvests whatever the slots hold
        sl, out, nxt, nh = jax.lax.while_loop(
            lambda z: jnp.any(finished(z[0])) & (z[3] < q),
            lambda z: harvest(*z, finished(z[0])),
            (sl, out, nxt, nh),
        )
        sl, iters, live_sum = stepping_phase(sl, iters, live_sum)
        return sl, out, nxt, nh, iters, live_sum

    sl, out, _, nh, iters, live_sum = jax.lax.while_loop(
        lambda c: jnp.any(c[0].occupied) & (c[3] < q) & (c[4] < budget),
        outer,
        (first, out0, jnp.asarray(b, jnp.int32), zero, zero, zero),
    )

    # the budget ran out (or a harvest bound was hit): every slot still occupied is
    # written with what it has — its own status if it finished, BUDGET_EXHAUSTED if not
    def cut(z):
        sl, out, nh = z
        i = jnp.argmax(sl.occupied)
        done = take(sl, i)
        stopped = running(done.motion, done.t_end, max_steps)
        out = jax.tree.map(lambda o, v: o.at[done.member].set(v), out, member_figures(done, stopped))
        return eqx.tree_at(lambda s: s.occupied, sl, sl.occupied.at[i].set(False)), out, nh + 1

    _, out, nh = jax.lax.while_loop(lambda z: jnp.any(z[0].occupied) & (z[2] < q), cut, (sl, out, nh))
    return out, {"iterations": iters, "live": live_sum, "harvests": nh}
