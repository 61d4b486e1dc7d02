"""Work-precision study: what a digit of accuracy costs, per solver and case.

For each case (one crank cycle from the nominal start, 360 samples) this script
computes a reference solution at a tight tolerance with two different solvers
(Kvaerno5 and the explicit Dopri8) and reports their disagreement, then runs every
solver over a grid of tolerances (rtol = atol) and reports

* the error of α, ÿ3 and Md over the saved cycle: max |x − x_ref| / (max x_ref − min x_ref),
* the run time after compile, the compile time, accepted and rejected steps.

Solvers: diffrax Kvaerno3/4/5 (implicit), Tsit5, Dopri5 and Dopri8 (explicit), all with
the project's SolverConfig defaults apart from name and tolerances, and scipy's
solve_ivp Radau, BDF and LSODA on the same jitted right-hand side
(tbsjax.model.vector_field) with a jitted jacfwd Jacobian: what a user would pick
instead. Each scipy run is capped by --time-limit and reported as "timed out".

Tolerances are traced (solve_cycles(tolerances=...)), so each diffrax solver compiles
once for all tolerances and cases; the compile time is that of one simulate call.

Every case is measured over the FIRST cycle from the nominal start: at 429 rpm and
with the paper's near-elastic μ the quasi-steady cycle is not unique (impacts are
chaotic), so later cycles of two accurate solvers need not agree. Where even the two
references part within the first cycle, the signal errors are taken over the leading
window on which they agree to 1e-4 of each range (printed in degrees of crank angle),
and the errors of δ_α and η_Md (paper eq. 20–21) over the whole first cycle are shown
beside them.

Usage:
    python benchmarks/accuracy.py --quick            # ~5 min: 2 cases, few solvers
    python benchmarks/accuracy.py                    # full study (hours on a shared CPU)
    python benchmarks/accuracy.py --cases settled,stiff --out-dir /tmp/acc
Writes <out-dir>/accuracy.json (all runs) and <out-dir>/accuracy.png (the diagram),
and prints the table and the equal-accuracy ratios.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np
from _timing import clock, fastest, interleaved

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
import jax
import jax.numpy as jnp
from scipy.integrate import solve_ivp

import tbsjax
from tbsjax.model import observe, state_scale, vector_field
from tbsjax.solve import initial_y, solve_cycles, status_name

MU_DAMPED = 3.5e7  # impacts at 1 cm/s lose ~20% of their energy (docs/model.md)
SAMPLES = 360
SIGNALS = ("alpha", "y3_ddot", "Md")
SCENE = tbsjax.Scene(outputs=("theta1", "Md0") + SIGNALS)
#: the error window ends where the two references first differ by more than this
#: fraction of a signal's range (chaotic impacts; the whole cycle otherwise)
WINDOW_AGREEMENT = 1e-4
BENCH_MAX_STEPS = 2_000_000  # large enough that no run in the grid stops on it

CASES = {
    "settled": (
        "damped (μ = 3.5e7), 75 rpm, 0.07 mm: the shaft settles into contact",
        dict(clearance_mm=0.07, rpm=75, mu=MU_DAMPED),
    ),
    "impacts": (
        "damped (μ = 3.5e7), 429 rpm, 0.07 mm: impacts every cycle",
        dict(clearance_mm=0.07, rpm=429, mu=MU_DAMPED),
    ),
    "rattling": (
        "paper's μ = 2 (near-elastic), 75 rpm, 0.07 mm: ~700 impacts per cycle",
        dict(clearance_mm=0.07, rpm=75),
    ),
    "stiff": (
        "stiff contact K = 1e11, damped (μ = 3.5e7), 75 rpm, 0.07 mm",
        dict(clearance_mm=0.07, rpm=75, mu=MU_DAMPED, K=1e11),
    ),
    "large": (
        "large clearance 1.5 mm at 1500 rpm, damped (μ = 3.5e7)",
        dict(clearance_mm=1.5, rpm=1500, mu=MU_DAMPED),
    ),
}

DIFFRAX = ("Kvaerno5", "Kvaerno4", "Kvaerno3", "Kvaerno5-diffrax", "Tsit5", "Dopri8", "Dopri5")
FULL_SOLVERS = ("Kvaerno5", "Kvaerno4", "Kvaerno3", "Kvaerno5-diffrax", "Tsit5", "Dopri8") + (
    "Radau",
    "BDF",
    "LSODA",
)
SCIPY = ("Radau", "BDF", "LSODA")
DEFAULT = tbsjax.SolverConfig().name
FULL_RTOLS = tuple(10.0**-k for k in range(3, 11))
# Low-order methods need very many steps at tight tolerances; the grid is thinned
# for them (a decade of rtol costs Kvaerno3 ~2.2x the steps, scipy's BDF/LSODA more).
RTOL_LIMIT = {
    "Kvaerno3": 1e-8,
    "Kvaerno4": 1e-9,
    "Kvaerno5-diffrax": 1e-9,
    "Radau": 1e-9,
    "BDF": 1e-8,
    "LSODA": 1e-9,
}
REF_RTOL = 1e-11
# The rattling case (~700 impacts per cycle) costs every solver ~10x more steps: its
# grid stops at 1e-8 and its reference is at 1e-10.
# K = 1e11 costs every solver ~10x more steps too (the Kvaerno5 reference at 1e-11:
# 362,000 steps): its grid stops at 1e-7 and its reference is at 1e-9.
CASE_RTOL_MIN = {"rattling": 1e-8, "stiff": 1e-7}
CASE_REF_RTOL = {"rattling": 1e-10, "stiff": 1e-9}


def solver_config(label, **kw):
    """'Kvaerno5' etc.: tbsjax's default stage solve (fused); 'Kvaerno5-diffrax':
    diffrax's own Kvaerno5 with the optimistix Newton root finder (the former default)."""
    if label.endswith("-diffrax"):
        return tbsjax.SolverConfig(name=label[: -len("-diffrax")], newton="newton", **kw)
    return tbsjax.SolverConfig(name=label, **kw)


def case_params(case):
    return tbsjax.Params.paper(**CASES[case][1])


# --- diffrax -------------------------------------------------------------------------------


class DiffraxRunner:
    """One compiled solve per solver name; tolerances and parameters are traced."""

    def __init__(self, name):
        self.name = name
        self.cfg = solver_config(name, max_steps=BENCH_MAX_STEPS)
        # primal runs: the forward-mode adjoint (plain loops), as simulate uses
        fn = jax.jit(
            lambda p, tol: solve_cycles(
                p, 1.0, scene=SCENE, solver=self.cfg, samples=SAMPLES, tolerances=tol, adjoint="forward"
            )
        )
        p = case_params("settled")
        t0 = clock()
        self.compiled = fn.lower(p, jnp.array([1e-6, 1e-6])).compile()
        self.compile_s = clock() - t0
        # one warm call (first-call allocations), not timed; later calls reuse it
        jax.block_until_ready(self.compiled(p, jnp.array([1e-3, 1e-3])))

    def run(self, p, rtol):
        tol = jnp.array([rtol, rtol])
        t0 = clock()
        raw = jax.block_until_ready(self.compiled(p, tol))
        run_s = clock() - t0
        return dict(
            signals={k: np.asarray(raw.observables[k]) for k in SIGNALS + ("Md0",)},
            run_s=run_s,
            steps=int(raw.steps),
            rejected=int(raw.rejected_steps),
            status=status_name(raw.status),
        )


# --- scipy ---------------------------------------------------------------------------------


class _TimeUp(Exception):
    pass


class ScipyRunner:
    """solve_ivp on the jitted vector field and its jitted jacfwd Jacobian."""

    def __init__(self):
        rhs = jax.jit(lambda t, y, p: vector_field(t, y, (p, SCENE)))
        jac = jax.jit(jax.jacfwd(lambda t, y, p: vector_field(t, y, (p, SCENE)), argnums=1))
        obs = jax.jit(jax.vmap(lambda t, y, p: observe(t, y, p, SCENE), in_axes=(0, 0, None)))
        p = case_params("settled")
        y0 = initial_y(p, SCENE)
        t0 = clock()
        self.rhs = rhs.lower(0.0, y0, p).compile()
        self.jac = jac.lower(0.0, y0, p).compile()
        self.compile_s = clock() - t0
        self.obs = obs.lower(jnp.zeros(SAMPLES), jnp.zeros((SAMPLES, y0.size)), p).compile()

    def run(self, method, p, rtol, time_limit):
        y0 = np.asarray(initial_y(p, SCENE))
        T = float(p.period)
        ts = T * np.arange(SAMPLES) / SAMPLES
        atol = rtol * np.asarray(state_scale(SCENE, p))
        deadline = clock() + time_limit

        def fun(t, y):
            if clock() > deadline:
                raise _TimeUp
            return np.asarray(self.rhs(t, y, p))

        def jac(t, y):
            return np.asarray(self.jac(t, y, p))

        t0 = clock()
        try:
            sol = solve_ivp(
                fun, (0.0, T), y0, method=method, t_eval=ts, rtol=rtol, atol=atol, jac=jac, first_step=1e-5
            )
        except _TimeUp:
            return dict(signals=None, run_s=clock() - t0, steps=None, rejected=None, status="timed out")
        run_s = clock() - t0
        if not sol.success or sol.y.shape[1] != SAMPLES:
            return dict(signals=None, run_s=run_s, steps=None, rejected=None, status=f"failed: {sol.message}")
        out = self.obs(jnp.asarray(ts), jnp.asarray(sol.y.T), p)
        # solve_ivp does not report accepted/rejected steps; nfev and njev are what it has
        return dict(
            signals={k: np.asarray(out[k]) for k in SIGNALS + ("Md0",)},
            run_s=run_s,
            steps=None,
            rejected=None,
            nfev=int(sol.nfev),
            njev=int(sol.njev),
            status="successful",
        )


# --- errors and ratios ---------------------------------------------------------------------


def merits(sig):
    """δ_α = α_max − α_min and η_Md = max |Md − Md0| (paper eq. 20–21) over the cycle."""
    return float(np.ptp(sig["alpha"])), float(np.max(np.abs(sig["Md"] - sig["Md0"])))


def agreement_window(sig, ref):
    """Number of leading samples on which `sig` and `ref` agree to WINDOW_AGREEMENT of
    each signal's range (all samples when they agree throughout), at least 10."""
    bad = np.zeros(SAMPLES, bool)
    for k in SIGNALS:
        bad |= ~(np.abs(sig[k] - ref[k]) <= WINDOW_AGREEMENT * np.ptp(ref[k]))
    return SAMPLES if not bad.any() else max(10, int(np.argmax(bad)))


def signal_errors(sig, ref, window=SAMPLES):
    """max |x − x_ref| / range(x_ref) per signal over the first `window` samples, and
    the relative errors of δ_α and η_Md over the whole cycle (NaN when the run failed)."""
    if sig is None:
        return {k: float("nan") for k in SIGNALS + ("delta_alpha", "eta_Md")}
    out = {}
    for k in SIGNALS:
        rng = float(np.ptp(ref[k][:window]))
        out[k] = (
            float(np.max(np.abs(sig[k][:window] - ref[k][:window])) / rng)
            if np.all(np.isfinite(sig[k]))
            else float("nan")
        )
    for name, a, b in zip(("delta_alpha", "eta_Md"), merits(sig), merits(ref)):
        out[name] = abs(a - b) / abs(b)
    return out


def worst(errs):
    v = [errs[k] for k in SIGNALS]
    return float("nan") if any(math.isnan(x) for x in v) else max(v)


def cheapest_time(runs, solver, target):
    """Run time of the cheapest run of `solver` whose worst error is ≤ target."""
    times = [
        r["run_s"]
        for r in runs
        if r["solver"] == solver and not math.isnan(r["error"]) and r["error"] <= target
    ]
    return min(times) if times else None


def equal_accuracy_ratios(runs, case, targets, floor):
    """Default solver's time over the others' at equal accuracy (cheapest run reaching it)."""
    rows = []
    for target in targets:
        if target < 3 * floor:  # the references do not resolve this level
            continue
        rr = [r for r in runs if r["case"] == case]
        solvers = sorted({r["solver"] for r in rr})
        t = {s: cheapest_time(rr, s, target) for s in solvers}
        if t.get(DEFAULT) is None:
            rows.append(dict(case=case, target=target, default_s=None))
            continue
        d = t[DEFAULT]
        sci = [t[s] for s in SCIPY if s in t]
        dfx = {s: t[s] for s in DIFFRAX if s in t and t[s] is not None}
        fastest = min(dfx, key=dfx.get)
        expl = {s: t[s] for s in ("Tsit5", "Dopri5", "Dopri8") if s in t}
        rows.append(
            dict(
                case=case,
                target=target,
                default_s=d,
                scipy_best_over_default=(
                    min([x for x in sci if x is not None]) / d if any(x is not None for x in sci) else None
                ),
                scipy_reached=[s for s in SCIPY if t.get(s) is not None],
                fastest_diffrax=fastest,
                default_over_fastest=d / dfx[fastest],
                explicit_best_over_default=(
                    min([x for x in expl.values() if x is not None]) / d
                    if any(x is not None for x in expl.values())
                    else None
                ),
            )
        )
    return rows


# --- main ----------------------------------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 cases, 5 solvers, 3 tolerances")
    ap.add_argument("--cases", default=None, help="comma-separated subset of " + ",".join(CASES))
    ap.add_argument("--solvers", default=None, help="comma-separated subset of solvers")
    ap.add_argument("--time-limit", type=float, default=120.0, help="seconds per scipy run")
    ap.add_argument("--out-dir", default=os.path.join(os.path.dirname(__file__), "..", "docs"))
    ap.add_argument(
        "--gradients",
        choices=("first", "last", "off"),
        default="last",
        help="when to measure the gradient cost",
    )
    ap.add_argument("--gradient-solver", default=DEFAULT, help="solver of the gradient-cost runs")
    ap.add_argument(
        "--micro",
        action="store_true",
        help="only the per-evaluation costs (vector field, Jacobian, linear solves)",
    )
    ap.add_argument(
        "--replot", default=None, help="comma-separated accuracy.json files to merge: table, ratios, plot"
    )
    args = ap.parse_args(argv)
    if args.micro:
        return per_evaluation_cost()
    if args.gradients == "first" and args.cases == "none":  # gradients only
        _save(args.out_dir, [], {}, {}, None, gradient_cost(solver=args.gradient_solver))
        return 0
    if args.replot:
        return replot(args.replot.split(","), args.out_dir)

    if args.quick:
        cases = ["settled", "stiff"]
        solvers = ["Kvaerno5", "Kvaerno3", "Tsit5", "Dopri8", "Radau", "LSODA"]
        rtols = (1e-4, 1e-6, 1e-8)
        ref_rtol = 1e-10
        time_limit = min(args.time_limit, 30.0)
    else:
        cases = list(CASES)
        solvers = list(FULL_SOLVERS)
        rtols = FULL_RTOLS
        ref_rtol = REF_RTOL
        time_limit = args.time_limit
    if args.cases:
        cases = args.cases.split(",")
    if args.solvers:
        solvers = args.solvers.split(",")
    bad = [c for c in cases if c not in CASES] + [s for s in solvers if s not in DIFFRAX + SCIPY]
    if bad:
        ap.error(f"unknown case/solver: {bad}")
    os.makedirs(args.out_dir, exist_ok=True)
    print(f"# accuracy.py {'--quick ' if args.quick else ''}cases={cases} solvers={solvers}")
    print(f"# jax {jax.__version__}, default solver: {tbsjax.SolverConfig()}")
    sys.stdout.flush()

    runners = {}
    compile_s = {}
    for s in sorted(set(solvers) | {"Kvaerno5", "Dopri8"}):
        if s in DIFFRAX:
            runners[s] = DiffraxRunner(s)
            compile_s[s] = runners[s].compile_s
    if any(s in SCIPY for s in solvers):
        runners["scipy"] = ScipyRunner()
        for s in SCIPY:
            compile_s[s] = runners["scipy"].compile_s
    print("compile time (s): " + ", ".join(f"{s} {v:.1f}" for s, v in compile_s.items()))
    sys.stdout.flush()

    grads = gradient_cost(solver=args.gradient_solver) if args.gradients == "first" else None
    runs, refs = [], {}
    for case in cases:
        p = case_params(case)
        tightest = max(min(rtols), CASE_RTOL_MIN.get(case, 0.0))
        case_ref_rtol = min(max(ref_rtol, CASE_REF_RTOL.get(case, 0.0)), tightest / 10)
        ref = runners["Kvaerno5"].run(p, case_ref_rtol)
        chk = runners["Dopri8"].run(p, case_ref_rtol)
        window = agreement_window(chk["signals"], ref["signals"])
        agree = signal_errors(chk["signals"], ref["signals"], window)
        floor = worst(agree)
        refs[case] = dict(
            description=CASES[case][0],
            rtol=case_ref_rtol,
            kvaerno5=_strip(ref),
            dopri8=_strip(chk),
            agreement=agree,
            floor=floor,
            window_deg=360.0 * window / SAMPLES,
            merits=dict(zip(("delta_alpha", "eta_Md"), merits(ref["signals"]))),
        )
        print(f"\n## {case}: {CASES[case][0]}")
        print(
            f"reference Kvaerno5 rtol={case_ref_rtol:g}: {ref['steps']} steps, {ref['run_s']:.1f} s; "
            f"Dopri8: {chk['steps']} steps, {chk['run_s']:.1f} s; they agree to "
            + ", ".join(f"{k} {v:.1e}" for k, v in agree.items())
            + f" over the first {360.0 * window / SAMPLES:.0f}° of crank angle (errors below "
            "use this window; δ_α and η_Md the whole cycle)"
        )
        print(
            f"{'solver':9s} {'rtol':>7s} {'err_alpha':>9s} {'err_y3dd':>9s} {'err_Md':>9s} "
            f"{'err_dA':>8s} {'err_eta':>8s} {'run_s':>8s} {'steps':>8s} {'rejected':>8s} status"
        )
        sys.stdout.flush()
        for s in solvers:
            for rtol in rtols:
                if rtol < RTOL_LIMIT.get(s, 0.0) or rtol < CASE_RTOL_MIN.get(case, 0.0):
                    continue
                if s in DIFFRAX:
                    r = runners[s].run(p, rtol)
                else:
                    r = runners["scipy"].run(s, p, rtol, time_limit)
                errs = signal_errors(r["signals"], ref["signals"], window)
                row = dict(
                    case=case,
                    solver=s,
                    rtol=rtol,
                    errors=errs,
                    error=worst(errs),
                    **{k: v for k, v in r.items() if k != "signals"},
                )
                runs.append(row)
                steps = "-" if r["steps"] is None else str(r["steps"])
                rej = "-" if r["rejected"] is None else str(r["rejected"])
                if r.get("nfev") is not None:
                    steps, rej = f"f{r['nfev']}", f"J{r['njev']}"
                print(
                    f"{s:9s} {rtol:7.0e} {errs['alpha']:9.1e} {errs['y3_ddot']:9.1e} "
                    f"{errs['Md']:9.1e} {errs['delta_alpha']:8.1e} {errs['eta_Md']:8.1e} {r['run_s']:8.3f} {steps:>8s} {rej:>8s} {r['status']}"
                )
                sys.stdout.flush()
                _save(args.out_dir, runs, refs, compile_s, None, grads)
                if r["status"] == "timed out":
                    break  # tighter tolerances only take longer

    ratios = print_ratios(runs, refs, cases)
    if args.gradients == "last":
        grads = gradient_cost(solver=args.gradient_solver)
    _save(args.out_dir, runs, refs, compile_s, ratios, grads)
    plot(args.out_dir, runs, refs, cases)
    return 0


def print_ratios(runs, refs, cases):
    ratios = []
    print(
        "\n## equal accuracy: time of the cheapest run reaching the error level (worst of "
        "α, ÿ3, Md), ratios to the default " + DEFAULT
    )
    for case in cases:
        for row in equal_accuracy_ratios(runs, case, (1e-2, 1e-3, 1e-4, 1e-5), refs[case]["floor"]):
            ratios.append(row)
            print(_fmt_ratio(row))
    return ratios


def replot(paths, out_dir):
    """Merge the JSON of several (partial) runs: print the table and ratios, plot."""
    runs, refs, compile_s, grads = [], {}, {}, None
    for path in paths:
        with open(path) as fh:
            d = json.load(fh)
        # a (case, solver) measured again in a later file replaces the earlier runs;
        # a case's reference is the one of the last file that has it
        again = {(r["case"], r["solver"]) for r in d["runs"]}
        runs = [r for r in runs if (r["case"], r["solver"]) not in again] + d["runs"]
        refs.update(d["references"])
        compile_s.update(
            {f"{k} ({os.path.basename(os.path.dirname(path))})": v for k, v in d["compile_s"].items()}
        )
        if d.get("gradients"):  # one entry per file: each may use another solver
            grads = dict(grads or {}, **{os.path.basename(os.path.dirname(path)): d["gradients"]})
    cases = [c for c in CASES if c in refs]
    print("compile time (s): " + ", ".join(f"{s} {v:.1f}" for s, v in compile_s.items()))
    for case in cases:
        ag = refs[case]["agreement"]
        print(f"\n## {case}: {refs[case]['description']}")
        print(
            f"reference Kvaerno5 rtol={refs[case]['rtol']:g} ({refs[case]['kvaerno5']['steps']} steps) "
            f"vs Dopri8 ({refs[case]['dopri8']['steps']} steps): "
            + ", ".join(f"{k} {v:.1e}" for k, v in ag.items())
        )
        if "window_deg" in refs[case]:
            print(f"error window: first {refs[case]['window_deg']:.0f}° of crank angle")
        print(
            "| solver | rtol | err α | err ÿ3 | err Md | err δα | err ηMd | run s | steps | rejected | status |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for r in runs:
            if r["case"] != case:
                continue
            e = r["errors"]
            steps = r["steps"] if r["steps"] is not None else (f"nfev {r['nfev']}" if r.get("nfev") else "-")
            rej = (
                r["rejected"]
                if r["rejected"] is not None
                else (f"njev {r['njev']}" if r.get("njev") else "-")
            )
            m = lambda k: f"{e[k]:.1e}" if k in e else "-"
            print(
                f"| {r['solver']} | {r['rtol']:.0e} | {e['alpha']:.1e} | {e['y3_ddot']:.1e} | "
                f"{e['Md']:.1e} | {m('delta_alpha')} | {m('eta_Md')} | {r['run_s']:.3f} | {steps} | "
                f"{rej} | {r['status']} |"
            )
    ratios = print_ratios(runs, refs, cases)
    for label, g in (grads or {}).items():
        print(f"\n## gradient cost ({label})")
        for name, r in g.items():
            print(
                f"{name:24s} run {r['run_s']:.3f} s  ratio {r['ratio']:.2f}  compile {r['compile_s']:.1f} s"
            )
    os.makedirs(out_dir, exist_ok=True)
    _save(out_dir, runs, refs, compile_s, ratios, grads)
    plot(out_dir, runs, refs, cases)
    return 0


def _strip(r):
    return {k: v for k, v in r.items() if k != "signals"}


def _fmt_ratio(row):
    if row.get("default_s") is None:
        return f"{row['case']:9s} err≤{row['target']:.0e}: default does not reach it"
    f = lambda x: "n/a" if x is None else f"{x:.2f}"
    return (
        f"{row['case']:9s} err≤{row['target']:.0e}: default {row['default_s']:.3f} s; "
        f"best scipy/default {f(row['scipy_best_over_default'])} "
        f"(reached: {','.join(row['scipy_reached']) or 'none'}); "
        f"default/fastest diffrax ({row['fastest_diffrax']}) {f(row['default_over_fastest'])}; "
        f"best explicit/default {f(row['explicit_best_over_default'])}"
    )


def _save(out_dir, runs, refs, compile_s, ratios, grads):
    path = os.path.join(out_dir, "accuracy.json")
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(
            dict(runs=runs, references=refs, compile_s=compile_s, ratios=ratios, gradients=grads),
            fh,
            indent=1,
            default=float,
        )
    os.replace(tmp, path)


# --- gradient cost -------------------------------------------------------------------------


def gradient_cost(case="settled", rtol=1e-6, repeats=3, solver=DEFAULT):
    """Time of ∂loss/∂(log K, log μ) over one cycle, reverse and forward mode, against
    the forward solve with the same solver (default) and tolerance."""
    p0 = case_params(case)
    cfg = solver_config(solver, rtol=rtol, atol=rtol)
    target = solve_cycles(
        p0.replace(K=1.2 * p0.K, mu=0.8 * p0.mu),
        1.0,
        scene=SCENE,
        solver=cfg,
        samples=SAMPLES,
        adjoint="forward",
    )
    scale = {k: float(np.ptp(np.asarray(target.observables[k]))) for k in SIGNALS}

    def loss(theta, adjoint):
        p = p0.replace(K=jnp.exp(theta[0]), mu=jnp.exp(theta[1]))
        sol = solve_cycles(p, 1.0, scene=SCENE, solver=cfg, samples=SAMPLES, adjoint=adjoint)
        return sum(jnp.mean(((sol.observables[k] - target.observables[k]) / scale[k]) ** 2) for k in SIGNALS)

    theta = jnp.log(jnp.array([p0.K, p0.mu]))
    fns = {
        "forward solve": jax.jit(lambda th: loss(th, "forward")),
        "reverse (checkpointed)": jax.jit(jax.value_and_grad(lambda th: loss(th, "recursive"))),
        "forward mode": jax.jit(
            lambda th: (loss(th, "forward"), jax.jacfwd(lambda x: loss(x, "forward"))(th))
        ),
    }
    out = {}
    for name, fn in fns.items():
        t0 = clock()
        c = fn.lower(theta).compile()
        comp = clock() - t0
        val, run_s = fastest(c, theta, reps=repeats)
        out[name] = dict(
            compile_s=comp,
            run_s=run_s,
            grad=None if name == "forward solve" else np.asarray(val[1]).tolist(),
        )
    base = out["forward solve"]["run_s"]
    print(
        f"\n## gradient cost ({case}, {solver}, rtol=atol={rtol:g}, 1 cycle, "
        f"loss over α, ÿ3, Md; min of {repeats})"
    )
    for name, r in out.items():
        r["ratio"] = r["run_s"] / base
        g = "" if r["grad"] is None else f"  dL/dlog(K, mu) = {r['grad'][0]:+.4e}, {r['grad'][1]:+.4e}"
        print(f"{name:24s} run {r['run_s']:.3f} s  ratio {r['ratio']:.2f}  compile {r['compile_s']:.1f} s{g}")
    return out


# --- per-evaluation costs ------------------------------------------------------------------


def per_evaluation_cost(n_loop=2000, repeats=5):
    """µs per vector-field evaluation and per jacfwd, with the mass-matrix solve by
    LAPACK (jnp.linalg.solve) and by the unrolled Cholesky (tbsjax.model._linalg.solve_spd),
    and of the 6×6 LU solve a Newton/Chord iteration makes; timed inside one jitted
    fori_loop each (no dispatch), interleaved, min of `repeats`."""
    import lineax as lx

    from tbsjax.model import _equations as equations

    scene = tbsjax.Scene()
    p = case_params("settled")
    y0 = initial_y(p, scene) + jnp.array([0.0, 3e-4, 1e-4, 1e-3, 1e-3, 1e-3])  # in contact

    def compiled(body):
        def run(y):
            return jax.lax.fori_loop(0, n_loop, lambda i, acc: acc + body(y + 1e-12 * i), jnp.zeros(()))

        c = jax.jit(run).lower(y0).compile()
        c(y0).block_until_ready()
        return c

    f = lambda y: vector_field(0.01, y, (p, scene))
    fns = {}
    for label, solve in (("LAPACK", jnp.linalg.solve), ("unrolled", equations.solve_spd)):
        saved = equations.solve_spd
        equations.solve_spd = solve  # trace-time swap: the compiled code keeps its solver
        try:
            fns[f"vector field, {label} 3x3 solve"] = compiled(lambda y: f(y).sum())
            fns[f"jacfwd of it, {label}"] = compiled(lambda y: jax.jacfwd(f)(y).sum())
        finally:
            equations.solve_spd = saved
    A = jnp.eye(6) + 0.01 * jnp.outer(y0, y0)
    fns["6x6 LU solve (lineax)"] = compiled(
        lambda y: lx.linear_solve(
            lx.MatrixLinearOperator(A + 1e-9 * jnp.outer(y, y)),
            y,
            lx.AutoLinearSolver(well_posed=None),
            throw=False,
        ).value.sum()
    )
    times = interleaved({k: (c, (y0,)) for k, c in fns.items()}, reps=repeats)
    print(f"## per-evaluation cost (µs, min of {repeats}, interleaved)")
    for k, v in times.items():
        print(f"{k:34s} {1e6 * v / n_loop:8.2f}")
    return 0


# --- plot ----------------------------------------------------------------------------------

STYLE = {
    "Kvaerno5": ("C0", "o", "-"),
    "Kvaerno4": ("C1", "s", "-"),
    "Kvaerno3": ("C2", "^", "-"),
    "Kvaerno5-diffrax": ("C9", "D", "-."),
    "Tsit5": ("C3", "o", "--"),
    "Dopri5": ("C4", "s", "--"),
    "Dopri8": ("C5", "^", "--"),
    "Radau": ("C6", "o", ":"),
    "BDF": ("C7", "s", ":"),
    "LSODA": ("C8", "^", ":"),
}


def plot(out_dir, runs, refs, cases):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(cases)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.0), squeeze=False)
    for ax, case in zip(axes[0], cases):
        for s in STYLE:
            rr = [r for r in runs if r["case"] == case and r["solver"] == s and not math.isnan(r["error"])]
            if not rr:
                continue
            c, m, ls = STYLE[s]
            ax.loglog(
                [r["run_s"] for r in rr], [r["error"] for r in rr], color=c, marker=m, ls=ls, label=s, ms=4
            )
        ax.axhline(refs[case]["floor"], color="k", lw=0.8, ls="-.", label="ref. agreement")
        ax.set_title(case)
        ax.set_xlabel("run time after compile (s)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("max error of α, ÿ3, Md / signal range")
    axes[0][-1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    path = os.path.join(out_dir, "accuracy.png")
    fig.savefig(path + ".tmp.png", dpi=110)
    os.replace(path + ".tmp.png", path)
    print(f"\nwrote {path}")


if __name__ == "__main__":
    sys.exit(main())
