"""Quasi-steady fit (identify.fitting): speed against scipy.optimize.least_squares, and
coverage of its 95 % intervals over noise seeds. Loaded machine: ratios are measured side
by side in one run.

    python benchmarks/identify_steady.py compare [records...]      # default: qs_070um 75/183/300
    python benchmarks/identify_steady.py coverage N [records...]   # N noise seeds
    python benchmarks/identify_steady.py coverage-linear N [records...]  # one GN step per seed
    python benchmarks/identify_steady.py ratio [records...]        # J vs residual evaluation

compare: the same quasi-steady Problem (records, residuals, warm-started orbits) minimised from
the same start (truth × (1.10, 0.90), as benchmarks/identify_scipy.py) by identify's LM
with the forward-sensitivity Jacobian and by scipy's least_squares ('trf', 2-point finite
differences) with a tuned step (diff_step on z) and its default step.

coverage: "clean" channels = the periodic model at the truth solved at Tsit5 1e-9 (a
tighter tolerance than the fit's 1e-6) through each record's chain; each seed adds fresh
white noise of the record's sidecar noise_std and is refitted (LM from the truth's
neighbourhood: the scan only brings a fit into the basin, ~100× wider than the
seed-to-seed scatter); coverage = fraction of seeds whose 95 % interval holds the truth.
For a record fitted by statistics the seeds perturb its cycle features through the same
noise.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import tbsjax

DATA = Path(__file__).resolve().parents[1] / "data"
DEFAULT = [DATA / f"qs_070um_{r:03d}rpm.csv" for r in (75, 183, 300)]
TRUE_K, TRUE_MU = 2.0e9, 7.83e7


def _records(args):
    from tbsjax.identify.records import read_trace

    return [read_trace(p) for p in (args or DEFAULT)]


def ratio(paths):
    from tbsjax.identify import coords as L
    from tbsjax.identify.fitting import quasi_steady_problem

    trs = _records(paths)
    prob = quasi_steady_problem(trs)
    z = L.from_physical(TRUE_K, TRUE_MU)
    t = time.perf_counter()
    prob.evaluate(z)
    print(f"first evaluation (orbits, compiles or cache loads): {time.perf_counter() - t:.1f} s")
    rows = []
    for k in range(3):
        zk = z + np.array([0.002, -0.003]) * (k + 1)
        t = time.perf_counter()
        prob.residuals(zk)
        a = time.perf_counter() - t
        zk = zk + np.array([0.001, 0.001])
        t = time.perf_counter()
        prob.evaluate(zk)
        b = time.perf_counter() - t
        rows.append((a, b))
        print(f"residuals {a:.2f} s   residuals + Jacobian {b:.2f} s   ratio {b / a:.2f}")
    a, b = np.median(np.array(rows), axis=0)
    print(f"median: residuals {a:.2f} s, residuals + Jacobian {b:.2f} s, ratio {b / a:.2f}")


def compare(paths):
    from scipy.optimize import least_squares

    from tbsjax.identify import coords as L
    from tbsjax.identify.fitting import levenberg_marquardt, quasi_steady_problem
    from tbsjax.identify.models import PeriodicRecordModel

    trs = _records(paths)
    z_true = L.from_physical(TRUE_K, TRUE_MU)
    z0 = L.from_physical(TRUE_K * 1.10, TRUE_MU * 0.90)
    prob = quasi_steady_problem(trs)
    t = time.perf_counter()
    prob.evaluate(z_true)  # orbits found once, compiles: shared by all methods below
    print(f"{len(trs)} records; warm-up (orbits, compiles) {time.perf_counter() - t:.1f} s")

    def reset():  # every method starts from the same warm orbits (at the truth)
        for p in prob.models:
            if isinstance(p, PeriodicRecordModel):
                p.state = saved[id(p)].copy()

    saved = {id(p): p.state.copy() for p in prob.models if isinstance(p, PeriodicRecordModel)}
    rows = []
    reset()
    n0 = dict(prob.evaluations)
    t = time.perf_counter()
    z, r, J, c, it, _ = levenberg_marquardt(prob, z0, max_iter=30)
    dt = time.perf_counter() - t
    ev = prob.evaluations["jacobian"] - n0["jacobian"]
    rows.append(("identify LM + sensitivities (r+J evals)", dt, ev, c, z))
    for step, name in ((1e-2, "diff_step 1e-2"), (3e-3, "diff_step 3e-3"), (None, "default step")):
        reset()
        n0 = dict(prob.evaluations)
        t = time.perf_counter()
        sol = least_squares(
            lambda zz: np.nan_to_num(prob.residuals(zz), nan=1e6),
            z0,
            method="trf",
            jac="2-point",
            diff_step=step,
            x_scale=1.0,
        )
        dt = time.perf_counter() - t
        ev = prob.evaluations["residuals"] - n0["residuals"]
        rows.append(
            (f"scipy least_squares trf, 2-point, {name}", dt, ev, 0.5 * float(sol.fun @ sol.fun), sol.x)
        )
    print(f"{'method':<48}{'time':>8}{'evals':>7}{'cost':>13}  K/K_true−1  μ/μ_true−1")
    for name, dt, ev, c, z in rows:
        K, mu = (float(v) for v in L.to_physical(z))
        print(f"{name:<48}{dt:7.1f}s{ev:7d}{c:13.3f}  {K / TRUE_K - 1:+.5f}   {mu / TRUE_MU - 1:+.5f}")
    ours = rows[0]
    for row in rows[1:]:
        print(
            f"ratio {row[0][34:]} / identify: time {row[1] / ours[1]:.2f}×, cost excess "
            f"{row[3] - ours[3]:+.3f}"
        )


def _clean_channels(trs, z_true):
    """The periodic model at the truth at Tsit5 1e-9 through each record's chain: (3, N)
    per record (NaN where not fitted)."""
    from tbsjax.identify.fitting import quasi_steady_problem
    from tbsjax.identify.models import SteadyConfig

    tight = SteadyConfig(solver=tbsjax.SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9, max_steps=2_000_000))
    return quasi_steady_problem(trs, cfg=tight).predictions(z_true)


def coverage(n_seeds, paths):
    from dataclasses import replace

    from tbsjax.identify import coords as L
    from tbsjax.identify.analysis import analyse
    from tbsjax.identify.fitting import levenberg_marquardt, quasi_steady_problem
    from tbsjax.identify.models import PeriodicRecordModel
    from tbsjax.identify.records import CHANNELS

    trs = _records(paths)
    z_true = L.from_physical(TRUE_K, TRUE_MU)
    t = time.perf_counter()
    clean = _clean_channels(trs, z_true)
    print(f"clean channels (Tsit5 1e-9 periodic model at the truth): {time.perf_counter() - t:.1f} s")
    cover = {"K": [], "mu": []}
    pulls = {"K": [], "mu": []}
    t_all = time.perf_counter()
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
        t = time.perf_counter()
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
        print(f"{line}  χ²_red {unc.chi2_reduced:.3f}  {it} it  {time.perf_counter() - t:.1f} s", flush=True)
    print(f"\n{n_seeds} refits in {time.perf_counter() - t_all:.1f} s")
    print(
        f"coverage of the 95% intervals: K {100 * np.mean(cover['K']):.0f}%, "
        f"μ {100 * np.mean(cover['mu']):.0f}%, both "
        f"{100 * np.mean(np.array(cover['K']) & np.array(cover['mu'])):.0f}%"
    )
    for name in ("K", "mu"):
        p = np.array(pulls[name])
        print(f"pulls {name}: mean {p.mean():+.2f} std {p.std():.2f} (ideal 0, 1)")
    print("methods:", [m["method"] for m in prob.methods()])


def coverage_linear(n_seeds, paths):
    """Linearised coverage (cheap): clean channels from the periodic model at the truth at
    Tsit5 1e-9; the fit's model (Tsit5 1e-7) and its Jacobian J at the truth once; per seed
    fresh noise e and one Gauss–Newton step from the truth, ẑ = z_true − (JᵀJ)⁻¹Jᵀ r with
    r = (clean + e − model)/σ. The fit solver's error (the bias that spoiled μ at 1e-6)
    is in r; the nonlinearity of the loss over ~1 sd is not (the full refit per seed is
    `coverage`)."""
    from tbsjax.identify import coords as L
    from tbsjax.identify.analysis import analyse
    from tbsjax.identify.fitting import quasi_steady_problem

    trs = _records(paths)
    z_true = L.from_physical(TRUE_K, TRUE_MU)
    t = time.perf_counter()
    clean = _clean_channels(trs, z_true)
    bias, Js = [], []
    for tr, cl, part in zip(trs, clean, quasi_steady_problem(trs).models):
        rec = part.record
        r_fit, J = part.residuals_and_jacobian(z_true, exact=True)
        used = part.used()
        bias.append(r_fit[used] - (rec.weight * (rec.measured - cl)).reshape(-1)[used])  # (clean − model)/σ
        Js.append(J[used])
        print(
            f"{tr.path.name}: solver bias rms {np.sqrt(np.mean(bias[-1] ** 2)):.3f} σ "
            f"({time.perf_counter() - t:.0f} s)",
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


def main(argv):
    tbsjax.configure()
    cmd = argv[0] if argv else "compare"
    if cmd == "ratio":
        ratio(argv[1:])
    elif cmd == "compare":
        compare(argv[1:])
    elif cmd == "coverage":
        coverage(int(argv[1]), argv[2:])
    elif cmd == "coverage-linear":
        coverage_linear(int(argv[1]), argv[2:])
    else:
        raise SystemExit(f"unknown command {cmd!r}")


if __name__ == "__main__":
    main(sys.argv[1:])
