"""Calibration of the 95% intervals over noise seeds (coverage of the truth).

For each of the six rig conditions the noise-free channels are simulated once (the
shipped stand-ins' generator: Tsit5 at rtol = atol = 1e-9, sensor chain); each seed
draws fresh noise at the shipped noise levels and the fit is REDONE: Levenberg–
Marquardt over the whole traces with its own Jacobian and covariance at its own
optimum. The refits start from the seed-0 estimate of the full pipeline instead of
rerunning the lattice and the short windows: those stages only bring the fit into
the final basin, which extends at least 0.1–0.2 in the fit coordinates (docs/identify.md)
— 100× the seed-to-seed scatter (sd ~1e-3) — so every seed's start is inside it.

Usage:  python benchmarks/identify_calibration.py [n_seeds]   (default 20)
"""

import sys
import time
from pathlib import Path

import numpy as np

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax.identify import MeasuredTrace, fit
from tbsjax.identify import synth as S
from tbsjax.identify.analysis import analyse
from tbsjax.identify.fitting import levenberg_marquardt, runup_problem
from tbsjax.identify.models import CompiledRunup
from tbsjax.identify.records import CHANNELS, REQUIRED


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


def main(argv):
    n_seeds = int(argv[0]) if argv else 20
    t0 = time.perf_counter()
    cleans = []
    for c, r in S.RIG_CONDITIONS:
        spec = S.SynthSpec(c, r)
        clean, theta1 = S.clean_channels(spec)
        cleans.append((spec, clean, theta1, S.noise_levels(clean)))
    print(f"clean channels of {len(cleans)} conditions: {time.perf_counter() - t0:.1f} s")
    Kt, mt = S.TRUE_K, S.TRUE_MU
    model = CompiledRunup()
    t0 = time.perf_counter()
    first = fit(noisy_traces(cleans, 0), model=model)
    print(
        f"seed 0 full pipeline: K/K_true = {first.K / Kt:.4f}, μ/μ_true = {first.mu / mt:.4f}, "
        f"{first.iterations} iterations, {time.perf_counter() - t0:.1f} s"
    )
    rows = []
    t0 = time.perf_counter()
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
    print(f"\n{n_seeds} refits in {time.perf_counter() - t0:.1f} s")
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


if __name__ == "__main__":
    main(sys.argv[1:])
