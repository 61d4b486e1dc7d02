"""The model of a quasi-steady record and its fit (issue 12, parts 2, 3 and 5).

A quasi-steady record starts at an unknown state of the settled motion. Its model is
the **periodic orbit** of the mechanism at the record's clearance and speed, with
t = 0 at the crank angle of the record's first sample, sampled at the record's crank
angles over all its cycles (a period-1 orbit: one revolution is solved, every sample
is a phase of it), passed through the record's sensor chain (a filter's state is
periodic too: the chain is run over one preceding revolution first) and compared
channel by channel: r = (measured − model)/σ.

Derivatives (no ``jax.jacfwd`` of an adaptive solve): the flow is integrated together
with its forward sensitivities (CVODES' simultaneous corrector: the variational
equations Ṡ = ∂f/∂y S + ∂f/∂z ride along in the same Tsit5 steps; only y enters the
step-size control), so one augmented solve over a revolution gives the stroboscopic
map P(y; z), its monodromy Φ = ∂P/∂y (Newton, Floquet multipliers) and ∂P/∂z. At the
fixed point y* = P(y*), dy*/dz = (I − Φ)⁻¹ ∂P/∂z (implicit function theorem), and the
sampled orbit's derivative is that of one more solve from y* with the two tangent
columns dy*/dz. Each orbit is warm-started from the previous optimizer iterate's
orbit, moved to first order by dy*/dz Δz.

Records that do not repeat (rattling) are recognised from the record itself (its
cycle-to-cycle spread against its noise) and from the model (Floquet multipliers on
or outside the unit circle, Newton failing): such a record is fitted by statistics of
its cycles (:mod:`identify.steady_stats`), never pointwise.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import tbsjax
from tbsjax import InputError, Params, Scene, SolverConfig
from tbsjax._compat import traced_without_callbacks
from tbsjax.model import n_states, observe, state_scale, vector_field

from . import loss as L
from .sensors import SensorChain
from .traces import CHANNELS, MeasuredTrace

#: saved phases are padded to a multiple of this, so records of similar length share
#: one compiled solve
SAVE_BUCKET = 2048
NEWTON_TOL = 1e-8  # ‖P(y) − y‖∞ in units of the state scales (equations.state_scale)
MAX_NEWTON = 10
SETTLE_CYCLES = 5
SETTLE_MORE = 25  # a second try after SETTLE_CYCLES + this


#: Tsit5 at 1e-7, tighter than the run-up fit's 1e-6: at 75 rpm the settled slider's
#: lateral acceleration ÿ3 spans only ~4e-4 m/s² (noise 7e-6), and at 1e-6 the solver's
#: error alone raised that channel's χ²/n at the truth to 1.29 on data/qs_070um_075rpm
#: (1.03 at 1e-9) and biased μ by +42 % with an interval that missed the truth
#: (docs/notes/issue-12.md). The global error scales ~ tol, its χ² excess ~ tol².
STEADY_SOLVER = SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7, max_steps=400_000)


@dataclass(frozen=True)
class SteadyConfig:
    """Static part of a quasi-steady fit (hashable)."""

    scene: Scene = L.FIT_SCENE
    solver: SolverConfig = STEADY_SOLVER


def _params(base: Params, z):
    K, mu = L.to_physical(z)
    return base.replace(K=K, mu=mu)


def _controller(p, cfg: SteadyConfig, augmented: bool = False):
    """PID controller with per-state absolute tolerances; on an augmented state (y, S)
    only the primal's error steers the steps (CVODES' simultaneous corrector with
    errconS = false): the steps are exactly those of a plain solve."""
    solver = cfg.solver
    atol = solver.atol * state_scale(cfg.scene, p)  # (n,): broadcasts over S (m, n) too
    norm = (lambda err: optx.rms_norm(err[0])) if augmented else optx.rms_norm
    return diffrax.PIDController(
        rtol=solver.rtol,
        atol=atol,
        pcoeff=solver.pcoeff,
        icoeff=solver.icoeff,
        dcoeff=solver.dcoeff,
        norm=norm,
    )


def _augmented_field(scene: Scene):
    """d(y, S)/dt: S (m, n) the sensitivities along m tangents whose parameter directions
    are the rows of E (m, 2): Ṡ_j = ∂f/∂y S_j + ∂f/∂z E_j, one batched JVP per stage.
    (Measured: a flat [y, vec S] state with jax.linearize cost 3-4× this.)"""

    def field_(t, state, args):
        base, z, E = args
        y, S = state

        def f(yy, zz):
            return vector_field(t, yy, (_params(base, zz), scene))

        fy = f(y, z)
        dS = jax.vmap(lambda s, e: jax.jvp(f, (y, z), (s, e))[1])(S, E)
        return fy, dS

    return field_


def _solve(base, z, y0, ts, cfg: SteadyConfig, S0=None, E=None):
    """One solve from t = 0 saving at ts (sorted; the last is the end): states (N, n),
    sensitivities (N, m, n) (None without S0: no tangents), ok. With S0 (m, n) and
    E (m, 2): forward sensitivities along the m tangents (S0_j, E_j)."""
    p = _params(base, z)
    if S0 is None:
        term, Y0, args = diffrax.ODETerm(vector_field), y0, (p, cfg.scene)
    else:
        term, Y0, args = diffrax.ODETerm(_augmented_field(cfg.scene)), (y0, S0), (base, z, E)
    sol = diffrax.diffeqsolve(
        term,
        getattr(diffrax, cfg.solver.name)(),
        t0=0.0,
        t1=ts[-1],
        dt0=cfg.solver.dt0,
        y0=Y0,
        args=args,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=_controller(p, cfg, S0 is not None),
        max_steps=cfg.solver.max_steps,
        throw=False,
        adjoint=diffrax.ForwardMode(),
    )
    ok = sol.result._value == 0
    if S0 is None:
        return sol.ys, None, ok
    return sol.ys[0], sol.ys[1], ok


def _observe_many(base, z, ts, ys, cfg):
    p = _params(base, z)
    obs = jax.vmap(lambda t, y: observe(t, y, p, cfg.scene))(ts, ys)
    return jnp.stack([obs[c] for c in CHANNELS])  # (3, N)


class SteadyModel:
    """Compiled pieces of the quasi-steady model for one SteadyConfig (shared by all
    records; changing K, μ, clearance, speed, phase or data never recompiles)."""

    def __init__(self, cfg: SteadyConfig = SteadyConfig()):
        self.cfg = cfg
        n = n_states(cfg.scene)
        self.n = n
        E_map = jnp.concatenate([jnp.zeros((n, 2)), jnp.eye(2)])  # (n + 2, 2)
        S_map = jnp.concatenate([jnp.eye(n), jnp.zeros((2, n))])  # (n + 2, n)

        def period(base):
            return (2.0 * jnp.pi / base.omega)[None]

        @jax.jit
        @traced_without_callbacks
        def advance(base, z, y0, cycles):
            """y after `cycles` revolutions from y0, ok."""
            ys, _, ok = _solve(base, z, y0, cycles * period(base), cfg)
            return ys[-1], ok

        @jax.jit
        @traced_without_callbacks
        def period_map(base, z, y0, cycles):
            """P^N(y0), Φ = ∂P^N/∂y0 (n, n), ∂P^N/∂z (n, 2), ok: one augmented solve over
            N = `cycles` revolutions (traced: a period-N orbit does not recompile)."""
            ys, Ss, ok = _solve(base, z, y0, cycles * period(base), cfg, S_map, E_map)
            return ys[-1], Ss[-1][:n].T, Ss[-1][n:].T, ok

        @jax.jit
        @traced_without_callbacks
        def sample(base, z, y0, save_ts, cycles):
            """Observables (3, N) at save_ts (sorted, < N·T) over the `cycles` revolutions
            from y0, y(N·T), ok."""
            ts = jnp.concatenate([save_ts, cycles * period(base)])
            ys, _, ok = _solve(base, z, y0, ts, cfg)
            return _observe_many(base, z, save_ts, ys[:-1], cfg), ys[-1], ok

        @jax.jit
        @traced_without_callbacks
        def sample_tangent(base, z, y0, dy0, save_ts, cycles):
            """As sample, with derivatives along the tangents (dy0[:, k], e_k), k = 0, 1:
            observables (3, N), their derivatives (3, N, 2), y(N·T), dy(N·T) (n, 2), ok."""
            ts = jnp.concatenate([save_ts, cycles * period(base)])
            ys, Ss, ok = _solve(base, z, y0, ts, cfg, dy0.T, jnp.eye(2))

            def obs_of(yy, zz):
                return _observe_many(base, zz, save_ts, yy, cfg)

            obs = obs_of(ys[:-1], z)
            dobs = jax.vmap(
                lambda dy, e: jax.jvp(obs_of, (ys[:-1], z), (dy, e))[1], in_axes=(1, 0), out_axes=-1
            )(Ss[:-1], jnp.eye(2))
            return obs, dobs, ys[-1], Ss[-1].T, ok

        self.advance = advance
        self.period_map = period_map
        self.sample = sample
        self.sample_tangent = sample_tangent


# --- the record ---------------------------------------------------------------------------


def _lowpass_periodic(x, dt, cutoff_hz):
    """The first-order low-pass of identify.sensors (y' = (x − y)/τ, exact for a
    piecewise-constant input) on rows of x (…, M), numpy; starts at rest on x[..., 0]."""
    from scipy.signal import lfilter

    a = math.exp(-2.0 * math.pi * cutoff_hz * dt)
    x = np.asarray(x, float)
    zi = a * x[..., :1]
    y, _ = lfilter([1.0 - a], [1.0, -a], x, axis=-1, zi=zi)
    return y


class SteadyRecord:
    """One quasi-steady record prepared for its periodic model (host side).

    The model's t = 0 is the record's first sample (crank angle θ1 from the encoder,
    wrapped); every point at which the sensor chain needs the model (the record's fine
    ADC grid and, when the chain filters, one revolution before it to warm the filter's
    periodic state) is a phase in [0, T) of the orbit; the distinct phases, sorted and
    padded to SAVE_BUCKET, are the save times of one solve over one revolution. For a
    period-N orbit (``period`` = N) the phases are taken modulo N revolutions."""

    def __init__(
        self,
        trace: MeasuredTrace,
        noise_std: dict,
        chain: SensorChain | None = None,
        base: Params | None = None,
        period: int = 1,
    ):
        self.trace = trace
        self.chain = trace.chain if chain is None else chain
        ch = self.chain
        omega = trace.rpm * tbsjax.RPM
        T = 2.0 * math.pi / omega
        self.period_s = T
        self.period = int(period)
        T_orbit = self.period * T
        if trace.t[-1] - trace.t[0] < T * (1.0 - 1e-9):
            raise InputError(
                f"{trace.path}: the record spans {trace.t[-1] - trace.t[0]:.4g} s, "
                f"less than one crank cycle ({T:.4g} s at {trace.rpm:g} rpm)"
            )
        # crank angle at the first sample, from the encoder (robust to its own noise)
        theta_first = float(np.median(trace.theta1 - omega * (trace.t - trace.t[0])))
        self.theta_first = theta_first
        base = base or Params()
        self.base = base.replace(
            r0=trace.clearance_mm * tbsjax.MM, omega=omega, theta10=math.remainder(theta_first, 2.0 * math.pi)
        )
        n, m = trace.n, ch.oversample
        dt = trace.dt
        self.dt_fine = dt / m
        # record time of each fine point, relative to the first sample
        offs = -dt * (m - 1 - np.arange(m)) / m
        fine = ((trace.t - trace.t[0])[:, None] + offs[None, :]).reshape(-1)
        filters = ch.accel_cutoff_hz is not None or ch.torque_cutoff_hz is not None
        self.n_warm = int(math.ceil(T / self.dt_fine)) if filters else 0
        warm = fine[0] - self.dt_fine * np.arange(self.n_warm, 0, -1)
        ext = np.concatenate([warm, fine])
        phase = np.mod(ext, T_orbit)
        phase = np.where(phase >= T_orbit * (1 - 1e-12), 0.0, phase)
        key = np.round(phase / T_orbit * 2**40)  # distinct phases to 1e-12 of the period
        uniq, inverse = np.unique(key, return_inverse=True)
        ts = uniq / 2**40 * T_orbit
        n_pad = int(math.ceil(len(ts) / SAVE_BUCKET) * SAVE_BUCKET)
        self.n_phases = len(ts)
        self.save_ts = jnp.asarray(np.concatenate([ts, np.full(n_pad - len(ts), ts[-1])]))
        self.inverse = inverse
        raw = np.stack(
            [
                np.asarray(trace.channels[c], float) if c in trace.channels else np.full(n, np.nan)
                for c in CHANNELS
            ]
        )
        self.mask = np.isfinite(raw)
        self.measured = np.where(self.mask, raw, 0.0)
        self.sigma = np.array([noise_std.get(c, 1.0) for c in CHANNELS])
        self.weight = self.mask / self.sigma[:, None]

    def chain_apply(self, obs_phase, dobs_phase=None):
        """Model channels (3, N) (and their derivatives (3, N, 2)) from the orbit's
        observables at the sorted phases (3, P[, 2]): through the sensor chain."""
        ch = self.chain
        P = self.n_phases
        x = np.asarray(obs_phase)[:, :P][:, self.inverse]  # (3, M_ext)
        d = None if dobs_phase is None else np.moveaxis(np.asarray(dobs_phase)[:, :P][:, self.inverse], -1, 1)
        if ch.alpha_from_eddy:
            if d is not None:
                d[0] = np.cos(x[0])[None, :] * d[0]
            x = x.copy()
            x[0] = np.sin(x[0])
        for i, fc in ((1, ch.accel_cutoff_hz), (2, ch.torque_cutoff_hz)):
            if fc is not None:
                x[i] = _lowpass_periodic(x[i], self.dt_fine, fc)
                if d is not None:
                    d[i] = _lowpass_periodic(d[i], self.dt_fine, fc)
        w, m = self.n_warm, ch.oversample
        x = x[:, w:].reshape(3, -1, m).mean(axis=2)
        if d is not None:
            d = d[:, :, w:].reshape(3, 2, -1, m).mean(axis=3)
            d = np.moveaxis(d, 1, -1)  # (3, N, 2)
        return x, d

    def residuals(self, model):
        return (self.weight * (self.measured - model)).reshape(-1)

    def jacobian(self, dmodel):
        return (-self.weight[:, :, None] * dmodel).reshape(-1, 2)


@dataclass
class OrbitState:
    """The orbit of one record at the last evaluated z (the warm start of the next)."""

    z: np.ndarray
    y0: np.ndarray
    dy0_dz: np.ndarray | None = None  # (n, 2), implicit function theorem
    monodromy: np.ndarray | None = None  # Φ at the last Newton
    multipliers: np.ndarray | None = None
    iterations: int = 0  # revolutions solved to find it (this z)


class PeriodicRecordModel:
    """The periodic model of one record: orbit tracking (warm starts, chord/Newton),
    residuals and the Jacobian by the implicit function theorem."""

    def __init__(self, record: SteadyRecord, model: SteadyModel, tol: float = None):
        self.rec = record
        self.m = model
        self.tol = tbsjax.periodic.default_tol(model.cfg.solver) if tol is None else tol
        self.scale = np.asarray(state_scale(model.cfg.scene, record.base))
        self.N = record.period
        self.state: OrbitState | None = None
        self.stats = {"revolutions": 0, "newton": 0, "tangent_solves": 0}
        self._last = None  # (z bytes, y0) of the last residual evaluation

    # the orbit ----------------------------------------------------------------------------
    def _newton(self, z, y):
        """Newton with the full monodromy from y (periodic_orbit's fixed-period core)."""
        p = _params(self.rec.base, jnp.asarray(z))
        orbit = _fixed_orbit(self.m.cfg, self.N)(p, jnp.asarray(y))
        self.stats["newton"] += 1
        return orbit

    def _first_orbit(self, z):
        p = _params(self.rec.base, jnp.asarray(z))
        if self.N > 1:
            return self._first_orbit_n(z, p)
        orbit = tbsjax.periodic_orbit(
            p, scene=self.m.cfg.scene, solver=self.m.cfg.solver, settle_cycles=SETTLE_CYCLES, max_period=1
        )
        self.stats["newton"] += 1
        if not bool(orbit.ok) and np.all(np.isfinite(np.asarray(orbit.y0))):
            # slow settling (e.g. 429 rpm): Newton from 5 cycles may diverge; settle longer
            orbit = tbsjax.periodic_orbit(
                p,
                scene=self.m.cfg.scene,
                solver=self.m.cfg.solver,
                y_guess=orbit.y0,
                settle_cycles=SETTLE_MORE,
                max_period=1,
            )
            self.stats["newton"] += 1
        return orbit

    def _first_orbit_n(self, z, p):
        """Newton on P^N for the record's N > 1 from 5, then 30 settled revolutions (from the
        centred start). A fixed point of P is one of P^N too: the orbit found must not
        repeat after fewer revolutions (its P^k(y*) ≠ y* for the divisors k of N)."""
        y = tbsjax.solve.initial_y(p, self.m.cfg.scene)
        orbit = None
        for cycles in (SETTLE_CYCLES, SETTLE_MORE):
            y, st = _settle(self.m.cfg)(p, y, float(cycles))
            if int(st) != 0:
                break
            orbit = jax.tree_util.tree_map(np.asarray, _fixed_orbit(self.m.cfg, self.N)(p, y))
            self.stats["newton"] += 1
            if bool(orbit.ok) and self._minimal_period(z, orbit.y0) == self.N:
                return orbit
        return orbit if orbit is not None else _no_orbit(self.m.n)

    def _minimal_period(self, z, y0) -> int:
        """The smallest k ≤ N with P^k(y0) = y0 (to 100× Newton's tolerance)."""
        y = np.asarray(y0)
        for k in range(1, self.N + 1):
            yk, ok = self.m.advance(self.rec.base, jnp.asarray(z), jnp.asarray(y0), float(k))
            if bool(ok) and np.max(np.abs((np.asarray(yk) - y) / self.scale)) <= 100 * self.tol:
                return k
        return self.N

    def _monodromy(self, z, y0):
        yT, Phi, Sz, ok = self.m.period_map(self.rec.base, jnp.asarray(z), jnp.asarray(y0), float(self.N))
        self.stats["tangent_solves"] += 1
        return np.asarray(yT), np.asarray(Phi), np.asarray(Sz), bool(ok)

    def orbit(self, z):
        """y*(z) by chord iterations (the last monodromy) from the warm start, falling back
        to Newton; returns y0 (n,) or None (no period-1 orbit found)."""
        z = np.asarray(z, float)
        st = self.state
        if st is None:
            orb = self._first_orbit(z)
            if not bool(orb.ok):
                return None
            y = np.asarray(orb.y0)
            _, Phi, Sz, ok = self._monodromy(z, y)
            self.state = OrbitState(
                z, y, np.linalg.solve(np.eye(len(y)) - Phi, Sz), Phi, np.asarray(orb.multipliers)
            )
            return y
        y = st.y0 + (st.dy0_dz @ (z - st.z) if st.dy0_dz is not None else 0.0)
        A = np.eye(len(y)) - st.monodromy
        prev = math.inf
        for it in range(MAX_NEWTON):
            yT, ok = self.m.advance(self.rec.base, jnp.asarray(z), jnp.asarray(y), float(self.N))
            self.stats["revolutions"] += 1
            g = np.asarray(yT) - y
            err = float(np.max(np.abs(g / self.scale))) if bool(ok) else math.inf
            if err <= 10 * self.tol:
                self.state = OrbitState(z, y, st.dy0_dz, st.monodromy, st.multipliers, it + 1)
                return y
            if not math.isfinite(err) or err > 0.5 * prev:  # chord stalls: a fresh Newton
                orb = self._newton(z, y if math.isfinite(err) else st.y0)
                if not bool(orb.ok):  # last resort: settle from the nominal start
                    orb = self._first_orbit(z)
                if not bool(orb.ok):
                    return None
                y = np.asarray(orb.y0)
                _, Phi, Sz, _ = self._monodromy(z, y)
                self.state = OrbitState(
                    z, y, np.linalg.solve(np.eye(len(y)) - Phi, Sz), Phi, np.asarray(orb.multipliers), it + 1
                )
                return y
            prev = err
            y = y + np.linalg.solve(A, g)
        return None

    # residuals and Jacobian ------------------------------------------------------------------
    def residuals(self, z):
        y = self.orbit(z)
        if y is None:
            return np.full(3 * self.rec.trace.n, np.nan)
        obs, yT, ok = self.m.sample(
            self.rec.base, jnp.asarray(z), jnp.asarray(y), self.rec.save_ts, float(self.N)
        )
        self.stats["revolutions"] += 1
        model, _ = self.rec.chain_apply(obs)
        return self.rec.residuals(model)

    def residuals_and_jacobian(self, z, exact: bool = False):
        """(r, J) at z. D = dy*/dz comes from the warm start corrected by one chord step
        on (I − Φ) D = ∂P/∂z per tangent solve; exact=True repeats until the correction is
        < 1e-4 of D (the covariance at the optimum), else one pass unless it is > 1e-2."""
        z = np.asarray(z, float)
        y = self.orbit(z)
        if y is None:
            n = 3 * self.rec.trace.n
            return np.full(n, np.nan), np.full((n, 2), np.nan)
        st = self.state
        D = st.dy0_dz
        A = np.eye(len(y)) - st.monodromy
        for _ in range(3):
            obs, dobs, yT, DT, ok = self.m.sample_tangent(
                self.rec.base, jnp.asarray(z), jnp.asarray(y), jnp.asarray(D), self.rec.save_ts, float(self.N)
            )
            self.stats["tangent_solves"] += 1
            corr = np.linalg.solve(A, np.asarray(DT) - D)  # chord on (I − Φ) D = ∂P/∂z
            D = D + corr
            if np.max(np.abs(corr)) <= (1e-4 if exact else 1e-2) * max(np.max(np.abs(D)), 1e-300):
                break
        st.dy0_dz = D
        model, dmodel = self.rec.chain_apply(obs, dobs)
        return self.rec.residuals(model), self.rec.jacobian(dmodel)


@functools.cache
def _fixed_orbit(cfg: SteadyConfig, period: int = 1):
    from tbsjax.periodic import default_tol, periodic_orbit_fixed

    return jax.jit(
        functools.partial(
            periodic_orbit_fixed, period=period, scene=cfg.scene, solver=cfg.solver, tol=default_tol(cfg.solver)
        )
    )


@functools.cache
def _settle(cfg: SteadyConfig):
    return jax.jit(functools.partial(tbsjax.periodic.settle, scene=cfg.scene, solver=cfg.solver))


def _no_orbit(n):
    return tbsjax.PeriodicOrbit(
        y0=np.full(n, np.nan),
        period=np.asarray(0, np.int32),
        multipliers=np.full(n, np.nan + 0j),
        status=np.asarray(tbsjax.ORBIT_STATUS["solver_failed"], np.int32),
        ok=np.asarray(False),
        residual=np.asarray(np.nan),
        newton_iterations=np.asarray(0, np.int32),
    )


# --- which method: does the record repeat? -------------------------------------------------

#: a record whose cycle-to-cycle spread exceeds this many times what its noise explains
#: does not repeat (its cycles differ by more than noise): not fitted pointwise
REPEAT_SPREAD_MAX = 2.0


def cycle_spread(trace: MeasuredTrace, noise_std: dict, lag: int = 1) -> dict:
    """{channel: rms(x(t + N·T) − x(t)) / (√2 σ)} over the samples `lag` = N revolutions
    apart (x(t + N·T) linearly interpolated): ≈ 1 for a record that repeats every N
    revolutions (noise only), ≫ 1 when it does not. α and M_d only when present (the
    filtered ÿ3 spikes are not interpolable at the sampling rate); ÿ3 when it is the only
    channel. Empty when the record is too short for the lag (< 8 sample pairs)."""
    T = lag * 2.0 * math.pi / (trace.rpm * tbsjax.RPM)
    t = trace.t
    later = t + T
    use = later <= t[-1]
    chans = [c for c in ("alpha", "Md") if c in trace.channels] or list(trace.present)
    out = {}
    for c in chans:
        x = np.asarray(trace.channels[c], float)
        ok = np.isfinite(x)
        if use.sum() < 8 or ok.sum() < 8:
            continue
        shifted = np.interp(later[use], t[ok], x[ok])
        d = shifted - x[use]
        d = d[np.isfinite(d)]
        out[c] = float(np.sqrt(np.mean(d * d)) / (math.sqrt(2.0) * noise_std[c]))
    return out


#: the longest repetition looked for, in revolutions (the model's multipliers confirm it)
MAX_PERIOD = 4


def repeat_period(trace: MeasuredTrace, noise_std: dict, max_period: int = MAX_PERIOD):
    """(N, {lag: spread}) : the smallest N ≤ max_period at which the record repeats
    (its worst channel's :func:`cycle_spread` at lag N ≤ REPEAT_SPREAD_MAX), or None when
    it repeats at no lag the record is long enough to test; spread per lag tested."""
    spreads = {}
    for lag in range(1, max_period + 1):
        sp = cycle_spread(trace, noise_std, lag)
        if not sp:
            break
        spreads[lag] = sp
        if max(sp.values()) <= REPEAT_SPREAD_MAX:
            return lag, spreads
    return None, spreads


# --- statistics of a record that does not repeat -------------------------------------------

STAT_NAMES = ("delta_alpha", "y3_ddot_rms", "Md_rms")
STAT_CYCLES = 16  # model cycles averaged per evaluation (after STAT_SETTLE)
STAT_SETTLE = 4
STAT_FD_STEP = 0.05  # central differences in z (the averages of a chaotic motion)


def cycle_statistics(t, channels: dict, period_s: float) -> np.ndarray:
    """(cycles, 3) per full crank cycle: δ_α = max − min of α, rms of ÿ3 about its cycle
    mean and rms of M_d about its cycle mean (band power over the whole band); NaN for a
    channel that is absent."""
    t = np.asarray(t) - t[0]
    k = np.floor(t / period_s).astype(int)
    rows = []
    for c in range(int(k.max()) + (1 if (t[-1] - t[0]) >= period_s * (k.max() + 1) - 1e-12 else 0)):
        sel = k == c
        if sel.sum() < 4:
            continue
        row = []
        for name in ("alpha", "y3_ddot", "Md"):
            x = channels.get(name)
            if x is None:
                row.append(np.nan)
                continue
            x = np.asarray(x)[sel]
            x = x[np.isfinite(x)]
            row.append(float(x.max() - x.min()) if name == "alpha" else float(np.std(x)))
        rows.append(row)
    return np.asarray(rows, float).reshape(-1, 3)


class StatisticsRecordModel:
    """A record that does not repeat, fitted by the statistics of its cycles: residuals
    (mean_record − mean_model)/sd of the record's per-cycle δ_α, ÿ3 rms and M_d rms; sd from
    the cycle-to-cycle spread (the record's own pooled with the model's, since 2–4 record
    cycles alone give a poor variance) over the record's and the model's cycle counts.
    The model is STAT_CYCLES revolutions after STAT_SETTLE from the nominal start at the
    record's speed and clearance through the record's sensor chain; its Jacobian is by
    central differences over ±STAT_FD_STEP in z (a chaotic motion has no useful pointwise
    derivative; its averages vary smoothly)."""

    def __init__(self, record: SteadyRecord, cfg: SteadyConfig):
        self.rec = record
        self.cfg = cfg
        tr = record.trace
        self.present = np.array([c in tr.channels for c in CHANNELS])
        self.rec_stats = cycle_statistics(tr.t, tr.channels, record.period_s)
        self.n_rec = self.rec_stats.shape[0]
        ch = record.chain
        dt = tr.dt
        m = ch.oversample
        T = record.period_s
        n_per = int(round(STAT_CYCLES * T / dt))
        t_samp = STAT_SETTLE * T + dt * (1 + np.arange(n_per))
        offs = -dt * (m - 1 - np.arange(m)) / m
        self.t_model = t_samp - t_samp[0]
        self.t_fine = jnp.asarray((t_samp[:, None] + offs[None, :]).reshape(-1))
        self.dt_fine = dt / m
        self.stats = {"solves": 0}
        self._fn = _stat_solver(cfg)

    def model_stats(self, z):
        from .sensors import measure

        obs, ok = self._fn(self.rec.base, jnp.asarray(z), self.t_fine)
        self.stats["solves"] += 1
        if not bool(ok):
            return None
        meas = measure({k: v for k, v in obs.items()}, self.dt_fine, self.rec.chain)
        ch = {c: np.asarray(meas[c]) for c in CHANNELS}
        return cycle_statistics(self.t_model, ch, self.rec.period_s)

    def _residual_of(self, ms):
        rs = self.rec_stats
        mean_r, mean_m = np.nanmean(rs, axis=0), np.mean(ms, axis=0)
        var_m = np.var(ms, axis=0, ddof=1)
        var_r = np.var(rs, axis=0, ddof=1) if self.n_rec > 1 else var_m
        # pooled per-cycle variance (record and model cycles)
        pooled = ((self.n_rec - 1) * var_r + (ms.shape[0] - 1) * var_m) / max(self.n_rec + ms.shape[0] - 2, 1)
        sd = np.sqrt(pooled * (1.0 / self.n_rec + 1.0 / ms.shape[0]))
        sd = np.maximum(sd, 1e-12 * np.abs(mean_r) + 1e-300)
        r = (mean_r - mean_m) / sd
        return np.where(self.present, r, 0.0), sd

    def residuals(self, z):
        ms = self.model_stats(z)
        if ms is None:
            return np.full(3, np.nan)
        return self._residual_of(ms)[0]

    def residuals_and_jacobian(self, z, exact: bool = False):
        z = np.asarray(z, float)
        ms = self.model_stats(z)
        if ms is None:
            return np.full(3, np.nan), np.full((3, 2), np.nan)
        r, sd = self._residual_of(ms)
        cols = []
        for k in range(2):
            e = np.zeros(2)
            e[k] = STAT_FD_STEP
            hi, lo = self.model_stats(z + e), self.model_stats(z - e)
            if hi is None or lo is None:
                return r, np.full((3, 2), np.nan)
            cols.append(-(np.mean(hi, 0) - np.mean(lo, 0)) / (2 * STAT_FD_STEP) / sd)
        J = np.where(self.present[:, None], np.stack(cols, axis=1), 0.0)
        return r, J


@functools.cache
def _stat_solver(cfg: SteadyConfig):
    from tbsjax.solve import initial_y

    @jax.jit
    @traced_without_callbacks
    def run(base, z, t_fine):
        p = _params(base, z)
        ys, _, ok = _solve(base, z, initial_y(p, cfg.scene), t_fine, cfg)
        obs = jax.vmap(lambda t, y: observe(t, y, p, cfg.scene))(t_fine, ys)
        return {c: obs[c] for c in CHANNELS}, ok

    return run


# --- the joint problem ------------------------------------------------------------------------


@dataclass
class RecordMethod:
    """Which model fits one record, and why (reported in the output)."""

    record: str
    method: str  # "periodic" | "statistics"
    reason: str
    spread: dict = field(default_factory=dict)
    multipliers_abs: list | None = None

    def to_dict(self):
        d = {
            "record": self.record,
            "method": self.method,
            "reason": self.reason,
            "cycle_spread_over_noise": self.spread,
        }
        if self.multipliers_abs is not None:
            d["floquet_multipliers_abs"] = self.multipliers_abs
        return d


class SteadyProblem:
    """A joint fit of one K and μ to quasi-steady records (duck-types fitting.Problem for
    identify.optimize: residuals(z, window_s) and evaluate(z, window_s); windows are not
    used: every record is fitted whole)."""

    def __init__(
        self,
        traces: list[MeasuredTrace],
        *,
        model: SteadyModel | None = None,
        base: Params | None = None,
        noise_std: dict | None = None,
        z_probe=None,
        force_method: str | None = None,
    ):
        from .fitting import estimate_noise

        if not traces:
            raise InputError("traces: need at least one record to fit")
        self.model = model or steady_model(SteadyConfig())
        self.traces = traces
        self.noise_source = "sidecar"
        self.evaluations = {"residuals": 0, "jacobian": 0}
        self.records, self.parts, self.methods = [], [], []
        for tr in traces:
            std = dict(noise_std or tr.noise_std or {})
            if any(c not in std for c in tr.present):
                std = {**estimate_noise(tr), **std}
                self.noise_source = "estimated from the data (sidecar has no noise_std)"
            label = tr.label if hasattr(tr, "label") else str(tr.path)
            N, spreads = repeat_period(tr, std)
            spread = spreads.get(1, {})
            if force_method == "statistics" or (force_method is None and N is None):
                rec = SteadyRecord(tr, std, base=base)
                worst = max(spread.values()) if spread else math.nan
                tested = ", ".join(f"{k}: {max(v.values()):.3g}" for k, v in spreads.items())
                why = (
                    f"the record does not repeat: its spread after N revolutions over what its "
                    f"noise explains is ({tested}) for N = 1…{max(spreads) if spreads else 0} "
                    f"(> {REPEAT_SPREAD_MAX:g}); fitted by the statistics of its "
                    f"{cycle_statistics(tr.t, tr.channels, rec.period_s).shape[0]} cycles"
                    if force_method is None
                    else "statistics requested"
                )
                self.records.append(rec)
                self.parts.append(StatisticsRecordModel(rec, self.model.cfg))
                self.methods.append(RecordMethod(label, "statistics", why, spread))
            else:
                N = N or 1
                rec = SteadyRecord(tr, std, base=base, period=N)
                worst = max(spreads[N].values()) if spreads else math.nan
                if not spreads:
                    why = "one cycle only: its repetition cannot be checked"
                elif N == 1:
                    why = f"the record repeats (cycle-to-cycle spread {worst:.3g}× its noise, ≤ {REPEAT_SPREAD_MAX:g})"
                else:
                    before = ", ".join(f"{max(spreads[k].values()):.3g}" for k in range(1, N))
                    why = (
                        f"the record repeats every {N} revolutions (spread after {N}: {worst:.3g}× its "
                        f"noise, ≤ {REPEAT_SPREAD_MAX:g}; after 1…{N - 1}: {before}): a period-{N} orbit"
                    )
                self.records.append(rec)
                self.parts.append(PeriodicRecordModel(rec, self.model))
                method = "periodic" if N == 1 else f"period-{N}"
                self.methods.append(RecordMethod(label, method, why, spread))

    def _each(self, z, jac: bool, exact=False):
        """Per-record residuals (and Jacobians). A periodic record whose model has no stable
        period-1 orbit at z gives NaN (the optimizer rejects that step)."""
        rs, Js = [], []
        for part in self.parts:
            out = part.residuals_and_jacobian(z, exact=exact) if jac else (part.residuals(z), None)
            rs.append(out[0])
            Js.append(out[1])
        return rs, Js

    def residuals(self, z, window_s=None):
        self.evaluations["residuals"] += 1
        return np.concatenate(self._each(z, False)[0])

    def evaluate(self, z, window_s=None, exact: bool = False):
        self.evaluations["jacobian"] += 1
        rs, Js = self._each(z, True, exact)
        return np.concatenate(rs), np.concatenate(Js)

    def subset(self, idx) -> SteadyProblem:
        """A view on some records (same record models and orbit states, shared counts)."""
        import copy

        sub = copy.copy(self)
        sub.parts = [self.parts[k] for k in idx]
        sub.records = [self.records[k] for k in idx]
        sub.methods = [self.methods[k] for k in idx]
        sub.traces = [self.traces[k] for k in idx]
        return sub

    def blocks(self):
        """(start, stop) of each record's rows in the stacked residuals."""
        out, k = [], 0
        for part in self.parts:
            n = 3 if isinstance(part, StatisticsRecordModel) else 3 * part.rec.trace.n
            out.append((k, k + n))
            k += n
        return out

    def report_methods(self):
        for k, part in enumerate(self.parts):
            if (
                isinstance(part, PeriodicRecordModel)
                and part.state is not None
                and part.state.multipliers is not None
            ):
                self.methods[k].multipliers_abs = [
                    round(float(abs(v)), 4) for v in part.state.multipliers[:4]
                ]
        return [m.to_dict() for m in self.methods]


_MODELS: dict = {}


def steady_model(cfg: SteadyConfig) -> SteadyModel:
    if cfg not in _MODELS:
        _MODELS[cfg] = SteadyModel(cfg)
    return _MODELS[cfg]


# --- the fit -------------------------------------------------------------------------------


def is_quasi_steady(trace: MeasuredTrace) -> bool:
    """A record without a known start (no sidecar ``start``) is quasi-steady."""
    return "start" not in trace.sidecar


def fit_steady(
    traces: list[MeasuredTrace],
    *,
    starts=None,
    max_iter: int = 30,
    progress=None,
    noise_std: dict | None = None,
    model: SteadyModel | None = None,
    force_method: str | None = None,
    problem: SteadyProblem | None = None,
    scan_start: bool = True,
    screen: bool = True,
):
    """Fit one (K, μ) to quasi-steady records: Levenberg–Marquardt (identify.optimize) on
    the stacked residuals of every record's model (periodic orbit or cycle statistics),
    from the first of `starts` (default: the physics start), each orbit warm-started
    from the previous iterate's. Returns (FitResult, SteadyProblem); the Jacobian at the
    optimum is recomputed with the tangent D = dy*/dz converged (exact=True)."""
    from . import faults as FA
    from .fitting import FitResult, StageRecord, estimate_noise
    from .optimize import levenberg_marquardt
    from .start import physics_start

    t0 = time.perf_counter()
    reports = []
    if screen and problem is None:
        screened = []
        for tr in traces:
            std = dict(noise_std or tr.noise_std or {})
            std = {**estimate_noise(tr), **std}
            tr, rep = FA.screen(tr, std)
            screened.append(tr)
            reports.append(rep.to_dict())
        traces = screened
    problem = problem or SteadyProblem(traces, model=model, noise_std=noise_std, force_method=force_method)
    starts = [physics_start()] if starts is None else list(starts)
    for K, mu in starts:
        Params.from_rig(K=K, mu=mu)
    z0 = L.from_physical(*starts[0])
    history: list[dict] = []
    scan = []
    if scan_start:
        z0, scan = start_scan(problem, z0, progress=progress)
        if not np.all(np.isfinite(problem.residuals(z0))):
            # a record's model fails at the scan's best point (at 429 rpm the orbit may not
            # exist 25 % off in K): fit the scanned records first, then all from there
            sub = problem.subset(scan_records(problem))
            z0 = levenberg_marquardt(
                sub, z0, max_iter=max_iter, loss_tol=0.5, progress=progress, tag="scanned records"
            )[0]
            if progress:
                import sys

                sys.stderr.write("\n")
            for k, part in enumerate(problem.parts):
                if isinstance(part, PeriodicRecordModel) and not np.all(np.isfinite(part.residuals(z0))):
                    K_, mu_ = (float(v) for v in L.to_physical(z0))
                    problem.parts[k] = StatisticsRecordModel(problem.records[k], problem.model.cfg)
                    problem.methods[k].method = "statistics"
                    problem.methods[k].reason += (
                        f"; but the model has no stable period-1 orbit at the other records' "
                        f"optimum (K = {K_:.3g}, μ = {mu_:.3g}: Newton failed or |multiplier| ≥ 1), "
                        f"so it is fitted by the statistics of its cycles"
                    )
    z, r, J, c, it, conv = levenberg_marquardt(
        problem, z0, max_iter=max_iter, history=history, progress=progress, tag="quasi-steady"
    )
    if progress:
        import sys

        sys.stderr.write("\n")
    r, J = problem.evaluate(z, exact=True)
    c = 0.5 * float(r @ r)
    used = np.concatenate(
        [
            np.asarray(rec.mask).reshape(-1) if isinstance(p, PeriodicRecordModel) else p.present
            for rec, p in zip(problem.records, problem.parts)
        ]
    )
    K, mu = (float(v) for v in L.to_physical(z))
    res = FitResult(
        z=np.asarray(z),
        K=K,
        mu=mu,
        loss=c,
        n_residuals=int(used.sum()),
        iterations=it,
        seconds=time.perf_counter() - t0,
        history=history,
        stages=[StageRecord(window_s=float("nan"), iterations=it, loss=c)],
        starts=[{"K0": starts[0][0], "mu0": starts[0][1], "scan": scan}],
        jacobian=J[used],
        residuals=r[used],
        noise_source=problem.noise_source,
        converged=conv,
        problem=None,
        optimizer="lm",
        evaluations=dict(problem.evaluations),
        faults=reports,
    )
    return res, problem


#: the start scan: offsets in z_K (factors e in K) from the start, walked in this order so
#: each orbit continues from its neighbour's, then offsets in z_D at the best z_K
SCAN_ZK = (0.0, -1.0, -2.0, -3.0, -4.0, -5.0, -6.0)
#: offsets in z_D at the best z_K: none. Measured: at the scan's best z_K (0.26 off in
#: z_K) the loss along z_D varied by 2e-5 relative (K's misfit dominates), its "best"
#: z_D sent LM to μ = 3.9 × the truth, where it stopped 131 above the optimum that LM
#: from the physics z_D reaches (docs/notes/issue-12.md)
SCAN_ZD: tuple = ()
SCAN_MAX_RPM = 350.0


def scan_records(problem: SteadyProblem) -> list[int]:
    """The records the start scan uses: the periodic ones below SCAN_MAX_RPM if any (at
    429 rpm the orbit far from the truth may be unstable: NaN there would make every scan
    point infinite), else all."""
    low = [
        k
        for k, (rec, p) in enumerate(zip(problem.records, problem.parts))
        if isinstance(p, PeriodicRecordModel) and rec.trace.rpm <= SCAN_MAX_RPM
    ]
    return low or list(range(len(problem.parts)))


def start_scan(problem: SteadyProblem, z0, *, progress=None):
    """Residual-only costs along z_K from the start (physics' Hertz K is an upper bound:
    pins and bearings add compliance), then along z_D at the best z_K; returns the best
    point and the scan [(z_K, z_D, cost)]. Every orbit is continued from the previous
    point's (warm start), so the scan costs a few revolutions per point and record."""
    from .optimize import cost

    z0 = np.asarray(z0, float)
    pts = []
    best = (math.inf, z0)
    saved: dict = {}

    # the scan uses the records whose orbits exist over a wide range of K: the periodic
    # ones below SCAN_MAX_RPM if there are any (at 429 rpm the orbit at a K far from the
    # truth may be unstable: NaN there would make every scan point infinite)
    use = scan_records(problem)

    def visit(z):
        nonlocal best
        c = cost(np.concatenate([problem.parts[k].residuals(z) for k in use]))
        pts.append((float(z[0]), float(z[1]), c))
        if progress:
            K, mu = (float(v) for v in L.to_physical(z))
            progress("start scan", len(pts), len(SCAN_ZK) + len(SCAN_ZD), c, K, mu)
        if c < best[0]:
            best = (c, np.asarray(z, float))
            saved.clear()
            saved.update(
                {
                    k: _copy_state(p.state)
                    for k, p in enumerate(problem.parts)
                    if isinstance(p, PeriodicRecordModel)
                }
            )

    rising = 0
    for d in SCAN_ZK:  # downhill from the start; stop two points past the minimum
        before = best[0]
        visit(np.clip(z0 + np.array([d, 0.0]), L.Z_LOWER, L.Z_UPPER))
        rising = rising + 1 if best[0] >= before else 0
        if rising >= 2 or (rising >= 1 and not math.isfinite(pts[-1][2])):
            break
    zk = best[1]
    for d in SCAN_ZD:
        visit(np.clip(zk + np.array([0.0, d]), L.Z_LOWER, L.Z_UPPER))
    for k, st in saved.items():  # the optimizer starts from the best point's orbits
        problem.parts[k].state = st
    if progress:
        import sys

        sys.stderr.write("\n")
    return best[1], pts


def _copy_state(st):
    if st is None:
        return None
    return OrbitState(**{k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in st.__dict__.items()})


def insensitivity_reasons(problem: SteadyProblem, J: np.ndarray, unc) -> dict:
    """Words for a parameter that is not identifiable: which records carry (almost) no
    information on it. {"K": str, "mu": str} (empty when identifiable)."""
    A = L.LOG_JACOBIAN
    J_log = J @ np.linalg.inv(A)  # columns: ∂r/∂ln K, ∂r/∂ln μ
    used_rows = []
    for rec, p in zip(problem.records, problem.parts):
        used_rows.append(
            np.asarray(rec.mask).reshape(-1) if isinstance(p, PeriodicRecordModel) else p.present
        )
    out = {}
    for i, (name, est, word) in enumerate((("K", unc.K, "stiffness"), ("mu", unc.mu, "damping"))):
        if est.identifiable:
            continue
        k = 0
        parts = []
        for (rec, p), u in zip(zip(problem.records, problem.parts), used_rows):
            n = int(u.sum())
            info = float(np.sum(J_log[k : k + n, i] ** 2))
            k += n
            sd = 1.0 / math.sqrt(info) if info > 0 else math.inf
            kind = "settled orbit" if isinstance(p, PeriodicRecordModel) else "cycle statistics"
            if sd > 0.5 * math.log(MAX_RATIO_FOR_WORDS) / 1.96:
                parts.append(
                    f"the {kind} at {rec.trace.rpm:g} rpm ({rec.trace.clearance_mm:g} mm) "
                    f"is insensitive to {word} (alone: sd of ln {name} {sd:.2g})"
                )
        if parts:
            out[name] = f"{'μ' if name == 'mu' else name}: " + "; ".join(parts)
    return out


MAX_RATIO_FOR_WORDS = 3.0
