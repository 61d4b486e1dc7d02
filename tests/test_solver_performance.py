"""Solver performance contracts (issue 4): no recompiles, compile-time sanity, the
default implicit solver against named alternatives, and the cost of gradients.

Timings on a shared CPU are noisy, so time bounds are generous ratios measured side
by side; step counts (deterministic) carry the sharp assertions. The full
work-precision study is benchmarks/accuracy.py (docs/accuracy.md).
"""

import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tbsjax
from tbsjax.solve import solve_cycles

from conftest import MU_DAMPED

SHORT = 0.25  # crank cycles: the shaft falls from the centre into contact and settles


class CompileCounter:
    """Counts XLA backend compilations (JAX's monitoring events) while active."""

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __init__(self):
        self.count = 0
        self.active = False
        jax.monitoring.register_event_duration_secs_listener(self._listen)

    def _listen(self, event, duration, **kwargs):
        if self.active and event == self.EVENT:
            self.count += 1

    def __enter__(self):
        self.count, self.active = 0, True
        return self

    def __exit__(self, *exc):
        self.active = False


@pytest.fixture(scope="module")
def compile_counter():
    return CompileCounter()


def test_new_parameter_values_do_not_recompile(damped_trace, compile_counter):
    """A second simulate with other K, μ, r0 and ω reuses the compiled solve."""
    p = damped_trace.params.replace(K=2.0e9, mu=2.0 * MU_DAMPED, r0=0.1e-3,
                                    omega=2 * np.pi * 90 / 60)
    with compile_counter as cc:
        tr = tbsjax.simulate(p, cycles=2, samples=360)
    assert cc.count == 0
    assert tr.solver.compile_s == 0.0
    # and the new values did take effect (different physics, not a stale result)
    assert abs(tr.delta_alpha - damped_trace.delta_alpha) > 1e-3 * damped_trace.delta_alpha


def test_compile_counter_sees_compiles(compile_counter):
    """The counter used above is not blind: a fresh function compiles once."""
    with compile_counter as cc:
        jax.jit(lambda x: jnp.sin(x) * 3.0 + 1.234567)(jnp.arange(3.0)).block_until_ready()
    assert cc.count >= 1


def test_compile_time_of_default_simulate(damped_trace):
    """Issue 4 target: ≤ 10 s on an idle CPU. Asserted with head-room for a shared CPU
    (and the persistent cache may have made it shorter still)."""
    assert damped_trace.solver.compile_s <= 30.0


@pytest.fixture(scope="module")
def side_by_side():
    """Default (Kvaerno5 + Newton) and Tsit5 at the default tolerances on a quarter
    cycle of the settled case, the default's old root finder VeryChord on the same."""
    p = tbsjax.Params.paper(mu=MU_DAMPED)
    out = {}
    for label, cfg in (("default", tbsjax.SolverConfig()),
                       ("tsit5", tbsjax.SolverConfig(name="Tsit5")),
                       ("verychord", tbsjax.SolverConfig(newton="verychord"))):
        fn = jax.jit(lambda pp, cfg=cfg: solve_cycles(pp, SHORT, solver=cfg, samples=90))
        c = fn.lower(p).compile()
        jax.block_until_ready(c(p))
        t0 = time.perf_counter()
        raw = jax.block_until_ready(c(p))
        out[label] = (raw, time.perf_counter() - t0)
    return out


@pytest.mark.stress
def test_default_against_alternatives(side_by_side):
    raw, t = side_by_side["default"]
    raw_t, t_t = side_by_side["tsit5"]
    raw_v, t_v = side_by_side["verychord"]
    assert bool(raw.ok) and bool(raw_t.ok) and bool(raw_v.ok)
    # the three agree on the physics (the solvers, not the model, differ)
    a, at = np.asarray(raw.observables["alpha"]), np.asarray(raw_t.observables["alpha"])
    assert np.max(np.abs(a - at)) < 1e-3 * np.ptp(at)
    # Newton: fewer steps than the explicit solver and than VeryChord
    assert int(raw.steps) < int(raw_t.steps)
    assert int(raw.steps) < int(raw_v.steps) / 3
    assert t < t_v
    assert t < 20 * t_t  # generous: the per-step cost of an implicit solver
