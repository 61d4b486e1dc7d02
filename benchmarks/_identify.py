"""The bodies of benchmarks/identify.py's subcommands (what each measures: its ``--help``).

Imported by benchmarks/identify.py after ``tbsjax.configure()`` (64-bit mode, the
compilation cache): it imports tbsjax.identify at once.
"""

from __future__ import annotations

import glob
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from _timing import clock
from scipy.optimize import least_squares

import tbsjax
from tbsjax.identify import coords as L
from tbsjax.identify import fit, read_trace
from tbsjax.identify.analysis import Condition, analyse, assess, design
from tbsjax.identify.cli import load_truthful_campaign, offset_starts, result_dict
from tbsjax.identify.fitting import (
    OPTIMIZERS,
    levenberg_marquardt,
    physics_start,
    polish,
    quasi_steady_problem,
    runup_problem,
)
from tbsjax.identify.fitting import cost as half_chi2
from tbsjax.identify.models import TIGHTER, CompiledRunup, PeriodicRecordModel, SteadyConfig, parse_free
from tbsjax.identify.records import CHANNELS, write_trace

# --- shared setup --------------------------------------------------------------------------

DATA = Path(__file__).resolve().parents[1] / "data"
#: the stand-ins' truth (identify.synth)
TRUE_K, TRUE_MU = 2.0e9, 7.83e7
#: the README's fit: the quasi-steady stand-ins at 0.07 mm, 75, 183 and 300 rpm
README = [str(DATA / f"qs_070um_{r:03d}rpm.csv") for r in (75, 183, 300)]


def rig_campaign():
    """(traces, K_true, mu_true) of the shipped run-up stand-ins data/rig_*.csv."""
    return load_truthful_campaign(sorted(glob.glob(str(DATA / "rig_*.csv"))))


# --- starts --------------------------------------------------------------------------------


def run_starts(files):
    traces, Kt, mt = load_truthful_campaign(files) if files else rig_campaign()
    model = CompiledRunup()
    starts = offset_starts(Kt, mt, physics_start=physics_start())
    print(f"{len(traces)} traces, truth K = {Kt:.4g}, μ = {mt:.4g}")
    print(
        f"{'start':<24} {'K/K_true':>9} {'μ/μ_true':>9} {'K 95% CI / truth':>18} "
        f"{'μ 95% CI / truth':>18} {'iters':>5} {'s':>6}"
    )
    for name, s in starts:
        t0 = clock()
        res = fit(traces, starts=[s], model=model)
        unc = analyse(res.z, res.jacobian, res.residuals)
        dt = clock() - t0
        kci = f"[{unc.K.ci95[0] / Kt:.4f}, {unc.K.ci95[1] / Kt:.4f}]"
        mci = f"[{unc.mu.ci95[0] / mt:.4f}, {unc.mu.ci95[1] / mt:.4f}]"
        print(
            f"{name:<24} {res.K / Kt:9.4f} {res.mu / mt:9.4f} {kci:>18} {mci:>18} "
            f"{res.iterations:5d} {dt:6.1f}",
            flush=True,
        )


#: three truths unlike the stand-ins' (K 5e8–5e9, μ 1e7–2e8: soft and heavily damped, middle,
#: stiff and lightly damped), each recorded at 0.07 mm at 75 and 300 rpm
TRUTHS = ((5.0e8, 2.0e8), (1.5e9, 4.0e7), (5.0e9, 1.0e7))
TRUTH_CONDITIONS = ((0.07, 75.0), (0.07, 300.0))
#: a fit reaches the optimum when its ½χ², re-solved at TIGHTER × the fit's tolerance, is
#: within this of the best fit's of its truth
SAME_OPTIMUM = 1.0


def truth_records(out: Path, K: float, mu: float) -> list[Path]:
    """The generator's quasi-steady records of one truth (made once, cached in out)."""
    from tbsjax.identify.synth import make_quasi_steady_files

    folder = out / f"K{K:.0e}_mu{mu:.0e}".replace("+", "")
    paths = [folder / f"tr_{round(c * 1000):03d}um_{round(r):03d}rpm.csv" for c, r in TRUTH_CONDITIONS]
    if not all(p.exists() for p in paths):
        t0 = clock()
        make_quasi_steady_files(
            folder, K=K, mu=mu, conditions=TRUTH_CONDITIONS, prefix="tr", progress=lambda *a: None
        )
        print(
            f"made K {K:.3g}, μ {mu:.3g} records (the generator's solver) in {clock() - t0:.0f} s", flush=True
        )
    return paths


def accurate_loss(res) -> float:
    """½χ² of a fit's records re-solved TIGHTER × more tightly at its estimate.

    The fit tolerance's own loss jitters by up to ~±10 in ½χ² between points a fraction
    of an sd apart on a weakly seen μ; the tighter solve's does not (docs/identify.md).
    """
    problem = res.problem
    r = (problem.tightened(TIGHTER) or problem).residuals_at(res.z)
    u = problem.used()
    return 0.5 * float(r[u] @ r[u])


def run_truths(out: Path):
    """From the default start and 0.1× / 10× the truth in K and μ, on three truths."""
    print(
        f"{'truth':<16} {'start':<16} {'K/Kt':>7} {'μ/μt':>7} {'½χ²−best':>9} {'conv':>4} "
        f"{'intervals':<9} {'K cov':>5} {'μ cov':>5} {'verdict':<22} {'s':>5}"
    )
    tally = {"same optimum": 0, "says so": 0, "MISLEADS": 0}
    for Kt, mt in TRUTHS:
        traces = [read_trace(p) for p in truth_records(out, Kt, mt)]
        starts = [("default", None)] + [(n, s) for n, s in offset_starts(Kt, mt, physics_start=None)[1:]]
        rows = []
        for name, s in starts:
            t0 = clock()
            try:
                res = fit(traces) if s is None else fit(traces, starts=[s])
            except tbsjax.SimulationError as exc:
                rows.append((name, None, str(exc).splitlines()[0], clock() - t0))
                continue
            rows.append((name, (res, assess(res), accurate_loss(res)), "", clock() - t0))
        best = min((r[1][2] for r in rows if r[1] and r[1][0].converged), default=math.inf)
        for name, got, err, dt in rows:
            label = f"K {Kt:.2g} μ {mt:.2g}"
            if got is None:
                print(f"{label:<16} {name:<16} error: {err}", flush=True)
                tally["says so"] += 1
                continue
            res, unc, loss = got
            held = bool(unc.K.withheld or unc.mu.withheld)
            covers = [
                "—" if e.withheld else "yes" if e.ci95[0] <= t <= e.ci95[1] else "NO"
                for e, t in ((unc.K, Kt), (unc.mu, mt))
            ]
            gap = loss - best
            if res.converged and not held and gap <= SAME_OPTIMUM:
                verdict = "same optimum"
            elif not res.converged or held or not (unc.K.identifiable and unc.mu.identifiable):
                verdict = "says so"
            else:
                verdict = "MISLEADS"
            tally[verdict] += 1
            print(
                f"{label:<16} {name:<16} {res.K / Kt:7.4f} {res.mu / mt:7.4f} {gap:9.3g} "
                f"{'yes' if res.converged else 'NO':>4} {'withheld' if held else 'shown':<9} "
                f"{covers[0]:>5} {covers[1]:>5} {verdict:<22} {dt:5.0f}",
                flush=True,
            )
    n = sum(tally.values())
    print(
        f"{n} fits: the same optimum (½χ² within {SAME_OPTIMUM:g} of the best of its truth) "
        f"{tally['same optimum']}, not converged and said so {tally['says so']}, "
        f"misleading {tally['MISLEADS']}"
    )


# --- optimizers ----------------------------------------------------------------------------


def run_optimizers(files):
    traces, Kt, mt = load_truthful_campaign(files) if files else rig_campaign()
    model = CompiledRunup()
    t0 = clock()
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
    print(f"{len(traces)} traces, truth K = {Kt:.4g}, μ = {mt:.4g}; warm-up (compiles) {clock() - t0:.1f} s")
    starts = offset_starts(Kt, mt, physics_start=physics_start())
    print(
        f"{'start':<23} {'opt':<6} {'K/K_true':>9} {'μ/μ_true':>9} {'K 95% CI / truth':>18} "
        f"{'μ 95% CI / truth':>18} {'loss':>9} {'iters':>5} {'res':>4} {'r+J':>4} {'s':>6}"
    )
    total = {opt: 0.0 for opt in OPTIMIZERS}
    for name, s in starts:
        for opt in OPTIMIZERS:
            t1 = clock()
            res = fit(traces, starts=[s], model=model, optimizer=opt)
            unc = analyse(res.z, res.jacobian, res.residuals)
            dt = clock() - t1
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


# --- scipy ---------------------------------------------------------------------------------


def run_scipy():
    traces, Kt, mt = rig_campaign()
    problem = runup_problem(traces, model=CompiledRunup())
    z0 = L.from_physical(1.10 * Kt, 0.90 * mt)
    problem.evaluate(z0)  # compile residuals + Jacobian
    problem.residuals(z0)  # compile residuals only
    t0 = clock()
    for _ in range(3):
        problem.evaluate(z0)
    t_jac = (clock() - t0) / 3
    t0 = clock()
    for _ in range(3):
        problem.residuals(z0)
    t_res = (clock() - t0) / 3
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
    t0 = clock()
    z, r, J, cost, it, conv = levenberg_marquardt(problem, z0, max_iter=30)
    ours = report("identify LM + jacfwd (res+Jacobian evals)", z, clock() - t0, it + 1)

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

        t0 = clock()
        sol = least_squares(fun, z0, jac="2-point", diff_step=step, method="trf", x_scale=1.0, max_nfev=60)
        out[label] = report(label, sol.x, clock() - t0, calls[0])
    s = out["scipy least_squares trf, 2-point, diff_step 1e-3"]
    print(
        f"\nratio scipy(diff_step 1e-3)/identify: time {s[0] / ours[0]:.2f}×, "
        f"cost excess {s[1] - ours[1]:+.3f}, |K error| {s[2] / max(ours[2], 1e-12):.2f}×, "
        f"|μ error| {s[3] / max(ours[3], 1e-12):.2f}×"
    )


# --- free ----------------------------------------------------------------------------------

#: the README's records with the 75 rpm one replaced by the offset stand-in data/qsr0_*
OFFSET = [str(DATA / "qsr0_070um_075rpm.csv")] + README[1:]


def _free_fit(files, free_text):
    traces = [read_trace(f) for f in files]
    t0 = clock()
    extra = {"free": parse_free(free_text)} if free_text else {}
    res = fit(traces, **extra)
    unc = assess(res)
    out = result_dict(res, unc, traces)
    dt = clock() - t0
    chi2 = []
    for k, m in enumerate(res.problem.models):
        r = m.residuals(res.problem.model_z(k, res.z))
        used = m.used()
        chi2.append(float(r[used] @ r[used]) / int(used.sum()))
    return out, chi2, dt


def _free_show(tag, files, out, chi2, dt):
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


def run_free(which):
    fixed = _free_show("offset record, r0 fixed", OFFSET, *_free_fit(OFFSET, None))
    free = _free_show("offset record, --free K,mu,r0", OFFSET, *_free_fit(OFFSET, "K,mu,r0"))
    w = lambda d: (d["ci95"][1] - d["ci95"][0]) / d["estimate"]  # noqa: E731
    print(
        f"offset set: K's interval free/fixed {w(free['K']) / w(fixed['K']):.3g}×, "
        f"mu's {w(free['mu']) / w(fixed['mu']):.3g}×"
    )
    if which == "all":
        a = _free_show("README records, r0 fixed", README, *_free_fit(README, None))
        b = _free_show("README records, --free K,mu,r0", README, *_free_fit(README, "K,mu,r0"))
        print(
            f"README set: K's interval free/fixed {w(b['K']) / w(a['K']):.3g}×, "
            f"mu's {w(b['mu']) / w(a['mu']):.3g}×"
        )


# --- free-jacobian -------------------------------------------------------------------------


def run_free_jacobian():
    prob = quasi_steady_problem([read_trace(f) for f in README], free=parse_free("K,mu,r0,Md_gain"))
    theta = prob.extend(L.from_physical(2.00004e9, 8.257e7))
    P = theta.size
    h = np.array([1e-3, 1e-3] + [0.05, 1.0] * 3)  # z_K, z_D; r0 in µm, gain in 1e-3
    r, J = prob.evaluate(theta)  # compile and settle once
    prob.residuals(theta)
    t_sens, t_fd = [], []
    for _ in range(3):
        t0 = clock()
        r, J = prob.evaluate(theta)
        t_sens.append(clock() - t0)
        t0 = clock()
        r0 = prob.residuals(theta)
        J_fd = np.empty((r0.size, P))
        for k in range(P):
            e = np.zeros(P)
            e[k] = h[k]
            J_fd[:, k] = (prob.residuals(theta + e) - r0) / h[k]
        t_fd.append(clock() - t0)
    print(f"{P} free parameters ({', '.join(prob.names())})")
    print(
        f"r + J by sensitivities {min(t_sens):.2f} s; forward differences (1 + {P} residual "
        f"evaluations) {min(t_fd):.2f} s: ratio FD / sensitivities {min(t_fd) / min(t_sens):.2f}"
    )
    n = read_trace(README[0]).n
    for k, name in enumerate(prob.names()):
        a, f = J[:n, k], J_fd[:n, k]  # α of the first record
        if np.linalg.norm(a) > 0:
            print(
                f"  {name}: |J − J_fd| / |J| on α of the first record {np.linalg.norm(f - a) / np.linalg.norm(a):.2g}"
            )


# --- faults --------------------------------------------------------------------------------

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


def _faults_fit(label, traces, Kt, mt, **kw):
    t0 = clock()
    res = fit(traces, **kw)
    unc = analyse(res.z, res.jacobian, res.residuals)
    dt = clock() - t0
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
        t0 = clock()
        make_quasi_steady_files(
            out,
            seed=seed,
            conditions=[(0.07, rpm)],
            sample_rate_hz=QS_RATE_HZ,
            chain=IDEAL,
            prefix="clean",
            progress=lambda *a: None,
        )
        print(f"generated {clean.name} (Kvaerno5 1e-9) in {clock() - t0:.0f} s", flush=True)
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
    t0 = clock()
    res = fit([tr])
    dt = clock() - t0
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


def run_faults_quasi_steady(seed, out: Path, rpms, warmup=True):
    from tbsjax.identify.synth import TRUE_K, TRUE_MU

    for rpm in rpms:
        clean, faulty, what = qs_records(out, rpm, seed)
        print(
            f"{rpm:g} rpm: {read_trace(clean).n} samples at {QS_RATE_HZ:g} Hz, ideal sensors; injected "
            f"{what['spikes']} spikes (+-{SPIKE_SIGMA:g} sigma) and a {QS_SLIP_COUNTS}-count slip of "
            f"{QS_COUNTS} at sample {what['slip_sample']} (theta1 steps back {what['steps_back']}x)",
            flush=True,
        )
        if warmup:  # compile first: the timed fits are side by side, warm
            qs_run("clean (warm-up)", clean, TRUE_K, TRUE_MU)
        t_clean = qs_run("clean", clean, TRUE_K, TRUE_MU)
        t_bad = qs_run("spikes + slip", faulty, TRUE_K, TRUE_MU)
        print(f"time faulty / clean {t_bad / t_clean:.2f}", flush=True)


def run_faults(seed, faulty_only=False):
    traces, Kt, mt = rig_campaign()
    print("loaded 2-core machine; shipped run-ups data/rig_*.csv, 6 records x 150 samples x 3 channels")
    if not faulty_only:
        _faults_fit("clean", traces, Kt, mt)
    bad, injected = with_faults(traces, seed)
    print(
        f"injected {injected} spikes (+-{SPIKE_SIGMA:g} sigma, {100 * SPIKE_FRACTION:g}% of samples) "
        f"and 2 encoder slips (3 and 4 counts of 4096) into record 1"
    )
    _faults_fit("spikes + slips, no screening", bad, Kt, mt, screen=False, reject_outliers=False)
    _faults_fit("spikes + slips, default (screened)", bad, Kt, mt)


# --- design --------------------------------------------------------------------------------

SHIPPED = [(c, r) for c in (0.07, 0.13) for r in (75.0, 183.0, 300.0)]
CYCLES = {75.0: 2.0}


def qs_path(c, r):
    return str(DATA / f"qs_{round(c * 1000):03d}um_{round(r):03d}rpm.csv")


def rel_half_width(est):
    lo, hi = est.ci95
    return 0.5 * math.log(hi / lo)


def fitted(files):
    trs = [read_trace(f) for f in files]
    t0 = clock()
    res = fit(trs)
    unc = assess(res, budget=False)
    return res, unc, clock() - t0


def design_cost():
    speeds = [75.0 + k * (429.0 - 75.0) / 15 for k in range(16)]
    conds = [Condition(c, r, 3.0) for c in (0.07, 0.13) for r in speeds]
    t0 = clock()
    d = design(conds, TRUE_K, TRUE_MU, k=3)
    dt = clock() - t0
    excluded = sum(1 for c in d.conditions if c.get("excluded"))
    print(f"--- cost: {len(conds)} conditions (2 × 16) in {dt:.1f} s ({excluded} excluded: no stable orbit)")
    for kind in ("D", "A"):
        b = d.best[kind]
        print(
            f"{kind}-optimal 3: {list(zip(b['conditions'], [round(r) for r in b['rpm']]))} -> {b['ci95_rel']}"
        )


def design_compare():
    conds = [Condition(c, r, CYCLES.get(r, 3.0)) for c, r in SHIPPED]
    d = design(conds, TRUE_K, TRUE_MU, k=3)
    print("--- prediction vs a fit of the stand-in alone (relative 95% half-widths, ln scale)")
    print(
        f"{'condition':>22}  {'K pred':>9} {'K fit':>9} {'ratio':>6}  {'mu pred':>9} {'mu fit':>9} {'ratio':>6}  covers"
    )
    for (c, r), row in zip(SHIPPED, d.conditions):
        res, unc, dt = fitted([qs_path(c, r)])
        pred = row["ci95_rel"]
        got = {"K": rel_half_width(unc.K), "mu": rel_half_width(unc.mu)}
        covers = [est.ci95[0] <= t <= est.ci95[1] for est, t in ((unc.K, TRUE_K), (unc.mu, TRUE_MU))]
        print(
            f"{c:g} mm {r:5.0f} rpm {CYCLES.get(r, 3.0):g} cyc  "
            f"{pred['K']:9.3g} {got['K']:9.3g} {got['K'] / pred['K']:6.2f}  "
            f"{pred['mu']:9.3g} {got['mu']:9.3g} {got['mu'] / pred['mu']:6.2f}  {covers} ({dt:.0f} s)"
        )
    return d


def design_applied(d):
    readme = [qs_path(0.07, r) for r in (75.0, 183.0, 300.0)]
    print("--- the recommendation applied (joint fits, statistical intervals)")
    sets = {"README (default)": readme}
    for kind in ("D", "A"):
        picks = [SHIPPED[i] for i in d.best[kind]["indices"]]
        sets[f"{kind}-optimal"] = [qs_path(c, r) for c, r in picks]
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


def run_design(which):
    design_cost()
    if which == "all":
        design_applied(design_compare())


# --- steady --------------------------------------------------------------------------------


def _records(args):
    return [read_trace(p) for p in (args or README)]


def steady_ratio(paths):
    trs = _records(paths)
    prob = quasi_steady_problem(trs)
    z = L.from_physical(TRUE_K, TRUE_MU)
    t = clock()
    prob.evaluate(z)
    print(f"first evaluation (orbits, compiles or cache loads): {clock() - t:.1f} s")
    rows = []
    for k in range(3):
        zk = z + np.array([0.002, -0.003]) * (k + 1)
        t = clock()
        prob.residuals(zk)
        a = clock() - t
        zk = zk + np.array([0.001, 0.001])
        t = clock()
        prob.evaluate(zk)
        b = clock() - t
        rows.append((a, b))
        print(f"residuals {a:.2f} s   residuals + Jacobian {b:.2f} s   ratio {b / a:.2f}")
    a, b = np.median(np.array(rows), axis=0)
    print(f"median: residuals {a:.2f} s, residuals + Jacobian {b:.2f} s, ratio {b / a:.2f}")


def steady_compare(paths):
    trs = _records(paths)
    z_true = L.from_physical(TRUE_K, TRUE_MU)
    z0 = L.from_physical(TRUE_K * 1.10, TRUE_MU * 0.90)
    prob = quasi_steady_problem(trs)
    t = clock()
    prob.evaluate(z_true)  # orbits found once, compiles: shared by all methods below
    print(f"{len(trs)} records; warm-up (orbits, compiles) {clock() - t:.1f} s")

    def reset():  # every method starts from the same warm orbits (at the truth)
        for p in prob.models:
            if isinstance(p, PeriodicRecordModel):
                p.state = saved[id(p)].copy()

    saved = {id(p): p.state.copy() for p in prob.models if isinstance(p, PeriodicRecordModel)}
    rows = []
    reset()
    n0 = dict(prob.evaluations)
    t = clock()
    z, r, J, c, it, _ = levenberg_marquardt(prob, z0, max_iter=30)
    dt = clock() - t
    ev = prob.evaluations["jacobian"] - n0["jacobian"]
    rows.append(("identify LM + sensitivities (r+J evals)", dt, ev, c, z))
    reset()
    n0 = dict(prob.evaluations)
    t = clock()
    z, r, J, c, it, _ = levenberg_marquardt(prob, z0, max_iter=30)
    z, *_ = polish(prob, z, r, 30, None, None)  # as identify.fit: LM, then the polish at 1e-8
    dt = clock() - t
    ev = prob.evaluations["jacobian"] - n0["jacobian"]
    rows.append(("identify LM + polish at 0.1× rtol (r+J evals)", dt, ev, half_chi2(prob.residuals(z)), z))
    for step, name in ((1e-2, "diff_step 1e-2"), (3e-3, "diff_step 3e-3"), (None, "default step")):
        reset()
        n0 = dict(prob.evaluations)
        t = clock()
        sol = least_squares(
            lambda zz: np.nan_to_num(prob.residuals(zz), nan=1e6),
            z0,
            method="trf",
            jac="2-point",
            diff_step=step,
            x_scale=1.0,
        )
        dt = clock() - t
        ev = prob.evaluations["residuals"] - n0["residuals"]
        rows.append(
            (f"scipy least_squares trf, 2-point, {name}", dt, ev, 0.5 * float(sol.fun @ sol.fun), sol.x)
        )
    # each end point's cost on the records re-solved 10× more tightly: at the fit's
    # tolerance the loss jitters by ~1 in ½χ², more than the methods' ends differ by
    tight = prob.tightened(TIGHTER)
    accurate = [half_chi2(tight.residuals(row[4])) for row in rows]
    print(f"{'method':<48}{'time':>8}{'evals':>7}{'cost':>13}{'cost 1e-8':>13}  K/K_true−1  μ/μ_true−1")
    for (name, dt, ev, c, z), ca in zip(rows, accurate):
        K, mu = (float(v) for v in L.to_physical(z))
        print(
            f"{name:<48}{dt:7.1f}s{ev:7d}{c:13.3f}{ca:13.3f}  {K / TRUE_K - 1:+.5f}   {mu / TRUE_MU - 1:+.5f}"
        )
    for k in (0, 1):
        for row, ca in zip(rows[2:], accurate[2:]):
            print(
                f"ratio {row[0][34:]} / {rows[k][0][:30]}: time {row[1] / rows[k][1]:.2f}×, cost excess "
                f"{row[3] - rows[k][3]:+.3f}, at 1e-8 {ca - accurate[k]:+.3f}"
            )


def _clean_channels(trs, z_true):
    """The periodic model at the truth at Tsit5 1e-9 through each record's chain: (3, N)
    per record (NaN where not fitted)."""
    tight = SteadyConfig(solver=tbsjax.SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9, max_steps=2_000_000))
    return quasi_steady_problem(trs, cfg=tight).predictions(z_true)


def steady_coverage(n_seeds, paths):
    trs = _records(paths)
    z_true = L.from_physical(TRUE_K, TRUE_MU)
    t = clock()
    clean = _clean_channels(trs, z_true)
    print(f"clean channels (Tsit5 1e-9 periodic model at the truth): {clock() - t:.1f} s")
    cover = {"K": [], "mu": []}
    pulls = {"K": [], "mu": []}
    t_all = clock()
    warm = None
    for seed in range(n_seeds):
        rng = np.random.default_rng(1000 + seed)
        noisy = []
        for tr, cl in zip(trs, clean):
            ch = {
                c: cl[i] + tr.noise_std[c] * rng.standard_normal(cl.shape[1])
                for i, c in enumerate(CHANNELS)
                if c in tr.channels
            }
            noisy.append(replace(tr, channels=ch))
        prob = quasi_steady_problem(noisy)
        if warm is not None:  # orbits of the previous seed (same z neighbourhood)
            for p, st in zip(prob.models, warm):
                if isinstance(p, PeriodicRecordModel) and st is not None:
                    p.state = st
        t = clock()
        z, r, J, c, it, _ = levenberg_marquardt(prob, z_true + np.array([0.02, -0.02]), max_iter=20)
        r, J = prob.evaluate(z, exact=True)
        used = prob.used()
        unc = analyse(z, J[used], r[used])
        warm = [p.state if isinstance(p, PeriodicRecordModel) else None for p in prob.models]
        line = f"seed {seed:2d}:"
        for name, est, truth in (("K", unc.K, TRUE_K), ("mu", unc.mu, TRUE_MU)):
            ok = est.ci95[0] <= truth <= est.ci95[1]
            cover[name].append(ok)
            pulls[name].append((np.log(est.estimate) - np.log(truth)) / est.sd_log)
            line += f"  {name}/true−1 {est.estimate / truth - 1:+.5f} (sd {est.sd_log:.5f}) covers {ok!s:5}"
        print(f"{line}  χ²_red {unc.chi2_reduced:.3f}  {it} it  {clock() - t:.1f} s", flush=True)
    print(f"\n{n_seeds} refits in {clock() - t_all:.1f} s")
    print(
        f"coverage of the 95% intervals: K {100 * np.mean(cover['K']):.0f}%, "
        f"μ {100 * np.mean(cover['mu']):.0f}%, both "
        f"{100 * np.mean(np.array(cover['K']) & np.array(cover['mu'])):.0f}%"
    )
    for name in ("K", "mu"):
        p = np.array(pulls[name])
        print(f"pulls {name}: mean {p.mean():+.2f} std {p.std():.2f} (ideal 0, 1)")
    print("methods:", [m["method"] for m in prob.methods()])


def steady_coverage_linear(n_seeds, paths):
    """Linearised coverage (cheap): clean channels from the periodic model at the truth at
    Tsit5 1e-9; the fit's model (Tsit5 1e-7) and its Jacobian J at the truth once; per seed
    fresh noise e and one Gauss–Newton step from the truth, ẑ = z_true − (JᵀJ)⁻¹Jᵀ r with
    r = (clean + e − model)/σ. The fit solver's error (the bias that spoiled μ at 1e-6)
    is in r; the nonlinearity of the loss over ~1 sd is not (the full refit per seed is
    `coverage`)."""
    trs = _records(paths)
    z_true = L.from_physical(TRUE_K, TRUE_MU)
    t = clock()
    clean = _clean_channels(trs, z_true)
    bias, Js = [], []
    for tr, cl, part in zip(trs, clean, quasi_steady_problem(trs).models):
        rec = part.record
        r_fit, J = part.residuals_and_jacobian(z_true, exact=True)
        used = part.used()
        bias.append(r_fit[used] - (rec.weight * (rec.measured - cl)).reshape(-1)[used])  # (clean − model)/σ
        Js.append(J[used])
        print(
            f"{tr.path.name}: solver bias rms {np.sqrt(np.mean(bias[-1] ** 2)):.3f} σ ({clock() - t:.0f} s)",
            flush=True,
        )
    b, J = np.concatenate(bias), np.concatenate(Js)
    H = J.T @ J
    cover = {"K": [], "mu": []}
    pulls = {"K": [], "mu": []}
    rng = np.random.default_rng(7)
    for seed in range(n_seeds):
        r = b + rng.standard_normal(b.size)
        z = z_true - np.linalg.solve(H, J.T @ r)
        r1 = r + J @ (z - z_true)
        unc = analyse(z, J, r1)
        for name, est, truth in (("K", unc.K, TRUE_K), ("mu", unc.mu, TRUE_MU)):
            cover[name].append(est.ci95[0] <= truth <= est.ci95[1])
            pulls[name].append((np.log(est.estimate) - np.log(truth)) / est.sd_log)
    print(
        f"{n_seeds} seeds (linearised): coverage K {100 * np.mean(cover['K']):.0f}%, "
        f"μ {100 * np.mean(cover['mu']):.0f}%; pulls K mean {np.mean(pulls['K']):+.2f} std "
        f"{np.std(pulls['K']):.2f}, μ mean {np.mean(pulls['mu']):+.2f} std {np.std(pulls['mu']):.2f}; "
        f"sd ln K {unc.K.sd_log:.2e}, sd ln μ {unc.mu.sd_log:.2e}"
    )
