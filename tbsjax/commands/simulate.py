"""`tbsjax simulate`: one run, written as CSV + JSON sidecar + PNG."""

from __future__ import annotations

import argparse
import math

from ..errors import InputError
from ..params import Params
from ..scene import Scene, SolverConfig


def finite_float(text):
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return x


def add_physics_arguments(p: argparse.ArgumentParser):
    """Flags shared by commands that run the model (rig units where they say so)."""
    g = p.add_argument_group("physics")
    g.add_argument("--clearance-mm", type=finite_float, default=None,
                   help="radial clearance r0 of the TBS joint, mm (paper: 0.06–1.5; rig 0.07, 0.13; default 0.07)")
    g.add_argument("--rpm", type=finite_float, default=None,
                   help="crank speed, rev/min (paper: 60–1500; rig 75–429; default 75)")
    g.add_argument("--K", type=finite_float, default=None,
                   help="contact stiffness K, N/m^1.5 (> 0; paper 1e9)")
    g.add_argument("--mu", type=finite_float, default=None,
                   help="contact damping μ of p = Kδ^1.5 + μ δ^n δ̇, N·s/m^(1+n) (>= 0; paper 2)")
    g.add_argument("--damping-exponent", type=finite_float, default=None,
                   help="exponent n of the damping term (0–3; paper 1)")
    s = p.add_argument_group("solver")
    s.add_argument("--solver", default=None,
                   help="diffrax solver class: Kvaerno5 (default), Kvaerno3, Kvaerno4, Tsit5, Dopri5, Dopri8, …")
    s.add_argument("--rtol", type=finite_float, default=None,
                   help="relative tolerance (1e-14–1; default see docs/accuracy.md)")
    s.add_argument("--atol", type=finite_float, default=None,
                   help="absolute tolerance, relative to each state's scale (0.1 mm at the lever arm)")
    s.add_argument("--max-steps", type=int, default=None, help="step budget of the solve (>= 10)")


def params_from_args(args, base: dict | None = None) -> Params:
    kw = dict(base or {})
    if args.clearance_mm is not None:
        kw["clearance_mm"] = args.clearance_mm
    if args.rpm is not None:
        kw["rpm"] = args.rpm
    for flag, field in (("K", "K"), ("mu", "mu"), ("damping_exponent", "n")):
        v = getattr(args, flag)
        if v is not None:
            kw[field] = v
    kw.setdefault("clearance_mm", 0.07)
    kw.setdefault("rpm", 75.0)
    return Params.from_rig(**kw)


def solver_from_args(args, base: SolverConfig | None = None) -> SolverConfig:
    cfg = base or SolverConfig()
    changes = {}
    for flag, field in (("solver", "name"), ("rtol", "rtol"), ("atol", "atol"),
                        ("max_steps", "max_steps")):
        v = getattr(args, flag, None)
        if v is not None:
            changes[field] = v
    return cfg.replace(**changes) if changes else cfg


def add_parser(sub):
    p = sub.add_parser("simulate", help="simulate one run and write CSV + JSON + PNG",
                       description="Simulate the crank–slider with TBS clearance and write the "
                       "last (quasi-steady) cycle: CSV trace, JSON sidecar and PNG of α, ÿ3, Md.")
    add_physics_arguments(p)
    p.add_argument("--cycles", type=int, default=5, help="crank revolutions to integrate (>= 1); the last is saved")
    p.add_argument("--samples", type=int, default=720, help="evenly spaced crank angles saved over the last cycle (>= 2)")
    p.add_argument("--out", default="run.csv", help="output CSV path; the sidecar .json and the .png take its stem")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    return p


def run(args) -> int:
    from ..io import write_trace
    from ..solve import simulate

    if not str(args.out).endswith(".csv"):
        raise InputError(f"--out: must be a .csv path, got {args.out!r}")
    params = params_from_args(args)
    scene = Scene()
    solver = solver_from_args(args)
    trace = simulate(params, scene=scene, solver=solver, cycles=args.cycles, samples=args.samples)
    paths = write_trace(trace, args.out, plot=not args.no_plot)
    s = trace.solver
    print(f"δ_α = {trace.delta_alpha:.4g} rad, η_Md = {trace.eta_Md:.4g} N·m; {s.name}: "
          f"{s.steps} steps ({s.rejected_steps} rejected), compile {s.compile_s:.2f} s, run {s.run_s:.2f} s")
    print("wrote " + ", ".join(map(str, paths)))
    return 0
