"""The `identify` command line: fit, design, synth and inspect.

`identify fit TRACES...` (through `identify.fit`: it prints the Fit's report and writes
its to_dict), `identify design` (which record to take next, `identify.analysis`),
`identify synth` and `identify inspect` (what the reader understood of each record).

Bad input prints one line ``identify: error: ...`` and exits with status 2 (no
traceback, no partial output files).
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from tbsjax import InputError
from tbsjax.cli import add_version, run_cli
from tbsjax.sweeps import parse_values

from ._help import EXAMPLES, HelpFormatter

__all__ = [
    "build_parser",
    "expand",
    "main",
]


def _positive(text):
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return x


def _start(text):
    try:
        k, m = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected K,MU (two numbers), got {text!r}") from None
    if not (math.isfinite(k) and k > 0 and math.isfinite(m) and m >= 0):
        raise argparse.ArgumentTypeError(f"need K > 0 and MU >= 0, got {text!r}")
    return (k, m)


SPEC_HELP = "a number, a list a,b,c or a range start:stop:count[:log] (ends included), as in tbsjax sweep"


def build_parser() -> argparse.ArgumentParser:
    """The `identify` argument parser (commands fit, design and synth)."""
    parser = argparse.ArgumentParser(
        prog="identify",
        description="Fit the TBS joint's contact stiffness K and damping μ to "
        "measured α, ÿ3 and M_d traces (docs/conventions.md's CSV + JSON sidecar), with 95% intervals.",
        epilog="identify COMMAND --help: each command's options and an example.\n\n" + EXAMPLES["fit"],
        formatter_class=HelpFormatter,
    )
    add_version(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    f = sub.add_parser(
        "fit",
        epilog=EXAMPLES["fit"],
        formatter_class=HelpFormatter,
        help="fit K and μ to one or more traces (one K, μ shared)",
        description="Fit one K and μ jointly to all traces (clearance and speed of "
        "each from its sidecar). Prints a table and optionally writes JSON and a plot.",
    )
    f.add_argument(
        "traces",
        nargs="+",
        help="record files (globs are expanded): our CSV, or a rig's TDMS, MDF, MATLAB, HDF5 or CSV "
        "file (docs/identify.md), each with a same-stem .json sidecar holding at least clearance_mm and rpm",
    )
    f.add_argument("--json", dest="json_out", default=None, help="write the result as JSON here")
    f.add_argument(
        "--plot", default=None, help="write a PNG: measured vs fitted α, ÿ3, M_d and the loss history"
    )
    f.add_argument(
        "--start",
        type=_start,
        action="append",
        default=None,
        metavar="K,MU",
        help="the start (N/m^1.5, N·s/m²; default: Hertz's K at restitution 0.9). Quasi-steady "
        "records take one (a scan walks K down from it; a second is refused); run-up records take "
        "several (repeat the flag), a 9×9 lattice scored around each",
    )
    f.add_argument(
        "--optimizer",
        choices=("lbfgs", "lm"),
        default=None,
        help="lbfgs: optax L-BFGS with a zoom line search (the default for run-ups); lm: "
        "optimistix Levenberg–Marquardt (docs/identify.md compares them; quasi-steady "
        "records are fitted by lm only)",
    )
    f.add_argument("--max-iter", type=int, default=30, help="optimizer iterations per stage (default 30)")
    from ..models import LOCAL

    f.add_argument(
        "--free",
        default=None,
        metavar="NAMES",
        help="parameters to fit, comma-separated (quasi-steady records; default K,mu): K and mu "
        "(shared) and per record "
        + "; ".join(f"{p.name}: {p.help}" for p in LOCAL.values()).replace("%", "%%")  # argparse formats help
        + ". Reported per record as NAME@<record stem>, SI, with the correlation matrix",
    )
    f.add_argument(
        "--profile",
        action="append",
        default=None,
        metavar="NAME",
        help="after the fit, the profile likelihood of this parameter (K, mu or a per-record "
        "NAME@<record stem>; repeat for several): its 95%% interval beside the Gauss-Newton one",
    )
    f.add_argument(
        "--profile-plot", default=None, help="with --profile: write a PNG of the profiles (Δ½χ² vs the value)"
    )
    f.add_argument(
        "--r0-tol-um",
        type=float,
        default=10.0,
        help="with --free ...,r0: each record's r0 within ± this of its sidecar's clearance_mm (µm; default 10)",
    )
    f.add_argument("--quiet", action="store_true", help="no progress bar")
    f.add_argument(
        "--timings",
        action="store_true",
        help="after the table, where the seconds went: wall time per stage, the model "
        "evaluations, and JAX's programs lowered and compiled (and their seconds)",
    )
    f.set_defaults(_run=run_fit)

    s = sub.add_parser(
        "synth",
        epilog=EXAMPLES["synth"],
        formatter_class=HelpFormatter,
        help="write synthetic rig stand-ins (seeded, reproducible)",
        description="Simulate the rig's conditions, pass them through the sensor "
        "chain, add noise and write CSV + JSON sidecars with the truth.",
    )
    s.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="output folder (required: the shipped records in data/ are never a default)",
    )
    s.add_argument(
        "--force", action="store_true", help="overwrite records of the same names in --out (default: refuse)"
    )
    s.add_argument("--seed", type=int, default=0, help="noise seed (trace k uses rng([seed, k]))")
    s.add_argument("--K", type=_positive, default=None, help="true K, N/m^1.5 (default 2e9)")
    s.add_argument(
        "--mu", type=float, default=None, help="true μ, N·s/m² (default 7.83e7: a 1 cm/s impact loses 25%%)"
    )
    s.add_argument(
        "--clearance-mm",
        action="append",
        default=None,
        metavar="SPEC",
        help=f"clearance(s), mm (default 0.07,0.13): {SPEC_HELP}; repeatable",
    )
    s.add_argument(
        "--rpm",
        action="append",
        default=None,
        metavar="SPEC",
        help=f"crank speed(s), rpm (default 75,183,429; 75,183,300,429 with --quasi-steady): {SPEC_HELP}; "
        "repeatable",
    )
    s.add_argument("--window-s", type=_positive, default=None, help="recorded window, s (default 0.15)")
    s.add_argument("--sample-rate-hz", type=_positive, default=None, help="DAQ rate, Hz (default 1000)")
    s.add_argument("--prefix", default=None, help="file name prefix (default rig; qs with --quasi-steady)")
    s.add_argument(
        "--stated-clearance-offset-um",
        type=float,
        default=0.0,
        help="with --quasi-steady: the sidecar states the clearance this much off the simulated one "
        "(µm; its name too; truth.clearance_mm keeps the simulated one)",
    )
    s.add_argument(
        "--quasi-steady",
        action="store_true",
        help="write quasi-steady records as a rig records them (settled motion, "
        "random crank phase and clock origin, 2-4 cycles; default conditions 0.07 and "
        "0.13 mm at 75, 183, 300, 429 rpm) instead of run-ups (data/README.md)",
    )
    s.set_defaults(_run=run_synth)

    d = sub.add_parser(
        "design",
        epilog=EXAMPLES["design"],
        formatter_class=HelpFormatter,
        help="predict the 95%% intervals of K and μ per candidate record and choose the best ones",
        description="Fisher information of K and μ per candidate condition (clearance × speed), "
        "from the orbit's sensitivities at a guess of (K, μ), the stand-ins' noise (2/2/4 % of "
        "each channel's range); the best k conditions by greedy D- and A-optimal selection, "
        "added to the records you have (--have).",
    )
    d.add_argument("--K", type=_positive, default=None, help="guess of K, N/m^1.5 (or --from-fit)")
    d.add_argument("--mu", type=_positive, default=None, help="guess of μ, N·s/m² (or --from-fit)")
    d.add_argument("--from-fit", default=None, help="take the guess from an `identify fit --json` result")
    d.add_argument(
        "--clearance-mm",
        action="append",
        default=None,
        metavar="SPEC",
        help=f"candidate clearance(s), mm (default 0.07,0.13): {SPEC_HELP}; repeatable",
    )
    d.add_argument(
        "--rpm",
        action="append",
        default=None,
        metavar="SPEC",
        help=f"candidate speed(s), rpm (default 75:429:8): {SPEC_HELP}; repeatable",
    )
    d.add_argument("--cycles", type=_positive, default=3.0, help="revolutions per record (default 3)")
    d.add_argument("--best", type=int, default=3, help="conditions to choose (default 3)")
    d.add_argument(
        "--free", default=None, metavar="NAMES", help="as identify fit --free: per-record r0 profiled out"
    )
    d.add_argument("--have", nargs="*", default=None, help="records you have (CSV with sidecar; globs)")
    d.add_argument("--json", dest="json_out", default=None, help="write the design as JSON here")
    d.add_argument("--plot", default=None, help="write a PNG heat map of the predicted intervals")
    d.set_defaults(_run=run_design)

    i = sub.add_parser(
        "inspect",
        epilog=EXAMPLES["inspect"],
        formatter_class=HelpFormatter,
        help="what the reader understood of each record (the first command on a new file)",
        description="Read each record (our CSV, or a rig's TDMS, MDF, MATLAB, HDF5 or CSV file "
        "with a sidecar 'channels' block) and print, per record: its source channels -> observables "
        "with units, samples, sample rate, duration, revolutions, the measured speed against the "
        "sidecar's, a noise estimate per channel and the faults found and repaired. No fit.",
    )
    i.add_argument(
        "records", nargs="+", help="record files (globs are expanded), each with a same-stem .json sidecar"
    )
    i.add_argument("--json", dest="json_out", default=None, help="write the inspection as JSON here")
    i.add_argument("--plot", default=None, help="write a PNG: the raw channels over crank angle")
    i.set_defaults(_run=run_inspect)
    return parser


def expand(patterns) -> list[Path]:
    """Record paths from command-line patterns (globs expanded, sorted).

    Raises:
        InputError: a pattern matches no file.
    """
    out = []
    for pat in patterns:
        hits = sorted(glob.glob(pat)) if any(ch in pat for ch in "*?[") else [pat]
        if not hits:
            raise InputError(f"traces: no file matches {pat!r}")
        out.extend(Path(h) for h in hits)
    return out


def _check_outputs(*outputs) -> None:
    """Refuse, before any work, an output with the wrong suffix or an unwritable folder.

    Args:
        *outputs: (flag, path or None, suffix) of each output.
    """
    from tbsjax.io import check_writable

    for name, path, suffix in outputs:
        if path is not None and not str(path).endswith(suffix):
            raise InputError(f"{name}: must be a {suffix} path, got {path!r}")
        if path is not None:
            check_writable(path, name)


def _write_outputs(writers: dict, last=None) -> None:
    """Write every output {path or None: writer(tmp path)} at once or none of them.

    Args:
        writers: {path or None: writer(tmp path)}, announced in this order.
        last: the path whose writer runs after the others' (the JSON that holds the
            time they took), or None.
    """
    from tbsjax.io import atomic_outputs

    paths = [p for p in writers if p]
    if not paths:
        return
    with atomic_outputs(*paths) as tmp:
        for path, t in sorted(zip(paths, tmp), key=lambda pt: pt[0] == last):
            writers[path](t)
    print("wrote " + ", ".join(paths))


def run_fit(args) -> int:
    from ..fitting import Timings
    from ..models import local_name, parse_free

    _check_outputs(
        ("--json", args.json_out, ".json"),
        ("--plot", args.plot, ".png"),
        ("--profile-plot", args.profile_plot, ".png"),
    )
    if not 1 <= args.max_iter <= 1000:
        raise InputError(f"--max-iter: must be in [1, 1000], got {args.max_iter}")
    with _flags({"free": "--free", "r0_tol_um": "--r0-tol-um"}):
        free = parse_free(args.free, args.r0_tol_um)
    if args.free is None and args.r0_tol_um != 10.0:
        raise InputError("--r0-tol-um: applies with --free ...,r0 only")
    files = expand(args.traces)
    if args.profile_plot is not None and not args.profile:
        raise InputError("--profile-plot: applies with --profile NAME only")
    fitted = ["K", "mu"] + [local_name(n, f) for f in files for n in free.local]
    for name in args.profile or ():
        if name not in fitted:
            raise InputError(f"--profile: {name!r} is not fitted here; fitted: {', '.join(fitted)}")
    with Timings() as timings:
        out, writers = _fit_and_report(args, files, free)
        timings.evaluations = dict(out.get("evaluations", {}))

        def write_json(p):
            if args.timings:  # the JSON is written last: its timings hold the plot's
                out["timings"] = timings.to_dict()
            p.write_text(json.dumps(out, indent=2) + "\n")

        _write_outputs({args.json_out: write_json, **writers}, last=args.json_out)
    if args.timings:
        print(timings.report())
    return 0


def _fit_and_report(args, files, free):
    """Read, fit, print the fit's report; returns (its JSON, {plot path: writer})."""
    from ..analysis import fit, profile_fit, table
    from ..fitting import stage, text_progress
    from ..records import read_trace
    from ._report import plot_fit, plot_profiles

    with stage("read the records"):
        traces = [read_trace(p) for p in files]
    progress = None if args.quiet else text_progress()
    extra = {"free": free} if free.local else {}
    with _flags({"optimizer": "--optimizer", "free": "--free", "starts": "--start"}):
        result = fit(
            traces,
            starts=args.start,
            max_iter=args.max_iter,
            optimizer=args.optimizer,
            progress=progress,
            **extra,
        )
    with stage("assess (intervals, shares)"):
        out = result.to_dict()
    profiles = []
    for name in args.profile or ():
        t0 = time.perf_counter()
        with stage("profiles"):
            prof = profile_fit(result, name, progress=progress)
        profiles.append({**prof.to_dict(), "seconds": time.perf_counter() - t0})
    if profiles:
        out["profiles"] = profiles
    print(table(out))  # without profiles: result.report()

    def plot(p):
        with stage("plot"):
            plot_fit(result, traces, p)

    return out, {args.plot: plot, args.profile_plot: lambda p: plot_profiles(profiles, p)}


@contextlib.contextmanager
def _flags(flags: dict):
    """Re-word the library's errors that name a keyword ("free: ...") by its flag ("--free: ...").

    Args:
        flags: {keyword: flag}.
    """
    try:
        yield
    except InputError as exc:
        name, sep, rest = str(exc).partition(": ")
        if sep and name in flags:
            raise InputError(f"{flags[name]}: {rest}") from None
        raise


def run_inspect(args) -> int:
    """`identify inspect`: read each record, print what was understood, write JSON/PNG.

    Args:
        args: the parsed arguments.

    Returns:
        0 (bad input raises InputError: exit 2, nothing written).
    """
    from ..records import describe, read_trace
    from ._inspect import inspect_table, plot_inspect

    _check_outputs(("--json", args.json_out, ".json"), ("--plot", args.plot, ".png"))
    traces = [read_trace(p) for p in expand(args.records)]
    records = [describe(t) for t in traces]
    print(inspect_table(records))
    _write_outputs(
        {
            args.json_out: lambda p: p.write_text(json.dumps({"records": records}, indent=2) + "\n"),
            args.plot: lambda p: plot_inspect(traces, records, p),
        }
    )
    return 0


def run_synth(args) -> int:
    from tbsjax.io import check_writable

    from .. import synth as S

    command = "identify synth " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["synth"] else None
    if args.out is None:
        raise InputError("--out: required: the folder to write the records into (e.g. --out stand_ins)")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise InputError(f"--out: {args.out!r} is a file; give a folder")
    check_writable(Path(args.out) / "x.csv", "--out")
    if args.mu is not None and not (math.isfinite(args.mu) and args.mu >= 0):
        raise InputError(f"--mu: must be a finite number >= 0, got {args.mu}")
    common = dict(
        seed=args.seed,
        K=args.K or S.TRUE_K,
        mu=S.TRUE_MU if args.mu is None else args.mu,
        command=command,
        overwrite=args.force,
    )
    if args.quasi_steady:
        if args.window_s is not None:
            raise InputError("--window-s: not used with --quasi-steady (records span 2-4 cycles)")
        if not (math.isfinite(args.stated_clearance_offset_um) and abs(args.stated_clearance_offset_um) < 50):
            raise InputError(
                f"--stated-clearance-offset-um: must be in (-50, 50) µm, got {args.stated_clearance_offset_um}"
            )
        with _refusal_to_replace():
            S.make_quasi_steady_files(
                args.out,
                conditions=_conditions(args, "75,183,300,429"),
                prefix=args.prefix or "qs",
                sample_rate_hz=args.sample_rate_hz or S.SAMPLE_RATE_HZ,
                stated_clearance_offset_mm=args.stated_clearance_offset_um * 1e-3,
                **common,
            )
        return 0
    kw = {}
    if args.window_s is not None:
        kw["window_s"] = args.window_s
    if args.sample_rate_hz is not None:
        kw["sample_rate_hz"] = args.sample_rate_hz
    with _refusal_to_replace():
        S.make_trace_files(
            args.out,
            conditions=_conditions(args, "75,183,429"),
            prefix=args.prefix or "rig",
            **common,
            **kw,
        )
    return 0


def _conditions(args, default_rpm: str) -> list[tuple[float, float]]:
    """(clearance mm, rpm) of every combination the synth flags ask for."""
    speeds = _values("--rpm", args.rpm, default_rpm)
    return [(c, r) for c in _values("--clearance-mm", args.clearance_mm, "0.07,0.13") for r in speeds]


@contextlib.contextmanager
def _refusal_to_replace():
    """The generator's refusal to replace a file, worded for the command (--out, --force)."""
    try:
        yield
    except InputError as exc:
        if str(exc).startswith("out_dir: "):
            raise InputError(f"--out: {str(exc).removeprefix('out_dir: ')} (--force overwrites)") from None
        raise


def _values(flag: str, specs, default) -> list[float]:
    """The values of a repeatable condition flag, all positive and finite.

    Each occurrence is a number, a list or a range (tbsjax.sweeps.parse_values, the
    sweep's own grammar); `default` (a spec) when the flag is not given.
    """
    out: list[float] = []
    for spec in specs or [default]:
        values = parse_values(flag, spec)
        if not np.all(np.isfinite(values) & (values > 0)):
            raise InputError(f"{flag}: must be positive, got {spec!r}")
        out.extend(float(v) for v in values)
    if len(out) > 200:
        raise InputError(f"{flag}: at most 200 values, got {len(out)}")
    return out


def run_design(args) -> int:

    from ..analysis import Condition, design
    from ..models import parse_free
    from ..records import read_trace
    from ._report import design_table, plot_design

    _check_outputs(("--json", args.json_out, ".json"), ("--plot", args.plot, ".png"))
    K, mu = args.K, args.mu
    if args.from_fit is not None:
        if K is not None or mu is not None:
            raise InputError("--from-fit: give either it or --K and --mu")
        try:
            fitted = json.loads(Path(args.from_fit).read_text())
            K, mu = float(fitted["K"]["estimate"]), float(fitted["mu"]["estimate"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(f"--from-fit: {args.from_fit}: not an identify fit result ({exc})") from None
    if K is None or mu is None:
        raise InputError("--K, --mu: the guess is needed (or --from-fit RESULT.json)")
    speeds = _values("--rpm", args.rpm, "75:429:8")
    clearances = _values("--clearance-mm", args.clearance_mm, "0.07,0.13")
    conds = [Condition(c, r, args.cycles) for c in clearances for r in speeds]
    with _flags({"free": "--free"}):
        free = parse_free(args.free)
    have = [read_trace(p) for p in expand(args.have)] if args.have else None
    t0 = time.perf_counter()
    with _flags({"k": "--best", "have": "--have"}):
        d = design(conds, K, mu, k=args.best, free=free if free.local else None, have=have)
    out = {**d.to_dict(), "seconds": time.perf_counter() - t0}
    print(design_table(out))
    _write_outputs(
        {
            args.json_out: lambda p: p.write_text(json.dumps(out, indent=2) + "\n"),
            args.plot: lambda p: plot_design(out, p),
        }
    )
    return 0


def main(argv=None) -> int:
    """Run the `identify` command line.

    Args:
        argv: the arguments (default ``sys.argv[1:]``).

    Returns:
        The exit status (2: bad input).
    """
    return run_cli(build_parser(), argv, prog="identify")


if __name__ == "__main__":
    sys.exit(main())
