"""The periodic model of a quasi-steady record, on `tbsjax.periodic`.

A quasi-steady record starts at an unknown state of the settled motion. Its model is
the **periodic orbit** of the mechanism at the record's clearance and speed, with
t = 0 at the crank angle of the record's first sample, sampled at the record's crank
angles over all its cycles (a period-1 orbit: one revolution is solved, every sample
is a phase of it), passed through the record's sensor chain (a filter's state is
periodic too: `identify.records.measure` runs over one preceding revolution first)
and compared channel by channel: r = (measured − model)/σ.

Derivatives without ``jax.jacfwd`` of Newton: the orbit y*(z) is tracked from the
previous evaluation's (warm start moved by dy*/dz Δz, then chord steps with the last
monodromy Φ; when they stall, a fresh Φ and ∂P/∂z from one solve with n + 2 tangents at
a looser tolerance, then chord steps again); dy*/dz = (I − Φ)⁻¹ ∂P/∂z (implicit
function theorem) is kept by chord steps on the tangent's own periodicity; the sampled
orbit's derivative is one solve from y* with the two tangents (dy*/dz_k, e_k)
([`tbsjax.periodic.flow_with_tangents`][tbsjax.periodic.flow_with_tangents]). The first orbit starts from a settled
state (the start scan's, `PeriodicRecordModel.scan_residuals`, or the nominal
start after a few revolutions). Records that do not repeat are fitted by
the statistics of their cycles instead (`identify.models`).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import PeriodicOrbit, SolverConfig, stored_jit
from tbsjax.model import observe, state_scale
from tbsjax.periodic import (
    default_tol,
    flow,
    flow_with_tangents,
    monodromy,
    periodic_orbit_fixed,
    settle,
    shooting_orbit_fixed,
)
from tbsjax.solve import initial_y

from ..coords import params_at, tangent_directions
from ..records import CHANNELS
from ._free import LOCAL, FreeSet, local_bounds
from ._protocol import RecordModel, check_whole
from ._runup import tighter
from ._steady_record import OrbitState, SteadyConfig, SteadyRecord, bind

__all__ = ["PeriodicRecordModel", "orbit_tol"]

#: chord iterations at most before a fresh monodromy
MAX_CHORD = 10
#: the monodromy Φ and ∂P/∂z are solved at this many times the model's tolerance: Φ only
#: preconditions the chord (its rate is ~ the error of Φ, 1e-3 is plenty) and ∂P/∂z only
#: starts dy*/dz, which the tangent passes correct on the accurate solve; the Floquet
#: multipliers are reported to 4 decimals. A solve with 8 tangents costs 10–17 plain
#: revolutions at the model's tolerance, ~2.5× fewer steps at 100× it.
MONODROMY_LOOSER = 100.0
SETTLE_CYCLES = 5
SETTLE_MORE = 25  # a second try after SETTLE_CYCLES + this
#: the start scan settles each point this many revolutions from its neighbour's state
#: (settling contracts the offset ~4× per revolution at |m| ≤ 0.25), and at most
#: SCAN_SETTLE_MAX while the state still moves by more than SCAN_SETTLED (scaled) per
#: revolution: the scan ranks losses that differ by factors, it needs no orbit to 1e-8
SCAN_SETTLE = 4
SCAN_SETTLE_MAX = 16
SCAN_SETTLED = 1e-3
#: the orbit tolerance (scaled state, max norm; accepted at 10×) of a period-N ≥ 2 orbit.
#: Where the motion repeats only every N revolutions it rattles, and the revolution map
#: is noisy at the impacts: at 0.13 mm, 429 rpm (Tsit5 1e-7) moving the start by 1e-10
#: moves P by 4e-4–2.4e-3, and shooting stalls at 5e-4–2.5e-3 (1e-9 does no better).
#: 1e-2 of the state scales moves α by < 2 % of the stand-ins' α noise.
MULTI_TOL = 1e-3
#: revolutions settled before the period-N orbit is shot, and more on a second try:
#: from 20 revolutions after the centred start shooting did not converge at 0.13 mm,
#: 429 rpm (residual 0.12 after 30 iterations); from 60 it did in 6
SHOOT_SETTLE = (40, 40)
SHOOT_ITER = 30
#: a period-N ≥ 2 orbit is accepted when a deviation from it grows at most this much over
#: the record (|m|max^(revolutions/N)): a record can follow an unstable orbit that far.
#: The stand-in data/qs_130um_429rpm follows its period-2 orbit at the truth, |m| 1.65
#: per two revolutions (×2.7 over its 4 revolutions), at χ²/n 1.08 (35 on the other
#: branch of the orbit)
MAX_GROWTH = 10.0


def _solve_params(base, z, fields):
    """Params at z = (z_K, z_D, u_1 … u_L): K, μ from (z_K, z_D), each of `fields` at base + u·scale."""
    p = params_at(base, z[:2])
    return p.replace(**{f: getattr(base, f) + z[2 + i] * scale for i, (f, scale) in enumerate(fields)})


def _solve_directions(z, fields):
    """The model coordinates' axes as directions in Params (column k = ∂θ/∂z_k)."""
    m = 2 + len(fields)
    pad = [jnp.zeros(len(fields))]
    out = {k: jnp.concatenate([v, *pad]) for k, v in tangent_directions(z[:2]).items()}
    for i, (f, scale) in enumerate(fields):
        out[f] = jnp.zeros(m).at[2 + i].set(scale)
    return out


@functools.cache
def _compiled(cfg: SteadyConfig, period: int = 1, fields: tuple = ()):
    """The compiled pieces of the periodic model for one configuration, period N (revolutions) and fields.

    The free Params fields beside K and μ: ((field, SI per unit), …). Shared by all
    records; changing K, μ, clearance, speed, phase or data never recompiles.
    """
    kw = dict(scene=cfg.scene, solver=cfg.solver)
    params_of = functools.partial(_solve_params, fields=fields)
    directions = functools.partial(_solve_directions, fields=fields)

    def observables(p, ts, ys):
        obs = jax.vmap(lambda t, y: observe(t, y, p, cfg.scene))(ts, ys)
        return jnp.stack([obs[c] for c in CHANNELS])  # (3, P)

    def sample(base, z, y0, save_ts):
        """Observables (3, P) at save_ts (sorted, < N·T) on the N revolutions from y0, y(N·T), status."""
        p = params_of(base, z)
        ts = jnp.concatenate([save_ts, period * p.period[None]])
        ys, status = flow(p, y0, ts, **kw)
        return observables(p, save_ts, ys[:-1]), ys[-1], status

    def sample_tangent(base, z, y0, dy0, save_ts):
        """As sample, with derivatives along the tangents (dy0[:, k], e_k), k < m = len(z).

        Returns observables (3, P), their derivatives (3, P, m), y(N·T), dy(N·T) (n, m),
        status.
        """
        p = params_of(base, z)
        ts = jnp.concatenate([save_ts, period * p.period[None]])
        dtheta = directions(z)
        ys, dys, status = flow_with_tangents(p, y0, ts, dy0.T, dtheta, **kw)
        theta = {k: getattr(p, k) for k in dtheta}

        def obs_of(yy, th):
            return observables(p.replace(**th), save_ts, yy)

        dobs = jax.vmap(
            lambda dy, dth: jax.jvp(obs_of, (ys[:-1], theta), (dy, dth))[1], in_axes=(1, 0), out_axes=-1
        )(dys[:-1], dtheta)
        return obs_of(ys[:-1], theta), dobs, ys[-1], dys[-1].T, status

    loose = dataclasses.replace(
        cfg.solver, rtol=cfg.solver.rtol * MONODROMY_LOOSER, atol=cfg.solver.atol * MONODROMY_LOOSER
    )

    def period_map(base, z, y0):
        """Φ = ∂P^N/∂y0 (n, n), ∂P^N/∂z (n, m) at y0, P^N(y0) of that solve, status.

        One solve with n + m tangents, at MONODROMY_LOOSER × the tolerance.
        """
        return monodromy(params_of(base, z), y0, directions(z), period=period, scene=cfg.scene, solver=loose)

    def settle_from(base, z, y0, cycles):
        """The state after `cycles` revolutions from y0 (plain simulation), and the status."""
        return settle(params_of(base, z), y0, cycles, **kw)

    # kept on disk: a later process skips their tracing (5.8 s of the README fit's 7.4 s)
    sample, sample_tangent, period_map, settle_from = (
        stored_jit(f, name=f"identify-{f.__name__}", static=(cfg, period, fields))
        for f in (sample, sample_tangent, period_map, settle_from)
    )
    tol = orbit_tol(cfg.solver, period)
    shoot = jax.jit(functools.partial(shooting_orbit_fixed, tol=tol, max_iter=SHOOT_ITER, **kw))
    chord_fn = functools.partial(
        periodic_orbit_fixed,
        period=period,
        tol=tol,
        max_newton=MAX_CHORD,
        method="chord",
        multipliers=False,
        **kw,
    )
    chord = stored_jit(chord_fn, name="identify-chord", static=(cfg, period), output=PeriodicOrbit)
    return sample, sample_tangent, period_map, chord, settle_from, params_of, shoot


def orbit_tol(solver: SolverConfig, period: int) -> float:
    """The orbit's tolerance (scaled state): the solver's default for period 1, ≥ MULTI_TOL for N ≥ 2."""
    tol = default_tol(solver)
    return tol if period == 1 else max(tol, MULTI_TOL)


class PeriodicRecordModel(RecordModel):
    """The periodic model of one record.

    Orbit tracking (warm starts, chord/Newton), residuals and the Jacobian by the
    implicit function theorem.

    Args:
        record: the record's phases (`SteadyRecord`).
        cfg: the static configuration.
        reason: why the record is fitted pointwise (printed with the fit).
        spread: its cycle-to-cycle spread (identify.models.cycle_spread).
        free: the per-record parameters it fits beside K and μ (identify.models; None: none).
    """

    method = "periodic"

    def __init__(
        self,
        record: SteadyRecord,
        cfg: SteadyConfig = SteadyConfig(),
        reason: str = "",
        spread=None,
        free: FreeSet | None = None,
    ):
        bind(self, record, cfg, reason, spread)
        self.tol = orbit_tol(cfg.solver, record.period)
        self.scale = np.asarray(state_scale(cfg.scene, record.base))
        self.state: OrbitState | None = None
        self.stats = {"revolutions": 0, "newton": 0, "tangent_solves": 0}
        self.N = record.period
        # per-record parameters: those the solve sees first, then the channels' (model z
        # = (z_K, z_D, solve's …, channels' …))
        self.free = free or FreeSet()
        local = self.free.local
        solve = tuple(n for n in local if LOCAL[n].kind == "params")
        self.local = solve + tuple(n for n in local if LOCAL[n].kind != "params")
        self.ms = 2 + len(solve)
        fields = tuple((LOCAL[n].field, LOCAL[n].scale) for n in solve)
        (
            self._sample,
            self._sample_tangent,
            self._period_map,
            self._chord,
            self._settle,
            self._params_of,
            self._shoot,
        ) = _compiled(cfg, self.N, fields)
        span = float(record.trace.t[-1] - record.trace.t[0])
        self.revolutions = max(1.0, span / record.period_s)
        self.scan_y: np.ndarray | None = None

    # the orbit ----------------------------------------------------------------------------
    def _full(self, z) -> np.ndarray:
        """The full z (2 + len(local),): a (z_K, z_D) alone has its per-record parameters as stated."""
        z = np.asarray(z, float)
        return np.concatenate([z, np.zeros(2 + len(self.local) - z.size)]) if z.size == 2 else z

    def local_bounds(self):
        return local_bounds(self.free, self.local, float(self.steady.base.r0))

    def local_values(self, z) -> dict:
        """{name: SI value} of the per-record parameters at model coordinates z.

        Args:
            z: (2 + len(local),) model coordinates, or (2,) (z_K, z_D) alone.

        Returns:
            dict: {per-record parameter name: SI value}.
        """
        u = self._full(z)[2:]
        stated = {"r0": float(self.steady.base.r0)}
        return {n: LOCAL[n].value(stated.get(n, 0.0), float(u[i])) for i, n in enumerate(self.local)}

    def _zs(self, z):
        """The coordinates the solve sees (z_K, z_D, r0's …), traced-ready."""
        return jnp.asarray(self._full(z)[: self.ms])

    def _params(self, z):
        return self._params_of(self.steady.base, self._zs(z))

    def _settled(self, z, y, cycles):
        """The state `cycles` revolutions after y (None if the solve fails)."""
        y1, status = self._settle(self.steady.base, self._zs(z), jnp.asarray(y), float(cycles))
        self.stats["revolutions"] += int(cycles)
        return np.asarray(y1) if int(status) == 0 else None

    def _fresh(self, z, y, iterations=0, judged=False):
        """The orbit from a settled state y, and its state with dy*/dz.

        Φ and ∂P/∂z at y (one solve with n + m tangents), then chord iterations with
        that Φ (Newton's first step, then chord: one plain revolution per iteration);
        the state with dy*/dz = (I − Φ)⁻¹ ∂P/∂z.
        y0, or None when the chord does not converge or the multipliers are not
        accepted (`accepts`; `judged`: already judged on an accurate monodromy —
        this Φ, at MONODROMY_LOOSER × the tolerance, only preconditions: on a rattling
        period-2 orbit it put |m| at 12–19 where the model's tolerance gives 1.4).
        """
        zj, base = self._zs(z), self.steady.base
        _, Phi, dP_dz, status = self._period_map(base, zj, jnp.asarray(y))
        self.stats["tangent_solves"] += 1
        self.stats["newton"] += 1
        if int(status) != 0:
            return None
        Phi, dP_dz = np.asarray(Phi), np.asarray(dP_dz)
        # a solve can end with status 0 and tangents that overflowed (a settled state
        # far from any orbit): no orbit here, and eigvals would raise on them
        if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(dP_dz))):
            return None
        mult = np.linalg.eigvals(Phi)
        mult = mult[np.argsort(-np.abs(mult))]
        if not (judged or self.accepts(mult)):
            return None
        orb = self._chord(self._params(z), jnp.asarray(y), monodromy_guess=jnp.asarray(Phi))
        self.stats["revolutions"] += int(orb.newton_iterations)
        if not bool(orb.ok):
            return None
        y = np.asarray(orb.y0)
        D = np.linalg.solve(np.eye(len(y)) - Phi, dP_dz)
        self.state = OrbitState(np.asarray(zj), y, D, Phi, mult, iterations + int(orb.newton_iterations))
        return y

    def accepts(self, multipliers) -> bool:
        """Whether an orbit with these Floquet multipliers models the record.

        A stable one always; a period-N ≥ 2 orbit also when a deviation from it grows at
        most MAX_GROWTH× over the record's revolutions (a record can shadow it that far).

        Args:
            multipliers: (n,) the orbit's Floquet multipliers (complex).

        Returns:
            bool: whether the orbit is accepted.
        """
        m = float(np.max(np.abs(multipliers)))
        if m < 1.0:
            return True
        return self.N > 1 and m ** (self.revolutions / self.N) <= MAX_GROWTH

    def _cost(self, z, y) -> float:
        """½‖r‖² of the motion from y over the record (inf when the solve fails)."""
        obs, _, status = self._sample(self.steady.base, self._zs(z), jnp.asarray(y), self.steady.save_ts)
        self.stats["revolutions"] += self.N
        if int(status) != 0:
            return math.inf
        r = self._weighted(obs, z)[self.used()]
        return float(0.5 * np.sum(r**2))

    def _branch(self, z, states) -> np.ndarray:
        """Of a period-N motion's N consecutive revolution states, the one that starts the record.

        The record's first revolution may be any of the orbit's N.
        """
        costs = [self._cost(z, s) for s in states]
        return np.asarray(states[int(np.argmin(costs))])

    def _consecutive(self, z, y):
        """(N, n) the states after 0, 1, …, N − 1 revolutions from y (None on failure)."""
        out = [np.asarray(y)]
        for _ in range(self.N - 1):
            nxt = self._settled(z, out[-1], 1)
            if nxt is None:
                return None
            out.append(nxt)
        return np.stack(out)

    def _first_orbit_shooting(self, z, y):
        """A period-N ≥ 2 orbit by multiple shooting (tbsjax.periodic).

        From N consecutive states of the motion settled from y, on the branch that starts
        the record, then `_fresh` there (its Φ, dy*/dz).
        """
        for extra in SHOOT_SETTLE:
            y = self._settled(z, y, extra)
            S = None if y is None else self._consecutive(z, y)
            if S is None:
                return None
            orb = self._shoot(self._params(z), jnp.asarray(S))
            self.stats["newton"] += int(orb.iterations)
            self.stats["revolutions"] += int(orb.iterations) * self.N * 2
            if int(orb.status) in (0, tbsjax.solve.UNSTABLE) and self.accepts(np.asarray(orb.multipliers)):
                found = self._fresh(z, self._branch(z, np.asarray(orb.states)), judged=True)
                if found is not None:
                    self.state.multipliers = np.asarray(orb.multipliers)
                    return found
            y = np.asarray(orb.states[0]) if np.all(np.isfinite(orb.states)) else y
        return None

    def _first_orbit(self, z, y=None):
        """The orbit from y after SETTLE_CYCLES revolutions, then after SETTLE_MORE more if that fails.

        y defaults to the scan's state, else the nominal start.
        """
        if y is None:
            y = (
                self.scan_y
                if self.scan_y is not None
                else np.asarray(initial_y(self._params(z), self.cfg.scene))
            )
        if self.N > 1:
            return self._first_orbit_shooting(z, y)
        cycles = 1 if y is self.scan_y else SETTLE_CYCLES
        for extra in (cycles, SETTLE_MORE):
            y = self._settled(z, y, extra)
            if y is None:
                return None
            found = self._fresh(z, y)
            if found is not None:
                return found
        return None

    def orbit(self, z):
        """y*(z) by chord iterations from the warm start, falling back to a fresh monodromy.

        Args:
            z: (2 + len(local),) model coordinates, or (2,) (z_K, z_D) alone.

        Returns:
            np.ndarray | None: y0 (n,), the orbit's state at t = 0, or None when no stable
            (or accepted) orbit is found.
        """
        z = np.asarray(z, float)
        st = self.state
        if st is None:
            return self._first_orbit(z)
        zs = np.asarray(self._zs(z))
        y = st.y0 + (st.dy0_dz @ (zs - st.z) if st.dy0_dz is not None else 0.0)
        orb = self._chord(self._params(z), jnp.asarray(y), monodromy_guess=jnp.asarray(st.monodromy))
        iterations = int(orb.newton_iterations)
        self.stats["revolutions"] += iterations
        if bool(orb.ok):
            y = np.asarray(orb.y0)
            self.state = OrbitState(zs, y, st.dy0_dz, st.monodromy, st.multipliers, iterations)
            return y
        # the chord stalled (or the solver failed): a fresh monodromy where it stopped
        stalled = int(orb.status) == tbsjax.solve.NOT_CONVERGED
        found = self._fresh(z, np.asarray(orb.y0) if stalled else st.y0, iterations, judged=self.N > 1)
        return found if found is not None else self._first_orbit(z, st.y0)

    def scan_residuals(self, z):
        """Residuals at z from a settled state instead of the orbit (the start scan's ranking).

        From the previous scan point's state (or the nominal start), SCAN_SETTLE
        revolutions, more while the state still moves; the state is kept for the next
        point and for the first orbit after the scan.

        Args:
            z: (2 + len(local),) model coordinates, or (2,) (z_K, z_D) alone.

        Returns:
            np.ndarray: (R,) weighted residuals (all NaN when a solve failed).
        """
        z = np.asarray(z, float)
        rec = self.record
        first = self.scan_y is None
        y = np.asarray(initial_y(self._params(z), self.cfg.scene)) if first else self.scan_y
        y = self._settled(z, y, SETTLE_CYCLES if first else SCAN_SETTLE)
        done = 0 if y is None else SETTLE_CYCLES if first else SCAN_SETTLE
        while y is not None:
            obs, yT, status = self._sample(self.steady.base, self._zs(z), jnp.asarray(y), self.steady.save_ts)
            self.stats["revolutions"] += self.N
            if int(status) != 0:
                y = None
                break
            yT = np.asarray(yT)
            moved = float(np.max(np.abs((yT - y) / self.scale)))
            if moved <= SCAN_SETTLED or done >= SCAN_SETTLE_MAX:
                break
            y, done = yT, done + self.N
        if y is not None and self.N > 1:  # the branch that starts the record
            S = self._consecutive(z, y)
            y = None if S is None else self._branch(z, S)
            if y is not None:
                obs, _, status = self._sample(
                    self.steady.base, self._zs(z), jnp.asarray(y), self.steady.save_ts
                )
                y = y if int(status) == 0 else None
        if y is None:
            self.scan_y = None
            return np.full(rec.mask.size, np.nan)
        self.scan_y = y
        self.state = None  # the fit's first evaluation finds the orbit from scan_y
        return self._weighted(obs, z)

    # residuals and Jacobian ------------------------------------------------------------------
    def residuals(self, z, window_s=None):
        check_whole(window_s, self.method)
        y = self.orbit(z)
        rec = self.record
        if y is None:
            return np.full(rec.mask.size, np.nan)
        obs, _, _ = self._sample(self.steady.base, self._zs(z), jnp.asarray(y), self.steady.save_ts)
        self.stats["revolutions"] += 1
        return self._weighted(obs, z)

    def _channels(self, model, z):
        """The channels (3, N) with the per-record sensor offsets and gains at z.

        Also a function that carries a derivative (3, N, k) of the unscaled channels
        through them.
        """
        u = self._full(z)[self.ms :]
        gain, offset = np.ones(3), np.zeros(3)
        for i, name in enumerate(self.local[self.ms - 2 :]):
            lp = LOCAL[name]
            if lp.kind == "gain":
                gain[lp.field] = lp.value(0.0, u[i])
            else:
                offset[lp.field] = lp.value(0.0, u[i])
        return gain[:, None] * model + offset[:, None], lambda d: gain[:, None, None] * d

    def _channel_columns(self, model):
        """∂(channels)/∂u (3, N, L_out) of the offsets and gains (closed form)."""
        names = self.local[self.ms - 2 :]
        out = np.zeros(model.shape + (len(names),))
        for i, name in enumerate(names):
            lp = LOCAL[name]
            out[lp.field, :, i] = lp.scale * (model[lp.field] if lp.kind == "gain" else 1.0)
        return out

    def _weighted(self, obs, z):
        """The weighted residuals (R,) of the orbit's observables at the sorted phases."""
        rec = self.record
        model, _ = self.steady.chain_apply(obs)
        model, _ = self._channels(model, z)
        return (rec.weight * (rec.measured - model)).reshape(-1)

    def residuals_and_jacobian(self, z, window_s=None, exact: bool = False):
        """(r, J) at z.

        D = dy*/dz comes from the warm start corrected by one chord step on
        (I − Φ) D = ∂P/∂z per tangent solve; exact=True repeats until the correction is
        < 1e-4 of D (the covariance at the optimum), else one pass unless it is > 1e-2.

        Args:
            z: (2 + len(local),) model coordinates, or (2,) (z_K, z_D) alone.
            window_s: must be None (the periodic model fits whole records).
            exact: converge D to 1e-4 instead of 1e-2 (the optimum's covariance).

        Returns:
            tuple: r (R,) and J (R, 2 + len(local)); NaN when no orbit is found.
        """
        check_whole(window_s, self.method)
        z = self._full(z)
        rec = self.record
        n_z = z.size
        y = self.orbit(z)
        if y is None:
            n = rec.mask.size
            return np.full(n, np.nan), np.full((n, n_z), np.nan)
        st = self.state
        D = st.dy0_dz
        A = np.eye(len(y)) - st.monodromy
        for _ in range(3):
            obs, dobs, _, DT, _ = self._sample_tangent(
                self.steady.base, self._zs(z), jnp.asarray(y), jnp.asarray(D), self.steady.save_ts
            )
            self.stats["tangent_solves"] += 1
            corr = np.linalg.solve(A, np.asarray(DT) - D)  # chord on (I − Φ) D = ∂P/∂z
            D = D + corr
            if np.max(np.abs(corr)) <= (1e-4 if exact else 1e-2) * max(np.max(np.abs(D)), 1e-300):
                break
        st.dy0_dz = D
        raw, draw = self.steady.chain_apply(obs, dobs)
        model, carry = self._channels(raw, z)
        dmodel = np.concatenate([carry(draw), self._channel_columns(raw)], axis=-1)
        r = (rec.weight * (rec.measured - model)).reshape(-1)
        return r, (-rec.weight[:, :, None] * dmodel).reshape(-1, n_z)

    def used(self):
        return np.asarray(self.record.mask, bool).reshape(-1)

    def prediction(self, z):
        rec = self.record
        r = self.residuals(np.asarray(z)).reshape(rec.mask.shape)
        w = rec.weight
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(w > 0, rec.measured - r / w, np.nan)

    def tightened(self, factor: float) -> PeriodicRecordModel:
        """See [`RecordModel.tightened`][identify.RecordModel.tightened] (warm-started from this model's orbit).

        Args:
            factor: the tolerance factor (< 1: tighter).

        Returns:
            PeriodicRecordModel: the same record on the tighter solver.
        """
        cfg = self.cfg
        out = PeriodicRecordModel(
            self.steady,
            dataclasses.replace(cfg, solver=tighter(cfg.solver, factor)),
            self.reason,
            self.spread,
            self.free,
        )
        out.state = None if self.state is None else self.state.copy()
        return out

    @property
    def solver_rtol(self) -> float:
        """See [`RecordModel.solver_rtol`][identify.RecordModel.solver_rtol]."""
        return float(self.cfg.solver.rtol)

    def info(self):
        out = {**super().info(), "period_revolutions": self.N, "cycle_spread_over_noise": self.spread}
        if self.state is not None and self.state.multipliers is not None:
            out["floquet_multipliers_abs"] = [round(float(abs(v)), 4) for v in self.state.multipliers[:4]]
        return out
