"""Sweeps on Dask, measured side by side in one run (docs/sweeps.md).

    python benchmarks/sweep_cluster.py                 # 160 members, Tsit5 1e-6, 3 cycles
    python benchmarks/sweep_cluster.py --chunk-size 8 --rounds 3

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
the round trip of an empty Dask task is printed beside it.
"""

from __future__ import annotations

import argparse
import logging
import time


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clearance-mm", default="0.06:1.5:16")
    ap.add_argument("--rpm", default="60:1500:10", help="with the default clearances: 160 members")
    ap.add_argument("--mu", type=float, default=3.5e7)
    ap.add_argument("--cycles", type=int, default=3)
    ap.add_argument("--samples", type=int, default=90)
    ap.add_argument("--chunk-size", type=int, default=16)
    ap.add_argument("--tol", type=float, default=1e-6, help="Tsit5 rtol = atol")
    ap.add_argument("--rounds", type=int, default=2)
    return ap.parse_args(argv)


def _cpu():
    return time.process_time()


def _noop(x):
    return x


def main(argv=None):
    args = parse_args(argv)
    import numpy as np
    from distributed import Client, LocalCluster

    import tbsjax

    tbsjax.configure()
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
        t0 = time.perf_counter()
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
        start_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        warm = tbsjax.sweep(base, scheduler=c.scheduler_address, **kw)  # each worker compiles
        print(
            f"{n} worker(s): cluster start {start_s:.1f} s, first sweep (compile) "
            f"{time.perf_counter() - t0:.1f} s",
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
        t0, c0 = time.perf_counter(), time.process_time()
        tbsjax.sweep(base, **kw)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        best["local"] = min(best["local"], (wall, cpu))
        line = [f"round {r + 1}: in-process {wall:.2f} s (CPU {cpu:.2f} s)"]
        for n, (c, client, _) in clusters.items():
            before = client.run(_cpu)
            t0, c0 = time.perf_counter(), time.process_time()
            tbsjax.sweep(base, scheduler=c.scheduler_address, **kw)
            wall, here = time.perf_counter() - t0, time.process_time() - c0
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
    t0 = time.perf_counter()
    for i in range(50):
        client.submit(_noop, i, pure=False).result()
    noop_ms = (time.perf_counter() - t0) / 50 * 1e3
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


if __name__ == "__main__":
    main()
