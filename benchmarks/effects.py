"""Effects of the model: what each costs and buys, and the contact damping laws.

    python benchmarks/effects.py costs              # 75 rpm, 3 cycles: one effect changed at a time
    python benchmarks/effects.py costs --rpm 429 --cycles 3
    python benchmarks/effects.py damping            # e against v per damping law (tables)
    python benchmarks/effects.py damping --plot docs/img/restitution.png

``python benchmarks/effects.py SUBCOMMAND --help`` says what each measures.
"""

from __future__ import annotations

import argparse
import sys

import jax
import jax.numpy as jnp
import numpy as np
from _timing import clock

import tbsjax

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax import Params, Scene, SolverConfig
from tbsjax.io import save_figure, subplots
from tbsjax.model import damping_factor, restitution

COSTS = """What each effect costs and buys: the default case with one effect changed at a time.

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

    python benchmarks/effects.py costs                 # 75 rpm, 3 cycles
    python benchmarks/effects.py costs --rpm 429 --cycles 3"""

DAMPING = """Each contact damping law's parameter against the coefficient of restitution it gives.

One roller impact (m_eff = 1.05 kg, the slider) at approach speed v, solved exactly by
tbsjax.model.restitution for each law, next to the closed-form calibrations
(tbsjax.model.damping_factor). Prints the tables of docs/effects.md; with ``--plot`` also
draws e against v for each law (the figure at the top of docs/effects.md).

    python benchmarks/effects.py damping
    python benchmarks/effects.py damping --plot docs/img/restitution.png"""

# --- costs ---------------------------------------------------------------------------------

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


def run_costs(args):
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
            t0 = clock()
            tr = tbsjax.simulate(p, scene=scene, solver=cfg, cycles=args.cycles, samples=args.samples)
            if rnd == 0:
                traces[label], firsts[label] = tr, clock() - t0 - tr.solver.run_s
                print(f"  done: {label} ({clock() - t0:.1f} s incl. compile)", flush=True)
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


# --- damping -------------------------------------------------------------------------------

SPEEDS = (1e-3, 1e-2, 1e-1)  # m/s


def table(label, law, p, field, values):
    e_of = jax.jit(jax.vmap(lambda x, v: restitution(p.replace(**{field: x}), v_impact=v, damping=law)))
    print(f"\n{label}")
    print(f"| {field} | " + " | ".join(f"e at v = {v:g} m/s" for v in SPEEDS) + " |")
    print("|---:|" + "---:|" * len(SPEEDS))
    for x in values:
        e = e_of(jnp.full(len(SPEEDS), x), jnp.array(SPEEDS))
        print(f"| {x:.4g} | " + " | ".join(f"{float(a):.4f}" for a in e) + " |")


def plot(path, p):
    """e against the approach speed, one line per law and value."""
    v = jnp.logspace(-3, -1, 41)
    chi_hc = float(damping_factor(0.9, 0.01, "hunt_crossley"))
    lines = [
        ("paper law, n = 1, μ = 2 (the paper)", "paper", p, "mu", 2.0),
        ("paper law, n = 1, μ = 3.5e7 (the tests' damped case)", "paper", p, "mu", 3.5e7),
        (
            "paper law, n = 1, μ = 7.83e7, K = 2e9 (the rig stand-ins)",
            "paper",
            p.replace(K=2e9),
            "mu",
            7.83e7,
        ),
        (f"Hunt–Crossley, χ = {chi_hc:.3g} s/m (e = 0.9 at 1 cm/s)", "hunt_crossley", p, "chi", chi_hc),
        ("paper law, n = 1/4, μ = 1e4", "paper", p.replace(n=0.25), "mu", 1e4),
    ]
    fig, ax = subplots(figsize=(7.5, 4.2))
    for label, law, base, field, x in lines:
        e_of = jax.jit(jax.vmap(lambda vv: restitution(base.replace(**{field: x}), v_impact=vv, damping=law)))
        ax.semilogx(v, e_of(v), label=label)
    ax.set(xlabel="approach speed v (m/s)", ylabel="coefficient of restitution e", ylim=(0, 1.05))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    save_figure(
        fig,
        path,
        title="One roller impact (m_eff = 1.05 kg, K = 1e9 N/m^1.5 unless stated): e against v per damping law",
    )
    print(f"wrote {path}")


def run_damping(args):
    p = Params.paper()
    if args.plot:
        plot(args.plot, p)
    table(
        "paper law K δ^1.5 + μ δ^n δ̇, n = 1 (docs/conventions.md)",
        "paper",
        p,
        "mu",
        [2.0, 1e6, 1e7, 3.5e7, 1e8],
    )
    chi_hc = float(damping_factor(0.9, 0.01, "hunt_crossley"))
    chi_ln = float(damping_factor(0.9, 0.01, "lankarani_nikravesh"))
    table(
        f"K δ^1.5 (1 + χ δ̇): χ for e = 0.9 at 1 cm/s by Hunt–Crossley ({chi_hc:.4g} s/m) and "
        f"by Lankarani–Nikravesh ({chi_ln:.4g} s/m)",
        "hunt_crossley",
        p,
        "chi",
        [chi_hc, chi_ln, 1.0, 30.0],
    )
    table(
        "paper law with n = 1/4: e does not depend on the impact speed",
        "paper",
        p.replace(n=0.25),
        "mu",
        [3e3, 1e4, 3e4],
    )


# --- command line --------------------------------------------------------------------------


def parse_args(argv=None):
    raw = argparse.RawDescriptionHelpFormatter
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="SUBCOMMAND")
    c = sub.add_parser(
        "costs", help=COSTS.splitlines()[0].replace("%", "%%"), description=COSTS, formatter_class=raw
    )
    c.add_argument("--rpm", type=float, default=75.0)
    c.add_argument("--clearance-mm", type=float, default=0.07)
    c.add_argument("--cycles", type=int, default=3)
    c.add_argument("--samples", type=int, default=360)
    c.add_argument("--repeats", type=int, default=2, help="interleaved timing rounds (best kept)")
    d = sub.add_parser(
        "damping", help=DAMPING.splitlines()[0].replace("%", "%%"), description=DAMPING, formatter_class=raw
    )
    d.add_argument("--plot", default=None, help="also write the e(v) figure (PNG) here")
    return ap.parse_args(argv)


def main(argv=None):
    a = parse_args(argv)
    {"costs": run_costs, "damping": run_damping}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
