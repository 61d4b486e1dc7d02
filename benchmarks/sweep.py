"""Sweep throughput, measured side by side in one run (docs/sweeps.md).

    python benchmarks/sweep.py                      # 80 members (16 × 5), 1 cycle, Tsit5
    python benchmarks/sweep.py --cycles 2 --chunk-size 8

1. a Python loop of single jitted solves (tbsjax.solve_cycles, one member per call)
   against the sweep over the same members: the default pool (the pool, tbsjax/solve/_pool.py: --slots
   members stepped together, a finished member's slot refilled at once) and the
   lockstep vmapped solve (--chunk-size members per diffeqsolve) in grid order and in
   cost order (the lockstep cost: grid order mixes 60 rpm with 1500 rpm in a chunk);
2. the pool on 2 devices against 1 (CPU host devices forced with
   XLA_FLAGS=--xla_force_host_platform_device_count=N, set before jax is imported).

Compile times are excluded from the ratios and printed separately. CPU time per wall
second is printed too: on a shared machine it shows whether the second core was free.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clearance-mm", default="0.06:1.5:16")
    ap.add_argument("--rpm", default="60,75,183,429,1500")
    ap.add_argument(
        "--mu", type=float, default=3.5e7, help="contact damping (default: damped, settles at low speed)"
    )
    ap.add_argument("--cycles", type=int, default=1)
    ap.add_argument("--samples", type=int, default=90)
    ap.add_argument("--chunk-size", type=int, default=16, help="lockstep chunk (members per vmapped solve)")
    ap.add_argument(
        "--slots",
        type=int,
        default=None,
        help="pool: members stepped together per device (default: the sweep's)",
    )
    ap.add_argument(
        "--pool-chunk-size",
        type=int,
        default=None,
        help="pool: members per compiled call (default: the sweep's, 256)",
    )
    ap.add_argument("--solver", default="Tsit5")
    ap.add_argument("--tol", type=float, default=1e-6, help="rtol = atol")
    ap.add_argument("--devices", type=int, default=2, help="host devices to force for the sharding test")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds (best is kept)")
    ap.add_argument(
        "--batch-scaling",
        action="store_true",
        help="only measure CPU time per member-step against batch size (identical "
        "members, so no lockstep waste): what batching alone buys on this CPU",
    )
    return ap.parse_args(argv)


args = parse_args()
if "jax" in sys.modules:
    raise SystemExit("benchmarks/sweep.py must set XLA_FLAGS before jax is imported")
os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={args.devices}"
).strip()

import jax  # noqa: E402
import numpy as np  # noqa: E402

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
import tbsjax  # noqa: E402
from tbsjax.sweeps import SWEEP_OUTPUTS, expand_grid, member_fields, member_figures  # noqa: E402


def timed(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def batch_scaling():
    """CPU time per member-step of a vmapped solve of B identical members (1500 rpm, 0.13 mm)."""
    from tbsjax.sweeps import member_solve

    solver = tbsjax.SolverConfig(name=args.solver, rtol=args.tol, atol=args.tol)
    scene = tbsjax.Scene().replace(outputs=SWEEP_OUTPUTS)
    p = tbsjax.Params.paper(clearance_mm=0.13, rpm=1500, mu=args.mu)
    f = lambda pp: member_solve(
        pp,
        float(args.cycles),
        scene=scene,
        solver=solver,  # noqa: E731
        samples=args.samples,
    )["steps"]
    single = jax.jit(f)
    steps1 = int(single(p))
    print(
        f"{solver.name} rtol=atol={args.tol:g}, {args.cycles} cycle(s) at 1500 rpm, 0.13 mm: "
        f"{steps1} steps; best of 3, CPU time"
    )
    print(f"{'batch':>6s} {'us/member-step':>15s} {'single solve us/step':>21s} {'ratio':>6s}")
    for b in (2, 4, 8, 16, 64, 256):
        pb = jax.tree.map(lambda x: jax.numpy.broadcast_to(x, (b,)), p)
        batched = jax.jit(jax.vmap(f))
        steps = int(jax.block_until_ready(batched(pb)).max())
        best_b = best_1 = math.inf
        for _ in range(3):
            best_b = min(best_b, timed(lambda: jax.block_until_ready(batched(pb)))[2])
            best_1 = min(best_1, timed(lambda: jax.block_until_ready(single(p)))[2])
        per_b, per_1 = best_b / b / steps * 1e6, best_1 / steps1 * 1e6
        print(f"{b:6d} {per_b:15.2f} {per_1:21.2f} {per_1 / per_b:6.2f}", flush=True)


def main():
    if args.batch_scaling:
        return batch_scaling()
    solver = tbsjax.SolverConfig(name=args.solver, rtol=args.tol, atol=args.tol)
    base = tbsjax.Params.paper(mu=args.mu)
    grid = {"clearance_mm": args.clearance_mm, "rpm": args.rpm}
    run = dict(solver=solver, cycles=args.cycles, samples=args.samples)
    lockstep = dict(run, schedule="lockstep", chunk_size=args.chunk_size)
    pool = dict(run, schedule="pool", slots=args.slots, chunk_size=args.pool_chunk_size)
    names, values, shape = expand_grid(grid)
    fields = member_fields(base, names, values)
    m = len(values)
    devs = jax.devices()
    print(
        f"jax {jax.__version__}, {len(devs)} {devs[0].platform} devices, {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"grid clearance_mm={args.clearance_mm} x rpm={args.rpm}: {m} members, mu={args.mu:g}, "
        f"{solver.name} rtol=atol={args.tol:g}, {args.cycles} cycle(s), {args.samples} samples, "
        f"lockstep chunk {args.chunk_size}, pool slots {args.slots or 'auto'}"
    )

    # --- 1. Python loop of single jitted solves (compile once, then one call per member)
    scene = tbsjax.Scene().replace(outputs=SWEEP_OUTPUTS)
    # cycles compiled in, as the pool does (a constant: 15-20% faster than an argument)
    cyc = float(args.cycles)
    single = jax.jit(
        lambda p: member_figures(
            tbsjax.solve_cycles(p, cyc, scene=scene, solver=solver, samples=args.samples, adjoint="forward")
        )
    )
    members = [tbsjax.Params(**{k: v[i] for k, v in fields.items()}) for i in range(m)]
    t0 = time.perf_counter()
    single_c = single.lower(members[0]).compile()
    compile_single = time.perf_counter() - t0

    def loop():
        return [jax.block_until_ready(single_c(p)) for p in members]

    configs = [
        ("pool, cost order", "cost", devs[:1], pool),
        ("lockstep, grid order", "given", devs[:1], lockstep),
        ("lockstep, cost order", "cost", devs[:1], lockstep),
        (f"pool, cost order, {len(devs)} devices", "cost", devs, pool),
    ]
    compiles = [f"single solve {compile_single:.1f} s"]
    runs = {"Python loop of single jitted solves": loop}
    for label, order, devices, kw in configs:
        first = tbsjax.sweep(base, grid=grid, order=order, devices=devices, **kw)  # compiles
        compiles.append(f"{label}: {first.timing['compile_s']:.1f} s")
        runs[label] = lambda o=order, d=devices, kw=kw: tbsjax.sweep(
            base, grid=grid, order=o, devices=d, **kw
        )
    # Interleave the configurations and keep each one's fastest round: on a shared machine
    # the load changes from second to second, and the minimum is the least disturbed run.
    best = {k: (math.inf, math.inf, None) for k in runs}
    for _ in range(args.rounds):
        for label, fn in runs.items():
            out, wall, cpu = timed(fn)
            if wall < best[label][0]:
                best[label] = (wall, cpu, out)
    loop_out = best["Python loop of single jitted solves"][2]
    loop_steps = np.array([int(o["steps"]) for o in loop_out])
    loop_eta = np.array([float(o["eta_Md"]) for o in loop_out])
    # A batched implicit solve takes other step sequences than a single one (the fused
    # Kvaerno re-linearises every step under vmap instead of when its iteration slows,
    # see the fused Kvaerno, tbsjax/solve/_fused_kvaerno.py), so its members agree only to the tolerance's accuracy, and the
    # rattling members (high speed) are chaotic: their η_Md agrees only to ~5%.
    implicit = tbsjax.SolverConfig(name=args.solver).implicit
    steps_rtol, eta_rtol = (None, 0.1) if implicit else (0.02, 1e-6)
    for label, *_ in configs:
        r = best[label][2]
        if steps_rtol is not None:
            assert np.allclose(r.steps, loop_steps, rtol=steps_rtol), "sweep and loop disagree on steps"
        else:
            print(
                f"{label}: steps / loop's steps: median {np.median(r.steps / loop_steps):.3f}, "
                f"range {np.min(r.steps / loop_steps):.3f}-{np.max(r.steps / loop_steps):.3f}"
            )
        np.testing.assert_allclose(r.eta_Md, loop_eta, rtol=eta_rtol, equal_nan=True)

    total = loop_steps.sum()
    print(
        f"\nsteps per member: min {loop_steps.min()}, median {int(np.median(loop_steps))}, "
        f"max {loop_steps.max()} (sum {total}); failed: {int(np.sum(np.isnan(loop_eta)))}"
    )
    print("compile: " + "; ".join(compiles))
    print(f"best of {args.rounds} interleaved rounds:")
    print(
        f"{'run':44s} {'wall s':>7s} {'cpu s':>6s} {'cpu/wall':>8s} {'us/member-step':>14s} "
        f"{'lockstep eff.':>13s} {'speed-up':>8s}"
    )
    lw, lc, _ = best["Python loop of single jitted solves"]
    for label in runs:
        wall, cpu, r = best[label]
        eff = 1.0 if label.startswith("Python") else r.lockstep_efficiency
        print(
            f"{label:44s} {wall:7.2f} {cpu:6.2f} {cpu / wall:8.2f} {wall / total * 1e6:14.1f} "
            f"{eff:13.2f} {lw / wall:8.2f}"
        )
    p1, g, c1, p2 = (best[label] for label, *_ in configs)
    print(
        f"\npool vs Python loop: {lw / p1[0]:.2f}x wall, {lc / p1[1]:.2f}x cpu time "
        f"(efficiency {p1[2].lockstep_efficiency:.2f}, {p1[2].timing['slots']} slots)"
    )
    print(f"lockstep (cost order) vs Python loop: {lw / c1[0]:.2f}x wall, {lc / c1[1]:.2f}x cpu time")
    print(f"pool vs lockstep (cost order): {c1[0] / p1[0]:.2f}x wall, {c1[1] / p1[1]:.2f}x cpu time")
    print(
        f"lockstep: cost order vs grid order: {g[0] / c1[0]:.2f}x wall, {g[1] / c1[1]:.2f}x cpu time "
        f"(efficiency {c1[2].lockstep_efficiency:.2f} vs {g[2].lockstep_efficiency:.2f})"
    )
    print(f"{len(devs)} devices vs 1 (pool, cost order): {p1[0] / p2[0]:.2f}x wall")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
