"""Everything tbsjax assumes about its dependencies beyond their public API, in one place.

Each assumption has a test in ``tests/test_compat.py``, so a dependency upgrade that
breaks one fails there, loudly, instead of somewhere deep inside a solve. The versions
tested are pinned with upper bounds in ``pyproject.toml``.

The assumptions:

* every ``eqx.error_if`` on arrays calls the module global
  ``equinox._errors.branched_error_if_impl_jit``, looked up at call time, a jit of
  ``branched_error_if_impl(x, pred, index, msgs, on_error=...)`` whose
  ``on_error="nan"`` is a plain ``lax.cond``, no host callback
  (``equinox_checks_as_nan``);
* a diffrax ``RESULTS`` item carries its integer code in ``._value`` and the
  enumeration lists its items in ``._name_to_item`` (``result_code``,
  [`RESULT_NAMES`][tbsjax.solve.STATUS_NAMES]); diffrax has no public integer code, and a vmapped batch of
  statuses is best kept as plain int32 arrays;
* diffrax's integration loop (``diffrax._integrate.loop``), restated by
  the pool (``tbsjax/solve/_pool.py``): ``t1`` minus 100 ULP is the threshold above which a proposed
  ``tnext`` is rounded to ``t1`` (``t1_clip_floor``, ``clip_to_end``); a NaN
  error estimate is +inf; the first unsuccessful result is kept, the solver's (of a
  kept step) before the controller's (``merge_results``); the loop runs while
  ``tprev < t1`` and the result is successful;
* the Butcher tableaus of diffrax's Kvaerno3/4/5 (class attribute ``tableau``: the
  fields ``c``, ``a_lower``, ``a_diagonal``, ``a_predictor``, ``b_sol``, ``b_error``),
  which [`tbsjax.solve.FusedKvaerno`][tbsjax.solve.FusedKvaerno] steps with (``kvaerno_tableau``);
* ``equinox.internal.while_loop`` with ``kind="lax"`` (forward-mode differentiable) or
  ``kind="bounded"`` (reverse-mode differentiable) and ``equinox.internal.prevbefore``
  (re-exported as ``while_loop``, ``prevbefore``).
"""

from __future__ import annotations

import contextlib
import functools
import threading

import diffrax
import equinox as eqx
import equinox._errors as _eqx_errors
import equinox.internal as _eqxi
import jax
import jax.numpy as jnp

#: equinox's loop with a static iteration bound: ``kind="lax"`` (a plain while loop)
#: or ``"bounded"`` (checkpointed, reverse-mode differentiable).
while_loop = _eqxi.while_loop
#: The next float below x (one ULP).
prevbefore = _eqxi.prevbefore


# --- equinox's runtime checks -----------------------------------------------------------


def _nan_mode_impl(x, pred, index, msgs, *, on_error):
    if on_error == "default":
        on_error = "nan"
    return _eqx_errors.branched_error_if_impl(x, pred, index, msgs, on_error=on_error)


#: equinox's jitted error check, with "nan" as its default mode, and its own trace cache.
_nan_mode_impl_jit = eqx.filter_jit(_nan_mode_impl)


#: Guards the swap of equinox's global: records are fitted on threads, each entering
#: the context while it traces; unguarded, two overlapping entries restore in the wrong
#: order and leave the NaN mode installed for the whole process.
_swap_lock = threading.Lock()
_swap_depth = 0
_original_impl_jit = None
#: Per thread: how deep this thread is inside the context.
_inside = threading.local()


def _routed_impl_jit(*args, **kwargs):
    """Route equinox's checks while any thread is inside the context.

    That thread's checks go to the NaN-mode jit, every other thread's to equinox's own
    (which raises).
    """
    if getattr(_inside, "depth", 0) > 0:
        return _nan_mode_impl_jit(*args, **kwargs)
    assert _original_impl_jit is not None
    return _original_impl_jit(*args, **kwargs)


@contextlib.contextmanager
def equinox_checks_as_nan():
    """Make equinox's runtime checks resolve to NaN while tracing inside this context.

    The checks are ``eqx.error_if``, used by diffrax and optimistix; inside the context
    they resolve to NaN instead of a host callback that raises.

    Why: JAX does not put executables with host callbacks into its persistent
    compilation cache, and tbsjax checks every solve's status itself (``throw=False``;
    ``solve_cycles`` returns it, ``simulate`` raises).

    How: every ``eqx.error_if`` with array arguments goes through the module global
    ``equinox._errors.branched_error_if_impl_jit`` (an ``eqx.filter_jit``, looked up at
    call time), which reads the mode ``EQX_ON_ERROR`` when it is *traced*. Setting that
    mode here would not do: the jit's trace cache keeps the mode of a check's first
    trace for every later check of the same shapes and messages, so a user's check
    traced after ours would come back as NaN instead of raising (and ours as a callback
    after theirs). Here the global is swapped, while our functions trace, for a router
    that sends the checks of the threads inside the context to a separate jit of the
    same function whose default mode is "nan", with a cache of its own, and every other
    thread's to equinox's; a user's checks (traced outside, in any thread) keep
    equinox's default (raise), unlike with a process-wide ``EQX_ON_ERROR``. The swap is
    counted under a lock, so threads entering and leaving in any order restore
    equinox's global when the last one leaves.

    (A cache one level up is shared all the same: a *jitted* library call with no
    function of ours among its arguments, e.g. ``lineax.linear_solve`` on a matrix of
    the same shape, traced first by us, is re-used by a user's identical call. The
    default solver, [`tbsjax.solve.FusedKvaerno`][tbsjax.solve.FusedKvaerno], makes no such call.)
    """
    global _swap_depth, _original_impl_jit
    with _swap_lock:
        if _swap_depth == 0:
            _original_impl_jit = _eqx_errors.branched_error_if_impl_jit
            _eqx_errors.branched_error_if_impl_jit = _routed_impl_jit
        _swap_depth += 1
    _inside.depth = getattr(_inside, "depth", 0) + 1
    try:
        yield
    finally:
        _inside.depth -= 1
        with _swap_lock:
            _swap_depth -= 1
            if _swap_depth == 0:
                assert _original_impl_jit is not None
                _eqx_errors.branched_error_if_impl_jit = _original_impl_jit
                _original_impl_jit = None


def traced_without_callbacks(fn):
    """Decorator: trace `fn` under ``equinox_checks_as_nan``."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with equinox_checks_as_nan():
            return fn(*args, **kwargs)

    return wrapper


# --- diffrax's RESULTS codes ------------------------------------------------------------

#: int code -> name of every diffrax RESULTS item (0 = "successful").
# equinox's Enumeration declares its members (RESULTS.successful, ...) as str for type
# checkers; at runtime each is an _EnumerationItem holding its int code in ``_value``
RESULT_NAMES = {int(item._value): name for name, item in diffrax.RESULTS._name_to_item.items()}
#: The code of diffrax.RESULTS.successful.
SUCCESSFUL = int(diffrax.RESULTS.successful._value)  # type: ignore[attr-defined]
#: The code of diffrax.RESULTS.max_steps_reached.
MAX_STEPS_REACHED = int(diffrax.RESULTS.max_steps_reached._value)  # type: ignore[attr-defined]


def result_code(result):
    """The int32 code of a diffrax RESULTS item (``sol.result``; traced or batched)."""
    return jnp.asarray(result._value, jnp.int32)


# --- diffrax's integration loop, restated by the pool, tbsjax/solve/_pool.py ----------------------------------

#: How far below t1 a proposed step end is rounded to t1, in ULP
#: (``diffrax._integrate.loop``: "so we don't end up with too-small intervals").
CLIP_ULPS = 100


def t1_clip_floor(t1):
    """t1 − 100 ULP: a proposed ``tnext`` above it becomes t1 (diffrax's loop rule)."""
    return jax.lax.fori_loop(0, CLIP_ULPS, lambda _, t: prevbefore(t), t1)


def clip_to_end(tprev, tnext, t1, floor, keep):
    """Clip the next step's end as diffrax's ``_clip_to_end`` does.

    A ``tnext`` beyond `floor` becomes t1 after a kept step, and half the remaining
    interval after a rejected one.
    """
    return jnp.where(tnext > floor, jnp.where(keep, t1, tprev + 0.5 * (t1 - tprev)), tnext)


def merge_results(previous, solver_result, controller_result, keep):
    """One step's RESULTS code from the codes so far and the step's solver and controller.

    `previous` is the int32 code so far; the step's solver and controller give RESULTS
    items. The first unsuccessful result is kept; a
    rejected step's solver result does not count; the solver's comes before the
    controller's (diffrax's loop body).
    """
    solver = jnp.where(keep, result_code(solver_result), SUCCESSFUL)
    out = jnp.where(previous == SUCCESSFUL, solver, previous)
    return jnp.where(out == SUCCESSFUL, result_code(controller_result), out).astype(jnp.int32)


# --- the Kvaerno tableaus, stepped by the fused Kvaerno, tbsjax/solve/_fused_kvaerno.py ---------------------------------------


def kvaerno_tableau(order: int) -> diffrax.ButcherTableau:
    """The Butcher tableau of diffrax's Kvaerno3, 4 or 5.

    An ESDIRK with an explicit first stage, one diagonal coefficient γ, a stage predictor
    and an embedded error estimate.
    """
    tableau = {3: diffrax.Kvaerno3, 4: diffrax.Kvaerno4, 5: diffrax.Kvaerno5}[order].tableau
    if not isinstance(tableau, diffrax.ButcherTableau):  # a MultiButcherTableau is for IMEX methods
        raise TypeError(f"diffrax.Kvaerno{order}.tableau is a {type(tableau).__name__}, not a ButcherTableau")
    return tableau
