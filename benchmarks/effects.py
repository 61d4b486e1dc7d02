"""What each effect costs and buys: the default case with one effect changed at a time.

The default case is the damped rig case of the tests (0.07 mm, μ = 3.5e7 N·s/m², paper
damping law, gravity, rotating groove, constant crank speed, all observables). Each row
switches one effect off (or, for the effects the default leaves out, on) and reports,
measured side by side in this one run:

* run time of the solve (compiled once beforehand, best of ``--repeats`` interleaved
  rounds) and its ratio to the default case, plus the solver's step count, which does
  not depend on the load of the (shared) machine;
* the change in α, ÿ3 and M_d over the last cycle, max |x − x_default| divided by the
  range (max − min) of x_default: 0 = no visible change, 1 = as large as the signal.
  The "noise floor" row repeats the default at 10× tighter tolerances: changes at or
  below its level are the solver's, not the effect's.

    python benchmarks/effects.py                 # 75 rpm, 3 cycles
    python benchmarks/effects.py --rpm 429 --cycles 3
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
import tbsjax
from tbsjax import Params, Scene, SolverConfig

MU_DAMPED = 3.5e7  # impacts at 1 cm/s lose ~20 % of their energy (tests/conftest.py)
COMPARED = ("alpha", "y3_ddot", "Md")


def cases(solver):
    """(label, scene, solver, SI parameter overrides) — the default first."""
    base = Scene()
    tight = solver.replace(rtol=solver.rtol / 10, atol=solver.atol / 10)
    rows = [
        ("default (all effects of the paper)", base, {}),
        (f"default at rtol = atol = {tight.rtol:g} (solver noise floor)", base, {}),
        ("gravity off", base.replace(gravity=False), {}),
        ("groove rotation off (fixed sleeve)", base.replace(groove_rotation=False), {}),
        ("contact damping off (elastic Hertz)", base.replace(damping="none"), {}),
        ("joint ideal (no clearance, closed form)", base.replace(joint="ideal"), {}),
        ("outputs: alpha, y3_ddot, Md only", base.replace(outputs=COMPARED), {}),
        (
            "+ viscous groove friction 0.01 N·m·s",
            base.replace(groove_friction="viscous"),
            {"friction_viscous": 0.01},
        ),
        ("+ motor drive (5 N·m·s, 0.05 kg·m²)", base.replace(drive="motor"), {}),
    ]
    return [
        (label, scene, tight if "noise floor" in label else solver, extra) for label, scene, extra in rows
    ]


def relative_change(x, ref):
    span = float(np.max(ref) - np.min(ref))
    return float(np.max(np.abs(np.asarray(x) - ref))) / span if span > 0 else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rpm", type=float, default=75.0)
    ap.add_argument("--clearance-mm", type=float, default=0.07)
    ap.add_argument("--cycles", type=int, default=3)
    ap.add_argument("--samples", type=int, default=360)
    ap.add_argument("--repeats", type=int, default=2, help="interleaved timing rounds (best kept)")
    args = ap.parse_args(argv)
    solver = SolverConfig()
    print(
        f"tbsjax effects benchmark: {args.clearance_mm} mm, {args.rpm:g} rpm, μ = {MU_DAMPED:g}, "
        f"{args.cycles} cycles, {args.samples} samples, solver {solver.name}/{solver.newton} "
        f"rtol={solver.rtol:g}"
    )
    todo = cases(solver)
    traces, runs, firsts = {}, {}, {}
    # Rounds interleave the cases so a load change on the shared machine hits all rows;
    # each row keeps its best (least disturbed) run time.
    for rnd in range(args.repeats):
        for label, scene, cfg, extra in todo:
            p = Params.paper(clearance_mm=args.clearance_mm, rpm=args.rpm, mu=MU_DAMPED, **extra)
            t0 = time.perf_counter()
            tr = tbsjax.simulate(p, scene=scene, solver=cfg, cycles=args.cycles, samples=args.samples)
            if rnd == 0:
                traces[label], firsts[label] = tr, time.perf_counter() - t0 - tr.solver.run_s
                print(f"  done: {label} ({time.perf_counter() - t0:.1f} s incl. compile)", flush=True)
            runs[label] = min(runs.get(label, float("inf")), tr.solver.run_s)
    ref = traces[todo[0][0]]
    rows = []
    for label, *_ in todo:
        tr = traces[label]
        changes = [relative_change(tr[k], ref[k]) for k in COMPARED]
        rows.append((label, tr.solver.steps, runs[label], firsts[label], changes))

    base_run = rows[0][2]
    head = (
        "| case | steps | run (s) | run / default | Δα / range | Δÿ3 / range | ΔMd / range |\n"
        "|---|---:|---:|---:|---:|---:|---:|"
    )
    print()
    print(head)
    for label, steps, run_s, _, ch in rows:
        ratio = run_s / base_run if base_run > 0 else float("nan")
        print(
            f"| {label} | {steps} | {run_s:.3f} | {ratio:.3f} | " + " | ".join(f"{c:.3g}" for c in ch) + " |"
        )
    print()
    print(
        "compile + first-call overhead (s): "
        + ", ".join(f"{label.split(' (')[0]}: {c:.1f}" for label, _, _, c, _ in rows)
    )
    print(
        f"default case ranges: α {np.ptp(ref['alpha']):.3g} rad, ÿ3 {np.ptp(ref['y3_ddot']):.3g} "
        f"m/s², Md {np.ptp(ref['Md']):.3g} N·m"
    )


if __name__ == "__main__":
    main()
