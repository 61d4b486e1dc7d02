"""LM with the forward-mode Jacobian (identify) vs scipy.optimize.least_squares with
finite differences, on the same model, data and start (one run, side by side).

Both minimise the same weighted residuals over the whole shipped traces from the same
start inside the final basin (truth × (1.10, 0.90) in K, μ). scipy evaluates only the
residuals (compiled once, no Jacobian) and differences them; identify evaluates
residuals and the exact Jacobian of the discrete solve in one forward-mode pass.
Compile times are paid before timing. Usage: python benchmarks/identify_scipy.py
"""

import glob
import time

import numpy as np
from scipy.optimize import least_squares

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax.identify import coords as L
from tbsjax.identify.cli import common_truth
from tbsjax.identify.fitting import cost as half_chi2
from tbsjax.identify.fitting import levenberg_marquardt, runup_problem
from tbsjax.identify.models import CompiledRunup
from tbsjax.identify.records import read_trace


def main():
    traces = [read_trace(f) for f in sorted(glob.glob("data/rig_*.csv"))]
    truth = common_truth(traces)
    Kt, mt = truth["K"], truth["mu"]
    problem = runup_problem(traces, model=CompiledRunup())
    z0 = L.from_physical(1.10 * Kt, 0.90 * mt)
    problem.evaluate(z0)  # compile residuals + Jacobian
    problem.residuals(z0)  # compile residuals only
    t0 = time.perf_counter()
    for _ in range(3):
        problem.evaluate(z0)
    t_jac = (time.perf_counter() - t0) / 3
    t0 = time.perf_counter()
    for _ in range(3):
        problem.residuals(z0)
    t_res = (time.perf_counter() - t0) / 3
    print(
        f"one evaluation over all traces: residuals {t_res:.3f} s, residuals + jacfwd "
        f"{t_jac:.3f} s ({t_jac / t_res:.1f}×)"
    )

    def report(name, z, seconds, evals):
        K, mu = (float(v) for v in L.to_physical(z))
        cost = half_chi2(problem.residuals(z))
        print(
            f"{name:<44} {seconds:7.1f} s  {evals:>4}  cost {cost:10.3f}  "
            f"K/K_true−1 {K / Kt - 1:+.5f}  μ/μ_true−1 {mu / mt - 1:+.5f}",
            flush=True,
        )
        return seconds, cost, abs(K / Kt - 1), abs(mu / mt - 1)

    print(f"{'method':<44} {'time':>9}  {'evals':>4}")
    t0 = time.perf_counter()
    z, r, J, cost, it, conv = levenberg_marquardt(problem, z0, max_iter=30)
    ours = report("identify LM + jacfwd (res+Jacobian evals)", z, time.perf_counter() - t0, it + 1)

    out = {}
    for label, step in (
        ("scipy least_squares trf, 2-point, diff_step 1e-3", 1e-3),
        ("scipy least_squares trf, 2-point, default step", None),
    ):
        calls = [0]

        def fun(zz):
            calls[0] += 1
            rr = problem.residuals(zz)
            return np.where(np.isfinite(rr), rr, 1e6)

        t0 = time.perf_counter()
        sol = least_squares(fun, z0, jac="2-point", diff_step=step, method="trf", x_scale=1.0, max_nfev=60)
        out[label] = report(label, sol.x, time.perf_counter() - t0, calls[0])
    s = out["scipy least_squares trf, 2-point, diff_step 1e-3"]
    print(
        f"\nratio scipy(diff_step 1e-3)/identify: time {s[0] / ours[0]:.2f}×, "
        f"cost excess {s[1] - ours[1]:+.3f}, |K error| {s[2] / max(ours[2], 1e-12):.2f}×, "
        f"|μ error| {s[3] / max(ours[3], 1e-12):.2f}×"
    )


if __name__ == "__main__":
    main()
