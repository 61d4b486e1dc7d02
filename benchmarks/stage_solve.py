"""Per-step cost of the implicit stage solve, side by side in one process (docs/accuracy.md).

    python benchmarks/stage_solve.py                       # settled, impacts, stiff at rtol 1e-6
    python benchmarks/stage_solve.py --cases settled --rtol 1e-7

For each case, one crank cycle from the nominal start with the default fused Kvaerno5
(tbsjax.solve.FusedKvaerno), diffrax's own Kvaerno5 with the optimistix Newton root
finder (newton="newton") and Tsit5, all with the project's PID controller and the
forward-mode adjoint (primal runs, as simulate uses): wall time (best of --repeats,
interleaved), steps, µs per step, and for the fused solver the Newton iterations and
Jacobian evaluations per accepted step (from its solver state).
"""

from __future__ import annotations

import argparse

import diffrax
import jax
from _timing import interleaved

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from accuracy import CASES, case_params  # the study's cases (benchmarks/accuracy.py)

import tbsjax
from tbsjax.model import state_scale, vector_field
from tbsjax.solve import initial_y, make_solver

SOLVERS = {
    "Kvaerno5 (fused)": dict(),
    "Kvaerno5 (diffrax Newton)": dict(newton="newton"),
    "Tsit5": dict(name="Tsit5"),
}


def compiled_solve(cfg, p, scene, rtol):
    atol = rtol * state_scale(scene, p)
    solver = make_solver(cfg, rtol, atol, reverse=False)
    controller = diffrax.PIDController(rtol=rtol, atol=atol, pcoeff=cfg.pcoeff, icoeff=cfg.icoeff)

    def solve(pp):
        return diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field),
            solver,
            0.0,
            pp.period,
            cfg.dt0,
            initial_y(pp, scene),
            (pp, scene),
            saveat=diffrax.SaveAt(t1=True, solver_state=True),
            stepsize_controller=controller,
            max_steps=1_000_000,
            adjoint=diffrax.ForwardMode(),
            throw=False,
        )

    return jax.jit(solve).lower(p).compile()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="settled,impacts,stiff")
    ap.add_argument("--rtol", type=float, default=1e-6, help="rtol = atol")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    scene = tbsjax.Scene()
    print(f"jax {jax.__version__}; rtol = atol = {args.rtol:g}; best of {args.repeats} interleaved")
    print(
        f"{'case':8s} {'solver':26s} {'wall s':>8s} {'steps':>7s} {'rejected':>8s} {'us/step':>8s} "
        f"{'iters/acc':>9s} {'jac/acc':>8s}"
    )
    for case in args.cases.split(","):
        if case not in CASES:
            ap.error(f"unknown case {case!r}; one of {', '.join(CASES)}")
        p = case_params(case)
        runs = {
            label: compiled_solve(tbsjax.SolverConfig(**kw), p, scene, args.rtol)
            for label, kw in SOLVERS.items()
        }
        best, sols = interleaved(
            {label: (fn, (p,)) for label, fn in runs.items()}, reps=args.repeats, outputs=True
        )
        for label, sol in sols.items():
            n = int(sol.stats["num_steps"])
            acc = int(sol.stats["num_accepted_steps"])
            st = sol.solver_state
            extra = ""
            if hasattr(st, "iterations"):
                extra = f"{int(st.iterations) / acc:9.2f} {int(st.jacobians) / acc:8.3f}"
            print(
                f"{case:8s} {label:26s} {best[label]:8.3f} {n:7d} {n - acc:8d} "
                f"{1e6 * best[label] / n:8.1f} {extra}",
                flush=True,
            )
        f, d = best["Kvaerno5 (fused)"], best["Kvaerno5 (diffrax Newton)"]
        print(
            f"{case:8s} fused vs diffrax Kvaerno5: {d / f:.2f}x faster; vs Tsit5: "
            f"{f / best['Tsit5']:.2f}x its time"
        )


if __name__ == "__main__":
    main()
