"""Coverage of the 95 % intervals over noise seeds, with refits, one subcommand each.

    python benchmarks/coverage.py record data/qs_070um_183rpm.csv --seeds 20   # one record, full refits
    python benchmarks/coverage.py readme --seeds 20  # the README's three records, jointly
    python benchmarks/coverage.py oracle --seeds 200 # an ideal estimator on the same draws
    python benchmarks/coverage.py runup 20          # the six run-up conditions, LM refits
    python benchmarks/coverage.py design            # `identify design`'s predicted intervals

``python benchmarks/coverage.py SUBCOMMAND --help`` says what each measures. Every
subcommand draws fresh noise per seed on clean channels and refits; they differ in where
the clean channels come from and which interval is counted.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
from _cli import subcommands
from _timing import clock

import tbsjax

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax.identify import MeasuredTrace, fit, read_trace, write_trace
from tbsjax.identify import coords as C
from tbsjax.identify import synth as S
from tbsjax.identify.analysis import Condition, analyse, assess, design
from tbsjax.identify.fitting import levenberg_marquardt, quasi_steady_problem, runup_problem
from tbsjax.identify.models import CompiledRunup
from tbsjax.identify.records import CHANNELS, REQUIRED
from tbsjax.identify.synth import _generate as G

RECORD = """Coverage of the reported 95 % intervals over noise seeds, with full refits.

For one record (its conditions, times, crank angles and stated noise), the clean
channels are the fit's own model at the record's truth (the method the fit chooses for
it: run-up or periodic orbit), solved at --clean-factor × its tolerance (0.01: data
that do not carry the fit solver's own error); each seed adds fresh white noise of the stated σ, and
the record is refitted by ``identify.fit`` from the default start (not from the truth),
then reported by ``identify.analysis.assess`` (intervals, identifiability, the solver's
error budget). The table gives each seed's relative errors and whether each reported
interval covers the truth; the summary the coverage of K and μ (a 95 % interval should
cover 95 % of the time; over n seeds the binomial sd is √(0.05·0.95/n)).

A record fitted by cycle statistics is refused here: its K and μ are reported not
identifiable (identify.analysis), so there is no interval to cover.

    python benchmarks/coverage.py record data/qs_070um_183rpm.csv --seeds 20
    python benchmarks/coverage.py record data/rig_070um_183rpm.csv --seeds 20"""

RUNUP = """Calibration of the 95% intervals over noise seeds (coverage of the truth).

For each of the six rig conditions the noise-free channels are simulated once (the
shipped stand-ins' generator: Tsit5 at rtol = atol = 1e-9, sensor chain); each seed
draws fresh noise at the shipped noise levels and the fit is REDONE: Levenberg–
Marquardt over the whole traces with its own Jacobian and covariance at its own
optimum. The refits start from the seed-0 estimate of the full pipeline instead of
rerunning the lattice and the short windows: those stages only bring the fit into
the final basin, which extends at least 0.1–0.2 in the fit coordinates (docs/identify.md)
— 100× the seed-to-seed scatter (sd ~1e-3) — so every seed's start is inside it.

    python benchmarks/coverage.py runup [n_seeds]   (default 20)"""

DESIGN = """Coverage of `identify design`'s predicted intervals over noise seeds, with full refits.

For a condition, the stand-in generator (identify.synth, the fused Kvaerno5 at 1e-9 — not
the fit's model) makes the settled record once; its clean channels are kept and 20 noise
draws (the generator's noise levels) are added, each written as a record and fitted alone
(the whole `fit` + `assess` path, statistical intervals). Counted per parameter: how
often the truth lies inside estimate · exp(± the *predicted* relative half-width), and
inside the fit's own interval; and the spread of the estimates against the prediction.

    python benchmarks/coverage.py design                 # 0.13 mm and 0.07 mm at 300 rpm
    python benchmarks/coverage.py design 0.13 300 20     # one condition, N seeds"""

TRUE_K, TRUE_MU = S.TRUE_K, S.TRUE_MU
Z95 = 1.959963984540054  # the normal distribution's 97.5 % point


# --- record --------------------------------------------------------------------------------


def record(args) -> int:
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
    # the clean channels from the model re-solved --clean-factor × more tightly: data made at
    # the fit's own tolerance carry its solver's error, which on a weakly seen μ is the
    # size of μ's own signal (qsi 75 rpm: every refit's μ 1.26-2.2 × the truth)
    accurate = problem.tightened(args.clean_factor) if args.clean_factor < 1 else None
    source = accurate.models[0] if accurate is not None else model
    clean = source.prediction(C.from_physical(K, mu))
    sigma = model.record.sigma
    print(
        f"{tr.label}: method {model.method}; truth K {K:.4g}, mu {mu:.4g}; {args.seeds} seeds; "
        f"clean channels at {args.clean_factor if accurate is not None else 1:g} × the fit's rtol"
    )
    print(
        f"{'seed':>4} {'K err':>10} {'K cov':>5} {'mu err':>10} {'mu cov':>6} {'mu id':>5} {'widened':>7} "
        f"{'mu from':>9} {'s':>6}"
    )
    cover, held = np.zeros(2), np.zeros(2)
    n = 0
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        rng = np.random.default_rng([seed, 12345])
        channels = {
            c: clean[i] + sigma[i] * rng.standard_normal(clean.shape[1])
            for i, c in enumerate(CHANNELS)
            if c in tr.channels
        }
        noisy = dataclasses.replace(tr, channels=channels)
        t0 = clock()
        res = fit([noisy])
        unc = assess(res, budget=not args.no_budget)
        sec = clock() - t0
        # a withheld interval holds nothing; a profile's open end is ±inf
        ck = not unc.K.withheld and unc.K.ci95[0] <= K <= unc.K.ci95[1]
        cm = not unc.mu.withheld and unc.mu.ci95[0] <= mu <= unc.mu.ci95[1]
        cover += [ck, cm]
        held += [bool(unc.K.withheld), bool(unc.mu.withheld)]
        n += 1
        wid = "K" * bool(unc.K.widened) + "mu" * bool(unc.mu.widened) or "-"
        src = "withheld" if unc.mu.withheld else "profile" if unc.mu.profile is not None else "ellipse"
        cells = ["—" if e.withheld else "yes" if c else "NO" for e, c in ((unc.K, ck), (unc.mu, cm))]
        print(
            f"{seed:>4} {res.K / K - 1:>+10.2e} {cells[0]:>5} {res.mu / mu - 1:>+10.2e} "
            f"{cells[1]:>6} {'yes' if unc.mu.identifiable else 'NO':>5} {wid:>7} {src:>9} "
            f"{sec:>6.0f}",
            flush=True,
        )
    sd = np.sqrt(0.05 * 0.95 / max(n, 1))
    print(
        f"coverage over {n} seeds: K {cover[0] / n:.0%}, mu {cover[1] / n:.0%} (binomial sd at 95 %: {sd:.0%}); "
        f"withheld: K {held[0]:.0f}, mu {held[1]:.0f}"
    )
    return 0


# --- runup ---------------------------------------------------------------------------------


def noisy_traces(cleans, seed):
    out = []
    for k, (spec, clean, theta1, std) in enumerate(cleans):
        rng = np.random.default_rng([1000 + seed, k])
        ch = {c: clean[c] + std[c] * rng.standard_normal(clean[c].shape) for c in CHANNELS}
        side = {
            "clearance_mm": spec.clearance_mm,
            "rpm": spec.rpm,
            "noise_std": {REQUIRED[c]: std[c] for c in CHANNELS},
            "truth": {"K": spec.K, "mu": spec.mu},
            "start": "paper §5 initial state at t = 0",
        }
        out.append(
            MeasuredTrace(
                Path(f"seed{seed}_{k}.csv"),
                S.sample_times(spec),
                theta1,
                ch,
                spec.clearance_mm,
                spec.rpm,
                side,
            )
        )
    return out


def runup(n_seeds):
    t0 = clock()
    cleans = []
    for c, r in S.RIG_CONDITIONS:
        spec = S.SynthSpec(c, r)
        clean, theta1 = S.clean_channels(spec)
        cleans.append((spec, clean, theta1, S.noise_levels(clean)))
    print(f"clean channels of {len(cleans)} conditions: {clock() - t0:.1f} s")
    Kt, mt = S.TRUE_K, S.TRUE_MU
    model = CompiledRunup()
    t0 = clock()
    first = fit(noisy_traces(cleans, 0), model=model)
    print(
        f"seed 0 full pipeline: K/K_true = {first.K / Kt:.4f}, μ/μ_true = {first.mu / mt:.4f}, "
        f"{first.iterations} iterations, {clock() - t0:.1f} s"
    )
    rows = []
    t0 = clock()
    for seed in range(n_seeds):
        problem = runup_problem(noisy_traces(cleans, seed), model=model)
        z, r, J, cost, it, conv = levenberg_marquardt(problem, first.z, max_iter=30)
        u = analyse(z, J, r)
        d = np.array([np.log(u.K.estimate / Kt), np.log(u.mu.estimate / mt)])
        sd = np.sqrt(np.diag(u.cov_log))
        cover = (u.K.ci95[0] <= Kt <= u.K.ci95[1], u.mu.ci95[0] <= mt <= u.mu.ci95[1])
        rows.append((seed, *d, *(d / sd), *cover, u.chi2_reduced, it))
        print(
            f"seed {seed:2d}: K/K_true−1 = {u.K.estimate / Kt - 1:+.5f} (sd {sd[0]:.5f})  "
            f"μ/μ_true−1 = {u.mu.estimate / mt - 1:+.5f} (sd {sd[1]:.5f})  covers K {cover[0]!s:5} "
            f"μ {cover[1]!s:5}  χ²_red {u.chi2_reduced:.3f}  {it} it",
            flush=True,
        )
    a = np.array(rows, dtype=float)
    print(f"\n{n_seeds} refits in {clock() - t0:.1f} s")
    print(
        f"coverage of the 95% intervals: K {a[:, 5].mean() * 100:.0f}%, μ {a[:, 6].mean() * 100:.0f}%, "
        f"both {(a[:, 5] * a[:, 6]).mean() * 100:.0f}%"
    )
    print(
        f"pulls (ln est − ln true)/sd: K mean {a[:, 3].mean():+.2f} std {a[:, 3].std(ddof=1):.2f}; "
        f"μ mean {a[:, 4].mean():+.2f} std {a[:, 4].std(ddof=1):.2f} (ideal 0, 1)"
    )
    print(
        f"mean reduced χ² {a[:, 7].mean():.3f}; scatter of ln K {a[:, 1].std(ddof=1):.5f}, "
        f"of ln μ {a[:, 2].std(ddof=1):.5f}"
    )


# --- design --------------------------------------------------------------------------------


def clean_record(clearance_mm, rpm, folder):
    """The generator's record of the condition and its clean channels (before noise)."""
    kept = {}
    add = G._add_noise  # the generator's noise step, wrapped to keep the clean channels

    def keep(clean, std, rng):
        kept["clean"], kept["std"] = {c: np.asarray(clean[c]) for c in CHANNELS}, dict(std)
        return add(clean, std, rng)

    G._add_noise = keep
    try:
        (path,) = S.make_quasi_steady_files(
            folder, conditions=[(clearance_mm, rpm)], progress=lambda *_: None
        )
    finally:
        G._add_noise = add
    return path, kept["clean"], kept["std"]


def design_condition(clearance_mm, rpm, n_seeds):
    cycles = S.QS_RECORD_CYCLES.get(float(rpm), 3.0)
    d = design([Condition(clearance_mm, rpm, cycles)], TRUE_K, TRUE_MU, k=1)
    pred = d.conditions[0]["ci95_rel"]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = clock()
        path, clean, std = clean_record(clearance_mm, rpm, tmp)
        gen_s = clock() - t0
        base = read_trace(path)
        sidecar = json.loads(Path(path).with_suffix(".json").read_text())
        rows = []
        t0 = clock()
        for seed in range(n_seeds):
            rng = np.random.default_rng([1000 + seed])
            noisy = {c: clean[c] + std[c] * rng.standard_normal(clean[c].shape) for c in CHANNELS}
            out = Path(tmp) / f"seed{seed:02d}.csv"
            write_trace(
                out,
                t=base.t,
                theta1=base.theta1,
                channels=noisy,
                clearance_mm=clearance_mm,
                rpm=rpm,
                sidecar=sidecar,
                digits_time=12,
            )
            res = fit([read_trace(out)])
            unc = assess(res, budget=False)
            rows.append((unc.K, unc.mu))
        fit_s = clock() - t0
    print(
        f"--- {clearance_mm:g} mm, {rpm:g} rpm, {cycles:g} cycles: {n_seeds} seeds "
        f"(generator {gen_s:.0f} s, fits {fit_s:.0f} s)"
    )
    for i, (name, truth) in enumerate((("K", TRUE_K), ("mu", TRUE_MU))):
        est = np.array([r[i].estimate for r in rows])
        in_pred = sum(abs(math.log(e / truth)) <= pred[name] for e in est)
        in_fit = sum(r[i].ci95[0] <= truth <= r[i].ci95[1] for r in rows)
        flagged = sum(not r[i].identifiable for r in rows)
        spread = 1.96 * float(np.std(np.log(est), ddof=1))
        print(
            f"{name:3s} predicted ±{pred[name]:.3g}; 1.96 × sd of ln estimates over seeds {spread:.3g} "
            f"(ratio {spread / pred[name]:.2f}); truth inside predicted {in_pred}/{n_seeds}, "
            f"inside the fit's own {in_fit}/{n_seeds}; flagged {flagged}"
        )


README = """Coverage of the reported intervals on the README's three records, full refits.

The generator (identify.synth's quasi-steady records: Kvaerno5 at 1e-9, the sensor
chain) makes the clean channels of the README's three conditions (0.07 mm at 75, 183,
300 rpm) once; each seed adds fresh noise at the stated σ to all three, writes them as
rig records (CSV + sidecar), and `identify.fit` + `identify.analysis.assess` (what
`identify fit` prints) fit them jointly from the default start. Per seed: the
estimates' errors, whether each reported interval holds the truth (— where it is
withheld), and whether the parameter is flagged; then the counts.

    python benchmarks/coverage.py readme --seeds 20"""


ORACLE = """The coverage an ideal estimator has on the same noise draws as `readme`.

The same clean channels and the same seeds' noise as `readme`; no fit. The exact
information at the truth (the periodic model's Jacobian re-solved at 0.1 × the fit's
rtol) projects each seed's weighted noise onto ln K and ln μ: the optimum of the
linearised model, which a 95 % interval of sd √((JᵀJ)⁻¹) covers with probability 0.95
exactly. Per seed the deviation in sd; then how often |dev| < 1.96 and the deviations'
sd (1 for white noise of the stated σ). Where `readme`'s fit misses on a seed the
oracle also misses, the miss is the noise draw's, not the method's.

    python benchmarks/coverage.py oracle --seeds 200"""

README_CONDITIONS = [(0.07, 75.0), (0.07, 183.0), (0.07, 300.0)]


def readme_traces(made, seed, folder, scale=1.0):
    """The README conditions' records with seed's noise (× scale) on their clean channels."""
    rng = np.random.default_rng([2000 + seed])
    traces = []
    for k, (path, clean, std) in enumerate(made):
        base = read_trace(path)
        noisy = {c: clean[c] + scale * std[c] * rng.standard_normal(clean[c].shape) for c in CHANNELS}
        out = Path(folder) / f"seed{seed:02d}_{k}.csv"
        sidecar = json.loads(Path(path).with_suffix(".json").read_text())
        write_trace(
            out,
            t=base.t,
            theta1=base.theta1,
            channels=noisy,
            clearance_mm=base.clearance_mm,
            rpm=base.rpm,
            sidecar=sidecar,
            digits_time=12,
        )
        traces.append(read_trace(out))
    return traces


def readme(args) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = clock()
        made = [clean_record(c, r, tmp) for c, r in README_CONDITIONS]
        print(f"the README's three conditions made in {clock() - t0:.0f} s", flush=True)
        print(
            f"{'seed':>4} {'K err':>10} {'K cov':>5} {'K id':>4} {'mu err':>10} {'mu cov':>6} {'mu id':>5} {'s':>5}"
        )
        counts = {"K": [0, 0, 0], "mu": [0, 0, 0]}  # covers, withheld, flagged
        seeds = args.only or list(range(args.first_seed, args.first_seed + args.seeds))
        for seed in seeds:
            traces = readme_traces(made, seed, tmp)
            t0 = clock()
            res = fit(traces)
            unc = assess(res)
            cells = []
            for name, est, truth in (("K", unc.K, TRUE_K), ("mu", unc.mu, TRUE_MU)):
                held = bool(getattr(est, "withheld", ""))
                cov = (not held) and est.ci95[0] <= truth <= est.ci95[1]
                counts[name][0] += cov
                counts[name][1] += held
                counts[name][2] += not est.identifiable
                cells.append(
                    (est.estimate / truth - 1, "—" if held else "yes" if cov else "NO", est.identifiable)
                )
            (ek, ck, ik), (em, cm, im) = cells
            print(
                f"{seed:>4} {ek:>+10.2e} {ck:>5} {'yes' if ik else 'NO':>4} {em:>+10.2e} {cm:>6} "
                f"{'yes' if im else 'NO':>5} {clock() - t0:>5.0f}",
                flush=True,
            )
    n = len(seeds)
    for name, (cov, held, flagged) in counts.items():
        print(
            f"{name}: interval holds the truth {cov}/{n}, withheld {held}/{n}, excludes it {n - cov - held}/{n}; flagged {flagged}/{n}"
        )
    return 0


def oracle(args) -> int:
    """The coverage an ideal estimator would have on the same noise draws as `readme`."""
    z_true = C.from_physical(TRUE_K, TRUE_MU)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = clock()
        made = [clean_record(c, r, tmp) for c, r in README_CONDITIONS]
        clean = quasi_steady_problem(readme_traces(made, 0, tmp, scale=0.0))
        _, J = clean.tightened(0.1).evaluate(z_true, exact=True)
        used = clean.used()
        J = J[used]
        cov = C.LOG_JACOBIAN @ np.linalg.inv(J.T @ J) @ C.LOG_JACOBIAN.T
        sd = np.sqrt(np.diag(cov))
        print(
            f"the README's three conditions made, J at the truth at 0.1 × rtol: {clock() - t0:.0f} s; "
            f"sd ln K {sd[0]:.3g}, sd ln mu {sd[1]:.3g}",
            flush=True,
        )

        def weighted(prob):
            return np.concatenate([(m.record.weight * m.record.measured).reshape(-1) for m in prob.models])

        base = weighted(clean)
        seeds = list(range(args.first_seed, args.first_seed + args.seeds))
        print(f"{'seed':>4} {'ln K dev / sd':>14} {'ln mu dev / sd':>15}")
        devs = []
        for seed in seeds:
            noise = (weighted(quasi_steady_problem(readme_traces(made, seed, tmp))) - base)[used]
            # the optimum of the linearised model: r = w(measured − model), J = −w ∂model
            d = C.LOG_JACOBIAN @ -np.linalg.lstsq(J, noise, rcond=None)[0] / sd
            devs.append(d)
            print(f"{seed:>4} {d[0]:>+14.2f} {d[1]:>+15.2f}", flush=True)
    devs = np.array(devs)
    n = len(seeds)
    for i, name in enumerate(("K", "mu")):
        held = int(np.sum(np.abs(devs[:, i]) < Z95))
        misses = [s for s, v in zip(seeds, devs[:, i]) if abs(v) >= Z95]
        print(
            f"{name}: the ideal interval holds the truth {held}/{n}; sd of the deviations {devs[:, i].std():.3f} (ideal 1); misses at seeds {misses}"
        )
    return 0


# --- command line --------------------------------------------------------------------------


def parse_args(argv=None):
    ap, add = subcommands(__doc__)

    r = add("record", RECORD)
    r.add_argument("record")
    r.add_argument("--seeds", type=int, default=20)
    r.add_argument("--first-seed", type=int, default=0)
    r.add_argument("--no-budget", action="store_true", help="skip the 10× tighter re-solve")
    r.add_argument(
        "--clean-factor",
        type=float,
        default=0.01,
        help="the clean channels' solver tolerance over the fit's (1: the fit's own; default 0.01)",
    )
    add("runup", RUNUP).add_argument("n_seeds", nargs="?", type=int, default=20)
    m = add("readme", README)
    m.add_argument("--seeds", type=int, default=20)
    m.add_argument("--first-seed", type=int, default=0)
    m.add_argument(
        "--only", type=lambda t: [int(v) for v in t.split(",")], default=None, help="these seeds (a,b,c)"
    )
    o = add("oracle", ORACLE)
    o.add_argument("--seeds", type=int, default=20)
    o.add_argument("--first-seed", type=int, default=0)
    d = add("design", DESIGN)
    d.add_argument("clearance_mm", nargs="?", type=float, help="one condition (default: 0.13 and 0.07 mm)")
    d.add_argument("rpm", nargs="?", type=float, help="its speed (default: 300)")
    d.add_argument("seeds", nargs="?", type=int, default=20)
    return ap.parse_args(argv)


def main(argv=None) -> int:
    a = parse_args(argv)
    if a.cmd == "record":
        return record(a)
    if a.cmd == "readme":
        return readme(a)
    if a.cmd == "oracle":
        return oracle(a)
    if a.cmd == "runup":
        runup(a.n_seeds)
    elif a.clearance_mm is not None:
        if a.rpm is None:
            raise SystemExit("coverage.py design: a clearance needs its rpm")
        design_condition(a.clearance_mm, a.rpm, a.seeds)
    else:
        for c in (0.13, 0.07):
            design_condition(c, 300.0, 20)
    return 0


if __name__ == "__main__":
    sys.exit(main())
