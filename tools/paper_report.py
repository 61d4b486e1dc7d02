"""How the paper study (tbsjax.studies.runs) should batch its runs: one jax.vmap call
against a loop over one jitted solve, side by side on the same members.

A vmapped diffrax solve steps all members in lockstep until the slowest finishes, so it
costs about B × max(steps); the loop costs Σ steps. The report's members differ ~10x
in steps (the paper's μ rattles, the damped contact settles), so the loop can win on a
CPU; a batch wins where a step of B members costs about one member's (accelerators).

    python tools/paper_report.py            # 4 members, 2 cycles each
    python tools/paper_report.py --cycles 4
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1] / "benchmarks"))  # benchmarks/_timing.py
import jax
from _timing import clock

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax.studies import runs as R


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=float, default=2.0)
    ap.add_argument("--samples", type=int, default=720)
    a = ap.parse_args()
    params = [R.paper_params(d, clearance_mm=r0) for d in ("damped", "elastic") for r0 in (0.07, 0.13)]
    labels = [f"{d}/{r0}" for d in ("damped", "elastic") for r0 in (0.07, 0.13)]
    print(
        f"{len(params)} members ({', '.join(labels)}), {a.cycles:g} cycles, {a.samples} samples, "
        f"{R.REPORT_SOLVER.name} rtol={R.REPORT_SOLVER.rtol:g}; {jax.devices()[0].platform}"
    )
    out = {}
    for batched in (False, True):
        # compile (and warm) first, then time a second call
        R.solve_batch(params, a.cycles, labels, samples=a.samples, batched=batched)
        t = clock()
        res = R.solve_batch(params, a.cycles, labels, samples=a.samples, batched=batched)
        out[batched] = (clock() - t, [c.steps for c in res], res)
    (t_loop, steps, loop_res), (t_vmap, _, vmap_res) = out[False], out[True]
    print(f"steps per member: {steps}  (sum {sum(steps)}, B x max {len(steps) * max(steps)})")
    print(f"loop  {t_loop:7.2f} s  ({1e6 * t_loop / sum(steps):.1f} us per member-step)")
    print(
        f"vmap  {t_vmap:7.2f} s  ({1e6 * t_vmap / (len(steps) * max(steps)):.1f} us per lockstep member-step)"
    )
    print(f"vmap / loop = {t_vmap / t_loop:.2f}")
    same = all(
        abs(x.obs["alpha"] - y.obs["alpha"]).max() < 1e-9
        for x, y in zip(loop_res, vmap_res)
        if "damped" in x.label
    )
    print(f"damped members agree between loop and vmap to 1e-9 rad: {same}")


if __name__ == "__main__":
    main()
