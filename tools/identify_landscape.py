"""The loss landscape of the shipped stand-ins along each fit coordinate, per window.

Prints ½Σr² over all six traces at z_true + offset along z_K = ln(K/K_ref) (μ/K^0.8
held) and along z_D = ln(μ/μ_ref) − 0.8 z_K (K held), for the 20 ms, 40 ms and whole
(150 ms) windows. A funnel (loss falling monotonically toward offset 0) is what LM
needs; the whole window is a golf hole. Usage: python tools/identify_landscape.py
"""

import glob

import numpy as np

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax.identify import coords as L
from tbsjax.identify.cli import common_truth
from tbsjax.identify.fitting import cost as half_chi2
from tbsjax.identify.fitting import runup_problem
from tbsjax.identify.models import CompiledRunup
from tbsjax.identify.records import read_trace

OFFSETS = np.linspace(-2.5, 2.5, 11)


def main():
    traces = [read_trace(f) for f in sorted(glob.glob("data/rig_*.csv"))]
    truth = common_truth(traces)
    problem = runup_problem(traces, model=CompiledRunup())
    z0 = L.from_physical(truth["K"], truth["mu"])
    print("offset      " + " ".join(f"{d:+8.1f}" for d in OFFSETS))
    for w in (0.02, 0.04, None):
        for ax, name in ((0, "z_K"), (1, "z_D")):
            row = []
            for d in OFFSETS:
                z = z0.copy()
                z[ax] += d
                row.append(half_chi2(problem.residuals(z, w)))
            label = f"{'all' if w is None else f'{w * 1e3:.0f} ms'} {name}"
            print(f"{label:<11} " + " ".join(f"{v:8.3g}" for v in row), flush=True)


if __name__ == "__main__":
    main()
