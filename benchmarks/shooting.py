"""Period-N orbits by multiple shooting on the record that repeats every two revolutions
(data/qs_130um_429rpm, 0.13 mm, 429 rpm) at its generator's truth (K 2e9, μ 7.83e7).

Prints, side by side in one run:

* shooting (tbsjax.periodic.shooting_orbit, two one-revolution segments) from 20 and
  from 60 revolutions settled after the centred start: status, residual history,
  iterations, Floquet multipliers, wall time;
* the revolution map's own noise at the orbit: ‖P(s + ε e_1) − P(s)‖∞ (scaled) for
  ε = 1e-10, 1e-8, 1e-6, at the fit's tolerance (Tsit5 1e-7) and at 1e-9 — the floor
  below which no orbit solver can close the segments;
* the orbit's closure under an independent tight solve (Dopri8 1e-11);
* how well the record follows the orbit: χ²/n of the record against the orbit on each
  of its two branches (the record's first revolution may be either), against the
  motion settled 48 revolutions (the generator's own recipe), through the record's
  sensor chain (identify's periodic record model).

    python benchmarks/shooting.py            # ~2 min on 2 cores
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import SolverConfig
from tbsjax.identify import coords, read_trace
from tbsjax.identify.fitting import quasi_steady_problem
from tbsjax.model import state_scale
from tbsjax.periodic import revolution_map, shooting_orbit
from tbsjax.solve import initial_y

RECORD = Path(__file__).resolve().parents[1] / "data" / "qs_130um_429rpm.csv"
TRUTH = (2e9, 7.83e7)
TIGHT = SolverConfig(name="Dopri8", rtol=1e-11, atol=1e-11, max_steps=2_000_000)


def main() -> None:
    tbsjax.configure()
    model = quasi_steady_problem([read_trace(RECORD)], max_period=2).models[0]
    z = np.asarray(coords.from_physical(*TRUTH), float)
    p, scene, solver = model._params(z), model.cfg.scene, model.cfg.solver
    scale = np.asarray(state_scale(scene, p))
    print(f"record {RECORD.name}: {model.reason}")
    print(f"truth K {TRUTH[0]:.3g}, mu {TRUTH[1]:.3g}; fit solver {solver.name} {solver.rtol:g}\n")

    print("shooting, period 2 (tol 1e-3, accepted at 1e-2):")
    orbit = None
    for settle in (20, 60):
        t0 = time.perf_counter()
        o = shooting_orbit(
            p, period=2, scene=scene, solver=solver, settle_cycles=settle, tol=1e-3, max_iter=30
        )
        wall = time.perf_counter() - t0
        hist = np.log10(o.history[: int(o.iterations) + 1])
        print(
            f"  from {settle:2d} settled revolutions: {o.status_name}, residual {float(o.residual):.2e} "
            f"after {int(o.iterations)} iterations ({wall:.1f} s incl. compile), |m| "
            f"{np.round(np.abs(o.multipliers[:3]), 3)}; log10 residual {np.round(hist, 2)}"
        )
        if o.status_name in ("successful", "unstable"):
            orbit = o
    if orbit is None:
        print("no orbit found")
        return

    print("\nthe revolution map's noise at the orbit (scaled, max norm):")
    for rtol in (solver.rtol, 1e-9):
        s = dataclasses.replace(solver, rtol=rtol, atol=rtol)
        f = jax.jit(lambda y, s=s: revolution_map(p, y, scene=scene, solver=s)[0])
        base = np.asarray(f(orbit.states[0]))
        moves = [
            float(
                np.max(
                    np.abs(
                        (np.asarray(f(orbit.states[0] + e * scale * np.eye(len(scale))[0])) - base) / scale
                    )
                )
            )
            for e in (1e-10, 1e-8, 1e-6)
        ]
        print(f"  {s.name} {rtol:g}: eps 1e-10, 1e-8, 1e-6 move P by " + ", ".join(f"{m:.1e}" for m in moves))

    tight = jax.jit(lambda y: revolution_map(p, y, scene=scene, solver=TIGHT)[0])
    c = [
        float(np.max(np.abs((np.asarray(tight(orbit.states[i])) - orbit.states[1 - i]) / scale)))
        for i in (0, 1)
    ]
    gap = float(np.max(np.abs((orbit.states[1] - orbit.states[0]) / scale)))
    print(f"\nclosure under Dopri8 1e-11: {c[0]:.1e}, {c[1]:.1e}; |s1 − s0| = {gap:.1f} (a genuine period 2)")

    used = model.used()

    def chi2(y):
        obs, _, _ = model._sample(model.steady.base, model._zs(z), jnp.asarray(y), model.steady.save_ts)
        r = model._weighted(obs, z)[used]
        return float(np.sum(r**2) / used.sum())

    print("\nthe record against the model (chi2/n, sensor chain included):")
    for k in (0, 1):
        print(f"  period-2 orbit, branch {k}: {chi2(orbit.states[k]):.3f}")
    y = np.asarray(initial_y(p, scene))
    y = model._settled(z, y, 48)
    for k in (0, 1):
        print(f"  settled {48 + k} revolutions: {chi2(y):.3f}")
        y = model._settled(z, y, 1)


if __name__ == "__main__":
    main()
