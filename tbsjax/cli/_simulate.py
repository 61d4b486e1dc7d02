"""`tbsjax simulate`: one run, written as CSV + JSON sidecar + PNG."""

from __future__ import annotations

import argparse
import math

from .._errors import InputError
from ..model._params import Params
from ..model._scene import DAMPINGS, DRIVES, FRICTIONS, JOINTS, OBSERVABLES, Scene
from ..solve._config import SolverConfig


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
    g.add_argument(
        "--clearance-mm",
        type=finite_float,
        default=None,
        help="radial clearance r0 of the TBS joint, mm (paper: 0.06–1.5; rig 0.07, 0.13; default 0.07)",
    )
    g.add_argument(
        "--rpm",
        type=finite_float,
        default=None,
        help="crank speed, rev/min (paper: 60–1500; rig 75–429; default 75)",
    )
    g.add_argument(
        "--K", type=finite_float, default=None, help="contact stiffness K, N/m^1.5 (> 0; paper 1e9)"
    )
    g.add_argument(
        "--mu",
        type=finite_float,
        default=None,
        help="contact damping μ of p = Kδ^1.5 + μ δ^n δ̇, N·s/m^(1+n) (>= 0; paper 2)",
    )
    g.add_argument(
        "--damping-exponent",
        type=finite_float,
        default=None,
        help="exponent n of the damping term (0–3; paper 1)",
    )
    s = p.add_argument_group("solver")
    s.add_argument(
        "--solver",
        default=None,
        help="diffrax solver class: Kvaerno5 (default), Kvaerno3, Kvaerno4, Tsit5, Dopri5, Dopri8, …",
    )
    s.add_argument(
        "--rtol",
        type=finite_float,
        default=None,
        help="relative tolerance (1e-14–1; default see docs/accuracy.md)",
    )
    s.add_argument(
        "--atol",
        type=finite_float,
        default=None,
        help="absolute tolerance, relative to each state's scale (0.1 mm at the lever arm)",
    )
    s.add_argument("--max-steps", type=int, default=None, help="step budget of the solve (>= 10)")


def add_scene_arguments(p: argparse.ArgumentParser):
    """--scene FILE and one flag per Scene field; a flag overrides the file's value."""
    g = p.add_argument_group("scene (flags override the --scene file)")
    g.add_argument(
        "--scene",
        default=None,
        metavar="FILE",
        help="scene file (TOML, rig units; see scenes/ and docs/effects.md)",
    )
    g.add_argument(
        "--joint",
        choices=JOINTS,
        default=None,
        help="'clearance' (TBS model) or 'ideal' (nominal mechanism, closed form)",
    )
    g.add_argument(
        "--gravity", action=argparse.BooleanOptionalAction, default=None, help="include gravity (default on)"
    )
    g.add_argument(
        "--groove-rotation",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="let the sleeve rotate (β a state; default on); --no-groove-rotation fixes it",
    )
    g.add_argument("--damping", choices=DAMPINGS, default=None, help="contact damping law (default 'paper')")
    g.add_argument(
        "--groove-friction",
        choices=FRICTIONS,
        default=None,
        help="bearing moment on the sleeve (default 'off')",
    )
    g.add_argument(
        "--drive",
        choices=DRIVES,
        default=None,
        help="'constant_speed' (paper) or 'motor' (torque–speed line + flywheel)",
    )
    g.add_argument(
        "--outputs",
        default=None,
        metavar="NAMES",
        help=f"comma-separated observables to compute (default all): {','.join(OBSERVABLES)}",
    )
    g.add_argument(
        "--energy-audit",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="integrate drive work and dissipated energy (two extra states)",
    )


SCENE_FLAGS = (
    ("joint", "joint"),
    ("gravity", "gravity"),
    ("groove_rotation", "groove_rotation"),
    ("damping", "damping"),
    ("groove_friction", "groove_friction"),
    ("drive", "drive"),
    ("energy_audit", "energy_audit"),
)


def scene_from_args(args, base: Scene | None = None) -> Scene:
    """The base scene (file or default) with the scene flags applied."""
    changes = {
        field: getattr(args, flag) for flag, field in SCENE_FLAGS if getattr(args, flag, None) is not None
    }
    if getattr(args, "outputs", None) is not None:
        changes["outputs"] = tuple(o.strip() for o in args.outputs.split(",") if o.strip())
    if not changes:
        return base or Scene()
    merged = {**(_scene_kwargs(base) if base else {}), **changes}
    if base is not None and "outputs" not in changes and base.outputs == Scene(joint=base.joint).outputs:
        merged.pop("outputs")  # the base asked for everything: keep asking for everything
    try:
        return Scene(**merged)
    except InputError as exc:
        raise InputError(f"{exc} (scene after the command-line flags)") from None


def _scene_kwargs(scene: Scene) -> dict:
    from dataclasses import fields

    return {f.name: getattr(scene, f.name) for f in fields(scene)}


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
    for flag, field in (("solver", "name"), ("rtol", "rtol"), ("atol", "atol"), ("max_steps", "max_steps")):
        v = getattr(args, flag, None)
        if v is not None:
            changes[field] = v
    return cfg.replace(**changes) if changes else cfg


def add_parser(sub):
    p = sub.add_parser(
        "simulate",
        help="simulate one run and write CSV + JSON + PNG",
        description="Simulate the crank–slider with TBS clearance and write the "
        "last (quasi-steady) cycle: CSV trace, JSON sidecar and PNG of α, ÿ3, Md.",
    )
    add_scene_arguments(p)
    add_physics_arguments(p)
    p.add_argument(
        "--cycles",
        type=int,
        default=None,
        help="crank revolutions to integrate (>= 1; default: the scene file's, else 5); the last is saved",
    )
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="evenly spaced crank angles saved over the last cycle (>= 2; default: file's, else 720)",
    )
    p.add_argument(
        "--out", default="run.csv", help="output CSV path; the sidecar .json and the .png take its stem"
    )
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    return p


def check_output_path(out, *, plot: bool = True, flag: str = "--out"):
    """Fail before any solve if the outputs (CSV, its .json and .png) cannot be written."""
    from pathlib import Path

    from ..io import check_writable

    csv = Path(out)
    for target in [csv, csv.with_suffix(".json")] + ([csv.with_suffix(".png")] if plot else []):
        check_writable(target, flag)


PHYSICS_FLAGS = (
    ("clearance_mm", "clearance_mm"),
    ("rpm", "rpm"),
    ("K", "K"),
    ("mu", "mu"),
    ("damping_exponent", "n"),
)


def run(args) -> int:
    from ..io._scene_file import SceneFile, load_scene, parameters_used, why_unused
    from ..io._traces import write_trace
    from ..solve._simulate import simulate

    if not str(args.out).endswith(".csv"):
        raise InputError(f"--out: must be a .csv path, got {args.out!r}")
    check_output_path(args.out, plot=not args.no_plot)
    sf = load_scene(args.scene) if args.scene else SceneFile()
    scene = scene_from_args(args, sf.scene)
    # A physics flag the scene would ignore is a mistake worth reporting (e.g. --mu with
    # --damping hunt_crossley); values from the file were checked against the file's scene.
    used = parameters_used(scene)
    for flag, field in PHYSICS_FLAGS:
        if getattr(args, flag) is not None and field not in used:
            raise InputError(
                f"--{flag.replace('_', '-')}: {field} is not used by this scene ({why_unused(field, scene)})"
            )
    base = dict(sf.params)
    if scene.joint == "ideal":
        base.setdefault("clearance_mm", 0.0)
    params = params_from_args(args, base=base)
    solver = solver_from_args(args, sf.solver)
    cycles = args.cycles if args.cycles is not None else (sf.cycles or 5)
    samples = args.samples if args.samples is not None else (sf.samples or 720)
    trace = simulate(params, scene=scene, solver=solver, cycles=cycles, samples=samples)
    extra = {"scene_file": sf.source, "description": sf.description} if args.scene else None
    try:  # atomic: on any failure no output file (nor temporary) is left behind
        paths = write_trace(trace, args.out, plot=not args.no_plot, extra_sidecar=extra)
    except OSError as exc:
        raise InputError(f"--out: cannot write {args.out!r}: {exc.strerror or exc}") from None
    s = trace.solver
    merit = []
    if trace.delta_alpha is not None:
        merit.append(f"δ_α = {trace.delta_alpha:.4g} rad")
    if trace.eta_Md is not None:
        merit.append(f"η_Md = {trace.eta_Md:.4g} N·m")
    print(
        f"{', '.join(merit) or 'no figures of merit in these outputs'}; {s.name}: "
        f"{s.steps} steps ({s.rejected_steps} rejected), compile {s.compile_s:.2f} s, run {s.run_s:.2f} s"
    )
    print("wrote " + ", ".join(map(str, paths)))
    return 0
