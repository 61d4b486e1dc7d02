"""Multiple shooting: the model of a quasi-steady record whose cycles do not repeat.

A rattling record has no periodic orbit to stand for it and its initial state is
unknown, so it is cut into M segments of equal length (SEGMENT_S; shorter than the
time over which nearby motions part, benchmarks/divergence.py), each with its own
unknown initial state u_j = (y_j, f_j): the mechanism's state y_j (n,) and the state
f_j of each first-order sensor filter the record's chain has (the accelerometer's and
the torque channel's low-pass, their outputs at the segment's start). K and μ are shared
by every segment and record (Bock 1981; Baake et al., Phys. Rev. A 45 (1992) 5524).

Residuals of one record:

* data: (measured − model)/σ per channel and sample, the model of segment j being the
  solve from u_j over the segment's ADC points through the record's sensor chain;
* continuity: (u_{j+1} − U_j(u_j; z))/σ_c for j < M − 1, U_j the state at the end of
  segment j, σ_c = CONTINUITY_REL × (the state scales; the filtered channels' noise).
  With σ_c this small the continuity rows act as the constraints u_{j+1} = U_j: at the
  optimum the defects are ~1e-3 σ_c (reported), and a fit with σ_c 100× smaller gives
  the same estimates and intervals (docs/identify.md); written as weighted residuals the
  linearised constraints are met by every Gauss–Newton step (the generalised
  Gauss–Newton step is the limit σ_c → 0 of this one), and the merit function is the
  cost itself.

All segments of all records are one vmapped solve (equal lengths), with the tangents
∂/∂(y_j, z) integrated with the primal (tbsjax.flow_with_sensitivities). Segment states
are nuisance parameters: :func:`solve_joint` eliminates them record by record in every
damped Gauss–Newton step (the Schur complement, identify.uncertainty.profiled_information),
and the covariance of (K, μ) is that of the profiled information.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import InputError, Params, Scene, SolverConfig
from tbsjax.model import observe, state_scale

from . import loss as L
from .sensors import SensorChain, block_mean, first_order_lowpass
from .steady import STEADY_SOLVER, SteadyRecord
from .traces import CHANNELS, MeasuredTrace
from .uncertainty import profiled_information

#: segment length (s). Measured (benchmarks/divergence.py): the damped rattling motions
#: at 429 rpm part slowly (λ 3–6 /s over 560 ms; a state error grows ≤ 30× (median) over
#: any window up to a revolution, most of it within 2.5 ms: the contact converts a
#: position error into a rate error), while the paper's nearly elastic joint (μ = 2,
#: 183 rpm) parts with λ = 54 /s, an e-folding time of 18.6 ms. 20 ms keeps every case
#: within about one e-folding and a segment to a few impacts.
SEGMENT_S = 0.02
#: σ_c of the continuity rows relative to the state scales (and the filtered channels'
#: noise): far below what one segment's data tell about its state, far above the
#: solver's error over a segment
CONTINUITY_REL = 1e-3
#: the batch of segments is padded to a multiple of this (records share compiles)
BATCH_BUCKET = 8
#: the quasi-steady solver (steady.STEADY_SOLVER) with a step budget sized for one
#: segment: a trial state far off (an optimizer step into deep penetration) fails fast
#: instead of grinding through the periodic solver's 400 000 steps
SHOOTING_SOLVER = dataclasses.replace(STEADY_SOLVER, max_steps=40_000)


@dataclass(frozen=True)
class ShootingConfig:
    """Static part of a multiple-shooting model (hashable): scene, solver and the sensor
    chain of the records it fits."""

    scene: Scene = L.FIT_SCENE
    solver: SolverConfig = SHOOTING_SOLVER
    chain: SensorChain = SensorChain()

    @property
    def filters(self) -> tuple[tuple[int, float], ...]:
        """(channel index, cut-off Hz) of each first-order filter of the chain: its output
        at a segment's start is an unknown of the segment."""
        ch = self.chain
        return tuple(
            (i, fc) for i, fc in ((1, ch.accel_cutoff_hz), (2, ch.torque_cutoff_hz)) if fc is not None
        )


def _channels(t, y, p, scene):
    obs = observe(t, y, p, scene)
    return jnp.stack([obs[c] for c in CHANNELS])  # (3,)


def _chain(obs, f, dt_fine, cfg: ShootingConfig):
    """The record's sensor chain over one segment (identify.sensors: α = sin θ3 from the
    eddy pair, the filters, the integrating ADC): observables at the segment's ADC points
    (F, 3) and the filters' outputs f (n_f,) just before its first point -> model
    channels (3, F/m) and the filters' outputs at its last point (n_f,). A filter started
    from f is the chain's filter run over [f, x] (it starts at rest on its first input)."""
    ch = cfg.chain
    x = [obs[:, 0], obs[:, 1], obs[:, 2]]
    if ch.alpha_from_eddy:
        x[0] = jnp.sin(x[0])
    ends = []
    for k, (i, fc) in enumerate(cfg.filters):
        x[i] = first_order_lowpass(jnp.concatenate([f[k : k + 1], x[i]]), dt_fine, fc)[1:]
        ends.append(x[i][-1])
    model = jnp.stack([block_mean(v, ch.oversample) for v in x])
    return model, jnp.stack(ends) if ends else jnp.zeros((0,))


class ShootingModel:
    """Compiled segment solves for one ShootingConfig, vmapped over segments: every
    segment starts at its own crank angle θ10_j, state u_j = (y_j, f_j), clearance and
    speed, and is saved at the same times t_rel (F,) after its start (its ADC points).
    Shapes (B segments, q = n + n_f unknowns each, m_s = F/m samples):

    * ``primal(base, z, r0, omega, theta10, y0, f0, t_rel)`` -> model channels
      (B, 3, m_s), end state u (B, q), status (B,);
    * ``tangent(...)`` adds ∂model/∂(u_j, z) (B, 3, m_s, q + 2) and ∂u_end/∂(u_j, z)
      (B, q, q + 2): the flow's tangents integrated with the primal
      (tbsjax.flow_with_sensitivities), pushed through the chain by JVPs.

    Changing any traced value never recompiles (one compile per segment length)."""

    def __init__(self, cfg: ShootingConfig = ShootingConfig()):
        self.cfg = cfg
        scene, solver = cfg.scene, cfg.solver
        nf = len(cfg.filters)

        def params(base, z, r0, omega, theta10):
            K, mu = L.to_physical(z)
            return base.replace(K=K, mu=mu, r0=r0, omega=omega, theta10=theta10)

        def primal(base, z, r0, omega, theta10, y0, f0, t_rel):
            p = params(base, z, r0, omega, theta10)
            ys, code = tbsjax.flow(p, y0, t_rel, scene=scene, solver=solver)
            obs = jax.vmap(lambda t, y: _channels(t, y, p, scene))(t_rel, ys)
            model, f_end = _chain(obs, f0, t_rel[0], cfg)
            return model, jnp.concatenate([ys[-1], f_end]), code

        def tangent(base, z, r0, omega, theta10, y0, f0, t_rel):
            p = params(base, z, r0, omega, theta10)
            n = y0.shape[0]
            ys, dy0, dp, code = tbsjax.flow_with_sensitivities(
                p, y0, t_rel, scene=scene, solver=solver, wrt=("K", "mu")
            )
            K, mu = p.K, p.mu
            e = L.DISSIPATION_EXPONENT
            # ∂/∂z: z_K moves K and μ (μ = μ_ref e^{z_D + 0.8 z_K}), z_D moves μ
            dz = jnp.stack([dp["K"] * K + dp["mu"] * e * mu, dp["mu"] * mu], axis=-1)  # (F, n, 2)
            S = jnp.concatenate([dy0, dz], axis=-1)  # (F, n, n + 2): columns y0, z

            def one(t, y, s):
                def g(yy, KK, mm):
                    return _channels(t, yy, p.replace(K=KK, mu=mm), scene)

                obs, (gy, gK, gm) = g(y, K, mu), jax.jacfwd(g, argnums=(0, 1, 2))(y, K, mu)
                direct = jnp.stack([gK * K + gm * e * mu, gm * mu], axis=-1)  # (3, 2)
                return obs, gy @ s + jnp.concatenate([jnp.zeros((3, n)), direct], axis=1)

            obs, dobs = jax.vmap(one)(t_rel, ys, S)  # (F, 3), (F, 3, n + 2)
            model, f_end = _chain(obs, f0, t_rel[0], cfg)
            # tangents of (obs, f0) in the column order (y0, f0, z)
            T_obs = jnp.concatenate([dobs[..., :n], jnp.zeros(dobs.shape[:2] + (nf,)), dobs[..., n:]], -1)
            T_f = jnp.concatenate([jnp.zeros((nf, n)), jnp.eye(nf), jnp.zeros((nf, 2))], axis=1)

            def push(to, tf):
                return jax.jvp(lambda o, f: _chain(o, f, t_rel[0], cfg), (obs, f0), (to, tf))[1]

            dmodel, df_end = jax.vmap(push, in_axes=(-1, -1), out_axes=-1)(T_obs, T_f)
            dy_end = jnp.concatenate([S[-1][:, :n], jnp.zeros((n, nf)), S[-1][:, n:]], axis=1)
            end = jnp.concatenate([ys[-1], f_end])
            return model, dmodel, end, jnp.concatenate([dy_end, df_end]), code

        axes = (None, None, 0, 0, 0, 0, 0, None)
        self.primal = jax.jit(jax.vmap(primal, in_axes=axes))
        self.tangent = jax.jit(jax.vmap(tangent, in_axes=axes))


@functools.cache
def shooting_model(cfg: ShootingConfig) -> ShootingModel:
    return ShootingModel(cfg)


# --- one record -----------------------------------------------------------------------------


class ShootingRecord:
    """One record cut into M segments of m_s samples (the last n − M·m_s samples, fewer
    than one segment, are not fitted and are reported), prepared for the shooting model.

    Segment j starts at τ_j = j·m_s·Δt − Δt (model time from the record's first sample;
    the ADC integrates sample i over (t_i − Δt, t_i]), crank angle θ10_j = θ_first + ω τ_j,
    and is saved at its m_s·m ADC points (m = the chain's oversampling). Unknowns per
    segment, scaled: y_j / state_scale and f_j / σ of the filtered channel."""

    def __init__(
        self,
        trace: MeasuredTrace,
        noise_std: dict,
        *,
        chain: SensorChain | None = None,
        base: Params | None = None,
        segment_s: float = SEGMENT_S,
        scene: Scene = L.FIT_SCENE,
    ):
        self.rec = SteadyRecord(trace, noise_std, chain, base)
        self.trace = trace
        self.chain = ch = self.rec.chain
        self.scene = scene
        dt, m = trace.dt, ch.oversample
        self.m_s = max(2, int(round(segment_s / dt)))
        self.M = trace.n // self.m_s
        if self.M < 2:
            raise InputError(
                f"{trace.path}: {trace.n} samples, fewer than two shooting segments of {self.m_s} samples"
            )
        self.segment_s = self.m_s * dt
        self.n_used = self.M * self.m_s
        self.F = self.m_s * m
        self.t_rel = dt / m * np.arange(1, self.F + 1)
        self.tau = np.arange(self.M) * self.m_s * dt - dt
        base = self.rec.base
        self.omega = float(base.omega)
        self.r0 = float(base.r0)
        self.theta_start = self.rec.theta_first + self.omega * self.tau  # unwrapped
        self.theta10 = np.remainder(self.theta_start + math.pi, 2 * math.pi) - math.pi
        self.filters = ShootingConfig(scene=scene, chain=ch).filters
        scale = np.asarray(state_scale(scene, base))
        self.n = scale.shape[0]
        self.q = self.n + len(self.filters)
        self.u_scale = np.concatenate([scale, [self.rec.sigma[i] for i, _ in self.filters]])
        self.continuity_rel = CONTINUITY_REL
        used = slice(0, self.n_used)
        self.measured = self.rec.measured[:, used].reshape(3, self.M, self.m_s).transpose(1, 0, 2)
        self.weight = self.rec.weight[:, used].reshape(3, self.M, self.m_s).transpose(1, 0, 2)
        self.n_data = int(np.count_nonzero(self.weight))

    @property
    def sigma_c(self) -> np.ndarray:
        """σ of the continuity rows (q,): continuity_rel × (state scales, filter σ)."""
        return self.continuity_rel * self.u_scale

    @property
    def n_states(self) -> int:
        return self.M * self.q

    @property
    def n_continuity(self) -> int:
        return (self.M - 1) * self.q

    # the start -------------------------------------------------------------------------------
    def initial_states(self) -> np.ndarray:
        """(M, q) scaled: the measured α at each segment's start and its smoothed rate
        (a local quadratic over ±3 samples); the link placed so that the tripod centre A
        sits on the sleeve axis (within the clearance, y_A = l1 sin θ1 − l2 sin θ2 +
        l3 sin α = 0, and its rate), the nominal mechanism where α is not recorded; the
        groove at rest; the filters at the measured channel."""
        tr = self.trace
        p = self.rec.base
        l1, l2, l3 = float(p.l1), float(p.l2), float(p.l3)
        t = np.arange(tr.n) * tr.dt
        a = np.asarray(tr.channels.get("alpha", np.full(tr.n, np.nan)), float)
        if self.chain.alpha_from_eddy:
            a = np.arcsin(np.clip(a, -1.0, 1.0))
        free = list(self.scene.free_coordinates)
        out = np.zeros((self.M, self.q))
        for j in range(self.M):
            th1 = self.theta_start[j]
            q = np.zeros(4)
            u = np.zeros(4)
            q[0], u[0] = th1, self.omega
            near = np.abs(t - self.tau[j]) <= 3.5 * tr.dt
            ok = near & np.isfinite(a)
            al, al_dot = 0.0, 0.0
            if ok.sum() >= 3:
                c = np.polyfit(t[ok] - self.tau[j], a[ok], 2)
                al, al_dot = c[2], c[1]
            s2 = (l1 * math.sin(th1) + l3 * math.sin(al)) / l2
            q[1], q[2] = math.asin(s2), al
            u[1] = (l1 * math.cos(th1) * self.omega + l3 * math.cos(al) * al_dot) / (l2 * math.cos(q[1]))
            u[2] = al_dot
            y = np.concatenate([q[free], u[free]])
            f = []
            for i, _ in self.filters:
                x = np.asarray(tr.channels.get(CHANNELS[i], np.full(tr.n, np.nan)), float)
                good = np.isfinite(x)
                f.append(float(np.interp(self.tau[j], t[good], x[good])) if good.any() else 0.0)
            out[j] = np.concatenate([y, f]) / self.u_scale
        return out

    def unscale(self, w) -> np.ndarray:
        """Scaled unknowns (M, q) -> u (M, q) in SI: (y (n), f (n_f)) per segment."""
        return np.asarray(w).reshape(self.M, self.q) * self.u_scale

    # residuals ---------------------------------------------------------------------------
    def residuals(self, w, flow_out):
        """Weighted residuals (R,) of this record: data (M·3·m_s, segment-major), then
        continuity ((M − 1)·q). flow_out = (model (M, 3, m_s), u_end (M, q))."""
        model, end = flow_out
        u = self.unscale(w)
        rd = (self.weight * (self.measured - model)).reshape(-1)
        rc = ((u[1:] - end[:-1]) / self.sigma_c).reshape(-1)
        return np.concatenate([rd, rc])

    def residuals_and_jacobian(self, w, flow_out):
        """(r (R,), J_z (R, 2), J_w) in the scaled unknowns, J_w a :class:`BandedJacobian`
        (each data row sees one segment's unknowns, each continuity row two); flow_out =
        (model, dmodel (M, 3, m_s, q + 2), u_end, dend (M, q, q + 2)) of its segments."""
        model, dmodel, end, dend = flow_out
        M, q, ms = self.M, self.q, self.m_s
        r = self.residuals(w, (model, end))
        W = -self.weight[..., None]
        A = (W * dmodel[..., :q] * self.u_scale).reshape(M, 3 * ms, q)
        Zd = (W * dmodel[..., q:]).reshape(M, 3 * ms, 2)
        inv = 1.0 / self.sigma_c
        C = -inv[None, :, None] * dend[:-1, :, :q] * self.u_scale[None, None, :]
        Yc = -inv[None, :, None] * dend[:-1, :, q:]
        E = inv * self.u_scale  # ∂(continuity j)/∂w_{j+1}: diagonal
        nd = M * 3 * ms
        Jz = np.concatenate([Zd.reshape(-1, 2), Yc.reshape(-1, 2)])
        bj = BandedJacobian(
            A=A, Zd=Zd, rd=r[:nd].reshape(M, 3 * ms), C=C, E=E, Yc=Yc, rc=r[nd:].reshape(M - 1, q)
        )
        return r, Jz, bj

    def continuity_defects(self, r) -> float:
        """max |defect| / σ_c at r (the continuity rows of this record's residuals)."""
        rc = np.asarray(r)[self.M * 3 * self.m_s :]
        return float(np.max(np.abs(rc))) if rc.size else 0.0

    def segment_growth(self, dend) -> np.ndarray:
        """σ_max of each segment's scaled tangent map ∂y_end/∂y_j (M,): how much a state
        error grows over one segment at the current estimate."""
        s = self.u_scale[: self.n]
        phi = np.asarray(dend)[:, : self.n, : self.n] / s[None, :, None] * s[None, None, :]
        return np.linalg.svd(phi, compute_uv=False)[:, 0]


# --- the segments of all records, one solve -------------------------------------------------


class SegmentBatch:
    """All segments of the shooting records with the same save grid t_rel, solved as one
    vmapped batch (padded to BATCH_BUCKET by repeating the last segment)."""

    def __init__(self, records: list[ShootingRecord], model: ShootingModel):
        self.records = records
        self.model = model
        F = {r.F for r in records}
        t_rel = {tuple(np.round(r.t_rel * 1e12)) for r in records}
        if len(F) != 1 or len(t_rel) != 1:
            raise InputError(
                "records: multiple shooting needs the same sample rate, oversampling and segment "
                "length for every record it fits together"
            )
        self.t_rel = jnp.asarray(records[0].t_rel)
        self.sizes = [r.M for r in records]
        B = sum(self.sizes)
        self.B = B
        pad = (-B) % BATCH_BUCKET
        idx = np.concatenate([np.arange(B), np.full(pad, B - 1)])
        cat = np.concatenate
        self.r0 = jnp.asarray(cat([np.full(r.M, r.r0) for r in records])[idx])
        self.omega = jnp.asarray(cat([np.full(r.M, r.omega) for r in records])[idx])
        self.theta10 = jnp.asarray(cat([r.theta10 for r in records])[idx])
        self.idx = idx
        self.base = records[0].rec.base
        self.stats = {"primal": 0, "tangent": 0}

    def _u0(self, ws):
        u = np.concatenate([r.unscale(w) for r, w in zip(self.records, ws)])[self.idx]
        n = self.records[0].n
        return jnp.asarray(u[:, :n]), jnp.asarray(u[:, n:])

    def _split(self, arr):
        out, k = [], 0
        for m in self.sizes:
            out.append(np.asarray(arr[k : k + m]))
            k += m
        return out

    def primal(self, z, ws):
        """[(model, u_end)] per record, or None if a segment's solve failed."""
        out = self.model.primal(
            self.base, jnp.asarray(z), self.r0, self.omega, self.theta10, *self._u0(ws), self.t_rel
        )
        self.stats["primal"] += 1
        if np.any(np.asarray(out[-1])[: self.B] != 0):
            return None
        return list(zip(*(self._split(a) for a in out[:-1])))

    def tangent(self, z, ws):
        """[(model, dmodel, u_end, dend)] per record, or None if a segment's solve failed."""
        out = self.model.tangent(
            self.base, jnp.asarray(z), self.r0, self.omega, self.theta10, *self._u0(ws), self.t_rel
        )
        self.stats["tangent"] += 1
        if np.any(np.asarray(out[-1])[: self.B] != 0):
            return None
        return list(zip(*(self._split(a) for a in out[:-1])))


# --- the joint damped Gauss–Newton with nuisance states eliminated -----------------------------


class ShootingParts:
    """The shooting records of a fit with their unknown segment states, evaluated as one
    batch: residuals(z, ws), evaluate(z, ws) -> per record (r, J_z, J_w)."""

    def __init__(self, records: list[ShootingRecord], model: ShootingModel):
        self.records = records
        self.batch = SegmentBatch(records, model) if records else None

    def residuals(self, z, ws):
        if not self.records:
            return []
        out = self.batch.primal(z, ws)
        if out is None:
            return None
        return [rec.residuals(w, o) for rec, w, o in zip(self.records, ws, out)]

    def evaluate(self, z, ws):
        if not self.records:
            return [], []
        out = self.batch.tangent(z, ws)
        if out is None:
            return None, None
        return [rec.residuals_and_jacobian(w, o) for rec, w, o in zip(self.records, ws, out)], out


@dataclass
class BandedJacobian:
    """The Jacobian of one shooting record's residuals with respect to its scaled segment
    states, by blocks (M segments, q unknowns each, d = 3·m_s data rows each):
    data rows of segment j: A[j] (d, q) on w_j, Zd[j] (d, 2) on z, residuals rd[j];
    continuity rows j < M − 1: C[j] (q, q) on w_j, diag(E) (q,) on w_{j+1}, Yc[j] (q, 2)
    on z, residuals rc[j]. Row order as the record's residuals: all data, then all
    continuity."""

    A: np.ndarray
    Zd: np.ndarray
    rd: np.ndarray
    C: np.ndarray
    E: np.ndarray
    Yc: np.ndarray
    rc: np.ndarray

    @property
    def shape(self):
        M, d, q = self.A.shape
        return (M * d + (M - 1) * q, M * q)

    def dense(self) -> np.ndarray:
        """The full (R, M·q) matrix (for checks; the fit never forms it)."""
        M, d, q = self.A.shape
        J = np.zeros(self.shape)
        for j in range(M):
            J[j * d : (j + 1) * d, j * q : (j + 1) * q] = self.A[j]
        for j in range(M - 1):
            rows = slice(M * d + j * q, M * d + (j + 1) * q)
            J[rows, j * q : (j + 1) * q] = self.C[j]
            J[rows, (j + 1) * q : (j + 2) * q] = np.diag(self.E)
        return J

    def columns_norm(self) -> np.ndarray:
        """‖column‖ of the dense matrix (M·q,) (Marquardt's scaling)."""
        M, d, q = self.A.shape
        sq = np.sum(self.A**2, axis=1)  # (M, q)
        sq[:-1] += np.sum(self.C**2, axis=1)
        sq[1:] += self.E[None, :] ** 2
        return np.sqrt(sq).reshape(-1)


def _eliminate_banded(bj: BandedJacobian, lam: float, D):
    """Block recursion of the QR of one record's banded system (its states eliminated in
    time order, a square-root smoother): returns (P_z rows, p_r rows, back) as
    :func:`eliminate` does for a dense block, in O(M q²(d + q)) instead of O(R (M q)²)."""
    M, d, q = bj.A.shape
    D = np.asarray(D, float).reshape(M, q)
    sl = math.sqrt(lam)
    carry = np.zeros((0, q + 3))  # rows on [w_j | z | rhs]
    out, factors = [], []
    for j in range(M):
        last = j == M - 1
        rows = [
            np.hstack([carry[:, :q], np.zeros((len(carry), q)), carry[:, q:]]),
            np.hstack([bj.A[j], np.zeros((d, q)), bj.Zd[j], bj.rd[j][:, None]]),
        ]
        if lam > 0:
            rows.append(np.hstack([sl * np.diag(D[j]), np.zeros((q, q + 3))]))
        if not last:
            rows.append(np.hstack([bj.C[j], np.diag(bj.E), bj.Yc[j], bj.rc[j][:, None]]))
        blk = np.vstack(rows)
        Q, _ = np.linalg.qr(blk[:, :q], mode="complete")
        T = Q.T @ blk
        factors.append((T[:q, :q], T[:q, q : 2 * q], T[:q, 2 * q : 2 * q + 2], T[:q, -1]))
        rest = T[q:, q:]  # [w_{j+1} | z | rhs]
        if last:
            out.append(rest[:, q:])
            break
        Q2, _ = np.linalg.qr(rest[:, :q], mode="complete")
        T2 = Q2.T @ rest
        carry = T2[:q]
        out.append(T2[q:, q:])
    pure = np.vstack(out)

    def back(dz):
        dw = np.zeros((M, q))
        nxt = np.zeros(q)
        for j in range(M - 1, -1, -1):
            R, S, Zr, br = factors[j]
            dw[j] = -_solve_triangular(R, br + Zr @ dz + S @ nxt)
            nxt = dw[j]
        return dw.reshape(-1)

    return pure[:, :2], pure[:, 2], back


def eliminate(blocks, lam=0.0, D_w=None):
    """The damped Gauss–Newton system with every block's nuisance unknowns eliminated.

    blocks: [(r (R_k,), J_z (R_k, 2), J_w (R_k, q_k) or None)]; lam ≥ 0 the damping and
    D_w [(q_k,)] the scaling of each block's unknowns (Marquardt). For each block, a QR
    of [J_w; √λ D_w] removes from J_z and r their parts in its column space (the Schur
    complement A − B C⁻¹ Bᵀ of the normal equations, without forming them). Returns
    (P_z (ΣR, 2), p_r (ΣR,), back) with the reduced least-squares problem
    min ‖P_z dz + p_r‖² and back(dz) -> [dw_k]."""
    Pz, pr, solvers = [], [], []
    for k, (r, Jz, Jw) in enumerate(blocks):
        if Jw is None or Jw.shape[1] == 0:
            Pz.append(Jz)
            pr.append(r)
            solvers.append(None)
            continue
        if isinstance(Jw, BandedJacobian):
            P, p, b = _eliminate_banded(Jw, lam, D_w[k] if D_w is not None else np.ones(Jw.shape[1]))
            Pz.append(P)
            pr.append(p)
            solvers.append(b)
            continue
        q = Jw.shape[1]
        A = Jw if lam == 0 else np.vstack([Jw, math.sqrt(lam) * np.diag(D_w[k])])
        Bz = Jz if lam == 0 else np.vstack([Jz, np.zeros((q, 2))])
        br = r if lam == 0 else np.concatenate([r, np.zeros(q)])
        Q, R = np.linalg.qr(A)
        QtB, Qtr = Q.T @ Bz, Q.T @ br
        Pz.append(Bz - Q @ QtB)
        pr.append(br - Q @ Qtr)
        solvers.append((R, QtB, Qtr))

    def back(dz):
        out = []
        for s in solvers:
            if s is None:
                out.append(None)
                continue
            if callable(s):
                out.append(s(dz))
                continue
            R, QtB, Qtr = s
            out.append(-_solve_triangular(R, Qtr + QtB @ dz))
        return out

    return np.concatenate(Pz), np.concatenate(pr), back


def _solve_triangular(R, b):
    from scipy.linalg import solve_triangular

    return solve_triangular(R, b, lower=False, check_finite=False)


def information(blocks, D_w=None) -> tuple[np.ndarray, list[np.ndarray]]:
    """Fisher information of z with every block's nuisance unknowns profiled out (the
    Schur complement A − B C⁻¹ Bᵀ: identify.uncertainty.profiled_information for a
    dense block, the banded elimination for a shooting record), total and per block
    (they add: the blocks share only z). Unknowns no residual sees (the groove's rotation
    at β = 0) are held by the floor damping LAMBDA_FLOOR (a prior of ~1e5 state scales)."""
    per = []
    for k, (r, Jz, Jw) in enumerate(blocks):
        if Jw is None:
            per.append(Jz.T @ Jz)
        elif isinstance(Jw, BandedJacobian):
            D = D_w[k] if D_w is not None else np.maximum(Jw.columns_norm(), 1.0)
            P, _, _ = _eliminate_banded(Jw, LAMBDA_FLOOR, D)
            per.append(P.T @ P)
        else:
            per.append(profiled_information(Jz, Jw))
    return sum(per), per


#: smallest damping of the elimination (relative to the Marquardt scaling): directions the
#: data do not see at all (the groove's rotation at β = 0 enters the channels only at
#: second order) stay bounded instead of dividing by a round-off pivot
LAMBDA_FLOOR = 1e-10


@dataclass
class JointState:
    """Unknowns of a joint fit: z (2,) and the scaled segment states of each shooting
    record [(M_k, q_k)]."""

    z: np.ndarray
    ws: list


class JointProblem:
    """One K and μ for records fitted by multiple shooting (their segment states are
    unknowns too) and records whose model has no free states (periodic orbits: objects
    with ``residuals(z)`` and ``residuals_and_jacobian(z)``, e.g. steady.PeriodicRecordModel).

    blocks(state) -> [(r, J_z, J_w or None)] per record (shooting records first), the
    input of :func:`eliminate`; residuals(state) -> [r]; both None where a solve fails."""

    def __init__(self, shooting: list[ShootingRecord], others=(), model: ShootingModel | None = None):
        self.shooting = list(shooting)
        self.others = list(others)
        chains = {rec.chain for rec in self.shooting}
        if len(chains) > 1:
            raise InputError("records: multiple shooting fits records of one sensor chain together")
        scene = self.shooting[0].scene if self.shooting else L.FIT_SCENE
        self.model = model or shooting_model(
            ShootingConfig(scene=scene, chain=chains.pop() if chains else SensorChain())
        )
        self.parts = ShootingParts(self.shooting, self.model)
        self.evaluations = {"residuals": 0, "jacobian": 0}
        self.last_flow = None

    def initial_states(self) -> list:
        return [rec.initial_states() for rec in self.shooting]

    def residuals(self, st: JointState):
        self.evaluations["residuals"] += 1
        sh = self.parts.residuals(st.z, st.ws)
        if sh is None:
            return None
        rs = list(sh) + [np.asarray(o.residuals(st.z)) for o in self.others]
        return rs if all(np.all(np.isfinite(r)) for r in rs) else None

    def blocks(self, st: JointState):
        self.evaluations["jacobian"] += 1
        sh, flow = self.parts.evaluate(st.z, st.ws)
        if sh is None:
            return None
        self.last_flow = flow
        out = list(sh)
        for o in self.others:
            r, J = o.residuals_and_jacobian(st.z)
            out.append((np.asarray(r), np.asarray(J), None))
        ok = all(np.all(np.isfinite(r)) and np.all(np.isfinite(Jz)) for r, Jz, _ in out)
        return out if ok else None


def _matvec(Jw, dw):
    if not isinstance(Jw, BandedJacobian):
        return Jw @ dw
    M, d, q = Jw.A.shape
    x = dw.reshape(M, q)
    data = np.einsum("jdq,jq->jd", Jw.A, x).reshape(-1)
    cont = (np.einsum("jaq,jq->ja", Jw.C, x[:-1]) + Jw.E[None, :] * x[1:]).reshape(-1)
    return np.concatenate([data, cont])


def _cost(rs) -> float:
    return math.inf if rs is None else 0.5 * float(sum(r @ r for r in rs))


def _step(blocks, lam, D_z, D_w, fix_z):
    """Damped Gauss–Newton step (dz, [dw_k]) and the decrease its linear model predicts."""
    lam_w = max(lam, LAMBDA_FLOOR)
    Pz, pr, back = eliminate(blocks, lam_w, D_w)
    if fix_z:
        dz = np.zeros(2)
    else:
        A = np.vstack([Pz, math.sqrt(lam) * np.diag(D_z)]) if lam > 0 else Pz
        b = np.concatenate([-pr, np.zeros(2)]) if lam > 0 else -pr
        dz = np.linalg.lstsq(A, b, rcond=None)[0]
    dws = back(dz)
    lin = 0.0
    for (r, Jz, Jw), dw in zip(blocks, dws):
        res = r + Jz @ dz + (_matvec(Jw, dw) if dw is not None else 0.0)
        lin += 0.5 * float(res @ res)
    c = 0.5 * float(sum(r @ r for r, _, _ in blocks))
    return dz, dws, c - lin


def solve_joint(
    problem: JointProblem,
    z0,
    ws0=None,
    *,
    max_iter: int = 40,
    loss_tol: float = 0.05,
    max_rejections: int = 8,
    fix_z: bool = False,
    progress=None,
    tag: str = "multiple shooting",
    history: list | None = None,
):
    """Minimise ½Σ‖r‖² over z and every shooting record's segment states by
    Levenberg–Marquardt (Marquardt scaling, Nielsen's damping update), each step solving
    the damped Gauss–Newton system with the segment states eliminated record by record
    (:func:`eliminate`): a step costs one tangent solve of all segments (and the periodic
    records' r and J) plus one primal solve per trial.

    Stops when the Gauss–Newton decrement (the decrease an undamped step predicts, all
    unknowns) is below loss_tol (0.05: a tenth of one standard deviation's Δ½χ²), after
    max_rejections rejected trials in a row (the adaptive solve's jitter floor), or after
    max_iter steps. fix_z: only the states move (the start's state fit).

    Returns (JointState, blocks at it, cost, iterations, converged)."""
    ws = [np.array(w, float) for w in (problem.initial_states() if ws0 is None else ws0)]
    st = JointState(np.clip(np.asarray(z0, float), L.Z_LOWER, L.Z_UPPER), ws)
    blocks = problem.blocks(st)
    if blocks is None:
        K, mu = (float(v) for v in L.to_physical(st.z))
        raise tbsjax.SimulationError(f"fit: the segment solves failed at the start K = {K:.3g}, μ = {mu:.3g}")
    c = _cost([b[0] for b in blocks])
    D_z = np.zeros(2)
    D_w = [np.zeros(w.size) for w in ws]
    lam, nu = 1e-3, 2.0
    it, rejected, converged = 0, 0, False
    while it < max_iter:
        D_z = np.maximum(D_z, np.linalg.norm(np.vstack([b[1] for b in blocks]), axis=0))
        for k, (_, _, Jw) in enumerate(blocks[: len(ws)]):
            norm = Jw.columns_norm() if isinstance(Jw, BandedJacobian) else np.linalg.norm(Jw, axis=0)
            D_w[k] = np.maximum(D_w[k], norm)
        # unknowns are scaled to O(1) (state scales, filter σ): a floor of 1 bounds the
        # steps along directions the residuals hardly see (the groove's rotation)
        D_w = [np.maximum(d, 1.0) for d in D_w]
        D_z = np.maximum(D_z, 1.0)
        _, _, decrement = _step(blocks, 0.0, D_z, D_w, fix_z)
        if decrement < loss_tol:
            converged = True
            break
        dz, dws, predicted = _step(blocks, lam, D_z, D_w, fix_z)
        trial = JointState(st.z + dz, [w + dw.reshape(w.shape) for w, dw in zip(st.ws, dws)])
        inside = np.all(trial.z >= L.Z_LOWER) and np.all(trial.z <= L.Z_UPPER)
        c_new = _cost(problem.residuals(trial)) if inside else math.inf
        it += 1
        rho = (c - c_new) / predicted if predicted > 0 and math.isfinite(c_new) else -1.0
        accepted = rho > 0
        if accepted:
            new_blocks = problem.blocks(trial)
            if new_blocks is None:
                accepted = False
        if accepted:
            st, blocks, c = trial, new_blocks, _cost([b[0] for b in new_blocks])
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu, rejected = 2.0, 0
        else:
            lam *= nu
            nu *= 2.0
            rejected += 1
        K, mu = (float(v) for v in L.to_physical(st.z))
        if history is not None:
            history.append(
                {
                    "stage": tag,
                    "iteration": it,
                    "loss": c,
                    "K": K,
                    "mu": mu,
                    "accepted": bool(accepted),
                    "gn_decrement": decrement,
                    "damping": lam,
                }
            )
        if progress is not None:
            progress(tag, it, max_iter, c, K, mu)
        if rejected >= max_rejections:
            converged = True  # the cost's jitter floor: no descent left to find
            break
    return st, blocks, c, it, converged


#: the continuity homotopy: σ_c / scale of the stages of :func:`fit_records` (the last is
#: the fit's). A start far from the optimum has defects of O(1) scale at every segment
#: boundary; weighted at the final σ_c they would be 1e6× the data misfit, and the
#: Gauss–Newton steps of that stiff problem crawl (measured: 40 steps from truth × (1.1,
#: 0.9) left the cost at 6e12). Loose continuity first lets every segment fit its data;
#: each stage then tightens it 10× from the previous optimum.
CONTINUITY_SCHEDULE = (1.0, 1e-1, 1e-2, CONTINUITY_REL)


def fit_records(
    problem: JointProblem,
    z0,
    *,
    schedule=CONTINUITY_SCHEDULE,
    max_iter: int = 30,
    progress=None,
    history: list | None = None,
    fit_states_first: bool = True,
    ws0=None,
):
    """The multiple-shooting fit: the segment states at z0 from the data (z fixed,
    loosest continuity), then z and the states together through the continuity
    homotopy. Returns (JointState, blocks, cost, iterations, converged)."""
    ws = ws0
    its = 0
    z = np.asarray(z0, float)
    for k, rel in enumerate(schedule):
        for rec in problem.shooting:
            rec.continuity_rel = rel
        if k == 0 and fit_states_first:
            st, blocks, c, it, conv = solve_joint(
                problem,
                z,
                ws,
                max_iter=max_iter,
                fix_z=True,
                progress=progress,
                tag=f"states (σc {rel:g})",
                history=history,
            )
            ws, its = st.ws, its + it
            if progress:
                sys.stderr.write("\n")
        st, blocks, c, it, conv = solve_joint(
            problem,
            z,
            ws,
            max_iter=max_iter,
            progress=progress,
            tag=f"joint (σc {rel:g})",
            history=history,
        )
        z, ws, its = st.z, st.ws, its + it
        if progress:
            sys.stderr.write("\n")
    return st, blocks, c, its, conv
