"""Minimisers of ½‖r(z)‖² for the fit loop: optimistix Levenberg–Marquardt and optax L-BFGS.

One module: the two optimizers and the host objective both reach through one handle
registry; apart, each would import the other's half.

Both take a *problem* with ``evaluate(z, window_s) -> (r, J)`` (weighted residuals and
their forward-mode Jacobian, numpy) and return ``(z, r, J, cost, iterations, converged)``
with r, J at the returned z. The residuals come from already compiled solves on the host,
so the optimizer's own step (a 2 × 2 linear algebra problem and its bookkeeping) is
jitted once per residual length and reaches the problem through ``jax.pure_callback``.

**Which objective a compiled step calls.** The callback is a module function; the
objective it evaluates is looked up by an integer *handle* that is a traced argument of
the step (`HostObjective` registers itself under a fresh handle and removes
itself when closed). So two fits in one process, or in two threads, each reach their
own objective through the same compiled step; no class-level "active" slot is shared.
(A closure per fit would also work, but would recompile the step for every fit.)

* **Levenberg–Marquardt** (``optimizer="lm"``): ``optimistix.LevenbergMarquardt``
  (damped Gauss–Newton, classical trust region), driven step by step so that the fit's
  stopping rule, history and progress bar stay ours. The residual function is a
  ``jax.custom_jvp`` over the callback: its tangent is J·t with J from the same
  evaluation, so each optimistix step costs one residual-and-Jacobian evaluation.
  Outside the box identify.coords.Z_LOWER..Z_UPPER, or where the solve fails, the
  residuals are a large constant: the trust region rejects the step and shrinks.
* **L-BFGS** (``optimizer="lbfgs"``, default): optax.lbfgs with its zoom (strong-Wolfe)
  line search on ½‖r‖², gradient Jᵀr (custom_vjp over the callback).
"""

from __future__ import annotations

import itertools
import math
import threading

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx

import tbsjax
from tbsjax import InputError

from .. import coords as C

__all__ = [
    "DEFAULT_OPTIMIZER",
    "OPTIMIZERS",
    "HostObjective",
    "cost",
    "gauss_newton_decrement",
    "lbfgs",
    "levenberg_marquardt",
    "minimise",
    "objective",
]

#: optimizers of [`identify.fit`][identify.fit] (``optimizer=``)
OPTIMIZERS = ("lbfgs", "lm")
DEFAULT_OPTIMIZER = "lbfgs"
#: L-BFGS memory (pairs) and trials per zoom line search. Each trial costs one residual +
#: Jacobian evaluation; a search that finds no acceptable step in 10 ends the stage.
LBFGS_MEMORY = 10
LBFGS_LINESEARCH_STEPS = 10
#: residual value returned outside the box or when the solve fails (finite, so that the
#: trust region's ratio is defined and the step is rejected)
OUTSIDE = 1.0e6


def cost(r) -> float:
    """½‖r‖², or inf if any residual is not finite.

    Args:
        r: (R,) weighted residuals.

    Returns:
        float: ½ rᵀr, or inf.
    """
    return 0.5 * float(np.dot(r, r)) if np.all(np.isfinite(r)) else math.inf


def gauss_newton_decrement(r, J) -> float:
    """½ gᵀ(JᵀJ)⁻¹g with g = Jᵀr: the Gauss–Newton estimate of the decrease left.

    How far ½‖r‖² is above the minimum of its local linearisation (the decrease one
    exact GN step would give).
    """
    g = J.T @ r
    H = J.T @ J
    try:
        return float(0.5 * g @ np.linalg.solve(H, g))
    except np.linalg.LinAlgError:
        return math.inf


# --- the objective a compiled step reaches through its handle -----------------------------

_OBJECTIVES: dict[int, HostObjective] = {}
_LOCK = threading.Lock()
_HANDLES = itertools.count(1)


class HostObjective:
    """r(z), J(z) and ½‖r‖² of one window of a problem, evaluated on the host and cached by z.

    The optimum's r and J come back without another solve. Use as a context manager: it
    is reachable by compiled steps (through ``handle``) only inside the ``with`` block.

    Args:
        problem: what is minimised: ``evaluate(z, window_s) -> (r, J)``, and optionally
            ``bounds()``, ``extend(z)`` and ``theta(z)`` (a Problem has them).
        window_s: the window passed to ``problem.evaluate``, s (None: whole records).
    """

    def __init__(self, problem, window_s):
        self.problem = problem
        self.window_s = window_s
        self.evaluations = 0
        self.cache: dict[bytes, tuple] = {}
        self.handle = None
        # a Problem's θ may carry per-record parameters with boxes of their own
        bounds = getattr(problem, "bounds", None)
        self.lower, self.upper = bounds() if bounds is not None else (C.Z_LOWER, C.Z_UPPER)

    def __enter__(self):
        with _LOCK:
            self.handle = next(_HANDLES)
            _OBJECTIVES[self.handle] = self
        return self

    def __exit__(self, *exc):
        with _LOCK:
            _OBJECTIVES.pop(self.handle, None)
        self.handle = None
        return False

    def theta(self, z) -> np.ndarray:
        """The problem's full coordinates of z, for the history and the progress bar.

        A problem that holds some fixed maps its free ones through ``theta``.
        """
        to_theta = getattr(self.problem, "theta", None)
        return np.asarray(z if to_theta is None else to_theta(np.asarray(z)), float)

    def inside(self, z) -> bool:
        return bool(np.all(np.isfinite(z)) and np.all(z >= self.lower) and np.all(z <= self.upper))

    def evaluate(self, z):
        """(r, J, cost) at z (cost = inf and r = J = None outside the box / on failure)."""
        z = np.asarray(z, float)
        key = z.tobytes()
        if key not in self.cache:
            if not self.inside(z):
                entry = (None, None, math.inf)
            else:
                r, J = self.problem.evaluate(z, self.window_s)
                self.evaluations += 1
                entry = (r, J, cost(r))
                if not math.isfinite(entry[2]):
                    entry = (None, None, math.inf)
            if len(self.cache) >= 64:
                self.cache.clear()
            self.cache[key] = entry
        return self.cache[key]

    def value_and_grad(self, z):
        r, J, c = self.evaluate(z)
        if not math.isfinite(c):
            return np.float64(math.inf), np.zeros(np.size(z))
        return np.float64(c), np.asarray(J.T @ r, np.float64)

    def residual_and_jacobian(self, z, n: int):
        r, J, c = self.evaluate(z)
        if not math.isfinite(c):
            return np.full(n, OUTSIDE), np.zeros((n, np.size(z)))
        return np.asarray(r, np.float64), np.asarray(J, np.float64)


def _lookup(handle) -> HostObjective:
    obj = _OBJECTIVES.get(int(handle))
    if obj is None:
        raise RuntimeError(f"identify: objective {int(handle)} is not open (used outside its with block)")
    return obj


def _first(host: HostObjective, z0):
    """The start clipped to the box and its evaluation: (z, r, J, cost).

    A Problem's θ is made from a (z_K, z_D) alone.
    """
    extend = getattr(host.problem, "extend", None)
    z = np.asarray(z0 if extend is None else extend(z0), float)
    z = np.clip(z, host.lower, host.upper)
    r, J, c = host.evaluate(z)
    if not math.isfinite(c):
        # a problem holding some coordinates fixed (a profile's point) maps its free ones
        # to the full θ for the message
        K, mu = (float(v) for v in C.to_physical(host.theta(z)[:2]))
        raise tbsjax.SimulationError(f"fit: the model failed at the start K = {K:.3g}, mu = {mu:.3g}")
    return z, r, J, c


def _report(history, progress, where, z, c, accepted, predicted, details):
    """One iteration into the history (if kept) and the progress bar (if shown); where = (tag, it, max)."""
    tag, it, max_iter = where
    K, mu = (float(v) for v in C.to_physical(np.asarray(z)))
    if history is not None:
        history.append(
            {
                "stage": tag,
                "iteration": it,
                "loss": c,
                "K": K,
                "mu": mu,
                "accepted": bool(accepted),
                "gn_decrement": predicted if accepted else None,
                **details,
            }
        )
    if progress is not None:
        progress(tag, it, max_iter, c, K, mu)


# --- optax L-BFGS --------------------------------------------------------------------------


def _value_and_grad_callback(z, handle):
    shapes = (jax.ShapeDtypeStruct((), jnp.float64), jax.ShapeDtypeStruct(z.shape, jnp.float64))
    return jax.pure_callback(lambda zz, h: _lookup(h).value_and_grad(zz), shapes, z, handle)


@jax.custom_vjp
def objective(z, handle):
    """½‖r(z)‖² of the open HostObjective `handle`; reverse mode returns its Jᵀr."""
    return _value_and_grad_callback(z, handle)[0]


def _objective_fwd(z, handle):
    value, grad = _value_and_grad_callback(z, handle)
    return value, grad


def _objective_bwd(grad, cotangent):
    return cotangent * grad, None


objective.defvjp(_objective_fwd, _objective_bwd)


def _lbfgs_optimizer():
    return optax.lbfgs(
        memory_size=LBFGS_MEMORY,
        linesearch=optax.scale_by_zoom_linesearch(
            max_linesearch_steps=LBFGS_LINESEARCH_STEPS, initial_guess_strategy="one"
        ),
    )


@jax.jit
def _lbfgs_step(z, state, handle):
    """One optax L-BFGS iteration (direction + zoom line search) from z.

    With the value and gradient the previous line search left in the state. Compiled
    once per process.
    """
    opt = _lbfgs_optimizer()
    value_fn = lambda zz: objective(zz, handle)  # noqa: E731
    value, grad = optax.value_and_grad_from_state(value_fn)(z, state=state)
    updates, state = opt.update(grad, state, z, value=value, grad=grad, value_fn=value_fn)
    z_new = optax.apply_updates(z, updates)
    info = optax.tree.get(state, "info")
    return (
        z_new,
        state,
        optax.tree.get(state, "value"),
        optax.tree.get(state, "grad"),
        info.num_linesearch_steps,
    )


def lbfgs(
    problem,
    z0,
    *,
    window_s=None,
    max_iter=30,
    loss_tol=0.05,
    history=None,
    progress=None,
    tag="",
    carry: dict | None = None,
):
    """Minimise ½‖r(z)‖² from z0 with optax.lbfgs (zoom line search, strong Wolfe).

    Stopping rule: the Gauss–Newton estimate of the remaining decrease,
    ½gᵀ(JᵀJ)⁻¹g (gauss_newton_decrement, from the J the line search already computed),
    is below loss_tol (0.05: a tenth of the Δ(½χ²) = 0.5 of one standard deviation,
    i.e. statistically nothing left to gain), checked also before the first iteration;
    or the line search finds no lower cost (the adaptive solve makes the cost jitter at
    ~1e-5 relative, below which no step descends) even after forgetting the L-BFGS
    memory once and restarting from a gradient step; or max_iter iterations.

    Args:
        problem: as `levenberg_marquardt`; so are z0, window_s, max_iter, loss_tol,
            history, progress, tag and what it returns and raises.
        z0: the start.
        window_s: the window.
        max_iter: iterations at most.
        loss_tol: the converged decrement.
        history: the iterations' list.
        progress: the progress callback.
        tag: the stage's name.
        carry: a dict; the optax state (the L-BFGS memory) is read from carry["state"] if
            present and written back, so the next window starts with the curvature
            pairs of this one instead of a unit-length gradient step that its line
            search has to shrink.

    Returns:
        (z, r, J, cost, iterations, converged) with r, J at the returned z.

    Raises:
        SimulationError: the model fails at the start.
    """
    with HostObjective(problem, window_s) as host:
        z, r, J, c = _first(host, z0)
        handle = jnp.asarray(host.handle, jnp.int64)
        opt = _lbfgs_optimizer()
        zj = jnp.asarray(z)
        state = carry.get("state") if carry else None
        if state is None:
            state = opt.init(zj)
        # the first iteration reuses the start's evaluation: put it into the state
        state = optax.tree.set(state, value=jnp.asarray(c), grad=jnp.asarray(J.T @ r))
        converged = gauss_newton_decrement(r, J) < loss_tol
        it = 0
        predicted = None
        fresh = carry is None or carry.get("state") is None  # memory empty: a gradient step
        while it < max_iter and not converged:
            z_new, new_state, value, _, n_ls = _lbfgs_step(zj, state, handle)
            it += 1
            value = float(value)
            accepted = math.isfinite(value) and value < c
            restart = False
            if accepted:
                zj, c, state = z_new, value, new_state
                r, J, _ = host.evaluate(np.asarray(zj))  # cached: the line search's last trial
                predicted = gauss_newton_decrement(r, J)
                fresh = False
            elif not fresh:
                # the curvature memory (e.g. carried from a shorter window) gave a direction
                # the line search could not descend along: forget it and retry once from a
                # (unit-bounded) gradient step before calling this the jitter floor
                state = optax.tree.set(opt.init(zj), value=jnp.asarray(c), grad=jnp.asarray(J.T @ r))
                fresh = restart = True
            step = {"linesearch_steps": int(n_ls), "evaluations": host.evaluations, "restart": restart}
            _report(history, progress, (tag, it, max_iter), host.theta(zj), c, accepted, predicted, step)
            if (not accepted and not restart) or (accepted and predicted < loss_tol):
                converged = True
        if carry is not None:
            carry["state"] = state
        z = np.asarray(zj, float)
        r, J, c = host.evaluate(z)  # cached
    return z, r, J, c, it, converged


# --- optimistix Levenberg–Marquardt --------------------------------------------------------


def _rj_callback(z, args):
    handle, template = args
    n = template.shape[0]
    shapes = (jax.ShapeDtypeStruct((n,), jnp.float64), jax.ShapeDtypeStruct((n, z.shape[0]), jnp.float64))
    return jax.pure_callback(lambda zz, h: _lookup(h).residual_and_jacobian(zz, n), shapes, z, handle)


@jax.custom_jvp
def _residuals(z, args):
    return _rj_callback(z, args)[0]


@_residuals.defjvp
def _residuals_jvp(primals, tangents):
    z, args = primals
    dz, _ = tangents
    r, J = _rj_callback(z, args)
    return r, J @ dz


def _residual_fn(z, args):
    return _residuals(z, args), None


#: termination is ours (below), so optimistix's own Cauchy test is switched off
_LM = optx.LevenbergMarquardt(rtol=0.0, atol=0.0)


@eqx.filter_jit
def _lm_step(z, state, args):
    """One optimistix LM step: evaluate r, J at state.y_eval, accept or reject it, propose the next.

    Accepted or rejected by the trust region. Compiled once per residual length.
    """
    z, state, _ = _LM.step(_residual_fn, z, args, {}, state, frozenset())
    return z, state


_LM_INIT: dict = {}


def _lm_init(z, args):
    """The initial optimistix LM state at z.

    The state holds the linearisation's jaxpr as a static field, compared by identity
    in filter_jit's cache: one initial state per
    residual length and parameter count is kept and reused (with y_eval = z) so the step compiles once.
    """
    key = (args[1].shape[0], z.shape[0])
    if key not in _LM_INIT:
        f_struct = jax.ShapeDtypeStruct((key[0],), jnp.float64)
        _LM_INIT[key] = _LM.init(_residual_fn, z, args, {}, f_struct, None, frozenset())
    return eqx.tree_at(lambda s: s.y_eval, _LM_INIT[key], z)


def levenberg_marquardt(
    problem,
    z0,
    *,
    window_s=None,
    max_iter=30,
    xtol=1e-4,
    ftol=0.0,
    loss_tol=0.05,
    max_rejections=6,
    jitter_decrement=2.0,
    history=None,
    progress=None,
    tag="",
):
    """Minimise ½‖r(z)‖² from z0 with optimistix.LevenbergMarquardt.

    Every step (trial) costs one residual-and-Jacobian evaluation.

    Stopping rule (ours, checked on the host after each step), as L-BFGS's: the
    Gauss–Newton estimate of the remaining decrease ½gᵀ(JᵀJ)⁻¹g at the accepted point is
    below loss_tol (0.05: a tenth of the Δ(½χ²) = 0.5 of one standard deviation, i.e.
    statistically nothing left), checked also at the start. It ends *not converged*
    after max_rejections rejected steps in a row while the decrement left is above
    jitter_decrement (6: the trust region shrinks its radius 4× per rejection, so 6 in a
    row is a step 4096× shorter: a stall, e.g. a start the model's jitter traps, is not
    an optimum and its curvature is no interval), or after max_iter steps. (The
    hand-written LM stopped on "the last accepted step lowered the cost by < loss_tol";
    a trust region's short steps meet that early: from K×0.85, μ×1.25 it stopped 0.5 in
    ½χ² above the optimum, tools/identify_lm.py.) xtol, ftol: also stop when an
    accepted step moves |Δz|∞ < xtol *and* the decrement is below 10·loss_tol, or
    lowers the cost by less than ftol relative (0: off). And two rejected steps in a row
    once the decrement left is below jitter_decrement: the adaptive solve's cost
    jitters by ~1 in ½χ² between tolerances and phases (on the README's records the
    loss at one point moved by 0.6 when only the save-time padding changed), so a
    decrement that small is inside the jitter, and the rejected steps that follow each
    cost an evaluation without moving z (the README fit spent 6 of 12 that way).

    Args:
        problem: anything with ``evaluate(z, window_s) -> (r, J)`` (an identify Problem).
        z0: (2,) start, or a Problem's θ (clipped to the box).
        window_s: passed to the problem (run-up windows; None: whole records).
        max_iter: steps at most.
        xtol: see above.
        ftol: see above.
        loss_tol: the Gauss–Newton decrement that counts as converged.
        max_rejections: rejected steps in a row that end the minimisation.
        jitter_decrement: the decrement below which two rejections in a row end it.
        history: a list the iterations are appended to (None: none kept).
        progress: a progress callback (`text_progress`) or None.
        tag: the stage's name in the history and the progress bar.

    Returns:
        (z, r, J, cost, iterations, converged) with r, J at the returned z.

    Raises:
        SimulationError: the model fails at the start.
    """
    with HostObjective(problem, window_s) as host:
        z, r, J, c = _first(host, z0)
        args = (jnp.asarray(host.handle, jnp.int64), jnp.zeros(r.size))
        zj = jnp.asarray(z)
        state = _lm_init(zj, args)
        zj, state = _lm_step(zj, state, args)  # first step: evaluates z0 (cached), accepted
        it = 0
        rejected_in_row = 0
        predicted = gauss_newton_decrement(r, J)
        converged = predicted < loss_tol
        n_acc = int(state.num_accepted_steps)
        while it < max_iter and not converged:
            z_prev = np.asarray(zj)
            zj, state = _lm_step(zj, state, args)
            it += 1
            accepted = int(state.num_accepted_steps) > n_acc
            n_acc = int(state.num_accepted_steps)
            if accepted:
                z_new = np.asarray(zj)
                r, J, c_new = host.evaluate(z_new)  # cached
                rel = (c - c_new) / max(c, 1e-300)
                dz = float(np.max(np.abs(z_new - z_prev)))
                predicted = gauss_newton_decrement(r, J)
                c = c_new
                rejected_in_row = 0
            else:
                rejected_in_row += 1
            step = {"evaluations": host.evaluations}
            _report(history, progress, (tag, it, max_iter), host.theta(zj), c, accepted, predicted, step)
            if accepted and (predicted < loss_tol or rel < ftol or (dz < xtol and predicted < 10 * loss_tol)):
                converged = True
                break
            if predicted < jitter_decrement and rejected_in_row >= 2:
                converged = True  # at the cost's jitter floor: no descent left to find
                break
            if rejected_in_row >= max_rejections:
                # stalled: no step lowers the loss although the Gauss-Newton model
                # predicts a decrease above the jitter (a start the trust region cannot
                # leave): not an optimum, and not reported as one
                break
        z = np.asarray(zj, float)
        r, J, c = host.evaluate(z)  # cached
    return z, r, J, c, it, converged


def minimise(optimizer, problem, z0, carry=None, **kw):
    """`lbfgs` (carry: its memory) or `levenberg_marquardt` by name.

    Raises:
        InputError: an optimizer not in OPTIMIZERS.
    """
    if optimizer == "lbfgs":
        return lbfgs(problem, z0, carry=carry, **kw)
    if optimizer == "lm":
        return levenberg_marquardt(problem, z0, **kw)
    raise InputError(f"optimizer: must be one of {', '.join(OPTIMIZERS)}, got {optimizer!r}")
