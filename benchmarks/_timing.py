"""The one timer of benchmarks/ and tools/: every measured second is read here.

The machines are shared and noisy, so the scripts compare alternatives side by side in
one run (interleaved rounds, compiles and warm-ups paid before timing) and keep each
one's fastest run: the least disturbed one (the median moves by 3x between runs).

* :data:`clock` / :data:`cpu_clock`: the wall clock and this process's CPU time, for a
  single span (``t0 = clock(); ...; clock() - t0``);
* :func:`timed`: one call, wall and CPU seconds;
* :func:`fastest`: one function, warmed up, fastest of ``reps`` calls;
* :func:`interleaved`: several functions, warmed up, fastest of ``reps`` rounds that
  run each once.

jax is imported only where a result is waited for (jax.block_until_ready), so a script
may still set XLA_FLAGS after importing this module.
"""

from __future__ import annotations

import math
import time

#: wall clock, seconds (monotonic, highest resolution)
clock = time.perf_counter
#: CPU seconds of this process (all its threads)
cpu_clock = time.process_time


def _ready(out):
    import jax

    return jax.block_until_ready(out)


def timed(fn, *args, **kwargs):
    """(output, wall s, CPU s) of one call ``fn(*args, **kwargs)``, no warm-up; the
    caller waits for asynchronous (JAX) results inside `fn` where it needs to."""
    w0, c0 = clock(), cpu_clock()
    out = fn(*args, **kwargs)
    return out, clock() - w0, cpu_clock() - c0


def fastest(fn, *args, reps=7):
    """(output, fastest of `reps` runs): on a machine shared by other jobs the minimum
    is the stable statistic (the median moves by 3× between runs). One call first
    compiles / warms up; every call is waited for (jax.block_until_ready)."""
    _ready(fn(*args))  # compile / warm up
    ts = []
    for _ in range(reps):
        t0 = clock()
        out = _ready(fn(*args))
        ts.append(clock() - t0)
    return out, min(ts)


def interleaved(fns, reps=9, outputs=False):
    """Fastest of `reps` rounds, each round running every function once: load on a
    shared machine changes over seconds, so functions compared are timed side by side.

    Args:
        fns: {label: (fn, args)} (or {label: fn} for a function of no arguments); each
            is called once before timing (compile / warm up) and waited for
            (jax.block_until_ready).
        reps: the rounds.
        outputs: also return each function's output of the last round.

    Returns:
        {label: fastest seconds}, or ({label: fastest seconds}, {label: output}).
    """
    calls = {k: (v if isinstance(v, tuple) else (v, ())) for k, v in fns.items()}
    for fn, args in calls.values():
        _ready(fn(*args))  # compile / warm up
    best = {k: math.inf for k in calls}
    outs = {}
    for _ in range(reps):
        for k, (fn, args) in calls.items():
            t0 = clock()
            outs[k] = _ready(fn(*args))
            best[k] = min(best[k], clock() - t0)
    return (best, outs) if outputs else best
