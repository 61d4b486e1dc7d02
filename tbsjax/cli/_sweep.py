"""`tbsjax sweep`: a vmapped grid of runs, written as one CSV row per member (+ JSON).

    tbsjax sweep --clearance-mm 0.06:1.5:16 --rpm 60,75,183,429,1500 --out sweep.csv

Every value flag takes a number, a list "a,b,c" or a range "start:stop:count"
(both ends included; append ":log" for geometric spacing). Any Params field can be
swept or fixed in SI units with --param NAME=SPEC (repeatable), e.g. --param K=1e8:1e10:3:log.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .._errors import InputError
from ..model._params import Params
from ..model._scene import Scene
from ._simulate import finite_float, solver_from_args


def add_parser(sub):
    p = sub.add_parser(
        "sweep",
        help="sweep clearance, speed or any parameter (vmapped, sharded) to one CSV",
        description="Run the Cartesian grid of the given parameter values as vmapped, "
        "jit-compiled solves (chunked, sharded over all visible devices) and write one CSV "
        "row per member: swept parameters, δ_α, η_Md, max|ÿ3|, max contact force, contact "
        "fraction of each roller group, steps and solver status. Values: a number, a list "
        "'a,b,c' or a range 'start:stop:count[:log]' (ends included).",
    )
    g = p.add_argument_group("grid")
    g.add_argument(
        "--clearance-mm",
        default=None,
        metavar="SPEC",
        help="radial clearance r0, mm (paper 0.06–1.5; default 0.07), e.g. 0.06:1.5:16",
    )
    g.add_argument(
        "--rpm",
        default=None,
        metavar="SPEC",
        help="crank speed, rev/min (paper 60–1500; default 75), e.g. 60,75,183,429,1500",
    )
    g.add_argument("--K", default=None, metavar="SPEC", help="contact stiffness K, N/m^1.5 (paper 1e9)")
    g.add_argument(
        "--mu",
        default=None,
        metavar="SPEC",
        help="contact damping μ, N·s/m^(1+n) (paper 2; 3.5e7 loses ~20%% per impact)",
    )
    g.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=SPEC",
        help="any Params field in SI units, swept or fixed (repeatable), e.g. n=1,1.5",
    )
    s = p.add_argument_group("solver")
    s.add_argument(
        "--solver",
        default=None,
        help="diffrax solver class (default Kvaerno5; Tsit5 is far cheaper per step on CPU)",
    )
    s.add_argument("--rtol", type=finite_float, default=None, help="relative tolerance")
    s.add_argument(
        "--atol", type=finite_float, default=None, help="absolute tolerance, relative to each state's scale"
    )
    s.add_argument("--max-steps", type=int, default=None, help="step budget of each member (>= 10)")
    r = p.add_argument_group("run")
    r.add_argument("--cycles", type=int, default=3, help="crank revolutions per member; the last is observed")
    r.add_argument("--samples", type=int, default=360, help="samples saved over the last cycle")
    r.add_argument(
        "--chunk-size",
        type=int,
        default=None,
        help="members per compiled call (bounds memory; multiple of the device count; "
        "default 256 with the pool, 64 with lockstep)",
    )
    r.add_argument(
        "--schedule",
        choices=("pool", "lockstep"),
        default=None,
        help="'pool' (default): refill a finished member's slot at once; 'lockstep': one "
        "vmapped solve per chunk (the default with --grad)",
    )
    r.add_argument(
        "--slots",
        type=int,
        default=None,
        help="members stepped together per device by the pool (default: members per "
        "device / 2.5, at most 32)",
    )
    r.add_argument(
        "--order",
        choices=("cost", "given"),
        default="cost",
        help="'cost': group members of similar expected step count (default); 'given': grid order",
    )
    r.add_argument(
        "--grad",
        default=None,
        metavar="NAMES",
        help="also write dδ_α/dX and dη_Md/dX per member for these comma-separated parameters",
    )
    r.add_argument("--out", default="sweep.csv", help="output CSV (a JSON sidecar takes its stem)")
    r.add_argument(
        "--plots",
        action="store_true",
        help="also write <stem>_merit.png (Fig. 15 style) and <stem>_eta_map.png",
    )
    r.add_argument("--quiet", action="store_true", help="no progress bar or lines on stderr")
    st = p.add_argument_group("settled behaviour")
    st.add_argument(
        "--steady",
        choices=("settle", "periodic"),
        default="settle",
        help="'settle' (default): --cycles revolutions from the centred start; "
        "'periodic': each member's periodic orbit by shooting, warm-started from "
        "its neighbour along --along, with period, Floquet multipliers and a "
        "'steady' column (periodic / period-N / not periodic); explicit solvers only",
    )
    st.add_argument(
        "--last",
        type=int,
        default=4,
        help="--steady periodic: revolutions observed after the orbit (or settling): "
        "figures are their mean, with the spread (default 4)",
    )
    st.add_argument(
        "--along",
        default=None,
        metavar="NAME",
        help="--steady periodic: continuation axis (default: the last swept parameter)",
    )
    st.add_argument(
        "--max-period",
        type=int,
        default=4,
        help="--steady periodic: longest orbit looked for, in revolutions (default 4)",
    )
    k = p.add_argument_group("nothing lost, many machines")
    k.add_argument(
        "--resume",
        action="store_true",
        help="finish an interrupted sweep: keep the finished chunks of <stem>.store "
        "(written as chunks finish; removed once the outputs are written) and "
        "compute only the rest",
    )
    k.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="run chunks as tasks on a local Dask cluster of N worker processes "
        "(needs pip install 'tbsjax[cluster]'; default: this process only)",
    )
    k.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run chunks on an existing Dask cluster, e.g. tcp://10.0.0.1:8786 "
        "(see docs/sweeps.md: dask scheduler / dask worker, dask-jobqueue)",
    )
    return p


def grid_from_args(args) -> tuple[dict, dict]:
    """(swept grid, fixed SI overrides) from the flags; single values are fixed."""
    from ..sweeps import check_name, parse_values

    given = {}
    for flag, name in (("clearance_mm", "clearance_mm"), ("rpm", "rpm"), ("K", "K"), ("mu", "mu")):
        v = getattr(args, flag)
        if v is not None:
            given[name] = v
    for item in args.param:
        if "=" not in item:
            raise InputError(f"--param: must be NAME=SPEC, got {item!r}")
        name, spec = (s.strip() for s in item.split("=", 1))
        if name in given:
            raise InputError(f"--param: {name} given twice")
        given[check_name(name)] = spec
    si = [{"clearance_mm": "r0", "rpm": "omega"}.get(n, n) for n in given]
    dup = sorted({n for n in si if si.count(n) > 1})
    if dup:
        raise InputError(f"sweep: {', '.join(dup)} given twice (clearance_mm is r0, rpm is omega)")
    grid, fixed = {}, {}
    for name, spec in given.items():
        values = parse_values(name, spec)
        if len(values) > 1:
            grid[name] = values
        else:
            fixed[name] = float(values[0])
    if not grid:
        raise InputError(
            "sweep: give at least one parameter with several values, e.g. --rpm 60,75,183,429,1500"
        )
    return grid, fixed


def run(args) -> int:
    from ..io import check_writable
    from ..io._traces import atomic_outputs
    from ..sweeps import sweep, write_columns
    from ..sweeps._store import default_store_path

    if not str(args.out).endswith(".csv"):
        raise InputError(f"--out: must be a .csv path, got {args.out!r}")
    grid, fixed = grid_from_args(args)
    if args.plots and not {"clearance_mm", "rpm"} <= set(grid):
        raise InputError("--plots: needs both --clearance-mm and --rpm with several values")
    rig = {k: fixed.pop(k) for k in ("clearance_mm", "rpm") if k in fixed}
    base = Params.from_rig(**rig, **fixed)
    wrt = tuple(s.strip() for s in args.grad.split(",") if s.strip()) if args.grad else ()
    paths = [Path(args.out), Path(args.out).with_suffix(".json")]
    plots = []
    if args.plots:
        from ..io._plots import plot_eta_map, plot_merit_vs_speed

        out = Path(args.out)
        plots = [
            (out.with_name(out.stem + "_merit.png"), plot_merit_vs_speed),
            (out.with_name(out.stem + "_eta_map.png"), plot_eta_map),
        ]
    # refuse an output that cannot be written before the first member runs
    for target in paths + [p for p, _ in plots]:
        check_writable(target, "--out")
    periodic = args.steady == "periodic"
    if periodic and args.resume:
        raise InputError("--resume: not available with --steady periodic (no chunk store)")
    store = None if periodic else default_store_path(args.out)
    steady = (
        dict(steady="periodic", last=args.last, along=args.along, max_period=args.max_period)
        if periodic
        else {}
    )
    result = sweep(
        base,
        grid=grid,
        scene=Scene(),
        solver=solver_from_args(args),
        cycles=args.cycles,
        samples=args.samples,
        chunk_size=args.chunk_size,
        order=args.order,
        wrt=wrt,
        progress=not args.quiet,
        schedule=args.schedule,
        slots=args.slots,
        store=store,
        resume=args.resume,
        workers=args.workers,
        scheduler=args.scheduler,
        **steady,
    )
    # CSV, sidecar and figures appear together or not at all
    with atomic_outputs(*paths, *(p for p, _ in plots)) as tmp:
        write_columns(tmp[0], result.columns())
        tmp[1].write_text(json.dumps(result.sidecar(), indent=2) + "\n")
        for target, (_, fn) in zip(tmp[2:], plots):
            fn(result, target)
    paths += [p for p, _ in plots]
    from ..sweeps._store import remove_store

    if store is not None:
        remove_store(store)  # its results are in the outputs now
    t = result.timing
    if periodic:
        labels = list(result.steady["label"])
        kinds = ", ".join(f"{labels.count(k)} {k}" for k in dict.fromkeys(labels))
        print(
            f"{len(result)} members ({result.n_failed} failed) by shooting along "
            f"{t['along']}: {kinds}; {t['warm_starts']} warm starts; run {t['run_s']:.1f} s"
        )
        print("wrote " + ", ".join(map(str, paths)))
        return 0
    print(
        f"{len(result)} members ({result.n_failed} failed) on {t['devices']} device(s), "
        f"{t['chunks']} chunk(s) of {t['chunk_size']}, "
        + (f"pool of {t['slots']} slots" if t["schedule"] == "pool" else "lockstep")
        + f": compile {t['compile_s']:.1f} s, run {t['run_s']:.1f} s, "
        f"slot efficiency {t['lockstep_efficiency']:.2f}"
        + (f"; {t['chunks_resumed']} chunk(s) from the store" if t["chunks_resumed"] else "")
        + (f"; {t['workers']} Dask worker(s)" if t["engine"] == "dask" else "")
    )
    if result.n_failed:
        names = sorted(set(n for n, ok in zip(result.status_names, result.ok) if not ok))
        print(
            f"failed members: {result.n_failed} ({', '.join(names)}); see the status column", file=sys.stderr
        )
    print("wrote " + ", ".join(map(str, paths)))
    return 0
