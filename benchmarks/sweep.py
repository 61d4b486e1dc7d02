"""Sweeps: throughput, on Dask, and the steady sweep, one subcommand each (docs/sweeps.md).

    python benchmarks/sweep.py throughput --rounds 5    # loop vs pool vs lockstep; 2 devices vs 1
    python benchmarks/sweep.py cluster --rounds 3       # in-process vs 1 and 2 Dask workers
    python benchmarks/sweep.py steady speed             # steady='periodic' against settling
    python benchmarks/sweep.py steady diagram --mu 3.5e7 --out /tmp/bif_damped.npz

``python benchmarks/sweep.py SUBCOMMAND --help`` says what each measures. The bodies of
``throughput`` and ``steady`` are in benchmarks/_sweep.py; ``cluster``'s is here (its
worker probes must be pickled by value, from this script's ``__main__``).
"""

from __future__ import annotations

import logging
import os
import sys

from _cli import subcommands
from _timing import clock, cpu_clock, timed

THROUGHPUT = """Sweep throughput, measured side by side in one run (docs/sweeps.md).

    python benchmarks/sweep.py throughput           # 80 members (16 × 5), 1 cycle, Tsit5
    python benchmarks/sweep.py throughput --cycles 2 --chunk-size 8

1. a Python loop of single jitted solves (tbsjax.solve_cycles, one member per call)
   against the sweep over the same members: the default pool (the pool, tbsjax/solve/_pool.py: --slots
   members stepped together, a finished member's slot refilled at once) and the
   lockstep vmapped solve (--chunk-size members per diffeqsolve) in grid order and in
   cost order (the lockstep cost: grid order mixes 60 rpm with 1500 rpm in a chunk);
2. the pool on 2 devices against 1 (CPU host devices forced with
   XLA_FLAGS=--xla_force_host_platform_device_count=N, set before jax is imported).

Compile times are excluded from the ratios and printed separately. CPU time per wall
second is printed too: on a shared machine it shows whether the second core was free."""

CLUSTER = """Sweeps on Dask, measured side by side in one run (docs/sweeps.md).

    python benchmarks/sweep.py cluster                 # 160 members, Tsit5 1e-6, 3 cycles
    python benchmarks/sweep.py cluster --chunk-size 8 --rounds 3

On the same members and chunks, best of --rounds interleaved rounds (compiles done
before timing, each worker warmed by a first sweep):

1. the in-process sweep (no Dask);
2. a LocalCluster of 1 worker process;
3. a LocalCluster of 2 worker processes.

Prints wall seconds and CPU seconds of every worker (its process time, read in the
worker before and after the sweep): on a machine shared with other jobs the wall ratio
2-vs-1 measures what the machine gave, and the CPU-time ratio (1 worker's CPU s over
the busier of the 2 workers' CPU s) what the engine would give with two free cores.
The scheduling overhead per chunk is (1-worker wall − in-process wall) / chunks, and
the round trip of an empty Dask task is printed beside it."""

STEADY = """The steady sweep (sweep steady='periodic') against settling, and the bifurcation
diagram (docs/sweeps.md). Public API only.

    python benchmarks/sweep.py steady speed      # 2 clearances x 8 speeds: vs settling 8 cycles
    python benchmarks/sweep.py steady near       # |m| >= 0.8 (near a period doubling): vs
                                                 # settling to the same accuracy
    python benchmarks/sweep.py steady diagram --mu 3.5e7 --out /tmp/bif_damped.npz
    python benchmarks/sweep.py steady plot /tmp/bif_damped.npz /tmp/bif_paper.npz \
        --png docs/figures/bifurcation.png

speed: 0.07 and 0.13 mm x 60-240 rpm (8 speeds), mu = 3.5e7, Tsit5 1e-6 (the periodic
default solver), 90 samples. First each command once through the CLI in a fresh process
(wall time of the whole run: start, persistent-cache loads, solve, files), then both
in this process, compiles done, best of --rounds interleaved rounds; the figures'
differences on the members reported periodic; the paths the members took; and the cost
of one batched fixed-point step (a sensitivity revolution of every member, the core of
periodic_orbit_fixed) against a settled revolution in the pool.
near: 0.07 mm x 342, 342.1, 342.4, 342.5 rpm (|m|max 0.88-0.965, below the period
doubling at ~343 rpm; at 342.2-342.3 the centred start settles on another attractor):
reference orbits by tbsjax.periodic_orbit at Tsit5 1e-9 observed by solve_cycles; the
steady sweep's error and time; the revolutions settling needs for the same error and
the time of that settling sweep."""


def parse_args(argv=None):
    ap, add = subcommands(__doc__)

    t = add("throughput", THROUGHPUT)
    t.add_argument("--clearance-mm", default="0.06:1.5:16")
    t.add_argument("--rpm", default="60,75,183,429,1500")
    t.add_argument(
        "--mu", type=float, default=3.5e7, help="contact damping (default: damped, settles at low speed)"
    )
    t.add_argument("--cycles", type=int, default=1)
    t.add_argument("--samples", type=int, default=90)
    t.add_argument("--chunk-size", type=int, default=16, help="lockstep chunk (members per vmapped solve)")
    t.add_argument(
        "--slots",
        type=int,
        default=None,
        help="pool: members stepped together per device (default: the sweep's)",
    )
    t.add_argument(
        "--pool-chunk-size",
        type=int,
        default=None,
        help="pool: members per compiled call (default: the sweep's, 256)",
    )
    t.add_argument("--solver", default="Tsit5")
    t.add_argument("--tol", type=float, default=1e-6, help="rtol = atol")
    t.add_argument("--devices", type=int, default=2, help="host devices to force for the sharding test")
    t.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds (best is kept)")
    t.add_argument(
        "--batch-scaling",
        action="store_true",
        help="only measure CPU time per member-step against batch size (identical "
        "members, so no lockstep waste): what batching alone buys on this CPU",
    )
    c = add("cluster", CLUSTER)
    c.add_argument("--clearance-mm", default="0.06:1.5:16")
    c.add_argument("--rpm", default="60:1500:10", help="with the default clearances: 160 members")
    c.add_argument("--mu", type=float, default=3.5e7)
    c.add_argument("--cycles", type=int, default=3)
    c.add_argument("--samples", type=int, default=90)
    c.add_argument("--chunk-size", type=int, default=16)
    c.add_argument("--tol", type=float, default=1e-6, help="Tsit5 rtol = atol")
    c.add_argument("--rounds", type=int, default=2)
    steady = add("steady", STEADY).add_subparsers(
        dest="steady_cmd", required=True, metavar="speed|near|diagram|plot"
    )
    s = steady.add_parser("speed", help="2 clearances x 8 speeds: against settling 8 cycles")
    s.add_argument("--rounds", type=int, default=2)
    s.add_argument("--cycles", type=int, default=8, help="revolutions of the settling sweep")
    n = steady.add_parser(
        "near", help="|m| >= 0.8 (near a period doubling): against settling to the same accuracy"
    )
    n.add_argument("--rpm", default="342,342.1,342.4,342.5")
    n.add_argument("--clearance-mm", type=float, default=0.07)
    n.add_argument("--max-revolutions", type=int, default=600)
    d = steady.add_parser("diagram", help="the bifurcation diagram's members, to an .npz")
    d.add_argument("--mu", type=float, default=3.5e7)
    d.add_argument("--clearance-mm", default="0.07,0.13")
    d.add_argument("--rpm", default="60:1500:12:log")
    d.add_argument("--last", type=int, default=8)
    d.add_argument("--max-period", type=int, default=2)
    d.add_argument("--samples", type=int, default=90)
    d.add_argument("--max-newton", type=int, default=10)
    d.add_argument("--out", required=True)
    p = steady.add_parser("plot", help="the diagram from `diagram` files, to a PNG")
    p.add_argument("npz", nargs="+")
    p.add_argument("--png", required=True)
    return ap.parse_args(argv)


# --- cluster -------------------------------------------------------------------------------


def _cpu():
    return cpu_clock()


def _noop(x):
    return x


def run_cluster(args):
    import numpy as np
    from distributed import Client, LocalCluster

    import tbsjax

    base = tbsjax.Params.paper(mu=args.mu)
    kw = dict(
        grid={"clearance_mm": args.clearance_mm, "rpm": args.rpm},
        solver=tbsjax.SolverConfig(name="Tsit5", rtol=args.tol, atol=args.tol),
        cycles=args.cycles,
        samples=args.samples,
        chunk_size=args.chunk_size,
    )

    clusters = {}
    for n in (1, 2):
        t0 = clock()
        c = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        client = Client(c)
        client.wait_for_workers(n)
        start_s = clock() - t0
        t0 = clock()
        warm = tbsjax.sweep(base, scheduler=c.scheduler_address, **kw)  # each worker compiles
        print(
            f"{n} worker(s): cluster start {start_s:.1f} s, first sweep (compile) {clock() - t0:.1f} s",
            flush=True,
        )
        clusters[n] = (c, client, warm)

    ref = tbsjax.sweep(base, **kw)  # compiles in this process
    m, chunks = len(ref), ref.timing["chunks"]
    print(
        f"{m} members, {chunks} chunks of {ref.timing['chunk_size']}, "
        f"{ref.timing['slots']} slots, {args.cycles} cycles, Tsit5 {args.tol:g}",
        flush=True,
    )
    for n, (_, _, warm) in clusters.items():
        for k in ("steps", "delta_alpha", "eta_Md", "status"):
            np.testing.assert_array_equal(getattr(warm, k), getattr(ref, k))

    best = {"local": (np.inf, np.inf), 1: (np.inf, np.inf, (), 0.0), 2: (np.inf, np.inf, (), 0.0)}
    for r in range(args.rounds):
        _, wall, cpu = timed(tbsjax.sweep, base, **kw)
        best["local"] = min(best["local"], (wall, cpu))
        line = [f"round {r + 1}: in-process {wall:.2f} s (CPU {cpu:.2f} s)"]
        for n, (c, client, _) in clusters.items():
            before = client.run(_cpu)
            _, wall, here = timed(tbsjax.sweep, base, scheduler=c.scheduler_address, **kw)
            after = client.run(_cpu)
            cpus = tuple(sorted((after[a] - before[a] for a in after), reverse=True))
            if wall < best[n][0]:
                best[n] = (wall, max(cpus), cpus, here)
            line.append(
                f"{n} worker(s) {wall:.2f} s (worker CPU "
                + " + ".join(f"{x:.2f}" for x in cpus)
                + f" s, client+scheduler {here:.2f} s)"
            )
        print("; ".join(line), flush=True)

    client = clusters[1][1]
    client.submit(_noop, 0, pure=False).result()
    t0 = clock()
    for i in range(50):
        client.submit(_noop, i, pure=False).result()
    noop_ms = (clock() - t0) / 50 * 1e3
    for c, client, _ in clusters.values():
        client.close()
        c.close()

    w_local, c_local = best["local"]
    w1, c1, _, h1 = best[1]
    w2, c2max, c2, _ = best[2]
    print(
        f"best: in-process {w_local:.2f} s; 1 worker {w1:.2f} s (CPU {c1:.2f} s); "
        f"2 workers {w2:.2f} s (CPU {' + '.join(f'{x:.2f}' for x in c2)} s)"
    )
    print(
        f"2 workers vs 1: wall {w1 / w2:.2f}x; CPU-time {c1 / c2max:.2f}x "
        f"(1 worker's CPU s / the busier of 2 workers' CPU s)"
    )
    print(
        f"scheduling overhead per chunk: wall {(w1 - w_local) / chunks * 1e3:.0f} ms "
        f"(1-worker wall − in-process wall, over {chunks} chunks); CPU "
        f"{(c1 + h1 - c_local) / chunks * 1e3:.0f} ms (1 worker's + client's CPU s − "
        f"in-process CPU s); empty task round trip {noop_ms:.1f} ms; a chunk's CPU "
        f"{c_local / chunks * 1e3:.0f} ms"
    )


# --- command line --------------------------------------------------------------------------


def main(argv=None):
    a = parse_args(argv)
    if a.cmd == "throughput":  # CPU host devices for the 2-device run: before jax is imported
        if "jax" in sys.modules:
            raise SystemExit("benchmarks/sweep.py must set XLA_FLAGS before jax is imported")
        os.environ["XLA_FLAGS"] = (
            os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={a.devices}"
        ).strip()
    import tbsjax

    tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
    if a.cmd == "cluster":
        return run_cluster(a)
    import _sweep as B

    if a.cmd == "throughput":
        return B.run_throughput(a)
    {"speed": B.steady_speed, "near": B.steady_near, "diagram": B.steady_diagram, "plot": B.steady_plot}[
        a.steady_cmd
    ](a)


if __name__ == "__main__":
    sys.exit(main())
