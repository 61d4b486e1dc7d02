"""The periodic model of a quasi-steady record, on :mod:`tbsjax.periodic`.

A quasi-steady record starts at an unknown state of the settled motion. Its model is
the **periodic orbit** of the mechanism at the record's clearance and speed, with
t = 0 at the crank angle of the record's first sample, sampled at the record's crank
angles over all its cycles (a period-1 orbit: one revolution is solved, every sample
is a phase of it), passed through the record's sensor chain (a filter's state is
periodic too: :func:`identify.sensors.measure` runs over one preceding revolution first)
and compared channel by channel: r = (measured − model)/σ.

Derivatives without ``jax.jacfwd`` of Newton: the orbit y*(z) is tracked from the
previous evaluation's (warm start moved by dy*/dz Δz, then chord steps with the last
monodromy Φ; when they stall, a fresh Φ and ∂P/∂z from one solve with n + 2 tangents at
a looser tolerance, then chord steps again); dy*/dz = (I − Φ)⁻¹ ∂P/∂z (implicit
function theorem) is kept by chord steps on the tangent's own periodicity; the sampled
orbit's derivative is one solve from y* with the two tangents (dy*/dz_k, e_k)
(:func:`tbsjax.periodic.flow_with_tangents`). The first orbit starts from a settled
state (the start scan's, :meth:`PeriodicRecordModel.scan_residuals`, or the nominal
start after a few revolutions). Records that do not repeat are fitted by
the statistics of their cycles instead (:mod:`identify.statistics`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import InputError, Params, Scene, SolverConfig
from tbsjax.model import observe, state_scale
from tbsjax.periodic import (
    default_tol,
    flow,
    flow_with_tangents,
    monodromy,
    periodic_orbit_fixed,
    settle,
)
from tbsjax.solve import initial_y

from .coords import params_at, tangent_directions
from .free import LOCAL, FreeSet, local_bounds
from .prepare import PreparedRecord
from .problem import RecordModel, check_whole
from .records import CHANNELS
from .runup import FIT_SCENE
from .sensors import SensorChain, measure

__all__ = [
    "STEADY_SOLVER",
    "OrbitState",
    "PeriodicRecordModel",
    "SteadyConfig",
    "SteadyRecord",
]

#: saved phases are padded to a multiple of this, so records of similar length share
#: one compiled solve
SAVE_BUCKET = 8192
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

#: Tsit5 at 1e-7, tighter than the run-up fit's 1e-6: at 75 rpm the settled slider's
#: lateral acceleration ÿ3 spans only ~4e-4 m/s² (noise 7e-6), and at 1e-6 the solver's
#: error alone raised that channel's χ²/n at the truth to 1.29 on data/qs_070um_075rpm
#: (1.03 at 1e-9) and biased μ by +42 % with an interval that missed the truth
#: (docs/identify.md). The global error scales ~ tol, its χ² excess ~ tol².
STEADY_SOLVER = SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7, max_steps=400_000)


@dataclass(frozen=True)
class SteadyConfig:
    """Static part of a quasi-steady model (hashable).

    Attributes:
        scene: what the solve models.
        solver: an explicit solver (the tangents ride in its steps).
    """

    scene: Scene = FIT_SCENE
    solver: SolverConfig = STEADY_SOLVER


def _solve_params(base, z, fields):
    """Params at model coordinates z = (z_K, z_D, u_1 … u_L): K and μ from (z_K, z_D), each
    of `fields` ((Params field, SI per unit) pairs) its base value + u·scale."""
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
    """The compiled pieces of the periodic model for one configuration, orbit period N
    (revolutions) and the free Params fields beside K and μ (((field, SI per unit), …);
    shared by all records; changing K, μ, clearance, speed, phase or data never
    recompiles)."""
    kw = dict(scene=cfg.scene, solver=cfg.solver)
    params_of = functools.partial(_solve_params, fields=fields)
    directions = functools.partial(_solve_directions, fields=fields)

    def observables(p, ts, ys):
        obs = jax.vmap(lambda t, y: observe(t, y, p, cfg.scene))(ts, ys)
        return jnp.stack([obs[c] for c in CHANNELS])  # (3, P)

    @jax.jit
    def sample(base, z, y0, save_ts):
        """Observables (3, P) at save_ts (sorted, < N·T) on the N revolutions from y0,
        y(N·T), status."""
        p = params_of(base, z)
        ts = jnp.concatenate([save_ts, period * p.period[None]])
        ys, status = flow(p, y0, ts, **kw)
        return observables(p, save_ts, ys[:-1]), ys[-1], status

    @jax.jit
    def sample_tangent(base, z, y0, dy0, save_ts):
        """As sample, with derivatives along the tangents (dy0[:, k], e_k), k < m = len(z):
        observables (3, P), their derivatives (3, P, m), y(N·T), dy(N·T) (n, m), status."""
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

    @jax.jit
    def period_map(base, z, y0):
        """Φ = ∂P^N/∂y0 (n, n), ∂P^N/∂z (n, m) at y0 (one solve with n + m tangents, at
        MONODROMY_LOOSER × the tolerance), P^N(y0) of that solve, status."""
        return monodromy(params_of(base, z), y0, directions(z), period=period, scene=cfg.scene, solver=loose)

    @jax.jit
    def settle_from(base, z, y0, cycles):
        """y after `cycles` revolutions from y0 (plain simulation), status."""
        return settle(params_of(base, z), y0, cycles, **kw)

    tol = default_tol(cfg.solver)
    chord = jax.jit(
        functools.partial(
            periodic_orbit_fixed,
            period=period,
            tol=tol,
            max_newton=MAX_CHORD,
            method="chord",
            multipliers=False,
            **kw,
        )
    )
    return sample, sample_tangent, period_map, chord, settle_from, params_of


@functools.partial(jax.jit, static_argnames=("chain", "n_warm"))
def _chain(x_phase, inverse, dt_fine, *, chain: SensorChain, n_warm: int):
    """The sensor chain over the record's extended fine grid: x_phase (3, P) signals at
    the sorted phases, inverse (M,) the phase of each fine point → channels (3, N)
    after dropping the n_warm warm-up samples."""
    x = x_phase[:, inverse]
    out = measure({c: x[i] for i, c in enumerate(CHANNELS)}, dt_fine, chain)
    return jnp.stack([out[c] for c in CHANNELS])[:, n_warm:]


@functools.partial(jax.jit, static_argnames=("chain", "n_warm"))
def _chain_with_tangents(x_phase, dx_phase, inverse, dt_fine, *, chain: SensorChain, n_warm: int):
    """:func:`_chain` and its derivative along dx_phase (3, P, k): (3, N), (3, N, k)."""
    run = functools.partial(_chain, inverse=inverse, dt_fine=dt_fine, chain=chain, n_warm=n_warm)
    dy = jax.vmap(lambda d: jax.jvp(run, (x_phase,), (d,))[1], in_axes=-1, out_axes=-1)(dx_phase)
    return run(x_phase), dy


class SteadyRecord:
    """One quasi-steady record prepared for its periodic model (host side).

    The model's t = 0 is the record's first sample (crank angle θ1 from the encoder,
    wrapped); every point at which the sensor chain needs the model (the record's fine
    ADC grid and, when the chain filters, one revolution before it to warm the filters'
    periodic state, in whole samples) is a phase in [0, T) of the orbit; the distinct
    phases, sorted and padded to SAVE_BUCKET, are the save times of one solve over one
    revolution. For a motion that repeats every N revolutions (``period`` = N) the
    phases are taken modulo N revolutions and one solve spans N.

    Args:
        record: the prepared record.
        base: Params of the mechanism (clearance, speed and θ10 come from the record).
        period: N, the revolutions after which the record repeats.

    Raises:
        InputError: the record spans less than one crank cycle.
    """

    def __init__(self, record: PreparedRecord, base: Params | None = None, period: int = 1):
        self.prepared = record
        self.period = int(period)
        trace = record.trace
        self.trace = trace
        self.chain = trace.chain
        ch = self.chain
        omega = trace.rpm * tbsjax.RPM
        T = 2.0 * math.pi / omega
        self.period_s = T
        if trace.t[-1] - trace.t[0] < T * (1.0 - 1e-9):
            raise InputError(
                f"{trace.path}: the record spans {trace.t[-1] - trace.t[0]:.4g} s, "
                f"less than one crank cycle ({T:.4g} s at {trace.rpm:g} rpm)"
            )
        # crank angle at the first sample, from the encoder (robust to its own noise)
        theta_first = float(np.median(trace.theta1 - omega * (trace.t - trace.t[0])))
        self.theta_first = theta_first
        self.base = (base or Params()).replace(
            r0=trace.clearance_mm * tbsjax.MM, omega=omega, theta10=math.remainder(theta_first, 2.0 * math.pi)
        )
        dt, m = trace.dt, ch.oversample
        self.dt_fine = dt / m
        # record time of each fine point, relative to the first sample
        offs = -dt * (m - 1 - np.arange(m)) / m
        fine = ((trace.t - trace.t[0])[:, None] + offs[None, :]).reshape(-1)
        filters = ch.accel_cutoff_hz is not None or ch.torque_cutoff_hz is not None
        self.n_warm = int(math.ceil(math.ceil(T / self.dt_fine) / m)) if filters else 0  # samples
        warm = fine[0] - self.dt_fine * np.arange(m * self.n_warm, 0, -1)
        T_orbit = self.period * T
        phase = np.mod(np.concatenate([warm, fine]), T_orbit)
        phase = np.where(phase >= T_orbit * (1 - 1e-12), 0.0, phase)
        key = np.round(phase / T_orbit * 2**40)  # distinct phases to 1e-12 of the period
        uniq, inverse = np.unique(key, return_inverse=True)
        ts = uniq / 2**40 * T_orbit
        n_pad = int(math.ceil(len(ts) / SAVE_BUCKET) * SAVE_BUCKET)
        self.n_phases = len(ts)
        self.save_ts = jnp.asarray(np.concatenate([ts, np.full(n_pad - len(ts), ts[-1])]))
        self.inverse = jnp.asarray(inverse.reshape(-1))

    def chain_apply(self, obs_phase, dobs_phase=None):
        """Model channels (3, N) (and their derivatives (3, N, k)) from the orbit's
        observables at the padded sorted phases (3, P[, k]), through the sensor chain."""
        kw = dict(chain=self.chain, n_warm=self.n_warm)
        if dobs_phase is None:
            return np.asarray(_chain(obs_phase, self.inverse, self.dt_fine, **kw)), None
        x, d = _chain_with_tangents(obs_phase, dobs_phase, self.inverse, self.dt_fine, **kw)
        return np.asarray(x), np.asarray(d)


@dataclass
class OrbitState:
    """The orbit of one record at the last evaluated z (the warm start of the next).

    Attributes:
        z: (2,) where it was found.
        y0: (n,) the orbit's state at t = 0.
        dy0_dz: (n, 2) its derivative (implicit function theorem).
        monodromy: (n, n) Φ at the last Newton.
        multipliers: (n,) the Floquet multipliers found by that Newton.
        iterations: revolutions solved to find it (this z).
    """

    z: np.ndarray
    y0: np.ndarray
    dy0_dz: np.ndarray | None = None
    monodromy: np.ndarray | None = None
    multipliers: np.ndarray | None = None
    iterations: int = 0

    def copy(self) -> OrbitState:
        return OrbitState(
            **{k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}
        )


def bind(model, record: SteadyRecord, cfg: SteadyConfig, reason: str, spread) -> None:
    """Set the fields every quasi-steady record model has: its record (phases and
    prepared arrays), configuration, the reason for its method and its cycle spread."""
    model.steady, model.record, model.cfg = record, record.prepared, cfg
    model.reason, model.spread = reason, dict(spread or {})


class PeriodicRecordModel(RecordModel):
    """The periodic model of one record: orbit tracking (warm starts, chord/Newton),
    residuals and the Jacobian by the implicit function theorem.

    Args:
        record: the record's phases (:class:`SteadyRecord`).
        cfg: the static configuration.
        reason: why the record is fitted pointwise (printed with the fit).
        spread: its cycle-to-cycle spread (identify.statistics.cycle_spread).
        free: the per-record parameters it fits beside K and μ (identify.free; None: none).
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
        self.tol = default_tol(cfg.solver)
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
        ) = _compiled(cfg, self.N, fields)
        self.scan_y: np.ndarray | None = None

    # the orbit ----------------------------------------------------------------------------
    def _full(self, z) -> np.ndarray:
        """z as (2 + len(local),): a (z_K, z_D) alone has its per-record parameters at
        their stated values."""
        z = np.asarray(z, float)
        return np.concatenate([z, np.zeros(2 + len(self.local) - z.size)]) if z.size == 2 else z

    def local_bounds(self):
        return local_bounds(self.free, self.local, float(self.steady.base.r0))

    def local_values(self, z) -> dict:
        """{name: SI value} of the per-record parameters at model coordinates z."""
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
        self.stats["revolutions"] += int(cycles) * self.N
        return np.asarray(y1) if int(status) == 0 else None

    def _fresh(self, z, y, iterations=0):
        """The orbit from a settled state y: Φ and ∂P/∂z at y (one solve with n + m
        tangents), then chord iterations with that Φ (Newton's first step, then chord:
        one plain revolution per iteration); the state with dy*/dz = (I − Φ)⁻¹ ∂P/∂z.
        y0, or None when the chord does not converge or |multiplier| ≥ 1."""
        zj, base = self._zs(z), self.steady.base
        _, Phi, dP_dz, status = self._period_map(base, zj, jnp.asarray(y))
        self.stats["tangent_solves"] += 1
        self.stats["newton"] += 1
        if int(status) != 0:
            return None
        Phi, dP_dz = np.asarray(Phi), np.asarray(dP_dz)
        mult = np.linalg.eigvals(Phi)
        mult = mult[np.argsort(-np.abs(mult))]
        if not np.all(np.isfinite(Phi)) or np.max(np.abs(mult)) >= 1.0:
            return None
        orb = self._chord(self._params(z), jnp.asarray(y), monodromy_guess=jnp.asarray(Phi))
        self.stats["revolutions"] += int(orb.newton_iterations)
        if not bool(orb.ok):
            return None
        y = np.asarray(orb.y0)
        D = np.linalg.solve(np.eye(len(y)) - Phi, dP_dz)
        self.state = OrbitState(np.asarray(zj), y, D, Phi, mult, iterations + int(orb.newton_iterations))
        return y

    def _first_orbit(self, z, y=None):
        """The orbit from y (default: the scan's state, else the nominal start) after
        SETTLE_CYCLES revolutions, then after SETTLE_MORE more if that fails."""
        if y is None:
            y = (
                self.scan_y
                if self.scan_y is not None
                else np.asarray(initial_y(self._params(z), self.cfg.scene))
            )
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
        """y*(z) by chord iterations (the last monodromy) from the warm start, falling back
        to a fresh monodromy; y0 (n,), or None when no stable orbit is found."""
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
        found = self._fresh(z, np.asarray(orb.y0) if stalled else st.y0, iterations)
        return found if found is not None else self._first_orbit(z, st.y0)

    def scan_residuals(self, z):
        """Residuals at z from a settled state instead of the orbit (the start scan's
        ranking): from the previous scan point's state (or the nominal start), SCAN_SETTLE
        revolutions, more while the state still moves; the state is kept for the next
        point and for the first orbit after the scan."""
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
        """The channels (3, N) with the per-record sensor offsets and gains at z, and a
        function that carries a derivative (3, N, k) of the unscaled channels through them."""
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
        """(r, J) at z. D = dy*/dz comes from the warm start corrected by one chord step
        on (I − Φ) D = ∂P/∂z per tangent solve; exact=True repeats until the correction is
        < 1e-4 of D (the covariance at the optimum), else one pass unless it is > 1e-2."""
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

    def info(self):
        out = {**super().info(), "period_revolutions": self.N, "cycle_spread_over_noise": self.spread}
        if self.state is not None and self.state.multipliers is not None:
            out["floquet_multipliers_abs"] = [round(float(abs(v)), 4) for v in self.state.multipliers[:4]]
        return out
