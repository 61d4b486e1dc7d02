"""Coverage of the reported 95 % intervals over noise seeds, with full refits.

For one record (its conditions, times, crank angles and stated noise), the clean
channels are the fit's own model at the record's truth (the method the fit chooses for
it: run-up or periodic orbit); each seed adds fresh white noise of the stated σ, and
the record is refitted by ``identify.fit`` from the default start (not from the truth),
then reported by ``identify.analysis.assess`` (intervals, identifiability, the solver's
error budget). The table gives each seed's relative errors and whether each reported
interval covers the truth; the summary the coverage of K and μ (a 95 % interval should
cover 95 % of the time; over n seeds the binomial sd is √(0.05·0.95/n)).

A record fitted by cycle statistics is refused here: its K and μ are reported not
identifiable (identify.analysis), so there is no interval to cover.

Usage:
    python benchmarks/coverage.py data/qs_070um_183rpm.csv --seeds 20
    python benchmarks/coverage.py data/rig_070um_183rpm.csv --seeds 20
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

import tbsjax
from tbsjax.identify import coords as C
from tbsjax.identify import fit, read_trace
from tbsjax.identify.analysis import assess
from tbsjax.identify.fitting import quasi_steady_problem, runup_problem
from tbsjax.identify.records import CHANNELS


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("record")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--no-budget", action="store_true", help="skip the 10× tighter re-solve")
    args = ap.parse_args(argv)
    tbsjax.configure()
    tr = read_trace(args.record)
    if tr.truth is None:
        print(f"{args.record}: its sidecar states no truth", file=sys.stderr)
        return 2
    K, mu = tr.truth["K"], tr.truth["mu"]
    problem = runup_problem([tr]) if tr.kind == "runup" else quasi_steady_problem([tr])
    model = problem.models[0]
    if model.method == "statistics":
        print(f"{args.record}: fitted by cycle statistics, reported not identifiable: nothing to cover")
        return 0
    clean = model.prediction(C.from_physical(K, mu))
    sigma = model.record.sigma
    print(f"{tr.label}: method {model.method}; truth K {K:.4g}, mu {mu:.4g}; {args.seeds} seeds")
    print(
        f"{'seed':>4} {'K err':>10} {'K cov':>5} {'mu err':>10} {'mu cov':>6} {'mu id':>5} {'widened':>7} {'s':>6}"
    )
    cover = np.zeros(2)
    n = 0
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        rng = np.random.default_rng([seed, 12345])
        channels = {
            c: clean[i] + sigma[i] * rng.standard_normal(clean.shape[1])
            for i, c in enumerate(CHANNELS)
            if c in tr.channels
        }
        noisy = dataclasses.replace(tr, channels=channels)
        t0 = time.perf_counter()
        res = fit([noisy])
        unc = assess(res, budget=not args.no_budget)
        sec = time.perf_counter() - t0
        ck = unc.K.ci95[0] <= K <= unc.K.ci95[1]
        cm = unc.mu.ci95[0] <= mu <= unc.mu.ci95[1]
        cover += [ck, cm]
        n += 1
        wid = "K" * bool(unc.K.widened) + "mu" * bool(unc.mu.widened) or "-"
        print(
            f"{seed:>4} {res.K / K - 1:>+10.2e} {'yes' if ck else 'NO':>5} {res.mu / mu - 1:>+10.2e} "
            f"{'yes' if cm else 'NO':>6} {'yes' if unc.mu.identifiable else 'NO':>5} {wid:>7} {sec:>6.0f}",
            flush=True,
        )
    sd = np.sqrt(0.05 * 0.95 / max(n, 1))
    print(
        f"coverage over {n} seeds: K {cover[0] / n:.0%}, mu {cover[1] / n:.0%} (binomial sd at 95 %: {sd:.0%})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
