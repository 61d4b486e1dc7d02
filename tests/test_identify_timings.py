"""identify.fitting.Timings (`identify fit --timings`): stage wall times against a clock
read around them, nesting, and JAX's compilations counted from its own monitoring events
(a new jitted function is one more program lowered; calling it again is none)."""

import time

import jax
import jax.numpy as jnp
import pytest

from tbsjax.identify.fitting import Timings, stage


def test_stages_nest_add_up_and_count_their_calls():
    with Timings() as t:
        t0 = time.perf_counter()
        with stage("outer"):
            for _ in range(3):
                with stage("inner"):
                    time.sleep(0.02)
        outer = time.perf_counter() - t0
    assert list(t.stages) == ["outer", "inner"] and t.depth == {"outer": 0, "inner": 1}
    assert t.stages["inner"][1] == 3 and t.stages["outer"][1] == 1
    assert 0.06 <= t.stages["inner"][0] <= t.stages["outer"][0] <= outer <= t.total
    text = t.report()
    assert "\n  inner" in text and "outer" in text
    with stage("nobody listens"):  # no Timings active: nothing recorded anywhere
        pass
    assert "nobody listens" not in t.stages


def test_compilations_are_counted_from_jax_events():
    def f(x):
        return jnp.sin(x) * 3.0 + jnp.cos(2.0 * x)

    g = jax.jit(f)
    x = jnp.ones(7).block_until_ready()  # its own small program, outside
    with Timings() as first:
        g(x).block_until_ready()
    with Timings() as again:
        g(x).block_until_ready()  # the executable is reused: nothing compiled
    assert first.counts["lowering"] == 1 and first.counts["tracing"] >= 1
    assert first.counts["XLA compilation"] == 1
    assert any("f" in name for name in first.programs)
    assert again.counts.get("lowering", 0) == 0 and again.counts.get("XLA compilation", 0) == 0
    d = first.to_dict()
    assert d["programs_lowered"] == 1 and d["total_s"] == pytest.approx(first.total)
