"""Rig faults, side by side with the clean records, in one run.

Run-up mode (default): the shipped run-up stand-ins with 0.5 % of the samples replaced by
±50 σ electrical spikes, and one record whose θ1 encoder drops counts; `identify fit` must
still recover K and μ (K within 5 %, μ within 20 %, 95 % intervals containing the truth),
and report how many samples it rejected.

Quasi-steady mode (``--quasi-steady``): records made by identify.synth's quasi-steady
generator (Kvaerno5 at 1e-9, not the fit's Tsit5 orbit), 0.07 mm, ideal sensors, 2 kHz, at
300 rpm (3 cycles, 1200 samples) and 75 rpm (2 cycles, 3200 samples); the faulty copy has
0.5 % of the samples of each channel replaced by ±50 σ spikes and a 3-count slip of the
4096-count encoder half-way (at 75 rpm it makes θ1 step back), written to CSV and read
back (the reader undoes the slip). Clean and faulty fits run in the same process; the
records are cached in --out (default /tmp/tbsjax_qs_faults).

Usage: python benchmarks/identify_faults.py [--seed N] [--faulty-only]
       python benchmarks/identify_faults.py --quasi-steady [--rpm 300] [--out DIR] [--no-warmup]
"""

import glob
import json
import sys
import time
from pathlib import Path

import numpy as np

import tbsjax

tbsjax.configure()
from dataclasses import replace  # noqa: E402

from tbsjax.identify import fit  # noqa: E402
from tbsjax.identify.analysis import analyse
from tbsjax.identify.cli import common_truth
from tbsjax.identify.records import CHANNELS, read_trace, write_trace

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


QS_RATE_HZ = 2000.0
QS_SLIP_COUNTS = 3
QS_COUNTS = 4096


def qs_records(out: Path, rpm: float, seed: int):
    """(clean path, faulty path, what was injected): the clean record made once by
    identify.synth (cached), the faulty copy written next to it."""
    from tbsjax.identify.records import IDEAL
    from tbsjax.identify.synth import make_quasi_steady_files

    out.mkdir(parents=True, exist_ok=True)
    clean = out / f"clean_070um_{int(rpm):03d}rpm.csv"
    if not clean.exists():
        t0 = time.perf_counter()
        make_quasi_steady_files(
            out,
            seed=seed,
            conditions=[(0.07, rpm)],
            sample_rate_hz=QS_RATE_HZ,
            chain=IDEAL,
            prefix="clean",
            progress=lambda *a: None,
        )
        print(f"generated {clean.name} (Kvaerno5 1e-9) in {time.perf_counter() - t0:.0f} s", flush=True)
    tr = read_trace(clean)
    rng = np.random.default_rng([seed, int(rpm)])
    ch = {c: np.array(v, float) for c, v in tr.channels.items()}
    spikes = {}
    for c in CHANNELS:
        k = int(round(SPIKE_FRACTION * tr.n))
        idx = rng.choice(tr.n, k, replace=False)
        ch[c][idx] += SPIKE_SIGMA * tr.noise_std[c] * rng.choice([-1.0, 1.0], k)
        spikes[c] = k
    q = 2 * np.pi / QS_COUNTS
    th = np.array(tr.theta1, float)
    # half-way, at the first increment shorter than the slip when there is one: the slip
    # then makes θ1 step back (as a rig's encoder does when it drops more than a sample's advance)
    half = tr.n // 2
    short = np.flatnonzero(np.diff(th)[half - 1 :] < (QS_SLIP_COUNTS - 0.5) * q)
    half += int(short[0]) if short.size and short[0] < tr.n // 10 else 0
    th[half:] -= QS_SLIP_COUNTS * q
    faulty = out / f"faulty_070um_{int(rpm):03d}rpm.csv"
    side = json.loads(clean.with_suffix(".json").read_text())
    write_trace(
        faulty,
        t=tr.t,
        theta1=th,
        channels={c: ch[c] for c in CHANNELS},
        clearance_mm=tr.clearance_mm,
        rpm=tr.rpm,
        sidecar={k: v for k, v in side.items() if k not in ("samples", "sample_rate_hz")},
        digits_time=12,
    )
    back = int(np.sum(np.diff(th) < 0))
    return clean, faulty, dict(spikes=spikes, slip_sample=half, steps_back=back)


def qs_run(label, path, Kt, mt):
    tr = read_trace(path)
    t0 = time.perf_counter()
    res = fit([tr])
    dt = time.perf_counter() - t0
    unc = analyse(res.z, res.jacobian, res.residuals)
    f = res.faults[0] if res.faults else {}
    print(
        f"{label:<22} {dt:6.1f} s  {res.iterations:3d} it  K {res.K / Kt - 1:+.4f} [{unc.K.ci95[0] / Kt:.4f}, "
        f"{unc.K.ci95[1] / Kt:.4f}]  mu {res.mu / mt - 1:+.4f} [{unc.mu.ci95[0] / mt:.3f}, "
        f"{unc.mu.ci95[1] / mt:.3f}]  chi2_red {unc.chi2_reduced:.3f}  "
        f"K ok {unc.K.identifiable} mu ok {unc.mu.identifiable} {unc.mu.reason or ''}",
        flush=True,
    )
    print(
        f"{'':<22} before fit {f.get('spikes_before_fit')}  after fit {f.get('outliers_after_fit')}  "
        f"kept {f.get('kept_after_fit')}  slips {[(s['sample'], s['counts']) for s in f.get('slips', [])]}  "
        f"method {res.problem.methods()[0]['method']}",
        flush=True,
    )
    return dt


def main_quasi_steady(seed):
    from tbsjax.identify.synth import TRUE_K, TRUE_MU

    out = (
        Path(sys.argv[sys.argv.index("--out") + 1]) if "--out" in sys.argv else Path("/tmp/tbsjax_qs_faults")
    )
    rpms = [float(sys.argv[sys.argv.index("--rpm") + 1])] if "--rpm" in sys.argv else [300.0, 75.0]
    for rpm in rpms:
        clean, faulty, what = qs_records(out, rpm, seed)
        print(
            f"{rpm:g} rpm: {read_trace(clean).n} samples at {QS_RATE_HZ:g} Hz, ideal sensors; injected "
            f"{what['spikes']} spikes (+-{SPIKE_SIGMA:g} sigma) and a {QS_SLIP_COUNTS}-count slip of "
            f"{QS_COUNTS} at sample {what['slip_sample']} (theta1 steps back {what['steps_back']}x)",
            flush=True,
        )
        if "--no-warmup" not in sys.argv:  # compile first: the timed fits are side by side, warm
            qs_run("clean (warm-up)", clean, TRUE_K, TRUE_MU)
        t_clean = qs_run("clean", clean, TRUE_K, TRUE_MU)
        t_bad = qs_run("spikes + slip", faulty, TRUE_K, TRUE_MU)
        print(f"time faulty / clean {t_bad / t_clean:.2f}", flush=True)


def main():
    seed = int(sys.argv[sys.argv.index("--seed") + 1]) if "--seed" in sys.argv else 0
    if "--quasi-steady" in sys.argv:
        return main_quasi_steady(seed)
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
