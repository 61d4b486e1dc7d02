"""How smooth the quasi-steady fit's loss is, and how far its Jacobian has converged, per
solver tolerance (Tsit5 rtol = atol = 1e-7 × each factor).

    python tools/loss_smoothness.py jitter [records...] [--moves 20] [--factors 1,0.1,0.01]
    python tools/loss_smoothness.py sensitivity [records...] [--at K,MU] [--factors 1,0.1,0.01,0.001]
    python tools/loss_smoothness.py slice [records...] [--at K,MU] [--factors 1,0.01]

jitter: at the fit's optimum z* (a fit at the default tolerance first), ½χ²(z* + δ) for
`moves` random δ (sd 1e-6 in the fit coordinates, where the quadratic model changes by
≤ 1e-3) minus the quadratic model ½χ²(z*) + gᵀδ + ½δᵀJᵀJδ: what the solver's step
choices add to the loss; its sd and max |·| in units of 1 in ½χ², and the seconds per
r + J (warm orbit), side by side.

sensitivity: at (K, μ) (default: the fit's optimum), the sd of ln K and ln μ from the
Jacobian (orbit tangents converged) and ‖∂r/∂z_D‖ per record at each tolerance: how far
the fit tolerance's Jacobian is from the converged one.

slice: ½χ² along z_D (±25 % in μ, 21 points, K fixed) at each tolerance, in both orders:
its departure from a parabola and the difference between the two passes (history).

Records default to the README's three (data/qs_070um_{075,183,300}rpm.csv).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import tbsjax

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = [str(ROOT / "data" / f"qs_070um_{r:03d}rpm.csv") for r in (75, 183, 300)]


def _problem(traces, f):
    """The records' quasi-steady problem with the solver's tolerances × f."""
    from tbsjax.identify.fitting import quasi_steady_problem
    from tbsjax.identify.models import STEADY_SOLVER, SteadyConfig

    solver = replace(
        STEADY_SOLVER,
        rtol=STEADY_SOLVER.rtol * f,
        atol=STEADY_SOLVER.atol * f,
        max_steps=int(STEADY_SOLVER.max_steps / f**0.25) + 1,
    )
    return quasi_steady_problem(traces, cfg=replace(SteadyConfig(), solver=solver)), solver.rtol


def _at(traces, at):
    from tbsjax.identify import coords as C
    from tbsjax.identify import fit

    if at:
        return np.asarray(C.from_physical(*(float(v) for v in at.split(","))), float)
    t0 = time.perf_counter()
    res = fit(traces)
    print(
        f"fit at the default tolerance: K {res.K:.7g}, mu {res.mu:.5g}, loss {res.loss:.3f}, "
        f"{res.iterations} iterations, {time.perf_counter() - t0:.1f} s"
    )
    return np.asarray(res.z, float)


def jitter(traces, args) -> None:
    z = _at(traces, args.at)
    moves = 1e-6 * np.random.default_rng(0).standard_normal((args.moves, z.size))
    print(
        f"\n{'rtol':>8s} {'loss at z*':>12s} {'jitter sd':>10s} {'max |jitter|':>12s} {'s per r+J':>10s} {'ratio':>6s}"
    )
    base_s = None
    for f in args.factors:
        problem, rtol = _problem(traces, f)
        problem.evaluate(z)  # converges the orbits at z*
        r0, J0 = problem.evaluate(z)
        c0, g, H = 0.5 * float(r0 @ r0), J0.T @ r0, J0.T @ J0
        jit, secs = [], []
        for d in moves:
            t = time.perf_counter()
            r, _ = problem.evaluate(z + d)
            secs.append(time.perf_counter() - t)
            jit.append(0.5 * float(r @ r) - (c0 + float(g @ d) + 0.5 * float(d @ H @ d)))
        s = float(np.median(secs))
        base_s = s if base_s is None else base_s
        j = np.asarray(jit)
        print(f"{rtol:8.0e} {c0:12.3f} {j.std():10.3g} {np.abs(j).max():12.3g} {s:10.2f} {s / base_s:6.2f}")


def sensitivity(traces, args) -> None:
    from tbsjax.identify import coords as C

    z = _at(traces, args.at)
    print(f"\n{'rtol':>8s} {'sd ln K':>10s} {'sd ln mu':>10s}  |dr/dz_D| per record")
    for f in args.factors:
        problem, rtol = _problem(traces, f)
        r, J = problem.evaluate(z, exact=True)
        used = problem.used()
        cov = np.linalg.inv(J[used].T @ J[used])  # of (z_K, z_D): ln K, ln μ are linear in them
        sd_log = np.sqrt(np.diag(C.LOG_JACOBIAN @ cov[:2, :2] @ C.LOG_JACOBIAN.T))
        norms, k = [], 0
        for m in problem.models:
            n = m.used().size
            col = J[k : k + n, 1]
            norms.append(float(np.linalg.norm(col[m.used()])))
            k += n
        print(f"{rtol:8.0e} {sd_log[0]:10.4g} {sd_log[1]:10.4g}  " + " ".join(f"{v:.4g}" for v in norms))


def slice_(traces, args) -> None:
    from tbsjax.identify.fitting import cost

    z = _at(traces, args.at)
    ds = np.linspace(-0.25, 0.25, 21)
    for f in args.factors:
        problem, rtol = _problem(traces, f)
        problem.evaluate(z)
        up = np.array([cost(problem.evaluate(z + [0.0, d])[0]) for d in ds])
        down = np.array([cost(problem.evaluate(z + [0.0, d])[0]) for d in ds[::-1]])[::-1]
        q = np.polyfit(ds, up, 2)
        dev = up - np.polyval(q, ds)
        print(
            f"rtol {rtol:g}: loss {up.min():.3f}..{up.max():.3f}; from its parabola max |·| "
            f"{np.abs(dev).max():.3g}; the two passes differ by up to {np.abs(down - up).max():.3g}"
        )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    for name, factors in (("jitter", "1,0.1,0.01"), ("sensitivity", "1,0.1,0.01,0.001"), ("slice", "1,0.01")):
        p = sub.add_parser(name)
        p.add_argument("records", nargs="*", default=DEFAULT)
        p.add_argument("--factors", default=factors, type=lambda s: [float(v) for v in s.split(",")])
        p.add_argument("--at", default=None, help="K,MU (default: the fit's optimum)")
        if name == "jitter":
            p.add_argument("--moves", type=int, default=20)
    args = ap.parse_args(argv)
    tbsjax.configure()
    from tbsjax.identify.records import read_trace

    traces = [read_trace(p) for p in args.records]
    {"jitter": jitter, "sensitivity": sensitivity, "slice": slice_}[args.command](traces, args)


if __name__ == "__main__":
    main(sys.argv[1:])
