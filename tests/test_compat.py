"""One test per assumption tbsjax makes about its dependencies' internals (tbsjax/_compat.py).

A diffrax/equinox upgrade that changes one of them fails here, by name, instead of as a
wrong number somewhere inside a solve. Each test checks the assumption against the
dependency itself (its own loop, its own functions), not against tbsjax's restatement.
"""

import inspect

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tbsjax import _compat
from tbsjax.solve._simulate import _ADVICE


def _decay(t, y, args):
    return -y * (1.0 + jnp.sin(3.0 * t))


def _user_solve(throw, max_steps=4):
    """A user's solve. Its vector field is a new function each call: diffeqsolve is an
    eqx.filter_jit whose trace cache would otherwise hand back the first trace (and the
    error mode it was traced with) to every later identical call."""

    def field(t, y, args):
        return _decay(t, y, args)

    return diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        0.0,
        10.0,
        0.01,
        jnp.ones(2),
        max_steps=max_steps,
        throw=throw,
    )


def _has_callback(lowered_text: str) -> bool:
    return "callback" in lowered_text.lower()


# --- equinox_checks_as_nan ------------------------------------------------------------------


def test_equinox_checks_are_nan_only_inside_the_context():
    """Traced inside the context a throw=True solve has no host callback; outside it has
    one (equinox's raise), whichever is traced first: the two do not share a trace
    cache (with a process-wide EQX_ON_ERROR they did, see _compat)."""
    import equinox._errors as eqx_errors

    assert eqx_errors.EQX_ON_ERROR == "raise"  # nothing set the process-wide mode
    original = eqx_errors.branched_error_if_impl_jit
    with _compat.equinox_checks_as_nan():
        assert eqx_errors.branched_error_if_impl_jit is not original
        inside = jax.jit(lambda: _user_solve(True).ys).lower().as_text()
    assert eqx_errors.branched_error_if_impl_jit is original
    outside = jax.jit(lambda: _user_solve(True).ys).lower().as_text()
    assert _has_callback(outside) and not _has_callback(inside)
    with _compat.equinox_checks_as_nan():  # and again after a trace outside
        assert not _has_callback(jax.jit(lambda: _user_solve(True).ys).lower().as_text())


def test_same_check_raises_outside_after_nan_inside():
    """The same check (same shapes, same message) traced first inside the context, then
    by a user: the user's still raises at run time, ours gives NaN."""

    def make_check():  # two functions (ours, the user's): jax.jit caches by function
        def check(x):
            return eqx.error_if(x, x[0] > 0, "tbsjax test: x[0] > 0")

        return check

    x = jnp.asarray([1.0, 2.0])
    with _compat.equinox_checks_as_nan():
        ours = jax.jit(make_check()).lower(x).compile()
    assert np.all(np.isnan(ours(x)))
    with pytest.raises(Exception, match="x\\[0\\] > 0"):
        jax.block_until_ready(jax.jit(make_check())(x))


def test_overlapping_threads_restore_equinoxs_check_and_keep_others_raising():
    """Records are fitted on threads: A enters, B enters, A leaves, B leaves (the order
    a naive save-and-restore gets wrong, leaving the NaN mode installed for the whole
    process). While both are inside, a third thread's check still has its callback; after
    both, equinox's global is its own again and a user's throw=True solve raises."""
    import threading

    import equinox._errors as eqx_errors

    original = eqx_errors.branched_error_if_impl_jit
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()
    texts = {}

    def a():
        with _compat.equinox_checks_as_nan():
            texts["a"] = jax.jit(lambda: _user_solve(True).ys).lower().as_text()
            a_in.set()
            b_in.wait(30)
        a_out.set()

    def b():
        a_in.wait(30)
        with _compat.equinox_checks_as_nan():
            b_in.set()
            texts["other"] = jax.jit(lambda: _user_solve(True).ys).lower().as_text()
            a_out.wait(30)
            texts["b"] = jax.jit(lambda: _user_solve(True).ys).lower().as_text()

    def other():  # outside the context while both threads are inside it
        b_in.wait(30)
        texts["outside"] = jax.jit(lambda: _user_solve(True).ys).lower().as_text()

    threads = [threading.Thread(target=f) for f in (a, b, other)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert eqx_errors.branched_error_if_impl_jit is original
    assert not _has_callback(texts["a"]) and not _has_callback(texts["b"])
    assert not _has_callback(texts["other"])
    assert _has_callback(texts["outside"])
    assert _has_callback(jax.jit(lambda: _user_solve(True).ys).lower().as_text())


def test_traced_without_callbacks_restores_the_mode_on_error():
    @_compat.traced_without_callbacks
    def bad():
        raise RuntimeError("boom")

    import equinox._errors as eqx_errors

    before = eqx_errors.branched_error_if_impl_jit
    with pytest.raises(RuntimeError):
        bad()
    assert eqx_errors.branched_error_if_impl_jit is before


# --- RESULTS codes ---------------------------------------------------------------------------


def test_result_codes_and_names():
    names = _compat.RESULT_NAMES
    assert names[_compat.SUCCESSFUL] == "successful" and _compat.SUCCESSFUL == 0
    assert names[_compat.MAX_STEPS_REACHED] == "max_steps_reached"
    assert len(names) == len(diffrax.RESULTS)  # every item, one code each
    assert set(_ADVICE) <= set(names.values())  # simulate's advice names real statuses
    # the code agrees with diffrax's public equality, item by item
    for code, name in names.items():
        item = getattr(diffrax.RESULTS, name)
        assert int(_compat.result_code(item)) == code
        assert bool(item == getattr(diffrax.RESULTS, name))


def test_result_code_of_a_solve_traced_and_batched():
    code = jax.jit(lambda: _compat.result_code(_user_solve(False).result))()
    assert int(code) == _compat.MAX_STEPS_REACHED
    sol = _user_solve(False)
    assert bool(sol.result == diffrax.RESULTS.max_steps_reached)
    codes = jax.vmap(
        lambda m: _compat.result_code(
            diffrax.diffeqsolve(
                diffrax.ODETerm(_decay),
                diffrax.Tsit5(),
                0.0,
                1.0,
                0.01,
                jnp.ones(2) * m,
                max_steps=128,
                throw=False,
            ).result
        )
    )(jnp.ones(3))
    assert codes.dtype == jnp.int32 and codes.tolist() == [0, 0, 0]


# --- diffrax's loop rules (restated by the pool, tbsjax/solve/_pool.py) -------------------------------------------


def test_clip_rule_is_diffraxs():
    """diffrax's loop clips at t1 − 100 ULP with _clip_to_end; ours equals it."""
    src = inspect.getsource(diffrax._integrate.loop)
    assert "range(100)" in src and "prevbefore" in src and "_clip_to_end" in src
    t1 = jnp.asarray(0.8, jnp.float64)
    floor = _compat.t1_clip_floor(t1)
    assert float(floor) == float(np.asarray(0.8) - 100 * np.spacing(0.8))
    rng = np.random.default_rng(0)
    tprev = jnp.asarray(rng.uniform(0.0, 0.8, 64))
    tnext = jnp.concatenate([floor + jnp.arange(32) * 1e-17, jnp.asarray(rng.uniform(0.0, 1.0, 32))])
    for keep in (True, False):
        keep = jnp.asarray(keep)
        np.testing.assert_array_equal(
            _compat.clip_to_end(tprev, tnext, t1, floor, keep),
            diffrax._integrate._clip_to_end(tprev, tnext, t1, floor, keep),
        )


def test_merge_rule_is_diffraxs():
    """diffrax keeps the first unsuccessful result; a rejected step's solver result does
    not count; the solver's comes before the controller's."""
    src = inspect.getsource(diffrax._integrate.loop)
    assert "RESULTS.where(keep_step, solver_result, RESULTS.successful)" in src
    assert "RESULTS.where(is_okay(state.result), solver_result, state.result)" in src
    assert "RESULTS.where(is_okay(result), stepsize_controller_result, result)" in src
    R, code = diffrax.RESULTS, _compat.result_code
    ok, div, dtmin, sing = R.successful, R.nonlinear_divergence, R.dt_min_reached, R.singular
    cases = [  # previous, solver, controller, keep -> expected
        (ok, div, ok, True, div),
        (ok, div, ok, False, ok),
        (ok, div, dtmin, True, div),
        (ok, ok, dtmin, False, dtmin),
        (sing, div, dtmin, True, sing),
        (ok, ok, ok, True, ok),
    ]
    for prev, s, c, keep, want in cases:
        got = _compat.merge_results(code(prev), s, c, jnp.asarray(keep))
        assert int(got) == int(code(want))


def _oscillator(t, y, args):
    return jnp.stack([y[1], -(1.0 + 0.5 * jnp.sin(3.0 * t)) * y[0]])


_PID = dict(rtol=1e-8, atol=1e-10, pcoeff=0.3, icoeff=0.4)


def _hand_loop(t1, max_steps):
    """diffrax's loop restated with _compat's rules (as the pool, tbsjax/solve/_pool.py does), jitted."""
    term, solver = diffrax.ODETerm(_oscillator), diffrax.Tsit5()
    ctrl = diffrax.PIDController(**_PID)
    y0, t0 = jnp.ones(2), jnp.zeros(())
    order = solver.error_order(term)
    tnext, cstate = ctrl.init(term, t0, t1, y0, 0.01, None, solver.func, order)
    tnext = jnp.minimum(tnext, t1)
    sstate = solver.init(term, t0, tnext, y0, None)
    floor = _compat.t1_clip_floor(t1)

    def cond(z):
        tprev, _, _, _, _, steps, _, result = z
        return (tprev < t1) & (result == _compat.SUCCESSFUL) & (steps < max_steps)

    def body(z):
        tprev, tnext, y, ss, cs, steps, acc, result = z
        y1, err, _, ss1, sres = solver.step(term, tprev, tnext, y, None, ss, False)
        err = jnp.where(jnp.isnan(err), jnp.inf, err)
        keep, tp, tn, _, cs, cres = ctrl.adapt_step_size(tprev, tnext, y, y1, None, err, order, cs)
        tp = jnp.minimum(tp, t1)
        tn = _compat.clip_to_end(tp, tn, t1, floor, keep)
        ss = jax.tree.map(lambda a, b: jnp.where(keep, a, b), ss1, ss)
        return (
            tp,
            tn,
            jnp.where(keep, y1, y),
            ss,
            cs,
            steps + 1,
            acc + keep.astype(jnp.int32),
            _compat.merge_results(result, sres, cres, keep),
        )

    zero = jnp.zeros((), jnp.int32)
    return jax.lax.while_loop(cond, body, (t0, tnext, y0, sstate, cstate, zero, zero, zero))


@pytest.mark.parametrize("max_steps", [4096, 7])
def test_restated_loop_takes_diffraxs_steps(max_steps):
    """The restated loop (init, step, NaN error → inf, adapt, clip, keep, merge, stop)
    takes diffeqsolve's steps and ends where it ends; cut short, it stops after the
    same number of steps (diffrax then reports max_steps_reached)."""
    t1 = jnp.asarray(20.0 / 3.0)
    tprev, _, y, _, _, steps, acc, _ = jax.jit(_hand_loop, static_argnums=1)(t1, max_steps)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_oscillator),
        diffrax.Tsit5(),
        0.0,
        t1,
        0.01,
        jnp.ones(2),
        stepsize_controller=diffrax.PIDController(**_PID),
        max_steps=max_steps,
        throw=False,
        saveat=diffrax.SaveAt(t1=True),
    )
    assert int(steps) == int(sol.stats["num_steps"])
    assert int(acc) == int(sol.stats["num_accepted_steps"])
    if max_steps > 100:
        assert int(steps) > 50 and int(steps) > int(acc) and float(tprev) == float(t1)
        assert bool(sol.result == diffrax.RESULTS.successful)
        np.testing.assert_allclose(y, sol.ys[-1], rtol=1e-14)
    else:
        assert float(tprev) < float(t1)
        assert bool(sol.result == diffrax.RESULTS.max_steps_reached)


# --- equinox.internal loops ---------------------------------------------------------------


def test_while_loop_kinds_and_prevbefore():
    """kind='bounded' is reverse-mode differentiable, kind='lax' forward-mode only;
    max_steps bounds the iterations; prevbefore is one ULP down."""

    def halve_until(x, kind, max_steps=50):
        def body(z):
            k, v = z
            return k + 1, 0.5 * v

        return _compat.while_loop(lambda z: z[1] > 1.0, body, (0, x), max_steps=max_steps, kind=kind)

    x = jnp.asarray(10.0)  # 10 -> 5 -> 2.5 -> 1.25 -> 0.625: four halvings, v = x/16
    k, v = halve_until(x, "bounded")
    assert int(k) == 4 and float(v) == 0.625
    assert float(jax.grad(lambda x: halve_until(x, "bounded")[1])(x)) == 1.0 / 16
    assert float(jax.jvp(lambda x: halve_until(x, "lax")[1], (x,), (1.0,))[1]) == 1.0 / 16
    with pytest.raises(Exception):
        jax.grad(lambda x: halve_until(x, "lax")[1])(x)
    assert int(halve_until(x, "lax", max_steps=2)[0]) == 2
    assert float(_compat.prevbefore(jnp.asarray(1.0))) == float(np.nextafter(1.0, 0.0))


# --- Kvaerno tableaus and the public Hermite interpolation ---------------------------------


@pytest.mark.parametrize("order", [3, 4, 5])
def test_kvaerno_tableau_fields(order):
    """The fields FusedKvaerno reads, and the structure it assumes: explicit first stage,
    one γ on the diagonal, row sums = c, stiffly accurate (last row = b_sol), weights
    summing to 1 and the error weights to 0."""
    tab = _compat.kvaerno_tableau(order)
    s = len(tab.a_diagonal)
    assert tab.a_diagonal[0] == 0 and np.all(tab.a_diagonal[1:] == tab.a_diagonal[1])
    assert len(tab.a_lower) == len(tab.a_predictor) == len(tab.c) == s - 1
    for i in range(1, s):
        row = np.concatenate([tab.a_lower[i - 1], [tab.a_diagonal[i]]])
        assert row.sum() == pytest.approx(tab.c[i - 1], abs=1e-12)
        assert np.sum(tab.a_predictor[i - 1]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(np.concatenate([tab.a_lower[-1], [tab.a_diagonal[-1]]]), tab.b_sol, atol=1e-14)
    assert np.sum(tab.b_sol) == pytest.approx(1.0) and np.sum(tab.b_error) == pytest.approx(0, abs=1e-12)


def test_hermite_interpolation_is_public_and_exact_on_cubics():
    interp_cls = diffrax.ThirdOrderHermitePolynomialInterpolation
    assert issubclass(interp_cls, diffrax.AbstractLocalInterpolation)
    f = lambda t: jnp.stack([t**3 - 2 * t, 1.0 + t**2])  # noqa: E731
    df = lambda t: jnp.stack([3 * t**2 - 2, 2 * t])  # noqa: E731
    t0, t1 = 0.3, 1.1
    h = t1 - t0
    it = interp_cls(t0=t0, t1=t1, y0=f(t0), y1=f(t1), k0=h * df(t0), k1=h * df(t1))
    for t in (0.3, 0.5, 0.77, 1.1):
        np.testing.assert_allclose(it.evaluate(t), f(t), rtol=1e-13, atol=1e-13)
    assert isinstance(it, eqx.Module)
