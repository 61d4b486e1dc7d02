"""From starts 10× too low/high in each parameter, does `identify fit` recover K and μ?

Runs the default pipeline (start lattice → LM over growing windows) on the shipped
stand-ins data/rig_*.csv from the physics start and from the four corners
(K_true·10^±1, μ_true·10^±1). One compiled model is shared, so only the first fit pays
the compile. Usage:  python benchmarks/identify_starts.py [data/rig_*.csv]
"""

import sys
import time

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax.identify import fit
from tbsjax.identify.analysis import analyse
from tbsjax.identify.cli import load_truthful_campaign, offset_starts
from tbsjax.identify.fitting import physics_start
from tbsjax.identify.models import CompiledRunup


def main(argv):
    traces, Kt, mt = load_truthful_campaign(argv)
    model = CompiledRunup()
    starts = offset_starts(Kt, mt, physics_start=physics_start())
    print(f"{len(traces)} traces, truth K = {Kt:.4g}, μ = {mt:.4g}")
    print(
        f"{'start':<24} {'K/K_true':>9} {'μ/μ_true':>9} {'K 95% CI / truth':>18} "
        f"{'μ 95% CI / truth':>18} {'iters':>5} {'s':>6}"
    )
    for name, s in starts:
        t0 = time.perf_counter()
        res = fit(traces, starts=[s], model=model)
        unc = analyse(res.z, res.jacobian, res.residuals)
        dt = time.perf_counter() - t0
        kci = f"[{unc.K.ci95[0] / Kt:.4f}, {unc.K.ci95[1] / Kt:.4f}]"
        mci = f"[{unc.mu.ci95[0] / mt:.4f}, {unc.mu.ci95[1] / mt:.4f}]"
        print(
            f"{name:<24} {res.K / Kt:9.4f} {res.mu / mt:9.4f} {kci:>18} {mci:>18} "
            f"{res.iterations:5d} {dt:6.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
