"""Where the seconds of ``identify fit`` go: the README's first command (the three shipped
0.07 mm quasi-steady records) run in this process through identify's own command line,
with timers around its stages and JAX's compile events counted.

    python tools/stage_profile.py [records...] [--threads N]

Prints one table: wall seconds per stage (nested stages are inside their parent's time),
how many calls, and JAX's tracing, lowering, XLA compilation and persistent-cache reads
over the whole run. A warm compilation cache (the second run) shows the floor: tracing
and lowering are paid by every process, compilation only by the first.
"""

from __future__ import annotations

import sys
import tempfile
from collections import defaultdict
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1] / "benchmarks"))  # benchmarks/_timing.py
import jax
from _timing import clock

DATA = Path(__file__).resolve().parents[1] / "data"
DEFAULT = [str(DATA / f"qs_070um_{r:03d}rpm.csv") for r in (75, 183, 300)]

WALL: dict[str, float] = defaultdict(float)
CALLS: dict[str, int] = defaultdict(int)
EACH: dict[str, list] = defaultdict(list)
EVENTS: dict[str, float] = defaultdict(float)


def _listen(name, secs, **_):
    EVENTS[name] += secs


def _timed(owner, attr, label):
    fn = getattr(owner, attr, None)
    if fn is None:  # a stage this version does not have
        return

    def wrapper(*a, **k):
        t = clock()
        try:
            return fn(*a, **k)
        finally:
            WALL[label] += clock() - t
            CALLS[label] += 1
            EACH[label].append(clock() - t)

    setattr(owner, attr, wrapper)


def main(argv):
    t_start = clock()
    import tbsjax

    tbsjax.configure()
    jax.monitoring.register_event_duration_secs_listener(_listen)
    from tbsjax.identify import cli, fitting
    from tbsjax.identify.analysis import _assess as budget
    from tbsjax.identify.cli import _report as report
    from tbsjax.identify.fitting import _optimize as optimize
    from tbsjax.identify.fitting import _quasi_steady as fit_steady
    from tbsjax.identify.models import _periodic as steady
    from tbsjax.identify.models import _protocol as problem

    WALL["import tbsjax, tbsjax.identify"] = clock() - t_start
    stages = [
        (fitting, "fit", "fit (all of it)"),
        (fit_steady, "screen_records", "  screen records"),
        (fit_steady, "quasi_steady_problem", "  build the problem"),
        (fit_steady, "start_scan", "  start scan"),
        (fit_steady, "levenberg_marquardt", "  Levenberg-Marquardt"),
        (problem.Problem, "evaluate", "  r and J (all records)"),
        (problem.Problem, "residuals", "  r only (all records)"),
        (steady.PeriodicRecordModel, "scan_residuals", "    scan point (settle + sample)"),
        (steady.PeriodicRecordModel, "_first_orbit", "    first orbit (settle + fresh)"),
        (steady.PeriodicRecordModel, "_fresh", "    fresh orbit (monodromy + chord)"),
        (steady.PeriodicRecordModel, "orbit", "    orbit tracking (all of it)"),
        (steady.PeriodicRecordModel, "residuals_and_jacobian", "    r and J of one record"),
        (budget, "assess", "assess (solver error, shares)"),
        (budget, "solver_error", "  re-solve at 10x tighter tolerance"),
        (report, "result_dict", "result table"),
        (report, "plot_fit", "plot"),
    ]
    for owner, attr, label in stages:
        _timed(owner, attr, label)
    # the CLI imported these names itself
    cli_mod = sys.modules["tbsjax.identify.cli"]
    for attr in ("assess",):
        if hasattr(cli_mod, attr):
            _timed(cli_mod, attr, "assess (solver error, shares)")
    models = []
    build = fit_steady.quasi_steady_problem

    def keep(*a, **k):
        prob = build(*a, **k)
        models.extend(prob.models)
        return prob

    fit_steady.quasi_steady_problem = keep
    paths = [a for a in argv if not a.startswith("--")] or DEFAULT
    with tempfile.TemporaryDirectory() as d:
        t = clock()
        cli.main(["fit", *paths, "--json", f"{d}/r.json", "--plot", f"{d}/f.png", "--quiet"])
        WALL["identify fit (the command)"] = clock() - t
    WALL["process total"] = clock() - t_start
    print(f"\n{'stage':44s} {'wall s':>8s} {'calls':>6s}")
    for label in ["import tbsjax, tbsjax.identify", "identify fit (the command)"] + [s[2] for s in stages]:
        if label in WALL:
            print(f"{label:44s} {WALL[label]:8.1f} {CALLS.get(label, 1):6d}")
    print(f"{'process total':44s} {WALL['process total']:8.1f}")
    names = {
        "/jax/core/compile/jaxpr_trace_duration": "JAX tracing",
        "/jax/core/compile/jaxpr_to_mlir_module_duration": "lowering to MLIR",
        "/jax/core/compile/backend_compile_duration": "XLA compilation (cache misses)",
        "/jax/compilation_cache/cache_retrieval_time_sec": "persistent-cache reads",
    }
    for k, label in names.items():
        print(f"{label:44s} {EVENTS.get(k, 0.0):8.1f}")
    for m in models:
        print(f"{m.record.label}: {getattr(m, 'stats', {})}")
    for label in ("  r and J (all records)", "  start scan"):
        print(f"{label.strip()} each: " + " ".join(f"{v:.2f}" for v in EACH[label]))
    _ = optimize  # the optimizer's step is jitted once per residual length (in LM's time)


if __name__ == "__main__":
    main(sys.argv[1:])
