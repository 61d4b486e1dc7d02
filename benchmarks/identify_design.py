"""`identify design`: its cost, its predictions against fits, and its recommendation applied.

    python benchmarks/identify_design.py          # all three (≈ 10 min on 2 cores)
    python benchmarks/identify_design.py cost     # the 2 × 16 grid only

1. Cost: the predicted intervals over 2 clearances × 16 speeds (75–429 rpm), 3 cycles,
   at the stand-ins' truth.
2. Prediction vs reality at the six shipped conditions whose motion repeats (0.07 and
   0.13 mm × 75, 183, 300 rpm; data/qs_*): the interval `identify design` predicts for a
   record of that condition (its cycles: 2 at 75 rpm, 3 else) against the statistical
   interval (before the solver's error is folded in) a fit of the shipped stand-in alone
   achieves; the ratio of relative half-widths.
3. The recommendation applied: the three of those six conditions that the D- and
   A-optimal selections pick, fitted jointly, against the README's three (0.07 mm at 75,
   183, 300 rpm), side by side.
"""

from __future__ import annotations

import math
import sys
import time

import tbsjax

tbsjax.configure()

from tbsjax.identify import fit, read_trace  # noqa: E402
from tbsjax.identify.analysis import Condition, assess, design

TRUE_K, TRUE_MU = 2.0e9, 7.83e7
SHIPPED = [(c, r) for c in (0.07, 0.13) for r in (75.0, 183.0, 300.0)]
CYCLES = {75.0: 2.0}


def path(c, r):
    return f"data/qs_{round(c * 1000):03d}um_{round(r):03d}rpm.csv"


def rel_half_width(est):
    lo, hi = est.ci95
    return 0.5 * math.log(hi / lo)


def fitted(files):
    trs = [read_trace(f) for f in files]
    t0 = time.perf_counter()
    res = fit(trs)
    unc = assess(res, budget=False)
    return res, unc, time.perf_counter() - t0


def cost():
    speeds = [75.0 + k * (429.0 - 75.0) / 15 for k in range(16)]
    conds = [Condition(c, r, 3.0) for c in (0.07, 0.13) for r in speeds]
    t0 = time.perf_counter()
    d = design(conds, TRUE_K, TRUE_MU, k=3)
    dt = time.perf_counter() - t0
    excluded = sum(1 for c in d.conditions if c.get("excluded"))
    print(f"--- cost: {len(conds)} conditions (2 × 16) in {dt:.1f} s ({excluded} excluded: no stable orbit)")
    for kind in ("D", "A"):
        b = d.best[kind]
        print(
            f"{kind}-optimal 3: {list(zip(b['conditions'], [round(r) for r in b['rpm']]))} -> {b['ci95_rel']}"
        )


def compare():
    conds = [Condition(c, r, CYCLES.get(r, 3.0)) for c, r in SHIPPED]
    d = design(conds, TRUE_K, TRUE_MU, k=3)
    print("--- prediction vs a fit of the stand-in alone (relative 95% half-widths, ln scale)")
    print(
        f"{'condition':>22}  {'K pred':>9} {'K fit':>9} {'ratio':>6}  {'mu pred':>9} {'mu fit':>9} {'ratio':>6}  covers"
    )
    for (c, r), row in zip(SHIPPED, d.conditions):
        res, unc, dt = fitted([path(c, r)])
        pred = row["ci95_rel"]
        got = {"K": rel_half_width(unc.K), "mu": rel_half_width(unc.mu)}
        covers = [est.ci95[0] <= t <= est.ci95[1] for est, t in ((unc.K, TRUE_K), (unc.mu, TRUE_MU))]
        print(
            f"{c:g} mm {r:5.0f} rpm {CYCLES.get(r, 3.0):g} cyc  "
            f"{pred['K']:9.3g} {got['K']:9.3g} {got['K'] / pred['K']:6.2f}  "
            f"{pred['mu']:9.3g} {got['mu']:9.3g} {got['mu'] / pred['mu']:6.2f}  {covers} ({dt:.0f} s)"
        )
    return d


def applied(d):
    readme = [path(0.07, r) for r in (75.0, 183.0, 300.0)]
    print("--- the recommendation applied (joint fits, statistical intervals)")
    sets = {"README (default)": readme}
    for kind in ("D", "A"):
        picks = [SHIPPED[i] for i in d.best[kind]["indices"]]
        sets[f"{kind}-optimal"] = [path(c, r) for c, r in picks]
    done = {}
    for name, files in sets.items():
        key = tuple(sorted(files))
        if key not in done:
            done[key] = fitted(files)
        res, unc, dt = done[key]
        print(
            f"{name:17s} {[f.split('/')[-1] for f in files]}: mu {unc.mu.estimate:.4g} "
            f"[{unc.mu.ci95[0]:.4g}, {unc.mu.ci95[1]:.4g}] (±{rel_half_width(unc.mu):.3g} rel), "
            f"K ±{rel_half_width(unc.K):.3g}, predicted mu ±"
            f"{d.best[name[0]]['ci95_rel']['mu'] if name[0] in 'DA' else float('nan'):.3g} ({dt:.0f} s)"
        )


def main(argv):
    which = argv[1] if len(argv) > 1 else "all"
    cost()
    if which == "all":
        applied(compare())


if __name__ == "__main__":
    main(sys.argv)
