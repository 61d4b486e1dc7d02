"""tbsjax.stored_jit: a program kept on disk answers a later process with jax.jit's numbers.

Independent reference: plain ``jax.jit`` of the same function (bit for bit). Each
"later process" is a fresh stored_jit over the same folder (its in-process table empty),
so the program it runs is the one read back from disk.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tbsjax
from tbsjax import _stored


def _scaled(c):
    def f(x, y):
        def body(v):
            k, acc = v
            return k + 1, acc * c + jnp.sin(x) * y

        return jax.lax.while_loop(lambda v: v[0] < 5, body, (0, x))[1], jnp.sum(x * y)

    return f


def test_a_program_read_back_gives_the_numbers_of_jit_and_a_new_shape_or_static_is_its_own(tmp_path):
    x, y = jnp.linspace(0.1, 1.0, 7), jnp.float64(0.3)
    first = tbsjax.stored_jit(_scaled(2.0), name="scaled", static=2.0, store=tmp_path)
    out = first(x, y)
    assert first.stats == {"loaded": 0, "exported": 1, "plain": 0}
    assert len(list(tmp_path.glob("scaled-*.bin"))) == 1
    later = tbsjax.stored_jit(_scaled(2.0), name="scaled", static=2.0, store=tmp_path)
    again = later(x, y)
    assert later.stats == {"loaded": 1, "exported": 0, "plain": 0}
    ref = jax.jit(_scaled(2.0))(x, y)
    for a, b, c in zip(out, again, ref):
        np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(b, c)
    # another static configuration is another program, never the stored one
    other = tbsjax.stored_jit(_scaled(3.0), name="scaled", static=3.0, store=tmp_path)
    np.testing.assert_array_equal(other(x, y)[0], jax.jit(_scaled(3.0))(x, y)[0])
    assert other.stats["exported"] == 1
    # another shape is another program
    x9 = jnp.linspace(0.1, 1.0, 9)
    np.testing.assert_array_equal(later(x9, y)[0], jax.jit(_scaled(2.0))(x9, y)[0])
    assert later.stats["exported"] == 1 and len(list(tmp_path.glob("scaled-*.bin"))) == 3


def test_a_torn_file_is_exported_anew_and_a_changed_source_is_a_new_key(tmp_path, monkeypatch):
    x, y = jnp.linspace(0.1, 1.0, 7), jnp.float64(0.3)
    tbsjax.stored_jit(_scaled(2.0), name="torn", static=2.0, store=tmp_path)(x, y)
    (path,) = tmp_path.glob("torn-*.bin")
    path.write_bytes(path.read_bytes()[:100])
    fresh = tbsjax.stored_jit(_scaled(2.0), name="torn", static=2.0, store=tmp_path)
    np.testing.assert_array_equal(fresh(x, y)[0], jax.jit(_scaled(2.0))(x, y)[0])
    assert fresh.stats == {"loaded": 0, "exported": 1, "plain": 0}
    monkeypatch.setattr(_stored, "_SOURCE_HASH", "another source")
    edited = tbsjax.stored_jit(_scaled(2.0), name="torn", static=2.0, store=tmp_path)
    edited(x, y)
    assert edited.stats["exported"] == 1 and len(list(tmp_path.glob("torn-*.bin"))) == 2


def test_plain_jit_where_nothing_can_be_stored(tmp_path, monkeypatch):
    x, y = jnp.linspace(0.1, 1.0, 7), jnp.float64(0.3)
    as_dict = tbsjax.stored_jit(
        lambda a, b: {"s": _scaled(2.0)(a, b)[0]}, name="dict", static=2.0, store=tmp_path
    )
    np.testing.assert_array_equal(as_dict(x, y)["s"], jax.jit(_scaled(2.0))(x, y)[0])
    assert as_dict.stats["plain"] == 1 and not list(tmp_path.glob("dict-*"))
    monkeypatch.setenv(_stored.OFF_VARIABLE, "0")
    off = tbsjax.stored_jit(_scaled(2.0), name="off", static=2.0, store=tmp_path)
    np.testing.assert_array_equal(off(x, y)[0], jax.jit(_scaled(2.0))(x, y)[0])
    assert not list(tmp_path.glob("off-*"))


@pytest.mark.parametrize("read_back", [False, True])
def test_a_stored_solve_is_the_jitted_solve_bit_for_bit(tmp_path, read_back):
    """One revolution of the mechanism (tbsjax.flow, Tsit5) with its status."""
    p = tbsjax.Params.paper(mu=3.5e7)
    y0 = tbsjax.solve.initial_y(p, tbsjax.Scene())
    ts = jnp.linspace(0.1, 1.0, 5) * p.period

    def one(pp, y, t):
        return tbsjax.flow(pp, y, t)

    store = tmp_path / "solve"
    fn = tbsjax.stored_jit(one, name="flow", store=store)
    out = fn(p, y0, ts)
    if read_back:
        fn = tbsjax.stored_jit(one, name="flow", store=store)
        out = fn(p, y0, ts)
        assert fn.stats["loaded"] == 1
    ref = jax.jit(one)(p, y0, ts)
    assert int(out[1]) == 0
    for a, b in zip(out, ref):
        np.testing.assert_array_equal(a, b)


class _Pair(eqx.Module):
    total: jax.Array
    last: jax.Array


def test_a_module_output_is_built_back_from_its_fields_and_keywords_travel(tmp_path):
    x = jnp.linspace(0.1, 1.0, 7)

    def pair(a, *, scale):
        return _Pair(total=jnp.sum(a) * scale, last=a[-1] * scale)

    fns = [tbsjax.stored_jit(pair, name="pair", store=tmp_path, output=_Pair) for _ in range(2)]
    out = [fn(x, scale=jnp.float64(2.0)) for fn in fns]  # exported, then read back by the second
    assert [fn.stats["exported"] for fn in fns] == [1, 0] and fns[1].stats["loaded"] == 1
    ref = jax.jit(pair)(x, scale=2.0)
    for o in out:
        assert type(o) is _Pair
        np.testing.assert_array_equal(o.total, ref.total)
        np.testing.assert_array_equal(o.last, ref.last)
    assert len(list(tmp_path.glob("pair-*.bin"))) == 1


def test_a_folder_that_cannot_be_written_runs_the_program_all_the_same(tmp_path):
    x, y = jnp.linspace(0.1, 1.0, 7), jnp.float64(0.3)
    blocked = tmp_path / "file"
    blocked.write_text("a file where the folder would be")
    fn = tbsjax.stored_jit(_scaled(2.0), name="blocked", static=2.0, store=blocked / "sub")
    np.testing.assert_array_equal(fn(x, y)[0], jax.jit(_scaled(2.0))(x, y)[0])
    assert fn.stats["exported"] == 1 and blocked.read_text().startswith("a file")
