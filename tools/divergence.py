"""How fast do nearby motions part? The finite-time Lyapunov exponent of the rattling
motions, which sets the longest multiple-shooting segment (identify.shooting).

    python tools/divergence.py [--quick]

For each condition the motion is settled from the paper's §5 start (SETTLE cycles at
Tsit5 1e-8), then from start points t0 every STEP_S along the next revolution the
tangent flow Φ(t0 + τ, t0) = ∂y(t0 + τ)/∂y(t0) is integrated with the primal
(tbsjax.flow_with_sensitivities, the same steps as a plain solve) and measured in the
scaled state (tbsjax.model.state_scale: 0.1 mm at each lever arm): the growth g(τ) =
σ_max(Φ_scaled), the largest singular value, and λ(τ) = ln g / τ. Printed per τ: the
median and the 90th percentile of g over the start points, and the time at which the
median growth first reaches 10 (the segment length below which a state error of the
fit's size grows by less than 10× within a segment).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1] / "benchmarks"))  # benchmarks/_timing.py
import jax
import jax.numpy as jnp
import numpy as np
from _timing import clock

import tbsjax
from tbsjax import Params, Scene, SolverConfig
from tbsjax.model import state_scale
from tbsjax.solve import initial_y

SCENE = Scene(outputs=("alpha", "y3_ddot", "Md"))
SOLVER = SolverConfig(name="Tsit5", rtol=1e-8, atol=1e-8, max_steps=2_000_000)
#: the stand-ins' truth and the paper's nearly elastic joint
CASES = (
    ("0.13 mm, 429 rpm, K 2e9, mu 7.83e7", dict(clearance_mm=0.13, rpm=429.0, K=2e9, mu=7.83e7)),
    ("0.07 mm, 429 rpm, K 2e9, mu 7.83e7", dict(clearance_mm=0.07, rpm=429.0, K=2e9, mu=7.83e7)),
    ("0.13 mm, 183 rpm, K 1e9, mu 2", dict(clearance_mm=0.13, rpm=183.0, K=1e9, mu=2.0)),
)
TAUS_MS = (2.5, 5.0, 10.0, 20.0, 40.0, 80.0, 140.0, 280.0, 560.0)
SETTLE = 20
STEP_S = 0.01


def growth(p: Params, y0, taus):
    """σ_max of the scaled tangent flow over each τ (s) from y0 at t = 0 (crank angle θ10)."""
    ys, dy_dy0, _, status = tbsjax.flow_with_sensitivities(
        p, y0, jnp.asarray(taus), scene=SCENE, solver=SOLVER, wrt=("K",)
    )
    s = state_scale(SCENE, p)
    phi = dy_dy0 / s[None, :, None] * s[None, None, :]
    return jnp.linalg.svd(phi, compute_uv=False)[:, 0], status


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="3 start points per case")
    args = ap.parse_args(argv)
    tbsjax.configure()
    taus = np.array(TAUS_MS) * 1e-3
    grow = jax.jit(growth)
    for label, kw in CASES:
        t_start = clock()
        p = Params.from_rig(**kw)
        T = float(p.period)
        y, st = tbsjax.periodic.settle(p, initial_y(p, SCENE), float(SETTLE), scene=SCENE, solver=SOLVER)
        y = np.asarray(y)
        n0 = 3 if args.quick else int(T / STEP_S)
        t0s = STEP_S * np.arange(n0)
        # states at the start points: one solve along the settled revolution
        ys, _ = tbsjax.flow(p, y, jnp.asarray(np.concatenate([t0s[1:], [T]])), scene=SCENE, solver=SOLVER)
        starts = [y] + [np.asarray(v) for v in ys[:-1]]
        gs = []
        for t0, y0 in zip(t0s, starts):
            q = p.replace(theta10=p.theta10 + p.omega * t0)  # the crank angle at t0
            g, code = grow(q, jnp.asarray(y0), taus)
            if int(code) == 0:
                gs.append(np.asarray(g))
        gs = np.array(gs)
        med = np.median(gs, axis=0)
        p90 = np.quantile(gs, 0.9, axis=0)
        lam = np.log(med) / taus
        print(
            f"\n{label}: {len(gs)} start points over one revolution ({T * 1e3:.1f} ms), settled {SETTLE} cycles"
        )
        print(f"{'tau ms':>8} {'median growth':>14} {'90% growth':>12} {'lambda 1/s':>11}")
        for k, tau in enumerate(TAUS_MS):
            print(f"{tau:8.1f} {med[k]:14.3g} {p90[k]:12.3g} {lam[k]:11.1f}")
        over = [TAUS_MS[k] for k in range(len(TAUS_MS)) if med[k] >= 10.0]
        print(
            f"median growth reaches 10 at tau = {over[0] if over else math.inf} ms; "
            f"lambda over the longest window {lam[-1]:.1f}/s (e-folding time "
            f"{1e3 / lam[-1] if lam[-1] > 0 else math.inf:.1f} ms); {clock() - t_start:.0f} s"
        )


if __name__ == "__main__":
    main()
