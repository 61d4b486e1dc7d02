"""Rig faults on the shipped run-up stand-ins: 0.5 % of the samples replaced by ±50 σ
electrical spikes, and one record whose θ1 encoder drops counts; `identify fit` must
still recover K and μ (K within 5 %, μ within 20 %, 95 % intervals containing the truth),
and report how many samples it rejected. A clean fit runs first, side by side.

Usage: python benchmarks/identify_faults.py [--seed N] [--faulty-only]   (~2-4 min on a loaded 2-core machine)
"""

import glob
import sys
import time

import numpy as np

import tbsjax

tbsjax.configure()
from dataclasses import replace  # noqa: E402

from tbsjax.identify import fit  # noqa: E402
from tbsjax.identify.records import CHANNELS, read_trace  # noqa: E402
from tbsjax.identify.report import common_truth  # noqa: E402
from tbsjax.identify.uncertainty import analyse  # noqa: E402

SPIKE_FRACTION = 0.005
SPIKE_SIGMA = 50.0


def with_faults(traces, seed):
    rng = np.random.default_rng(seed)
    out, injected = [], 0
    for j, tr in enumerate(traces):
        ch = {c: np.array(v, float) for c, v in tr.channels.items()}
        slots = [(c, i) for c in CHANNELS for i in range(tr.n)]
        pick = rng.choice(len(slots), int(round(SPIKE_FRACTION * len(slots))), replace=False)
        for s in pick:
            c, i = slots[s]
            ch[c][i] += SPIKE_SIGMA * tr.noise_std[c] * rng.choice([-1.0, 1.0])
        injected += len(pick)
        th = np.array(tr.theta1, float)
        if j == 0:  # the encoder of the first record drops 3 and then 4 counts
            q = 2 * np.pi / 4096
            th[40:] -= 3 * q
            th[110:] -= 4 * q
        out.append(replace(tr, channels=ch, theta1=th))
    return out, injected


def run(label, traces, Kt, mt, **kw):
    t0 = time.perf_counter()
    res = fit(traces, **kw)
    unc = analyse(res.z, res.jacobian, res.residuals)
    dt = time.perf_counter() - t0
    rejected = sum(f["rejected_samples"] for f in res.faults)
    slips = sum(f["encoder_slips"] for f in res.faults)
    print(
        f"{label:<34} {dt:6.1f} s  K {res.K / Kt - 1:+.4f} [{unc.K.ci95[0] / Kt:.3f}, "
        f"{unc.K.ci95[1] / Kt:.3f}]  mu {res.mu / mt - 1:+.4f} [{unc.mu.ci95[0] / mt:.3f}, "
        f"{unc.mu.ci95[1] / mt:.3f}]  chi2_red {unc.chi2_reduced:.3f}  rejected {rejected}  "
        f"encoder slips {slips}  identifiable K {unc.K.identifiable} mu {unc.mu.identifiable}",
        flush=True,
    )
    return res, unc


def main():
    seed = int(sys.argv[sys.argv.index("--seed") + 1]) if "--seed" in sys.argv else 0
    traces = [read_trace(f) for f in sorted(glob.glob("data/rig_*.csv"))]
    truth = common_truth(traces)
    Kt, mt = truth["K"], truth["mu"]
    print("loaded 2-core machine; shipped run-ups data/rig_*.csv, 6 records x 150 samples x 3 channels")
    if "--faulty-only" not in sys.argv:
        run("clean", traces, Kt, mt)
    bad, injected = with_faults(traces, seed)
    print(
        f"injected {injected} spikes (+-{SPIKE_SIGMA:g} sigma, {100 * SPIKE_FRACTION:g}% of samples) "
        f"and 2 encoder slips (3 and 4 counts of 4096) into record 1"
    )
    run("spikes + slips, no screening", bad, Kt, mt, screen=False, reject_outliers=False)
    run("spikes + slips, default (screened)", bad, Kt, mt)


if __name__ == "__main__":
    main()
