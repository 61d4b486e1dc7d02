"""A record's own motion by multiple shooting with Bock's condensed generalised Gauss–Newton.

A record that does not repeat (a rattling joint) has no orbit to stand for it. Its motion
is cut into M short segments of L samples; segment j starts at τ_j (the start of its
first sample's ADC window) from its own unknown u_j = (y_j / scale, f_j / σ): the
mechanism's state y (tbsjax.model layout, in its state scales) and the outputs f of the
sensor chain's first-order filters (the accelerometer's and the torque channel's, in
their channels' noise). K and μ (z, identify.coords) are shared. The residuals of
segment j are its samples' weighted misfits r_j(u_j, z); the continuity gaps

    c_j = U_j(u_j, z) − u_{j+1},   j = 0 … M − 2,

(U_j the segment's end) are constraints, linearised in every step (Bock 1983; Baake,
Baake, Bock & Briggs, Phys. Rev. A 45 (1992) 5524): a step may leave the motion
discontinuous, and the gaps close at convergence.

**The step** (`condensed_step`): minimise Σ_j ‖r_j + D_j Δu_j + E_j Δz‖² subject to
c_j + G_j Δu_j + P_j Δz − Δu_{j+1} = 0, with D_j = ∂r_j/∂u_j, E_j = ∂r_j/∂z,
G_j = ∂U_j/∂u_j, P_j = ∂U_j/∂z. The constraints give Δu_j = Φ_j Δu_0 + Ψ_j Δz + a_j
(Φ_0 = I, Ψ_0 = 0, a_0 = 0; Φ_{j+1} = G_j Φ_j, Ψ_{j+1} = G_j Ψ_j + P_j,
a_{j+1} = G_j a_j + c_j), and the step is the least-squares problem in (Δu_0, Δz)
alone: cost linear in M, never the (M·q)² system. Over a long record the product of the
G_j grows along the motion's unstable directions and the condensed system loses its
accuracy, so `fit_trajectory` takes the same step from the full constrained system
(`constrained_step`: dense, (M·q)² memory; a banded solve would keep it linear).

**Acceptance**: the ℓ1 merit ½‖r‖² + ρ Σ_j ‖c_j‖₁ with a backtracking line search, ρ
raised where the step's predicted data loss rises so that every accepted step lowers
the merit (the usual SQP rule); a Levenberg term on (Δu_0, Δz) where the Gauss–Newton
model is not trusted (on every unknown, in `constrained_step`).

**Nodes from the data** (`identify.models._nodes`): α, α̇ from a local polynomial of the
measured α, θ2, θ̇2 from the tripod-centre constraint, β = β̇ = 0 (the groove does not
turn in the planar motion), the filters' outputs from the measured ÿ3 and M_d.

The segments are one vmapped program (tbsjax.periodic.flow, differentiated in forward
mode by its tangent rule): changing K, μ or a node never recompiles.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import InputError, Params, Scene, SolverConfig
from tbsjax.model import observe, state_scale
from tbsjax.periodic import flow

from .. import coords as C
from ..records import CHANNELS, PreparedRecord, SensorChain, measure_segment
from ._nodes import crank_line, nodes_from_data
from ._runup import FIT_SCENE
from ._steady_record import STEADY_SOLVER

__all__ = [
    "SEGMENT_SAMPLES",
    "TRAJECTORY_SOLVER",
    "TrajectoryFit",
    "TrajectorySegments",
    "condensed_step",
    "fit_trajectory",
]

#: samples per segment: 10 ms at 1 kHz, four impacts' worth of growth at 429 rpm (a tangent
#: grows ×10 within 2.5 ms at an impact, tools/divergence.py)
SEGMENT_SAMPLES = 10
#: the state components that are node unknowns: θ2, α, θ̇2, α̇ (the groove's β, β̇ stay 0:
#: the planar motion does not turn it; on the stand-ins the true β spans 1e-10 of its scale)
FREE_STATES = (0, 1, 3, 4)
#: the quasi-steady solver with a step budget for one short segment: a trial state far
#: off fails fast
TRAJECTORY_SOLVER = dataclasses.replace(STEADY_SOLVER, max_steps=20_000)


def condensed_step(r, D, E, c, G, P, *, lam: float = 0.0):
    """Bock's condensed generalised Gauss–Newton step (module docstring).

    Args:
        r: (M, R) each segment's residuals (R rows per segment).
        D: (M, R, q) ∂r_j/∂u_j.
        E: (M, R, p) ∂r_j/∂z.
        c: (M − 1, q) the continuity gaps U_j − u_{j+1}.
        G: (M − 1, q, q) ∂U_j/∂u_j.
        P: (M − 1, q, p) ∂U_j/∂z.
        lam: Levenberg damping on (Δu_0, Δz), relative to the reduced system's diagonal.

    Returns:
        (dz (p,), du (M, q), reduced (M·R, q + p) the reduced Jacobian in (Δu_0, Δz),
        rhs (M·R,) its right-hand side): the linearised gaps are closed by du exactly.
    """
    r, D, E = np.asarray(r, float), np.asarray(D, float), np.asarray(E, float)
    c, G, P = np.asarray(c, float), np.asarray(G, float), np.asarray(P, float)
    M, R, q = D.shape
    p = E.shape[2]
    Phi, Psi, a = np.eye(q), np.zeros((q, p)), np.zeros(q)
    rows, rhs = [], []
    for j in range(M):
        rows.append(np.concatenate([D[j] @ Phi, D[j] @ Psi + E[j]], axis=1))
        rhs.append(r[j] + D[j] @ a)
        if j < M - 1:
            Phi, Psi, a = G[j] @ Phi, G[j] @ Psi + P[j], G[j] @ a + c[j]
    A, b = np.concatenate(rows), np.concatenate(rhs)
    if lam > 0.0:
        d = np.sqrt(lam * np.maximum(np.sum(A**2, axis=0), 1e-12))
        A_s, b_s = np.concatenate([A, np.diag(d)]), np.concatenate([b, np.zeros(q + p)])
    else:
        A_s, b_s = A, b
    x, *_ = np.linalg.lstsq(A_s, -b_s, rcond=None)
    du0, dz = x[:q], x[q:]
    du = np.zeros((M, q))
    du[0] = du0
    for j in range(M - 1):
        du[j + 1] = G[j] @ du[j] + P[j] @ dz + c[j]
    return dz, du, A, b


def constrained_step(r, D, E, c, G, P, *, lam: float = 0.0, close: float = 1.0):
    """The same step by the full constrained least-squares system (KKT), without condensing.

    Stable where condensing is not: the condensed step multiplies the segments' transition
    matrices G_j, whose product grows without bound along the motion's unstable
    directions over a long record (a rattling record's gaps come back as steps of 1e10).
    Here every node keeps its own step and the gaps are equality constraints of one
    symmetric indefinite system, [[JᵀJ + Λ, Cᵀ], [C, 0]].

    Args:
        r: (M, R) each segment's residuals, as `condensed_step`.
        D: (M, R, q) ∂r_j/∂u_j.
        E: (M, R, p) ∂r_j/∂z.
        c: (M − 1, q) the continuity gaps.
        G: (M − 1, q, q) ∂U_j/∂u_j.
        P: (M − 1, q, p) ∂U_j/∂z.
        lam: Levenberg damping (relative to JᵀJ's diagonal) on every unknown.
        close: the share of each gap the linearised step closes (1: Bock's step; less:
            a relaxed step that moves along the linearised motion, gaps kept in part).

    Returns:
        (dz (p,), du (M, q)).
    """
    r, D, E = np.asarray(r, float), np.asarray(D, float), np.asarray(E, float)
    c, G, P = np.asarray(c, float), np.asarray(G, float), np.asarray(P, float)
    M, R, q = D.shape
    p = E.shape[2]
    n = p + M * q
    H, g = np.zeros((n, n)), np.zeros(n)
    for j in range(M):
        cols = np.r_[np.arange(p), p + j * q + np.arange(q)]
        Jj = np.concatenate([E[j], D[j]], axis=1)
        H[np.ix_(cols, cols)] += Jj.T @ Jj
        g[cols] += Jj.T @ r[j]
    if lam > 0.0:
        H[np.diag_indices(n)] += lam * np.maximum(np.diag(H), 1e-12)
    Cm = np.zeros(((M - 1) * q, n))
    for j in range(M - 1):
        rows = slice(j * q, (j + 1) * q)
        Cm[rows, :p] = P[j]
        Cm[rows, p + j * q : p + (j + 1) * q] = G[j]
        Cm[rows, p + (j + 1) * q : p + (j + 2) * q] = -np.eye(q)
    K = np.block([[H, Cm.T], [Cm, np.zeros((Cm.shape[0], Cm.shape[0]))]])
    rhs = np.concatenate([-g, -close * c.reshape(-1)])
    x = np.linalg.lstsq(K, rhs, rcond=None)[0] if not np.all(np.isfinite(K)) else np.linalg.solve(K, rhs)
    return x[:p], x[p:n].reshape(M, q)


@dataclass(frozen=True)
class _Static:
    """The compiled segments' static part (hashable)."""

    scene: Scene
    solver: SolverConfig
    oversample: int
    samples: int
    alpha_from_eddy: bool
    accel_cutoff_hz: float | None
    torque_cutoff_hz: float | None


_PROGRAMS: dict = {}


def _programs(static: _Static):
    """(residual fn, residual-and-Jacobian fn) of a batch of segments, compiled once per static part."""
    if static in _PROGRAMS:
        return _PROGRAMS[static]
    chain = SensorChain(
        oversample=static.oversample,
        accel_cutoff_hz=static.accel_cutoff_hz,
        torque_cutoff_hz=static.torque_cutoff_hz,
        alpha_from_eddy=static.alpha_from_eddy,
    )
    n_filters = int(static.accel_cutoff_hz is not None) + int(static.torque_cutoff_hz is not None)

    free = np.asarray(FREE_STATES)
    n_free = free.size

    def one(z, u, theta10, base, ts, scale, fscale, measured, weight):
        K, mu = C.to_physical(z)
        p = base.replace(K=K, mu=mu, theta10=theta10)
        # the groove's turn β, β̇ is not a node unknown: 0 (module docstring)
        y0 = jnp.zeros(scale.shape[0]).at[free].set(u[:n_free]) * scale
        ys, status = flow(p, y0, ts, scene=static.scene, solver=static.solver)
        obs = jax.vmap(lambda t, y: observe(t, y, p, static.scene))(ts, ys)
        f0 = u[n_free:] * fscale
        model, f_end = measure_segment(
            {c: obs[c] for c in CHANNELS}, ts[1] - ts[0], chain, f0[:n_filters] if n_filters else None
        )
        x = jnp.stack([model[c] for c in CHANNELS])  # (3, L)
        r = (weight * (measured - x)).reshape(-1)
        y_end = (ys[-1] / scale)[free]
        end = jnp.concatenate([y_end, f_end / fscale[:n_filters]]) if n_filters else y_end
        ok = status == 0
        r = jnp.where(ok, r, jnp.nan)
        end = jnp.where(ok, end, jnp.nan)
        return r, end

    def jac(z, u, theta10, base, ts, scale, fscale, measured, weight):
        f = lambda w: one(w[:2], w[2:], theta10, base, ts, scale, fscale, measured, weight)  # noqa: E731
        w = jnp.concatenate([z, u])
        r, end = f(w)
        Jr, Jend = jax.jacfwd(f)(w)
        return r, end, Jr, Jend

    axes = (None, 0, 0, None, None, None, None, 0, 0)
    prim = jax.jit(jax.vmap(one, in_axes=axes))
    full = jax.jit(jax.vmap(jac, in_axes=axes))
    _PROGRAMS[static] = (prim, full)
    return prim, full


class TrajectorySegments:
    """A prepared record cut into segments, its nodes read from the data, and the compiled solves.

    Attributes:
        record: the prepared record.
        M: segments; L: samples per segment (samples past M·L are not fitted).
        q: unknowns per node (states, then the filters' outputs).
        u: (M, q) the node unknowns (scaled), warm between evaluations.
    """

    def __init__(self, record: PreparedRecord, *, samples: int = SEGMENT_SAMPLES, base: Params | None = None):
        tr = record.trace
        if tr.n < 2 * samples:
            raise InputError(f"{tr.path.name}: {tr.n} samples, fewer than two segments of {samples}")
        self.record = record
        ch = tr.chain
        self.L, m = int(samples), ch.oversample
        self.M = tr.n // self.L
        omega = tr.rpm * tbsjax.RPM
        t = np.asarray(tr.t, float) - float(tr.t[0])
        th0, w_fit = crank_line(t, tr.theta1)
        dt = tr.dt
        self.base = (base or Params()).replace(r0=tr.clearance_mm * tbsjax.MM, omega=omega)
        # segment j starts where its first sample's ADC window opens, τ_j = t_{jL} − Δ
        starts = np.arange(self.M) * self.L
        tau = t[starts] - dt
        self.theta10 = jnp.asarray(np.remainder(th0 + omega * tau, 2 * math.pi))
        offs = dt * (np.arange(m) + 1) / m  # fine points of a sample after its window opens
        self.ts = jnp.asarray((np.arange(self.L)[:, None] * dt + offs[None, :]).reshape(-1))
        self.scale = jnp.asarray(state_scale(FIT_SCENE, self.base))
        n_f = int(ch.accel_cutoff_hz is not None) + int(ch.torque_cutoff_hz is not None)
        fidx = [i for i, fc in ((1, ch.accel_cutoff_hz), (2, ch.torque_cutoff_hz)) if fc is not None]
        self.filter_channels = fidx
        self.fscale = jnp.asarray([record.sigma[i] for i in fidx] or [1.0])
        self.static = _Static(
            FIT_SCENE,
            TRAJECTORY_SOLVER,
            m,
            self.L,
            ch.alpha_from_eddy,
            ch.accel_cutoff_hz,
            ch.torque_cutoff_hz,
        )
        k = self.M * self.L
        self.measured = jnp.asarray(record.measured[:, :k].reshape(3, self.M, self.L).transpose(1, 0, 2))
        self.weight = jnp.asarray(record.weight[:, :k].reshape(3, self.M, self.L).transpose(1, 0, 2))
        self.n_used = int(np.asarray(record.mask[:, :k]).sum())
        self.q = len(FREE_STATES) + n_f
        self.u = self.nodes_from_data()
        self.omega = omega

    def nodes_from_data(self) -> np.ndarray:
        """(M, q) the node unknowns read from the record (module docstring), scaled."""
        tr = self.record.trace
        pos = np.arange(self.M) * self.L - 1.0  # τ_j is sample jL − 1's time
        y = nodes_from_data(tr, self.base, pos)
        parts = [(y / np.asarray(self.scale))[:, list(FREE_STATES)]]
        for k, i in enumerate(self.filter_channels):
            x = np.asarray(self.record.measured[i], float)
            ok = np.asarray(self.record.mask[i])
            vals = []
            for p0 in pos:
                lo, hi = max(0, int(p0) - 2), min(tr.n, int(p0) + 4)
                sel = np.arange(lo, hi)[ok[lo:hi]]
                vals.append(np.polyval(np.polyfit(sel - p0, x[sel], 1), 0.0) if sel.size >= 2 else 0.0)
            parts.append(np.asarray(vals)[:, None] / float(self.fscale[k]))
        return np.concatenate(parts, axis=1)

    def synchronise(self, z, *, sweeps: int | None = None) -> np.ndarray:
        """Node unknowns from a run synchronised to the data at z (replacement, Pecora & Carroll).

        Each node keeps the data's positions (θ2, α) and takes its rates and the filters'
        outputs from the end of the segment before it, swept from the first node on until
        nothing changes: the hidden components come from the dynamics, not from the
        local polynomials' derivatives.

        Args:
            z: (2,) the parameters the run is made at.
            sweeps: passes at most (None: M, enough for the front to reach the last node).

        Returns:
            (M, q) the node unknowns (also left in ``u``).
        """
        u = np.asarray(self.u, float).copy()
        n_pos = 2  # θ2 and α lead FREE_STATES
        for _ in range(sweeps or self.M):
            _, end = self.residuals(z, u)
            new = u.copy()
            new[1:, n_pos:] = end[:-1, n_pos:]
            if not np.all(np.isfinite(new)):
                break
            done = np.max(np.abs(new - u)) < 1e-9
            u = new
            if done:
                break
        self.u = u
        return u

    def _args(self, z, u):
        return (
            jnp.asarray(z, jnp.float64),
            jnp.asarray(u, jnp.float64),
            self.theta10,
            self.base,
            self.ts,
            self.scale,
            self.fscale,
            self.measured,
            self.weight,
        )

    def residuals(self, z, u):
        """(r (M, 3L), ends (M, q)) at (z, u)."""
        prim, _ = _programs(self.static)
        r, end = prim(*self._args(z, u))
        return np.asarray(r), np.asarray(end)

    def linearise(self, z, u):
        """(r, D, E, c, G, P) of `condensed_step` at (z, u)."""
        _, full = _programs(self.static)
        r, end, Jr, Jend = (np.asarray(a) for a in full(*self._args(z, u)))
        D, E = Jr[:, :, 2:], Jr[:, :, :2]
        G, P = Jend[:-1, :, 2:], Jend[:-1, :, :2]
        c = end[:-1] - np.asarray(u)[1:]
        return r, D, E, c, G, P


@dataclass
class TrajectoryFit:
    """The outcome of `fit_trajectory`.

    Attributes:
        z: (2,) fit coordinates at the end.
        u: (M, q) the node unknowns there.
        loss: ½‖r‖² of the data there.
        gap: max |c| (scaled) there.
        iterations: Gauss–Newton iterations.
        converged: the step and the gaps fell below their tolerances.
        history: per iteration (loss, gap, step length, ρ, λ).
        reduced: the reduced Jacobian in (Δu_0, Δz) at the end (its Schur complement on
            z is the information of z with the node states profiled out).
        n_used: residuals that carry weight.
    """

    z: np.ndarray
    u: np.ndarray
    loss: float
    gap: float
    iterations: int
    converged: bool
    history: list
    reduced: np.ndarray
    n_used: int

    @property
    def K(self) -> float:
        return float(C.to_physical(self.z)[0])

    @property
    def mu(self) -> float:
        return float(C.to_physical(self.z)[1])


def _merit(r, c, rho):
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(c))):
        return math.inf
    return 0.5 * float(np.sum(r**2)) + rho * float(np.sum(np.abs(c)))


def fit_trajectory(
    seg: TrajectorySegments,
    z0,
    *,
    max_iter: int = 40,
    gap_tol: float = 1e-6,
    step_tol: float = 1e-6,
    progress=None,
) -> TrajectoryFit:
    """K and μ of a record as its own motion: Bock's method from z0 and the segments' nodes.

    Args:
        seg: the record's segments (their ``u`` the start; left at the end).
        z0: (2,) the start in fit coordinates.
        max_iter: Gauss–Newton iterations.
        gap_tol: the largest gap (scaled) at convergence.
        step_tol: the largest step in z at convergence.
        progress: called with a line per iteration (None: silent).

    Returns:
        TrajectoryFit.
    """
    z, u = np.asarray(z0, float).copy(), np.asarray(seg.u, float).copy()
    rho, lam = 1.0, 1e-4
    history = []
    r, D, E, c, G, P = seg.linearise(z, u)
    if not np.all(np.isfinite(r)):
        raise tbsjax.SimulationError("trajectory: a segment fails at the start")
    converged, it, A = False, 0, None
    for it in range(1, max_iter + 1):
        loss0 = 0.5 * float(np.sum(r**2))
        while True:
            dz, du = constrained_step(r, D, E, c, G, P, lam=lam)
            lin = r + np.einsum("mrq,mq->mr", D, du) + E @ dz
            pred_data = loss0 - 0.5 * float(np.sum(lin**2))
            gap1 = float(np.sum(np.abs(c)))
            if gap1 > 0 and pred_data < 0:  # closing the gaps costs data loss: ρ must outweigh it
                rho = max(rho, -2.0 * pred_data / gap1)
            pred = pred_data + rho * gap1
            phi0 = loss0 + rho * gap1
            alpha, accepted = 1.0, False
            while alpha > 1e-3:
                z_t, u_t = z + alpha * dz, u + alpha * du
                if np.all(z_t >= C.Z_LOWER) and np.all(z_t <= C.Z_UPPER):
                    r_t, end_t = seg.residuals(z_t, u_t)
                    c_t = end_t[:-1] - u_t[1:]
                    if _merit(r_t, c_t, rho) <= phi0 - 1e-4 * alpha * max(pred, 0.0):
                        accepted = True
                        break
                alpha *= 0.5
            if accepted:
                lam = max(lam / 3.0, 1e-9) if alpha == 1.0 else lam
                break
            lam *= 10.0
            if lam > 1e6:
                break
        if not accepted:
            break
        z, u = z_t, u_t
        r, D, E, c, G, P = seg.linearise(z, u)
        gap = float(np.max(np.abs(c))) if c.size else 0.0
        history.append((0.5 * float(np.sum(r**2)), gap, alpha, rho, lam))
        if progress:
            K, mu = C.to_physical(z)
            progress(
                f"  iteration {it}: loss {history[-1][0]:.6g} (χ²/n {2 * history[-1][0] / seg.n_used:.3g}), "
                f"gap {gap:.2e}, step {alpha:g}, K {float(K):.5g}, mu {float(mu):.5g}"
            )
        if gap < gap_tol and float(np.max(np.abs(alpha * dz))) < step_tol:
            converged = True
            break
    seg.u = u
    gap = float(np.max(np.abs(c))) if c.size else 0.0
    if A is None or not np.all(np.isfinite(r)):
        A = np.zeros((0, seg.q + 2))
    else:
        _, _, A, _ = condensed_step(r, D, E, c, G, P)
    return TrajectoryFit(z, u, 0.5 * float(np.sum(r**2)), gap, it, converged, history, A, seg.n_used)
