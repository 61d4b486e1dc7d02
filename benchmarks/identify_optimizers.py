"""optax L-BFGS vs Levenberg–Marquardt inside the same `identify fit` pipeline.

On the shipped stand-ins data/rig_*.csv, from the physics start and from the four
corners K_true·10^±1 × μ_true·10^±1, runs fit(..., optimizer="lbfgs") and
fit(..., optimizer="lm") side by side (same lattice, windows, stopping tolerance, one
compiled model shared; a warm-up fit first so no row pays a compile). Prints accuracy,
95% intervals, iterations, solves and seconds per fit, and the time ratio.
Usage:  python benchmarks/identify_optimizers.py [data/rig_*.csv]
"""

import sys
import time

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax.identify import fit
from tbsjax.identify.analysis import analyse
from tbsjax.identify.cli import load_truthful_campaign, offset_starts
from tbsjax.identify.fitting import OPTIMIZERS, physics_start
from tbsjax.identify.models import CompiledRunup


def main(argv):
    traces, Kt, mt = load_truthful_campaign(argv)
    model = CompiledRunup()
    t0 = time.perf_counter()
    for opt in OPTIMIZERS:  # warm-up: compiles residuals, Jacobian and the optax step
        fit(
            traces[:1],
            starts=[physics_start()],
            model=model,
            lattice=False,
            max_iter=1,
            windows_s=(),
            optimizer=opt,
        )
    print(
        f"{len(traces)} traces, truth K = {Kt:.4g}, μ = {mt:.4g}; warm-up (compiles) "
        f"{time.perf_counter() - t0:.1f} s"
    )
    starts = offset_starts(Kt, mt, physics_start=physics_start())
    print(
        f"{'start':<23} {'opt':<6} {'K/K_true':>9} {'μ/μ_true':>9} {'K 95% CI / truth':>18} "
        f"{'μ 95% CI / truth':>18} {'loss':>9} {'iters':>5} {'res':>4} {'r+J':>4} {'s':>6}"
    )
    total = {opt: 0.0 for opt in OPTIMIZERS}
    for name, s in starts:
        for opt in OPTIMIZERS:
            t1 = time.perf_counter()
            res = fit(traces, starts=[s], model=model, optimizer=opt)
            unc = analyse(res.z, res.jacobian, res.residuals)
            dt = time.perf_counter() - t1
            total[opt] += dt
            kci = f"[{unc.K.ci95[0] / Kt:.4f}, {unc.K.ci95[1] / Kt:.4f}]"
            mci = f"[{unc.mu.ci95[0] / mt:.4f}, {unc.mu.ci95[1] / mt:.4f}]"
            ev = res.evaluations
            ok = "" if (unc.K.identifiable and unc.mu.identifiable) else "  NOT IDENTIFIABLE"
            print(
                f"{name:<23} {opt:<6} {res.K / Kt:9.4f} {res.mu / mt:9.4f} {kci:>18} {mci:>18} "
                f"{res.loss:9.2f} {res.iterations:5d} {ev['residuals']:4d} {ev['jacobian']:4d} "
                f"{dt:6.1f}{ok}",
                flush=True,
            )
    n = len(starts)
    print(
        f"mean seconds per fit: lbfgs {total['lbfgs'] / n:.1f}, lm {total['lm'] / n:.1f}; "
        f"ratio lbfgs/lm {total['lbfgs'] / total['lm']:.2f}× "
        f"(res = residual-only solves incl. the 81-point lattice, r+J = residual+Jacobian)"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
