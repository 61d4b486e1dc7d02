"""Can a record that does not repeat be fitted as a trajectory? The 429 rpm period-2
stand-in (data/qs_130um_429rpm, 0.13 mm; its generator's truth K 2e9, μ 7.83e7) with the
record's own motion as the model instead of a periodic orbit.

Two models, both through the record's sensor chain (its filters warmed over the
revolution before the first sample), fitted by Levenberg–Marquardt with the forward-mode
Jacobian (jax.jacfwd through tbsjax.periodic.flow):

* ``single``: one trajectory from a free start state y0 (6 states, in state scales) one
  revolution before the first sample: parameters (z_K, z_D, y0);
* ``multiple``: multiple shooting, one free state per one-revolution segment (5 × 6),
  the continuity defects y_j(T) − s_{j+1} as residuals of weight 1/σ_d (σ_d in state
  scales), optionally tightened step by step (``--sigmas 1,0.1,0.01,0.001``).

A start's states come from the motion settled 48–53 revolutions at the start's K and μ
(the branch, or per segment the revolution, that fits the record best). Prints per start:
the start's χ²/n, how LM ended, the fitted χ²/n (data only), the largest defect, K and μ
with 2σ intervals (pseudo-inverse: the start state has directions the data do not see),
and for ``single`` the Jacobian's singular values at the first start.

    python tools/record_trajectory.py single                      # ~2 min
    python tools/record_trajectory.py single --rtol 1e-9          # ~3 min
    python tools/record_trajectory.py multiple --sigmas 1,0.1,0.01,0.001   # ~12 min
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax

tbsjax.configure()
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _timing import clock  # noqa: E402

from tbsjax.identify import coords, read_trace  # noqa: E402
from tbsjax.identify.fitting import quasi_steady_problem  # noqa: E402
from tbsjax.identify.records import CHANNELS, measure  # noqa: E402
from tbsjax.model import observe, state_scale  # noqa: E402
from tbsjax.periodic import flow, settle  # noqa: E402
from tbsjax.solve import initial_y  # noqa: E402

RECORD = Path(__file__).resolve().parents[1] / "data" / "qs_130um_429rpm.csv"
STARTS = "2e9,7.83e7 2.4e9,7.83e7 2e9,5.5e7 2.4e9,1.1e8 1.6e9,5.5e7 3e9,5e7"


class Record:
    """The record's fine grid from one revolution before its first sample, cut into
    one-revolution segments (all starting at the same crank angle)."""

    def __init__(self, path: Path, rtol: float | None):
        model = quasi_steady_problem([read_trace(path)], max_period=2).models[0]
        st, prep = model.steady, model.record
        tr, self.chain = st.trace, st.chain
        self.scene, solver = model.cfg.scene, model.cfg.solver
        self.solver = solver if rtol is None else dataclasses.replace(solver, rtol=rtol, atol=rtol)
        T = self.T = st.period_s
        dt, m = tr.dt, self.chain.oversample
        self.dtf = dt / m
        offs = -dt * (m - 1 - np.arange(m)) / m
        fine = ((tr.t - tr.t[0])[:, None] + offs[None, :]).reshape(-1)
        warm = fine[0] - self.dtf * np.arange(m * st.n_warm, 0, -1)
        times = np.concatenate([warm, fine])
        self.tau = times - times[0]
        self.n_warm = st.n_warm
        omega = tr.rpm * tbsjax.RPM
        self.base = st.base.replace(theta10=math.remainder(st.base.theta10 + omega * times[0], 2 * math.pi))
        self.weight, self.measured = jnp.asarray(prep.weight), jnp.asarray(prep.measured)
        self.scale = np.asarray(state_scale(self.scene, self.base))
        self.n_used = int(np.asarray(prep.mask).sum())
        S = self.S = int(math.floor(self.tau[-1] / T)) + 1
        seg = np.minimum((self.tau / T).astype(int), S - 1)
        local = self.tau - seg * T
        L = np.bincount(seg, minlength=S).max() + 1
        ts = np.full((S, L), T)
        self.pos = np.zeros(len(self.tau), int)
        for j in range(S):
            idx = np.nonzero(seg == j)[0]
            ts[j, : len(idx)] = local[idx]
            self.pos[idx] = j * L + np.arange(len(idx))
        self.seg_ts = jnp.asarray(np.where(ts <= 0, 1e-12, ts))  # flow saves at t > 0
        self.sample_segment = seg[len(warm) :][m - 1 :: m]

    def channels(self, p, x):
        """Observables (3, M) on the fine grid → the record's channels (3, N)."""
        out = measure({c: x[i] for i, c in enumerate(CHANNELS)}, self.dtf, self.chain)
        return jnp.stack([out[c] for c in CHANNELS])[:, self.n_warm :]

    def segments(self, theta, sigma):
        """Data residuals (3, N) and defects (S − 1, n) of segment states theta[2:]."""
        p = coords.params_at(self.base, theta[:2])
        s = theta[2:].reshape(self.S, -1) * jnp.asarray(self.scale)
        kw = dict(scene=self.scene, solver=self.solver)
        ys, _ = jax.vmap(lambda y0, ts: flow(p, y0, ts, **kw))(s, self.seg_ts)
        obs = jax.vmap(jax.vmap(lambda t, y: observe(t, y, p, self.scene)))(self.seg_ts, ys)
        x = jnp.stack([obs[c].reshape(-1)[self.pos] for c in CHANNELS])
        data = self.weight * (self.measured - self.channels(p, x))
        return data, (ys[:-1, -1] - s[1:]) / jnp.asarray(self.scale) / sigma

    def single(self, theta):
        """Data residuals (3, N) of one trajectory from y0 = theta[2:] (state scales)."""
        p = coords.params_at(self.base, theta[:2])
        y0 = theta[2:] * jnp.asarray(self.scale)
        ys, _ = flow(p, y0, jnp.asarray(self.tau[1:]), scene=self.scene, solver=self.solver)
        ys = jnp.concatenate([y0[None], ys])
        obs = jax.vmap(lambda t, y: observe(t, y, p, self.scene))(jnp.asarray(self.tau), ys)
        return self.weight * (self.measured - self.channels(p, jnp.stack([obs[c] for c in CHANNELS])))

    def candidates(self, z, count=6):
        """States settled 48 … 48 + count − 1 revolutions at z (state scales)."""
        p = coords.params_at(self.base, jnp.asarray(z))
        kw = dict(scene=self.scene, solver=self.solver)
        y, _ = settle(p, initial_y(p, self.scene), 48, **kw)
        out = []
        for _ in range(count):
            out.append(np.asarray(y) / self.scale)
            y, _ = settle(p, y, 1, **kw)
        return out


def lm(r, J, theta, iters=40, lam=1e-3):
    """Levenberg–Marquardt (Marquardt's diagonal scaling, a small ridge for the directions
    the data do not see): theta, cost, iterations, how it ended."""
    f = np.asarray(r(theta))
    c = f @ f
    for it in range(iters):
        Jm = np.asarray(J(theta))
        g, A = Jm.T @ f, Jm.T @ Jm
        ridge = 1e-9 * np.trace(A) * np.eye(len(g))
        while True:
            step = -np.linalg.solve(A + lam * (np.diag(np.diag(A)) + ridge), g)
            f2 = np.asarray(r(theta + step))
            c2 = f2 @ f2
            if np.isfinite(c2) and c2 < c:
                theta, f, dc, c, lam = theta + step, f2, c - c2, c2, max(lam / 3, 1e-9)
                break
            lam *= 4
            if lam > 1e8:
                return theta, c, it, "stalled (no step lowers the loss)"
        if dc < 1e-7 * c:
            return theta, c, it, "converged"
    return theta, c, iters, "iteration limit"


def intervals(Jm, scale_chi2):
    """2σ (in the fit coordinates, ≈ relative) of z_K and z_D by the pseudo-inverse."""
    cov = np.linalg.pinv(Jm.T @ Jm, rcond=1e-12, hermitian=True) * max(scale_chi2, 1.0)
    return 2 * np.sqrt(cov[0, 0]), 2 * np.sqrt(cov[1, 1])


def run_single(rec: Record, starts):
    def r(theta):
        return rec.single(theta).reshape(-1)

    rj, Jj = jax.jit(r), jax.jit(jax.jacfwd(r))
    for i, (K0, mu0) in enumerate(starts):
        z0 = coords.from_physical(K0, mu0)
        tries = [np.concatenate([z0, y]) for y in rec.candidates(z0, 2)]
        costs = [float(np.sum(np.asarray(rj(t)) ** 2)) for t in tries]
        k = int(np.argmin(costs))
        t0 = clock()
        theta, c, its, how = lm(rj, Jj, tries[k])
        Jm = np.asarray(Jj(theta))
        if i == 0:
            sv = np.linalg.svd(Jm, compute_uv=False)
            print(
                f"  Jacobian's singular values at the first start's fit: {np.array2string(sv, precision=2)}"
            )
        sK, sD = intervals(Jm, c / (rec.n_used - 4))
        K, mu = coords.to_physical(theta[:2])
        print(
            f"  start K {K0:.3g} mu {mu0:.3g}: chi2/n {costs[k] / rec.n_used:.2f} (settled {48 + k}); "
            f"{how} after {its} iterations, {clock() - t0:.0f} s: chi2/n {c / rec.n_used:.3f}, "
            f"K {float(K):.5g} ±{100 * sK:.2g} %, mu {float(mu):.4g} ±{100 * sD:.2g} %",
            flush=True,
        )


def run_multiple(rec: Record, starts, sigmas):
    def r(theta, sigma):
        data, defect = rec.segments(theta, sigma)
        return jnp.concatenate([data.reshape(-1), defect.reshape(-1)])

    rj, Jj, pj = jax.jit(r), jax.jit(jax.jacfwd(r)), jax.jit(rec.segments)
    for K0, mu0 in starts:
        z0 = coords.from_physical(K0, mu0)
        cands = rec.candidates(z0)
        misfit = np.zeros((rec.S, len(cands)))
        for k, y in enumerate(cands):
            data, _ = pj(np.concatenate([z0, np.tile(y, rec.S)]), 1.0)
            per = np.asarray(jnp.sum(data**2, axis=0))
            misfit[:, k] = [per[rec.sample_segment == j].sum() for j in range(rec.S)]
        pick = misfit.argmin(axis=1)
        theta = np.concatenate([z0, *[cands[k] for k in pick]])
        t0 = clock()
        print(f"  start K {K0:.3g} mu {mu0:.3g} (segments settled {[48 + int(k) for k in pick]}):")
        for sigma in sigmas:
            theta, c, its, how = lm(lambda t, s=sigma: rj(t, s), lambda t, s=sigma: Jj(t, s), theta)
            data, defect = pj(theta, sigma)
            K, mu = coords.to_physical(theta[:2])
            print(
                f"    sigma_d {sigma:g}: {how} after {its} iterations: data chi2/n "
                f"{float(jnp.sum(data**2)) / rec.n_used:.3f}, largest defect "
                f"{float(jnp.max(jnp.abs(defect))) * sigma:.1e}, K {float(K):.5g}, mu {float(mu):.4g}",
                flush=True,
            )
        sK, sD = intervals(np.asarray(Jj(theta, sigmas[-1])), c / rec.n_used)
        print(f"    {clock() - t0:.0f} s; 2σ: K ±{100 * sK:.2g} %, mu ±{100 * sD:.2g} %", flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", choices=("single", "multiple"))
    ap.add_argument("--record", type=Path, default=RECORD)
    ap.add_argument("--rtol", type=float, default=None, help="solver tolerance (default: the fit's)")
    ap.add_argument("--starts", default=STARTS, help="'K,mu K,mu ...'")
    ap.add_argument("--sigmas", default="1e-3", help="σ_d sequence (multiple), comma-separated")
    a = ap.parse_args(argv)
    rec = Record(a.record, a.rtol)
    starts = [tuple(map(float, s.split(","))) for s in a.starts.split()]
    print(
        f"{a.record.name}: {rec.tau[-1] / rec.T:.2f} revolutions from the warm start, {rec.S} segments; "
        f"{rec.solver.name} {rec.solver.rtol:g}; {a.model} shooting"
    )
    if a.model == "single":
        run_single(rec, starts)
    else:
        run_multiple(rec, starts, [float(s) for s in a.sigmas.split(",")])


if __name__ == "__main__":
    main()
