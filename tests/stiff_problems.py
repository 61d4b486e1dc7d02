"""Hairer & Wanner's stiff test set: FusedKvaerno against diffrax's Kvaerno5 and scipy's Radau.

Problems (Hairer & Wanner, Solving ODEs II, §IV.10, and the Bari/CWI test set):

* VDPOL  Van der Pol, y1' = y2, y2' = ((1 − y1²) y2 − y1)/ε, ε = 1e-3, y(0) = (2, −0.66), t ∈ [0, 2]
* ROBER  Robertson's chemical kinetics (3 states), y(0) = (1, 0, 0), t ∈ [0, 40]
* HIRES  plant physiology (8 states), t ∈ [0, 321.8122]
* OREGO  the Oregonator (3 states), y(0) = (1, 2, 3), t ∈ [0, 360]

Each problem is solved by

* ``fused``   tbsjax.solve.FusedKvaerno (order 5; diffrax's Kvaerno5 tableau),
* ``kvaerno5`` diffrax.Kvaerno5() as shipped (its default VeryChord root finder),
* ``radau``   scipy.integrate.solve_ivp(method="Radau") with a jitted jacfwd Jacobian,

the two diffrax solvers under the same diffrax.PIDController (diffrax's default
coefficients), at rtol ∈ {1e-4, 1e-6, 1e-8} and atol = rtol × the problem's atol scale.
The reference is scipy Radau at rtol 1e-12 (atol 1e-12 × scale), stepped to each save
time exactly. Errors: |y − y_ref| at
t1, and the largest over 101 evenly spaced save times (read by dense output, so it
includes the interpolation error inside steps), the largest over the components, each
component divided by its largest |y_ref| over the interval.

Times: the best of --rounds runs after compile, this process's CPU seconds (wall
seconds beside them), the solvers run in turn within each round so load hits all alike;
scipy's one run. Tolerances are traced, so each (problem, solver) compiles once.
Ratios are printed side by side from the same run: on a shared machine compare those,
not absolute times.

Usage:
    python tests/stiff_problems.py                       # all four problems, ~3-6 min loaded
    python tests/stiff_problems.py --problems VDPOL,ROBER --rtols 1e-6
    python tests/stiff_problems.py --json /tmp/stiff.json
The functions here (PROBLEMS, reference, solve) are also what tests/test_esdirk.py uses.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Problem:
    name: str
    y0: tuple
    t1: float
    atol_scale: float  # atol = rtol × atol_scale (the smallest component's size)

    def f(self, t, y, args):
        return _FIELDS[self.name](t, y)


def _vdpol(t, y):
    import jax.numpy as jnp

    eps = 1e-3
    return jnp.stack([y[1], ((1.0 - y[0] ** 2) * y[1] - y[0]) / eps])


def _rober(t, y):
    import jax.numpy as jnp

    a = 0.04 * y[0]
    b = 1e4 * y[1] * y[2]
    c = 3e7 * y[1] ** 2
    return jnp.stack([-a + b, a - b - c, c])


def _hires(t, y):
    import jax.numpy as jnp

    y1, y2, y3, y4, y5, y6, y7, y8 = (y[i] for i in range(8))
    f7 = 280.0 * y6 * y8 - 1.81 * y7
    return jnp.stack(
        [
            -1.71 * y1 + 0.43 * y2 + 8.32 * y3 + 0.0007,
            1.71 * y1 - 8.75 * y2,
            -10.03 * y3 + 0.43 * y4 + 0.035 * y5,
            8.32 * y2 + 1.71 * y3 - 1.12 * y4,
            -1.745 * y5 + 0.43 * y6 + 0.43 * y7,
            -280.0 * y6 * y8 + 0.69 * y4 + 1.71 * y5 - 0.43 * y6 + 0.69 * y7,
            f7,
            -f7,
        ]
    )


def _orego(t, y):
    import jax.numpy as jnp

    return jnp.stack(
        [
            77.27 * (y[1] + y[0] * (1.0 - 8.375e-6 * y[0] - y[1])),
            (y[2] - (1.0 + y[0]) * y[1]) / 77.27,
            0.161 * (y[0] - y[2]),
        ]
    )


_FIELDS = {"VDPOL": _vdpol, "ROBER": _rober, "HIRES": _hires, "OREGO": _orego}
PROBLEMS = {
    "VDPOL": Problem("VDPOL", (2.0, -0.66), 2.0, 1.0),
    "ROBER": Problem("ROBER", (1.0, 0.0, 0.0), 40.0, 1e-4),
    "HIRES": Problem("HIRES", (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0057), 321.8122, 1e-3),
    "OREGO": Problem("OREGO", (1.0, 2.0, 3.0), 360.0, 1.0),
}
SOLVERS = ("fused", "kvaerno5")
REF_RTOL = 1e-12


def save_times(problem: Problem, n: int = 101) -> np.ndarray:
    return np.linspace(0.0, problem.t1, n)


def _scipy_field(problem: Problem):
    import jax

    f = jax.jit(lambda t, y: problem.f(t, y, None))
    jac = jax.jit(jax.jacfwd(lambda t, y: problem.f(t, y, None), argnums=1))
    y0 = np.asarray(problem.y0, float)
    f(0.0, y0), jac(0.0, y0)  # compile outside any timing
    return (lambda t, y: np.asarray(f(t, y))), (lambda t, y: np.asarray(jac(t, y)))


def radau(problem: Problem, rtol: float, ts: np.ndarray):
    """scipy Radau over [0, t1], read at `ts` by its dense output (as diffrax's SaveAt(ts)
    reads its solvers'): (ys (N, n), accepted steps, CPU s)."""
    from scipy.integrate import solve_ivp

    f, jac = _scipy_field(problem)
    t0 = time.process_time()
    sol = solve_ivp(
        f,
        (0.0, problem.t1),
        np.asarray(problem.y0, float),
        method="Radau",
        dense_output=True,
        rtol=rtol,
        atol=rtol * problem.atol_scale,
        jac=jac,
    )
    ys = sol.sol(ts).T
    cpu = time.process_time() - t0
    assert sol.success, sol.message
    return ys, len(sol.t) - 1, cpu


_REFS: dict = {}


def reference(problem: Problem, ts: np.ndarray | None = None) -> np.ndarray:
    """y at `ts` (default save_times) by scipy Radau at rtol 1e-12, stepping to each save
    time exactly (no interpolation error), cached per process."""
    from scipy.integrate import solve_ivp

    ts = save_times(problem) if ts is None else ts
    key = (problem.name, ts.tobytes())
    if key not in _REFS:
        f, jac = _scipy_field(problem)
        y = np.asarray(problem.y0, float)
        out = [y]
        for a, b in zip(ts[:-1], ts[1:]):
            sol = solve_ivp(
                f, (a, b), y, method="Radau", rtol=REF_RTOL, atol=REF_RTOL * problem.atol_scale, jac=jac
            )
            assert sol.success, sol.message
            y = sol.y[:, -1]
            out.append(y)
        _REFS[key] = np.asarray(out)
    return _REFS[key]


def error(ys, ref, *, end: bool = False) -> float:
    """Largest |y − y_ref| over the save times (or at t1 alone with `end`) and the
    components, each component divided by its largest |y_ref| over the interval."""
    scale = np.max(np.abs(ref), axis=0)
    e = np.abs(np.asarray(ys) - ref) / scale
    return float(np.max(e[-1] if end else e))


def make_solve(
    problem: Problem, solver: str, ts: np.ndarray, *, max_steps: int = 200_000, saveat_state: bool = False
):
    """A jitted rtol -> diffrax Solution of `problem` with `solver` ('fused' or 'kvaerno5')."""
    import diffrax
    import jax
    import jax.numpy as jnp

    from tbsjax.solve import FusedKvaerno

    y0 = jnp.asarray(problem.y0, jnp.float64)
    term = diffrax.ODETerm(problem.f)

    def run(rtol):
        atol = rtol * problem.atol_scale
        stepper = FusedKvaerno(rtol=rtol, atol=atol) if solver == "fused" else diffrax.Kvaerno5()
        return diffrax.diffeqsolve(
            term,
            stepper,
            0.0,
            problem.t1,
            1e-6,
            y0,
            saveat=diffrax.SaveAt(ts=jnp.asarray(ts), solver_state=saveat_state),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
            max_steps=max_steps,
            throw=False,
        )

    return jax.jit(run)


def solve(problem: Problem, solver: str, rtol: float, ts: np.ndarray | None = None):
    """(ys, steps, rejected, ok) of one solve (compiles on first use per problem/solver)."""
    ts = save_times(problem) if ts is None else ts
    sol = make_solve(problem, solver, ts)(rtol)
    return (np.asarray(sol.ys), int(sol.stats["num_steps"]), int(sol.stats["num_rejected_steps"]), _ok(sol))


def _ok(sol) -> bool:
    import diffrax

    return bool(sol.result == diffrax.RESULTS.successful)


def run_benchmark(problems, rtols, rounds: int) -> list[dict]:
    import jax

    rows = []
    for name in problems:
        prob = PROBLEMS[name]
        ts = save_times(prob)
        ref = reference(prob, ts)
        fns, compile_s = {}, {}
        for s in SOLVERS:
            t0 = time.perf_counter()
            fns[s] = make_solve(prob, s, ts).lower(rtols[0]).compile()
            compile_s[s] = time.perf_counter() - t0
        for rtol in rtols:
            out = {s: jax.block_until_ready(fns[s](rtol)) for s in SOLVERS}
            cpu = {s: [] for s in SOLVERS}
            wall = {s: [] for s in SOLVERS}
            for _ in range(rounds):
                for s in SOLVERS:
                    c0, w0 = time.process_time(), time.perf_counter()
                    jax.block_until_ready(fns[s](rtol))
                    cpu[s].append(time.process_time() - c0)
                    wall[s].append(time.perf_counter() - w0)
            for s in SOLVERS:
                sol = out[s]
                rows.append(
                    dict(
                        problem=name,
                        solver=s,
                        rtol=rtol,
                        ok=_ok(sol),
                        steps=int(sol.stats["num_steps"]),
                        rejected=int(sol.stats["num_rejected_steps"]),
                        error=error(sol.ys, ref),
                        error_end=error(sol.ys, ref, end=True),
                        cpu_s=min(cpu[s]),
                        wall_s=min(wall[s]),
                        compile_s=compile_s[s],
                    )
                )
            ys, steps, cpu_r = radau(prob, rtol, ts)
            rows.append(
                dict(
                    problem=name,
                    solver="radau",
                    rtol=rtol,
                    ok=True,
                    steps=steps,
                    rejected=None,
                    error=error(ys, ref),
                    error_end=error(ys, ref, end=True),
                    cpu_s=cpu_r,
                    wall_s=None,
                    compile_s=None,
                )
            )
    return rows


def table(rows) -> str:
    lines = [
        "| problem | rtol | solver | steps (rej.) | error at t1 | error, dense | CPU s "
        "| vs fused: steps | error at t1 | CPU |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    by = {(r["problem"], r["rtol"], r["solver"]): r for r in rows}
    for r in rows:
        f = by[(r["problem"], r["rtol"], "fused")]
        rej = "" if r["rejected"] is None else f" ({r['rejected']})"
        ok = "" if r["ok"] else " FAILED"
        lines.append(
            f"| {r['problem']} | {r['rtol']:.0e} | {r['solver']}{ok} | {r['steps']}{rej} | "
            f"{r['error_end']:.1e} | {r['error']:.1e} | {r['cpu_s']:.4f} | "
            f"{r['steps'] / f['steps']:.1f}× | {r['error_end'] / max(f['error_end'], 1e-300):.2g}× | "
            f"{r['cpu_s'] / f['cpu_s']:.1f}× |"
        )
    return "\n".join(lines)


def main(argv=None):
    import tbsjax

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    ap.add_argument("--rtols", default="1e-4,1e-6,1e-8")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", default=None, help="write the rows here")
    a = ap.parse_args(argv)
    tbsjax.configure()
    rows = run_benchmark(a.problems.split(","), [float(x) for x in a.rtols.split(",")], a.rounds)
    print(table(rows))
    print(
        "(steps: diffrax num_steps incl. rejected, Radau accepted steps; CPU: best of "
        "rounds, this process; ratios are per row against fused.)"
    )
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
