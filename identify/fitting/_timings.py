"""Where a fit's seconds go: wall time per stage and JAX's compilations (``identify fit --timings``).

`Timings` is a context manager; inside it, `stage(name)` blocks add their wall time
to it, and JAX's own monitoring events (tracing, lowering to MLIR, XLA compilation,
persistent-cache reads) are summed, with the number of programs lowered. Outside one,
`stage` costs a clock read. The JAX listener is registered once per process and feeds
whichever `Timings` is active (compilations happen on the records' threads too).
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from contextlib import contextmanager

__all__ = ["Timings", "stage"]

_LOCK = threading.Lock()
_ACTIVE: list[Timings] = []
_REGISTERED = False

#: JAX's monitoring events → what the report calls them
EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "tracing",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lowering",
    "/jax/core/compile/backend_compile_duration": "XLA compilation",
    "/jax/compilation_cache/cache_retrieval_time_sec": "persistent-cache reads",
}


def _on_duration(event: str, secs: float, **kw) -> None:
    name = EVENTS.get(event)
    if name is None:
        return
    with _LOCK:
        for t in _ACTIVE:
            t.events[name] += secs
            t.counts[name] += 1
            if name == "XLA compilation":  # a persistent-cache read included
                t.programs[str(kw.get("fun_name", "?"))] += secs


def _register() -> None:
    global _REGISTERED
    if not _REGISTERED:
        import jax

        jax.monitoring.register_event_duration_secs_listener(_on_duration)
        _REGISTERED = True


class Timings:
    """Stage wall times and JAX compile figures collected while active.

    Attributes:
        stages: {stage name: [wall seconds, calls]} in the order first entered; a stage
            entered inside another is inside its parent's time (``depth`` says how deep).
        depth: {stage name: nesting depth when first entered}.
        events: {"tracing" | "lowering" | "XLA compilation" | "persistent-cache reads": s}.
        counts: the same events, counted (lowering: programs; XLA compilation: programs
            compiled because the persistent cache did not have them).
        programs: {function name: seconds to compile it or read it from the
            persistent cache}, the programs this run compiled.
        evaluations: set by the caller: {"residuals": n, "jacobian": n}.
    """

    def __init__(self) -> None:
        self.stages: dict[str, list] = {}
        self.depth: dict[str, int] = {}
        self.events: dict[str, float] = defaultdict(float)
        self.counts: dict[str, int] = defaultdict(int)
        self.programs: dict[str, float] = defaultdict(float)
        self.evaluations: dict = {}
        self._level = 0
        self._t0 = 0.0
        self._total: float | None = None

    def __enter__(self) -> Timings:
        _register()
        with _LOCK:
            _ACTIVE.append(self)
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        self._total = time.perf_counter() - self._t0
        with _LOCK:
            _ACTIVE.remove(self)

    @property
    def total(self) -> float:
        """Wall seconds from entering to leaving (still active: so far)."""
        return time.perf_counter() - self._t0 if self._total is None else self._total

    def to_dict(self) -> dict:
        """JSON-ready: stages (seconds, calls), JAX's figures, evaluations, total."""
        return {
            "total_s": self.total,
            "stages": {k: {"seconds": v[0], "calls": v[1]} for k, v in self.stages.items()},
            "jax_seconds": dict(self.events),
            "programs_lowered": self.counts.get("lowering", 0),
            "programs_compiled_by_xla": self.counts.get("XLA compilation", 0),
            "persistent_cache_hits": self.counts.get("persistent-cache reads", 0),
            "evaluations": dict(self.evaluations),
        }

    def report(self, top: int = 6) -> str:
        """The printed table: stages, JAX's figures and the costliest programs compiled."""
        lines = [f"{'stage':46s} {'wall s':>7s} {'calls':>5s}"]
        for name, (secs, calls) in self.stages.items():
            label = "  " * self.depth[name] + name
            lines.append(f"{label:46s} {secs:7.1f} {calls:5d}")
        lines.append(f"{'total (from the records read to the outputs)':46s} {self.total:7.1f}")
        n = self.counts
        lines.append(
            f"JAX: {n.get('lowering', 0)} programs lowered, {n.get('XLA compilation', 0)} compiled by XLA, "
            f"{n.get('persistent-cache reads', 0)} read from the persistent cache; "
            + ", ".join(f"{k} {self.events.get(k, 0.0):.1f} s" for k in EVENTS.values())
        )
        big = sorted(self.programs.items(), key=lambda kv: -kv[1])[:top]
        if big:
            lines.append("costliest programs to compile: " + ", ".join(f"{k} {v:.2f} s" for k, v in big))
        if self.evaluations:
            lines.append(
                "model evaluations: "
                + ", ".join(f"{k} {v}" for k, v in self.evaluations.items())
                + " (jacobian: residuals and Jacobian in one)"
            )
        return "\n".join(lines)


@contextmanager
def stage(name: str):
    """Time the block as stage `name` of the active `Timings` (none active: no-op).

    Args:
        name: the stage's label (repeated blocks add up, with their count).

    Yields:
        None.
    """
    with _LOCK:
        active = list(_ACTIVE)
    if not active:
        yield
        return
    for t in active:
        t.stages.setdefault(name, [0.0, 0])
        t.depth.setdefault(name, t._level)
        t._level += 1
    t0 = time.perf_counter()
    try:
        yield
    finally:
        dt = time.perf_counter() - t0
        for t in active:
            t._level -= 1
            t.stages[name][0] += dt
            t.stages[name][1] += 1
