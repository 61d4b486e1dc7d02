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
(tbsjax.equations.vector_field) with a jitted jacfwd Jacobian: what a user would pick
instead. Each scipy run is capped by --time-limit and reported as "timed out".

Tolerances are traced (solve_cycles(tolerances=...)), so each diffrax solver compiles
once for all tolerances and cases; the compile time is that of one simulate call.

Every case is measured over the FIRST cycle from the nominal start: at 429 rpm and
with the paper's near-elastic μ the quasi-steady cycle is not unique (impacts are
chaotic), so later cycles of two accurate solvers need not agree.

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
import time

import numpy as np

import tbsjax
import jax
import jax.numpy as jnp
from scipy.integrate import solve_ivp

from tbsjax.equations import state_scale, vector_field
from tbsjax.observe import observe
from tbsjax.solve import initial_y, solve_cycles, status_name

MU_DAMPED = 3.5e7  # impacts at 1 cm/s lose ~20% of their energy (docs/model.md)
SAMPLES = 360
SIGNALS = ("alpha", "y3_ddot", "Md")
SCENE = tbsjax.Scene(outputs=("theta1",) + SIGNALS)
BENCH_MAX_STEPS = 2_000_000  # large enough that no run in the grid stops on it

CASES = {
    "settled": ("damped (μ = 3.5e7), 75 rpm, 0.07 mm: the shaft settles into contact",
                dict(clearance_mm=0.07, rpm=75, mu=MU_DAMPED)),
    "impacts": ("damped (μ = 3.5e7), 429 rpm, 0.07 mm: impacts every cycle",
                dict(clearance_mm=0.07, rpm=429, mu=MU_DAMPED)),
    "rattling": ("paper's μ = 2 (near-elastic), 75 rpm, 0.07 mm: ~700 impacts per cycle",
                 dict(clearance_mm=0.07, rpm=75)),
    "stiff": ("stiff contact K = 1e11, damped (μ = 3.5e7), 75 rpm, 0.07 mm",
              dict(clearance_mm=0.07, rpm=75, mu=MU_DAMPED, K=1e11)),
    "large": ("large clearance 1.5 mm at 1500 rpm, damped (μ = 3.5e7)",
              dict(clearance_mm=1.5, rpm=1500, mu=MU_DAMPED)),
}

DIFFRAX = ("Kvaerno5", "Kvaerno4", "Kvaerno3", "Tsit5", "Dopri8", "Dopri5")
SCIPY = ("Radau", "BDF", "LSODA")
DEFAULT = tbsjax.SolverConfig().name
FULL_RTOLS = tuple(10.0 ** -k for k in range(3, 11))
# Low-order methods need very many steps at tight tolerances; the grid is thinned
# for them (a decade of rtol costs Kvaerno3 ~2.2x the steps, scipy's BDF/LSODA more).
RTOL_LIMIT = {"Kvaerno3": 1e-8, "Kvaerno4": 1e-9, "Radau": 1e-9, "BDF": 1e-8, "LSODA": 1e-9}
REF_RTOL = 1e-11


def case_params(case):
    return tbsjax.Params.paper(**CASES[case][1])


# --- diffrax -------------------------------------------------------------------------------

class DiffraxRunner:
    """One compiled solve per solver name; tolerances and parameters are traced."""

    def __init__(self, name):
        self.name = name
        self.cfg = tbsjax.SolverConfig(name=name, max_steps=BENCH_MAX_STEPS)
        fn = jax.jit(lambda p, tol: solve_cycles(p, 1.0, scene=SCENE, solver=self.cfg,
                                                  samples=SAMPLES, tolerances=tol))
        p = case_params("settled")
        t0 = time.perf_counter()
        self.compiled = fn.lower(p, jnp.array([1e-6, 1e-6])).compile()
        self.compile_s = time.perf_counter() - t0
        # one warm call (first-call allocations), not timed; later calls reuse it
        jax.block_until_ready(self.compiled(p, jnp.array([1e-3, 1e-3])))

    def run(self, p, rtol):
        tol = jnp.array([rtol, rtol])
        t0 = time.perf_counter()
        raw = jax.block_until_ready(self.compiled(p, tol))
        run_s = time.perf_counter() - t0
        return dict(signals={k: np.asarray(raw.observables[k]) for k in SIGNALS},
                    run_s=run_s, steps=int(raw.steps), rejected=int(raw.rejected_steps),
                    status=status_name(raw.status))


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
        t0 = time.perf_counter()
        self.rhs = rhs.lower(0.0, y0, p).compile()
        self.jac = jac.lower(0.0, y0, p).compile()
        self.compile_s = time.perf_counter() - t0
        self.obs = obs.lower(jnp.zeros(SAMPLES), jnp.zeros((SAMPLES, y0.size)), p).compile()

    def run(self, method, p, rtol, time_limit):
        y0 = np.asarray(initial_y(p, SCENE))
        T = float(p.period)
        ts = T * np.arange(SAMPLES) / SAMPLES
        atol = rtol * np.asarray(state_scale(SCENE, p))
        deadline = time.perf_counter() + time_limit

        def fun(t, y):
            if time.perf_counter() > deadline:
                raise _TimeUp
            return np.asarray(self.rhs(t, y, p))

        def jac(t, y):
            return np.asarray(self.jac(t, y, p))

        t0 = time.perf_counter()
        try:
            sol = solve_ivp(fun, (0.0, T), y0, method=method, t_eval=ts, rtol=rtol, atol=atol,
                            jac=jac, first_step=1e-5)
        except _TimeUp:
            return dict(signals=None, run_s=time.perf_counter() - t0, steps=None, rejected=None,
                        status="timed out")
        run_s = time.perf_counter() - t0
        if not sol.success or sol.y.shape[1] != SAMPLES:
            return dict(signals=None, run_s=run_s, steps=None, rejected=None,
                        status=f"failed: {sol.message}")
        out = self.obs(jnp.asarray(ts), jnp.asarray(sol.y.T), p)
        # solve_ivp does not report accepted/rejected steps; nfev and njev are what it has
        return dict(signals={k: np.asarray(out[k]) for k in SIGNALS}, run_s=run_s,
                    steps=None, rejected=None, nfev=int(sol.nfev), njev=int(sol.njev),
                    status="successful")


# --- errors and ratios ---------------------------------------------------------------------

def signal_errors(sig, ref):
    """max |x − x_ref| / range(x_ref) per signal (NaN when the run failed)."""
    if sig is None:
        return {k: float("nan") for k in SIGNALS}
    out = {}
    for k in SIGNALS:
        rng = float(np.ptp(ref[k]))
        out[k] = float(np.max(np.abs(sig[k] - ref[k])) / rng) if np.all(np.isfinite(sig[k])) \
            else float("nan")
    return out


def worst(errs):
    v = [errs[k] for k in SIGNALS]
    return float("nan") if any(math.isnan(x) for x in v) else max(v)


def cheapest_time(runs, solver, target):
    """Run time of the cheapest run of `solver` whose worst error is ≤ target."""
    times = [r["run_s"] for r in runs if r["solver"] == solver and not math.isnan(r["error"])
             and r["error"] <= target]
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
        rows.append(dict(
            case=case, target=target, default_s=d,
            scipy_best_over_default=(min([x for x in sci if x is not None]) / d
                                     if any(x is not None for x in sci) else None),
            scipy_reached=[s for s in SCIPY if t.get(s) is not None],
            fastest_diffrax=fastest, default_over_fastest=d / dfx[fastest],
            explicit_best_over_default=(min([x for x in expl.values() if x is not None]) / d
                                        if any(x is not None for x in expl.values()) else None),
        ))
    return rows


# --- main ----------------------------------------------------------------------------------

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 cases, 5 solvers, 3 tolerances")
    ap.add_argument("--cases", default=None, help="comma-separated subset of " + ",".join(CASES))
    ap.add_argument("--solvers", default=None, help="comma-separated subset of solvers")
    ap.add_argument("--time-limit", type=float, default=120.0, help="seconds per scipy run")
    ap.add_argument("--out-dir", default=os.path.join(os.path.dirname(__file__), "..", "docs"))
    ap.add_argument("--no-gradients", action="store_true")
    args = ap.parse_args(argv)

    if args.quick:
        cases = ["settled", "stiff"]
        solvers = ["Kvaerno5", "Kvaerno3", "Tsit5", "Dopri8", "Radau", "LSODA"]
        rtols = (1e-4, 1e-6, 1e-8)
        ref_rtol = 1e-10
        time_limit = min(args.time_limit, 30.0)
    else:
        cases = list(CASES)
        solvers = list(DIFFRAX + SCIPY)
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

    runs, refs = [], {}
    for case in cases:
        p = case_params(case)
        ref = runners["Kvaerno5"].run(p, ref_rtol)
        chk = runners["Dopri8"].run(p, ref_rtol)
        agree = signal_errors(chk["signals"], ref["signals"]) if ref["signals"] else None
        floor = worst(agree)
        refs[case] = dict(description=CASES[case][0], rtol=ref_rtol, kvaerno5=_strip(ref),
                          dopri8=_strip(chk), agreement=agree, floor=floor)
        print(f"\n## {case}: {CASES[case][0]}")
        print(f"reference Kvaerno5 rtol={ref_rtol:g}: {ref['steps']} steps, {ref['run_s']:.1f} s; "
              f"Dopri8: {chk['steps']} steps, {chk['run_s']:.1f} s; they agree to "
              + ", ".join(f"{k} {v:.1e}" for k, v in agree.items()))
        print(f"{'solver':9s} {'rtol':>7s} {'err_alpha':>9s} {'err_y3dd':>9s} {'err_Md':>9s} "
              f"{'run_s':>8s} {'steps':>8s} {'rejected':>8s} status")
        sys.stdout.flush()
        for s in solvers:
            for rtol in rtols:
                if rtol < RTOL_LIMIT.get(s, 0.0):
                    continue
                if s in DIFFRAX:
                    r = runners[s].run(p, rtol)
                else:
                    r = runners["scipy"].run(s, p, rtol, time_limit)
                errs = signal_errors(r["signals"], ref["signals"])
                row = dict(case=case, solver=s, rtol=rtol, errors=errs, error=worst(errs),
                           **{k: v for k, v in r.items() if k != "signals"})
                runs.append(row)
                steps = "-" if r["steps"] is None else str(r["steps"])
                rej = "-" if r["rejected"] is None else str(r["rejected"])
                if r.get("nfev") is not None:
                    steps, rej = f"f{r['nfev']}", f"J{r['njev']}"
                print(f"{s:9s} {rtol:7.0e} {errs['alpha']:9.1e} {errs['y3_ddot']:9.1e} "
                      f"{errs['Md']:9.1e} {r['run_s']:8.3f} {steps:>8s} {rej:>8s} {r['status']}")
                sys.stdout.flush()
                _save(args.out_dir, runs, refs, compile_s, None, None)
                if r["status"] == "timed out":
                    break  # tighter tolerances only take longer

    ratios = []
    print("\n## equal accuracy: time of the cheapest run reaching the error level (worst of "
          "α, ÿ3, Md), ratios to the default " + DEFAULT)
    for case in cases:
        for row in equal_accuracy_ratios(runs, case, (1e-2, 1e-3, 1e-4, 1e-5), refs[case]["floor"]):
            ratios.append(row)
            print(_fmt_ratio(row))
    grads = None if args.no_gradients else gradient_cost()
    _save(args.out_dir, runs, refs, compile_s, ratios, grads)
    plot(args.out_dir, runs, refs, cases)
    return 0


def _strip(r):
    return {k: v for k, v in r.items() if k != "signals"}


def _fmt_ratio(row):
    if row.get("default_s") is None:
        return f"{row['case']:9s} err≤{row['target']:.0e}: default does not reach it"
    f = lambda x: "n/a" if x is None else f"{x:.2f}"
    return (f"{row['case']:9s} err≤{row['target']:.0e}: default {row['default_s']:.3f} s; "
            f"best scipy/default {f(row['scipy_best_over_default'])} "
            f"(reached: {','.join(row['scipy_reached']) or 'none'}); "
            f"default/fastest diffrax ({row['fastest_diffrax']}) {f(row['default_over_fastest'])}; "
            f"best explicit/default {f(row['explicit_best_over_default'])}")


def _save(out_dir, runs, refs, compile_s, ratios, grads):
    path = os.path.join(out_dir, "accuracy.json")
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(dict(runs=runs, references=refs, compile_s=compile_s, ratios=ratios,
                       gradients=grads), fh, indent=1, default=float)
    os.replace(tmp, path)


# --- gradient cost -------------------------------------------------------------------------

def gradient_cost(case="settled", rtol=1e-6, repeats=3):
    """Time of ∂loss/∂(log K, log μ) over one cycle, reverse and forward mode, against
    the forward solve with the same solver (default) and tolerance."""
    p0 = case_params(case)
    cfg = tbsjax.SolverConfig(rtol=rtol, atol=rtol)
    target = solve_cycles(p0.replace(K=1.2 * p0.K, mu=0.8 * p0.mu), 1.0, scene=SCENE,
                          solver=cfg, samples=SAMPLES)
    scale = {k: float(np.ptp(np.asarray(target.observables[k]))) for k in SIGNALS}

    def loss(theta, adjoint):
        p = p0.replace(K=jnp.exp(theta[0]), mu=jnp.exp(theta[1]))
        sol = solve_cycles(p, 1.0, scene=SCENE, solver=cfg, samples=SAMPLES, adjoint=adjoint)
        return sum(jnp.mean(((sol.observables[k] - target.observables[k]) / scale[k]) ** 2)
                   for k in SIGNALS)

    theta = jnp.log(jnp.array([p0.K, p0.mu]))
    fns = {
        "forward solve": jax.jit(lambda th: loss(th, "recursive")),
        "reverse (checkpointed)": jax.jit(jax.value_and_grad(lambda th: loss(th, "recursive"))),
        "forward mode": jax.jit(lambda th: (loss(th, "forward"),
                                            jax.jacfwd(lambda x: loss(x, "forward"))(th))),
    }
    out = {}
    for name, fn in fns.items():
        t0 = time.perf_counter()
        c = fn.lower(theta).compile()
        comp = time.perf_counter() - t0
        val = jax.block_until_ready(c(theta))
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            val = jax.block_until_ready(c(theta))
            ts.append(time.perf_counter() - t0)
        out[name] = dict(compile_s=comp, run_s=min(ts),
                         grad=None if name == "forward solve" else np.asarray(val[1]).tolist())
    base = out["forward solve"]["run_s"]
    print(f"\n## gradient cost ({case}, {DEFAULT}, rtol=atol={rtol:g}, 1 cycle, "
          f"loss over α, ÿ3, Md; min of {repeats})")
    for name, r in out.items():
        r["ratio"] = r["run_s"] / base
        g = "" if r["grad"] is None else f"  dL/dlog(K, mu) = {r['grad'][0]:+.4e}, {r['grad'][1]:+.4e}"
        print(f"{name:24s} run {r['run_s']:.3f} s  ratio {r['ratio']:.2f}  compile {r['compile_s']:.1f} s{g}")
    return out


# --- plot ----------------------------------------------------------------------------------

STYLE = {"Kvaerno5": ("C0", "o", "-"), "Kvaerno4": ("C1", "s", "-"), "Kvaerno3": ("C2", "^", "-"),
         "Tsit5": ("C3", "o", "--"), "Dopri5": ("C4", "s", "--"), "Dopri8": ("C5", "^", "--"),
         "Radau": ("C6", "o", ":"), "BDF": ("C7", "s", ":"), "LSODA": ("C8", "^", ":")}


def plot(out_dir, runs, refs, cases):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(cases)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.0), squeeze=False)
    for ax, case in zip(axes[0], cases):
        for s in STYLE:
            rr = [r for r in runs if r["case"] == case and r["solver"] == s
                  and not math.isnan(r["error"])]
            if not rr:
                continue
            c, m, ls = STYLE[s]
            ax.loglog([r["run_s"] for r in rr], [r["error"] for r in rr], color=c, marker=m,
                      ls=ls, label=s, ms=4)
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
