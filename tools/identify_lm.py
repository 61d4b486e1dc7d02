"""optimistix.LevenbergMarquardt (identify's `--optimizer lm`) vs the hand-written
Levenberg–Marquardt it replaced (kept here, verbatim apart from names, for this
comparison only), side by side in one run on the same problem and starts.

Problem: the shipped run-up stand-ins (data/rig_*.csv), whole traces, weighted
residuals and forward-mode Jacobian of identify.loss; starts inside the final basin
(truth × (1.10, 0.90) and × (0.85, 1.25)); same stopping tolerance (loss_tol 0.05).
Compiles are paid before timing. Prints time, r+J and r-only evaluations, cost and
errors per method and the time ratio. Usage: python tools/identify_lm.py [--quick]
(--quick: 2 records, 30 ms windows)
"""

import glob
import sys
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1] / "benchmarks"))  # benchmarks/_timing.py
import numpy as np
from _timing import clock

import tbsjax

tbsjax.configure()
from tbsjax.identify import coords as L
from tbsjax.identify.cli import common_truth
from tbsjax.identify.fitting import cost as half_chi2
from tbsjax.identify.fitting import levenberg_marquardt, runup_problem
from tbsjax.identify.models import CompiledRunup
from tbsjax.identify.records import read_trace


def handwritten_lm(
    problem, z0, *, window_s=None, max_iter=30, xtol=1e-4, loss_tol=0.05, max_step=1.0, max_rejections=3
):
    """identify's former numpy LM (before optimistix): Marquardt scaling,
    trust bound |Δz|∞ ≤ max_step, residual-only trial steps, r + J on acceptance."""
    z = np.clip(np.asarray(z0, float), L.Z_LOWER, L.Z_UPPER)
    r, J = problem.evaluate(z, window_s)
    cost = half_chi2(r)
    lam, it, rejected_in_row = 1e-3, 0, 0
    while it < max_iter:
        g, H = J.T @ r, J.T @ J
        D = np.diag(np.maximum(np.diag(H), 1e-12 * max(np.max(np.diag(H)), 1e-300)))
        step = -np.linalg.solve(H + lam * D, g)
        s_inf = np.max(np.abs(step))
        if s_inf > max_step:
            step *= max_step / s_inf
        z_new = np.clip(z + step, L.Z_LOWER, L.Z_UPPER)
        cost_new = half_chi2(problem.residuals(z_new, window_s))
        it += 1
        if cost_new < cost:
            r_new, J_new = problem.evaluate(z_new, window_s)
            cost_new = half_chi2(r_new)
            dz, decrease = np.max(np.abs(z_new - z)), cost - cost_new
            z, r, J, cost = z_new, r_new, J_new, cost_new
            lam = max(lam / 3.0, 1e-9)
            rejected_in_row = 0
            if dz < xtol or decrease < loss_tol:
                break
        else:
            lam = min(lam * 4.0, 1e9)
            rejected_in_row += 1
            if rejected_in_row >= max_rejections:
                break
    return z, r, J, cost, it, True


def main():
    quick = "--quick" in sys.argv
    files = sorted(glob.glob("data/rig_*.csv"))
    traces = [read_trace(f) for f in (files[:2] if quick else files)]
    window = 0.03 if quick else None
    truth = common_truth(traces)
    Kt, mt = truth["K"], truth["mu"]
    problem = runup_problem(traces, model=CompiledRunup())
    starts = [(1.10, 0.90), (0.85, 1.25)]
    # warm-up: compile residuals, Jacobian and the optimistix step
    z_w = L.from_physical(Kt, mt)
    handwritten_lm(problem, z_w, window_s=window, max_iter=1)
    levenberg_marquardt(problem, z_w, window_s=window, max_iter=1)
    print(f"loaded 2-core machine; {len(traces)} records, window {window or 'whole'}")
    print(
        f"{'method':<28} {'start':>12} {'time s':>7} {'r+J':>4} {'r':>4} {'cost':>11} "
        f"{'K err':>9} {'mu err':>9}"
    )
    tot = {"optimistix": 0.0, "hand-written": 0.0}
    for fk, fm in starts:
        z0 = L.from_physical(fk * Kt, fm * mt)
        for name, fn in (("hand-written", handwritten_lm), ("optimistix", levenberg_marquardt)):
            before = dict(problem.evaluations)
            t0 = clock()
            z, r, J, c, it, _ = fn(problem, z0, window_s=window, max_iter=30)
            dt = clock() - t0
            tot[name] += dt
            K, mu = (float(v) for v in L.to_physical(z))
            nj = problem.evaluations["jacobian"] - before["jacobian"]
            nr = problem.evaluations["residuals"] - before["residuals"]
            print(
                f"{name + ' LM':<28} {f'K×{fk:g} μ×{fm:g}':>12} {dt:7.2f} {nj:>4} {nr:>4} "
                f"{c:11.4f} {K / Kt - 1:+9.5f} {mu / mt - 1:+9.5f}",
                flush=True,
            )
    print(
        f"total time: optimistix {tot['optimistix']:.2f} s, hand-written {tot['hand-written']:.2f} s; "
        f"ratio optimistix/hand-written {tot['optimistix'] / tot['hand-written']:.2f}"
    )


if __name__ == "__main__":
    main()
