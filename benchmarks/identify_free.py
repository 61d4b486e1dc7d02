"""A clearance the sidecar gets wrong, with r0 fixed and with r0 free (``--free K,mu,r0``).

data/qsr0_070um_075rpm is a quasi-steady stand-in simulated at 0.076 mm whose sidecar
says 0.070 mm (``identify synth --quasi-steady --clearance-mm 0.076 --rpm 75 --prefix
qsr0 --stated-clearance-offset-um -6``). It replaces the 75 rpm record of the README's
fit (the one that carries 98 % of K's information). Three fits of the same three records
through identify's own entry points (fit, assess, result_dict):

* r0 fixed at the sidecars' clearances: the misfit (χ²/n per record) and the bias of K, μ;
* ``--free K,mu,r0``: each record's r0 and K, μ with r0 profiled out;
* for the widening of K's interval, the README's records (right clearances) with r0
  fixed and with r0 free.

    python benchmarks/identify_free.py            # all three (≈ 6–10 min on 2 cores)
    python benchmarks/identify_free.py offset     # the offset record only, fixed and free
"""

from __future__ import annotations

import sys
import time

import numpy as np

import tbsjax

tbsjax.configure()

from tbsjax.identify import fit  # noqa: E402
from tbsjax.identify.analysis import assess
from tbsjax.identify.cli import result_dict
from tbsjax.identify.models import parse_free
from tbsjax.identify.records import read_trace

README = ["data/qs_070um_075rpm.csv", "data/qs_070um_183rpm.csv", "data/qs_070um_300rpm.csv"]
OFFSET = ["data/qsr0_070um_075rpm.csv", "data/qs_070um_183rpm.csv", "data/qs_070um_300rpm.csv"]


def run(files, free_text):
    traces = [read_trace(f) for f in files]
    t0 = time.perf_counter()
    extra = {"free": parse_free(free_text)} if free_text else {}
    res = fit(traces, **extra)
    unc = assess(res)
    out = result_dict(res, unc, traces)
    dt = time.perf_counter() - t0
    chi2 = []
    for k, m in enumerate(res.problem.models):
        r = m.residuals(res.problem.model_z(k, res.z))
        used = m.used()
        chi2.append(float(r[used] @ r[used]) / int(used.sum()))
    return out, chi2, dt


def show(tag, files, out, chi2, dt):
    print(f"--- {tag}: {', '.join(f.split('/')[-1] for f in files)} ({dt:.0f} s)")
    for name in ("K", "mu"):
        d = out[name]
        lo, hi = d["ci95"]
        print(
            f"{name:3s} {d['estimate']:.5g}  [{lo:.5g}, {hi:.5g}]  truth {d.get('truth', float('nan')):.4g}  "
            f"rel.err {d.get('relative_error', float('nan')):+.4f}  covers {d.get('covers_truth')}  "
            f"identifiable {d['identifiable']}  width/estimate {(hi - lo) / d['estimate']:.3g}"
        )
    for name, d in out.items():
        if "@" in name and isinstance(d, dict):
            lo, hi = d["ci95"]
            print(
                f"{name}: {d['estimate'] * 1e6:.3f} µm [{lo * 1e6:.3f}, {hi * 1e6:.3f}] (stated "
                f"{d['stated'] * 1e6:.1f}, truth {d.get('truth', float('nan')) * 1e6:.1f}; off by "
                f"{(d['estimate'] - d.get('truth', float('nan'))) * 1e6:+.2f} µm) covers {d.get('covers_truth')}"
            )
    if out.get("confounded"):
        print("confounded:", "; ".join(out["confounded"]))
    if "correlation" in out:
        names = out["correlation"]["names"]
        M = np.asarray(out["correlation"]["matrix"])
        print("correlation:", names)
        print(np.array2string(M, precision=3, suppress_small=True))
    print("chi2/n per record:", ", ".join(f"{c:.3f}" for c in chi2), f"; loss {out['loss']:.2f}")
    return out


def main(argv):
    which = argv[1] if len(argv) > 1 else "all"
    fixed = show("offset record, r0 fixed", OFFSET, *run(OFFSET, None))
    free = show("offset record, --free K,mu,r0", OFFSET, *run(OFFSET, "K,mu,r0"))
    w = lambda d: (d["ci95"][1] - d["ci95"][0]) / d["estimate"]  # noqa: E731
    print(
        f"offset set: K's interval free/fixed {w(free['K']) / w(fixed['K']):.3g}×, "
        f"mu's {w(free['mu']) / w(fixed['mu']):.3g}×"
    )
    if which == "all":
        a = show("README records, r0 fixed", README, *run(README, None))
        b = show("README records, --free K,mu,r0", README, *run(README, "K,mu,r0"))
        print(
            f"README set: K's interval free/fixed {w(b['K']) / w(a['K']):.3g}×, "
            f"mu's {w(b['mu']) / w(a['mu']):.3g}×"
        )


if __name__ == "__main__":
    main(sys.argv)
