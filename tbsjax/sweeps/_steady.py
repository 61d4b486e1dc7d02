"""Settled behaviour of every member: ``sweep(..., steady="periodic")``.

A steady sweep's chunk runs in the same run phase as any sweep's (the store and
``--resume``, Dask workers, the progress bar, the chunk budget); inside the chunk
(``run_steady_chunk``), two batched paths:

1. **Settling in the pool.** The pool ([`run_pool`][tbsjax.solve.run_pool]) integrates one
   revolution of every unfinished member per *pass*, from where its previous revolution
   ended (the first from the paper's centred start), and returns that revolution's
   figures, its strobe samples (α and Md − Md0 at the revolution's start, crank angle
   θ10) and its end state. A member is **settled** with period p ≤ max_period when its
   state at the start of a revolution equals the one p revolutions earlier to
   ``settle_tol`` (max norm over the state, in units of ``state_scale``), for each of
   the last ``max(1, last − p + 1)`` revolutions, so the `last` revolutions reported
   repeat with period p. Its contraction per revolution (the ratio of successive
   one-revolution changes of the state) estimates its largest Floquet multiplier |m|.
2. **Newton, batched, only where settling does not pay.** A member still unsettled
   after ``settle_cycles`` revolutions, or earlier when its contraction is near 1
   (two successive ratios ≥ NEAR_ONE while its state moves by ≤ NEWTON_BASIN per
   revolution: settling to ``settle_tol`` would take tens of revolutions more), is shot:
   Newton on P^N (``jit(vmap(tbsjax.periodic_orbit_fixed))`` in batches of
   NEWTON_BATCH members) from its latest state, N = 1, then 2 … max_period, with the
   Floquet multipliers of the orbit it finds. A stable orbit is then observed for `last`
   revolutions in the pool. A member sent early whose Newton fails goes back to settling.

What is left (no stable orbit within the budget of revolutions: rattling, chaos, an
unstable orbit) is reported from its last `last` settling revolutions, labelled by
whether they repeat (``minimal_period``, to SETTLED_RTOL).

Every member's figures are the mean over its `last` reported revolutions (the spread,
max − min, beside them), its strobe samples those revolutions' (the bifurcation diagram's
points). Continuation from a neighbour's orbit is not used: a settled state is nearer
the orbit than a neighbour's (docs/sweeps.md), and members stay independent, so the
chunks are cut by cost like any sweep's and a chunk is reproducible on its own.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model._equations import state_scale
from ..model._params import Params
from ..model._scene import OBSERVABLES
from ..periodic import periodic_orbit_fixed
from ..solve._pool import default_budget, run_pool
from ..solve._simulate import BUDGET_EXHAUSTED, STATUS_NAMES, initial_y
from ._members import member_arrays, member_figures, shard_members

STEADY = ("settle", "periodic")
"""The allowed ``sweep(steady=...)`` values: simulate and observe the last cycles, or
find each member's settled motion (settled in the pool, shot where that does not pay)."""
#: how a member's steady state was found (the path it took), in chunk results as an index
PATHS = ("settled", "newton", "unsettled", "failed")
#: strobe samples of a shot orbit repeat to this (relative to their largest magnitude)
SHOT_RTOL = 1e-6
#: ... and of a member left unsettled, to call it periodic all the same
SETTLED_RTOL = 1e-4
#: a contraction per revolution at least this (twice running) is "near 1": shoot
NEAR_ONE = 0.8
#: ... once the state moves by at most this per revolution (scaled; Newton's basin is
#: ~1e-2 state scales, docs/periodic.md)
NEWTON_BASIN = 1e-2
#: revolutions of a period-p motion differ by more than this × settle_tol (p > 1)
DISTINCT = 100.0
#: members per batched Newton solve (a static shape: padded with copies)
NEWTON_BATCH = 8


@dataclass(frozen=True)
class SteadySettings:
    """The options of a steady sweep (see the module docstring); hashable and static.

    Attributes:
        last: revolutions reported per member (figures: their mean and spread).
        max_period: the longest period, in revolutions, settled or shot.
        settle_cycles: revolutions of settling before a member is shot.
        settle_tol: settled when the state repeats to this, max norm in state scales.
        max_newton: Newton iterations per try (one try per period N).
    """

    last: int = 2
    max_period: int = 4
    settle_cycles: int = 20
    settle_tol: float = 1e-4
    max_newton: int = 10

    def check(self) -> SteadySettings:
        for name, lo, hi in (
            ("last", 1, 1000),
            ("max_period", 1, 64),
            ("settle_cycles", 1, 10_000),
            ("max_newton", 1, 1000),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise InputError(f"{name}: must be an integer in [{lo}, {hi}], got {v!r}")
        if self.settle_cycles < self.last + 1:
            raise InputError(
                f"settle_cycles: must be at least last + 1 = {self.last + 1} (the reported "
                f"revolutions follow the first), got {self.settle_cycles}"
            )
        tol = self.settle_tol
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 1e-12 <= tol <= 1.0:
            raise InputError(f"settle_tol: must be a number in [1e-12, 1], got {tol!r}")
        return SteadySettings(
            int(self.last), int(self.max_period), int(self.settle_cycles), float(tol), int(self.max_newton)
        )


def period_label(n: int) -> str:
    return "periodic" if n == 1 else (f"period-{n}" if n > 1 else "not periodic")


def minimal_period(strobe_alpha, strobe_dev, max_period: int, rtol: float, found: int = 0) -> int:
    """The smallest period p ≤ max_period of the observed revolutions; 0 when none.

    p is a divisor of `found` when an orbit of `found` revolutions was shot, with
    x[j + p] = x[j] for every observed revolution j, for α and
    Md − Md0 at the strobe angle, to rtol of their largest magnitude; 0 when none
    (or when fewer than 2p revolutions were observed to tell).
    """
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


def settled_period(counts: np.ndarray, last: int) -> np.ndarray:
    """(M,) the smallest period p whose repeat test has held long enough; 0 if none.

    Held for the last max(1, last − p + 1) revolutions running (counts (M, max_period + 1): column p the
    run length of revolutions whose start state equals the one p earlier); 0 if none.
    """
    out = np.zeros(counts.shape[0], np.int64)
    for p in range(counts.shape[1] - 1, 0, -1):  # the smallest wins
        out = np.where(counts[:, p] >= max(1, last - p + 1), p, out)
    return out


def revolution_figures(raw) -> dict:
    """The pool's per-revolution output: the sweep's figures and the strobe samples."""
    figs = member_figures(raw)
    obs = raw.observables
    figs["strobe_alpha"] = obs["alpha"][0]
    figs["strobe_Md_dev"] = obs["Md"][0] - obs["Md0"][0]
    return figs


#: per-revolution figures kept for the last `last` revolutions of every member
_RING = (
    "delta_alpha",
    "eta_Md",
    "max_abs_y3_ddot",
    "max_contact_force",
    "contact_fraction",
    "strobe_alpha",
    "strobe_Md_dev",
)

_COMPILED: dict = {}


def _compiled(key, build, *args):
    """(executable, compile seconds) of build() lowered for args, once per process."""
    fn = _COMPILED.get(key)
    if fn is not None:
        return fn, 0.0
    t0 = time.perf_counter()
    fn = build().lower(*args).compile()
    _COMPILED[key] = fn
    return fn, time.perf_counter() - t0


def _pass_function(mesh, *, scene, solver, samples, slots):
    """jit(shard_map(run_pool)) of one revolution from given states, with end states."""

    def run(p, valid, y0, budget):
        out, stats = run_pool(
            p,
            valid,
            1.0,
            scene=scene,
            solver=solver,
            samples=samples,
            slots=slots,
            figures=revolution_figures,
            y0=y0,
            budget=budget[0],
            end_state=True,
        )
        return out, jax.tree.map(lambda x: x[None], stats)  # (1,) per device

    return shard_members(mesh, solver, run, 4)


def _newton_function(*, scene, solver, period, max_newton):
    return jax.jit(
        jax.vmap(
            functools.partial(
                periodic_orbit_fixed, period=period, scene=scene, solver=solver, max_newton=max_newton
            )
        )
    )


@functools.cache
def _member_setup(scene):
    """jit: Params batch -> (centred start states (M, n), state scales (M, n))."""
    return jax.jit(jax.vmap(lambda p: (initial_y(p, scene), state_scale(scene, p))))


class _Chunk:
    """The bookkeeping of one steady chunk (numpy, (Q, ...) in slot order)."""

    SETTLE, OBSERVE, NEWTON, DONE = range(4)

    def __init__(self, spec, valid, y0, scale):
        st = spec.steady
        q, n = y0.shape
        self.st, self.q = st, q
        self.scale = scale
        self.y = y0.copy()
        self.mode = np.where(valid, self.SETTLE, self.DONE)
        self.path = np.full(q, PATHS.index("failed"))
        self.revs = np.zeros(q, np.int64)  # revolutions of settling done
        self.observed = np.zeros(q, np.int64)  # revolutions in the ring since its reset
        self.ring: dict[str, np.ndarray] = {}  # name -> (Q, last, ...), from the first record
        # start states of the last max_period + 1 revolutions; column -1 the latest
        self.starts = np.full((q, st.max_period + 1, n), np.nan)
        self.starts[:, -1] = y0
        self.counts = np.zeros((q, st.max_period + 1), np.int64)
        self.change = np.full((q, 4), np.nan)  # the last four one-revolution changes
        self.contraction = np.full(q, np.nan)
        self.early_ok = np.ones(q, bool)  # may still be shot before settle_cycles
        self.period = np.zeros(q, np.int64)
        self.shot_period = np.zeros(q, np.int64)
        self.newton_next = np.ones(q, np.int64)
        self.max_multiplier = np.full(q, np.nan)
        self.orbit_status = np.full(q, -1, np.int64)
        self.newton_iterations = np.zeros(q, np.int64)
        self.steps = np.zeros(q, np.int64)
        self.rejected = np.zeros(q, np.int64)
        self.status = np.zeros(q, np.int64)

    def record(self, rows, figs):
        """Put one revolution's figures of `rows` into their rings."""
        if not self.ring:
            self.ring = {k: np.full((self.q, self.st.last) + np.shape(figs[k])[1:], np.nan) for k in _RING}
        slot = self.observed[rows] % self.st.last
        for k in _RING:
            self.ring[k][rows, slot] = figs[k][rows]
        self.observed[rows] += 1

    def after_pass(self, figs):
        """Book a pass of every member in SETTLE or OBSERVE mode."""
        st = self.st
        ran = (self.mode == self.SETTLE) | (self.mode == self.OBSERVE)
        self.steps[ran] += figs["steps"][ran]
        self.rejected[ran] += figs["rejected_steps"][ran]
        bad = ran & ~figs["ok"]
        self.status[bad] = figs["status"][bad]
        self.mode[bad], self.path[bad] = self.DONE, PATHS.index("failed")
        ok = ran & figs["ok"]
        self.record(np.flatnonzero(ok), figs)
        self.y[ok] = figs["y_end"][ok]
        # observing a shot orbit: done after `last` revolutions
        obs = ok & (self.mode == self.OBSERVE)
        done = obs & (self.observed >= st.last)
        self.mode[done], self.path[done] = self.DONE, PATHS.index("newton")
        # settling: the start states, the repeat tests and the contraction
        sett = ok & (self.mode == self.SETTLE)
        self.revs[sett] += 1
        self.starts[sett] = np.roll(self.starts[sett], -1, axis=1)
        self.starts[sett, -1] = self.y[sett]
        d = {
            p: np.max(np.abs(self.starts[:, -1] - self.starts[:, -1 - p]) / self.scale, axis=-1)
            for p in range(1, st.max_period + 1)
        }
        for p in range(1, st.max_period + 1):
            same = d[p] <= st.settle_tol  # NaN (too few revolutions yet) is not
            # a period p > 1 only where its revolutions differ clearly: near a period
            # doubling (m ≈ −1) a period-1 orbit's transient alternates, so p = 2 would
            # repeat long before p = 1 (it settles on, or is shot)
            for q in range(1, p):
                if p % q == 0:
                    same &= d[q] > DISTINCT * st.settle_tol
            self.counts[sett, p] = np.where(same[sett], self.counts[sett, p] + 1, 0)
            if p == 1:
                self.change[sett] = np.roll(self.change[sett], -1, axis=1)
                self.change[sett, -1] = d[1][sett]
                # the contraction as the change first drops below settle_tol: the mean
                # ratio over the last three revolutions (a complex pair of multipliers
                # turns the change, so one ratio scatters), above the map's noise floor
                first = sett & (self.counts[:, 1] == 1)
                with np.errstate(invalid="ignore", divide="ignore"):
                    self.contraction[first] = (self.change[first, -1] / self.change[first, 0]) ** (1 / 3)
        period = settled_period(self.counts, st.last)
        settled = sett & (period > 0)
        self.mode[settled], self.path[settled] = self.DONE, PATHS.index("settled")
        self.period[settled] = period[settled]
        # not settled: shoot at the cap, or early when the contraction is near 1
        left = sett & ~settled
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = self.change[:, -2:] / self.change[:, -3:-1]
        near_one = np.all((ratio >= NEAR_ONE) & (ratio < 1.0), axis=1) & (self.change[:, -1] <= NEWTON_BASIN)
        shoot = left & ((self.revs >= st.settle_cycles) | (near_one & self.early_ok))
        self.mode[shoot] = self.NEWTON
        self.newton_next[shoot] = 1

    def after_newton(self, rows, period, orbit):
        """Book a batched Newton try of period `period` for `rows`."""
        ok = np.asarray(orbit.ok)
        self.orbit_status[rows] = np.asarray(orbit.status)
        self.newton_iterations[rows] += np.asarray(orbit.newton_iterations)
        found = rows[ok]
        self.y[found] = np.asarray(orbit.y0)[ok]
        self.shot_period[found] = period
        self.max_multiplier[found] = np.asarray(jnp.max(jnp.abs(orbit.multipliers), axis=-1))[ok]
        self.mode[found], self.observed[found] = self.OBSERVE, 0
        for k in _RING:  # the orbit's own revolutions replace the settling ones
            self.ring[k][found] = np.nan
        failed = rows[~ok]
        more = failed[self.newton_next[failed] < self.st.max_period]  # try the next period
        self.newton_next[more] += 1
        out = np.setdiff1d(failed, more)
        back = out[(self.revs[out] < self.st.settle_cycles) & self.early_ok[out]]
        self.mode[back], self.early_ok[back] = self.SETTLE, False  # shot too early: settle on
        given_up = np.setdiff1d(out, back)
        self.mode[given_up], self.path[given_up] = self.DONE, PATHS.index("unsettled")

    def result(self) -> dict:
        """The chunk's figures (Q, ...) in slot order."""
        st, q = self.st, self.q
        order = (self.observed[:, None] + np.arange(st.last)) % st.last  # oldest first
        ring = {
            k: np.take_along_axis(v, order.reshape(order.shape + (1,) * (v.ndim - 2)), 1)
            for k, v in self.ring.items()
        }
        good = self.path != PATHS.index("failed")
        nan = np.where(good, 1.0, np.nan)
        per = ring["delta_alpha"]
        period = self.period.copy()
        for i in range(q):
            if self.path[i] == PATHS.index("newton"):
                period[i] = minimal_period(
                    ring["strobe_alpha"][i],
                    ring["strobe_Md_dev"][i],
                    st.max_period,
                    SHOT_RTOL,
                    self.shot_period[i],
                )
            elif self.path[i] == PATHS.index("unsettled"):
                period[i] = minimal_period(
                    ring["strobe_alpha"][i], ring["strobe_Md_dev"][i], st.max_period, SETTLED_RTOL
                )
        status = np.where(good, 0, self.status)
        return {
            "delta_alpha": per.mean(1) * nan,
            "eta_Md": ring["eta_Md"].mean(1) * nan,
            "max_abs_y3_ddot": ring["max_abs_y3_ddot"].max(1) * nan,
            "max_contact_force": ring["max_contact_force"].max(1) * nan,
            "contact_fraction": ring["contact_fraction"].mean(1) * nan[:, None],
            "steps": self.steps,
            "rejected_steps": self.rejected,
            "status": status.astype(np.int32),
            "ok": good,
            "traces": {},
            "steady": {
                "period": np.where(good, period, 0),
                "path": self.path,
                "max_multiplier": self.max_multiplier,
                "orbit_status": self.orbit_status,
                "newton_iterations": self.newton_iterations,
                "revolutions": self.revs,
                "contraction": np.where(good, self.contraction, np.nan),
                "delta_alpha_spread": np.ptp(per, axis=1) * nan,
                "eta_Md_spread": np.ptp(ring["eta_Md"], axis=1) * nan,
                "strobe_alpha": ring["strobe_alpha"] * nan[:, None],
                "strobe_Md_dev": ring["strobe_Md_dev"] * nan[:, None],
            },
        }


def run_steady_chunk(spec, mesh, fields_chunk: dict, valid) -> dict:
    """Solve one chunk of a steady sweep (see the module docstring).

    Returns {figure: (chunk, ...) numpy} in slot order, with "steady" (the steady columns), "_capacity" (the
    pool's slot-steps over every pass) and "_compile_s". Deterministic: the same chunk
    gives the same bits in any process (the store's --resume relies on it).
    """
    st, scene, solver = spec.steady, spec.scene, spec.solver
    valid = np.asarray(valid, bool)
    n_dev = mesh.devices.size
    per_dev = spec.chunk // n_dev
    p_host = Params(**{k: jnp.asarray(v) for k, v in fields_chunk.items()})
    y0, scale = (np.asarray(a) for a in _member_setup(scene)(p_host))
    box = _Chunk(spec, valid, y0, scale)
    devices = tuple(mesh.devices.flat)
    per_pass = default_budget(per_dev, spec.slots or 1, solver.max_steps)
    left = np.full(n_dev, spec.budget if spec.budget is not None else per_pass, np.int64)
    compile_s, capacity = 0.0, 0

    def one_pass():
        nonlocal compile_s, capacity
        run = (box.mode == box.SETTLE) | (box.mode == box.OBSERVE)
        budget = np.minimum(left, 2**31 - 1).astype(np.int32)
        args = member_arrays(mesh, p_host, run, box.y, budget)
        key = ("pass", scene, solver, spec.samples, spec.chunk, spec.slots, devices)
        fn, c = _compiled(
            key,
            lambda: _pass_function(mesh, scene=scene, solver=solver, samples=spec.samples, slots=spec.slots),
            *args,
        )
        compile_s += c
        figs, stats = jax.tree.map(np.asarray, jax.block_until_ready(fn(*args)))
        iters = stats["iterations"].reshape(-1)
        capacity += int(iters.sum()) * int(spec.slots)
        if spec.budget is not None:  # each device's own steps (one count when XLA partitions)
            left[:] = np.maximum(left - (iters if iters.size == n_dev else iters.sum()), 0)
        box.after_pass(figs)

    # the orbit search computes no observables: with the default outputs its compiled
    # Newton is the one tbsjax.periodic_orbit(p) uses
    scene_orbit = scene.replace(outputs=OBSERVABLES)

    def newton():
        nonlocal compile_s
        while np.any(box.mode == box.NEWTON):
            rows_all = np.flatnonzero(box.mode == box.NEWTON)
            period = int(box.newton_next[rows_all].min())
            rows_all = rows_all[box.newton_next[rows_all] == period]
            for lo in range(0, rows_all.size, NEWTON_BATCH):
                rows = rows_all[lo : lo + NEWTON_BATCH]
                # a vmapped Newton computes every lane: pad to the next power of two
                # (at most log2(NEWTON_BATCH) + 1 shapes to compile), not to a full batch
                batch = 1 << (rows.size - 1).bit_length()
                take = np.concatenate([rows, np.full(batch - rows.size, rows[-1])])
                p_b = jax.tree.map(lambda a: a[take], p_host)
                y_b = box.y[take]
                key = ("newton", scene_orbit, solver, period, st.max_newton, batch)
                fn, c = _compiled(
                    key,
                    lambda: _newton_function(
                        scene=scene_orbit, solver=solver, period=period, max_newton=st.max_newton
                    ),
                    p_b,
                    y_b,
                )
                compile_s += c
                orbit = jax.tree.map(np.asarray, fn(p_b, y_b))
                orbit = jax.tree.map(lambda a: a[: rows.size], orbit)
                box.after_newton(rows, period, orbit)

    # every member settles one revolution per pass; each pass is bounded by the pool's
    # budget, and a member takes at most settle_cycles + last passes (+ last once shot)
    for _ in range(2 * st.settle_cycles + 2 * st.last + 2):
        if not np.any((box.mode == box.SETTLE) | (box.mode == box.OBSERVE)):
            break
        one_pass()
        newton()
    stuck = (box.mode == box.SETTLE) | (box.mode == box.OBSERVE) | (box.mode == box.NEWTON)
    box.mode[stuck], box.status[stuck], box.path[stuck] = box.DONE, BUDGET_EXHAUSTED, PATHS.index("failed")
    res = box.result()
    res["_capacity"] = np.asarray(capacity, np.int64)
    res["_compile_s"] = np.asarray(compile_s)
    return res


def orbit_status_names(codes) -> np.ndarray:
    """STATUS_NAMES of the last Newton try's status codes ('' where Newton was not tried)."""
    return np.array([STATUS_NAMES.get(int(c), "") if c >= 0 else "" for c in codes], dtype=object)
