"""The `identify` command line: `identify fit TRACES...` (through :func:`identify.fit`)
and `identify synth`.

Bad input prints one line ``identify: error: ...`` and exits with status 2 (no
traceback, no partial output files)."""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
from pathlib import Path

from tbsjax import InputError
from tbsjax.cli import run_cli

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


def build_parser() -> argparse.ArgumentParser:
    """The `identify` argument parser (commands fit and synth)."""
    parser = argparse.ArgumentParser(
        prog="identify",
        description="Fit the TBS joint's contact stiffness K and damping μ to "
        "measured α, ÿ3 and M_d traces (MODEL.md's CSV + JSON sidecar), with 95% intervals.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    f = sub.add_parser(
        "fit",
        help="fit K and μ to one or more traces (one K, μ shared)",
        description="Fit one K and μ jointly to all traces (clearance and speed of "
        "each from its sidecar). Prints a table and optionally writes JSON and a plot.",
    )
    f.add_argument(
        "traces",
        nargs="+",
        help="trace CSV files (globs are expanded), each with a "
        "same-stem .json sidecar holding at least clearance_mm and rpm",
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
        help="a start (N/m^1.5, N·s/m²); repeat for several; a 9×9 lattice is scored "
        "around each (default: Hertz's K at restitution 0.9)",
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
    f.add_argument("--quiet", action="store_true", help="no progress bar")
    f.set_defaults(_run=run_fit)

    s = sub.add_parser(
        "synth",
        help="write synthetic rig stand-ins (seeded, reproducible)",
        description="Simulate the rig's conditions, pass them through the sensor "
        "chain, add noise and write CSV + JSON sidecars with the truth.",
    )
    s.add_argument("--out", default="data", help="output folder (default data/)")
    s.add_argument("--seed", type=int, default=0, help="noise seed (trace k uses rng([seed, k]))")
    s.add_argument("--K", type=_positive, default=None, help="true K, N/m^1.5 (default 2e9)")
    s.add_argument(
        "--mu", type=float, default=None, help="true μ, N·s/m² (default 7.83e7: a 1 cm/s impact loses 25%%)"
    )
    s.add_argument(
        "--clearance-mm",
        type=_positive,
        action="append",
        default=None,
        help="clearance(s), mm (default 0.07 and 0.13); repeat for several",
    )
    s.add_argument(
        "--rpm",
        type=_positive,
        action="append",
        default=None,
        help="crank speed(s), rpm (default 75, 183, 429); repeat for several",
    )
    s.add_argument("--window-s", type=_positive, default=None, help="recorded window, s (default 0.15)")
    s.add_argument("--sample-rate-hz", type=_positive, default=None, help="DAQ rate, Hz (default 1000)")
    s.add_argument("--prefix", default=None, help="file name prefix (default rig; qs with --quasi-steady)")
    s.add_argument(
        "--quasi-steady",
        action="store_true",
        help="write quasi-steady records as a rig records them (settled motion, "
        "random crank phase and clock origin, 2-4 cycles; default conditions 0.07 and "
        "0.13 mm at 75, 183, 300, 429 rpm) instead of run-ups (data/README.md)",
    )
    s.set_defaults(_run=run_synth)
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


def run_fit(args) -> int:
    from tbsjax.io import atomic_outputs, check_writable

    from .budget import assess
    from .fitting import fit
    from .optimize import text_progress
    from .records import read_trace
    from .report import plot_fit, result_dict, table

    for name, path, suffix in (("--json", args.json_out, ".json"), ("--plot", args.plot, ".png")):
        if path is not None and not str(path).endswith(suffix):
            raise InputError(f"{name}: must be a {suffix} path, got {path!r}")
        if path is not None:
            check_writable(path, name)
    if not 1 <= args.max_iter <= 1000:
        raise InputError(f"--max-iter: must be in [1, 1000], got {args.max_iter}")
    traces = [read_trace(p) for p in expand(args.traces)]
    progress = None if args.quiet else text_progress()
    try:
        result = fit(
            traces, starts=args.start, max_iter=args.max_iter, optimizer=args.optimizer, progress=progress
        )
    except InputError as exc:
        if str(exc).startswith("optimizer:"):
            raise InputError(f"--{exc}") from None
        raise
    unc = assess(result)
    out = result_dict(result, unc, traces)
    print(table(out))
    for m in out["methods"]:
        print(f"{m['record']}: {m['method']} ({m['reason']})")
    paths = [p for p in (args.json_out, args.plot) if p]
    if paths:
        with atomic_outputs(*paths) as tmp:
            tmp_map = dict(zip(paths, tmp))
            if args.json_out:
                tmp_map[args.json_out].write_text(json.dumps(out, indent=2) + "\n")
            if args.plot:
                plot_fit(result, traces, tmp_map[args.plot])
        print("wrote " + ", ".join(paths))
    return 0


def run_synth(args) -> int:
    from tbsjax.io import check_writable

    from . import synth as S

    command = "identify synth " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["synth"] else None
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise InputError(f"--out: {args.out!r} is a file; give a folder")
    check_writable(Path(args.out) / "x.csv", "--out")
    if args.mu is not None and not (math.isfinite(args.mu) and args.mu >= 0):
        raise InputError(f"--mu: must be a finite number >= 0, got {args.mu}")
    common = dict(
        seed=args.seed, K=args.K or S.TRUE_K, mu=S.TRUE_MU if args.mu is None else args.mu, command=command
    )
    if args.quasi_steady:
        if args.window_s is not None:
            raise InputError("--window-s: not used with --quasi-steady (records span 2-4 cycles)")
        speeds = args.rpm or (75.0, 183.0, 300.0, 429.0)
        S.make_quasi_steady_files(
            args.out,
            conditions=[(c, r) for c in (args.clearance_mm or (0.07, 0.13)) for r in speeds],
            prefix=args.prefix or "qs",
            sample_rate_hz=args.sample_rate_hz or S.SAMPLE_RATE_HZ,
            **common,
        )
        return 0
    kw = {}
    if args.window_s is not None:
        kw["window_s"] = args.window_s
    if args.sample_rate_hz is not None:
        kw["sample_rate_hz"] = args.sample_rate_hz
    speeds = args.rpm or (75.0, 183.0, 429.0)
    S.make_trace_files(
        args.out,
        conditions=[(c, r) for c in (args.clearance_mm or (0.07, 0.13)) for r in speeds],
        prefix=args.prefix or "rig",
        **common,
        **kw,
    )
    return 0


def main(argv=None) -> int:
    """Run the `identify` command line; returns the exit status (2: bad input)."""
    return run_cli(build_parser(), argv, prog="identify")


if __name__ == "__main__":
    sys.exit(main())
