"""Periodic steady states: fixed points of the stroboscopic map and the user's entry point.

Also Floquet multipliers and the orbit's derivative. One module: the fixed points and
the driver that tries them are one job.

At constant crank speed the vector field is periodic in time with the crank period
T = 2π/ω (θ1 = θ10 + ωt enters only through sin and cos). The stroboscopic map

    P(y; θ) = y(T)  of the solve from y(0) = y at t = 0 (crank angle θ10)

has the settled motion as a fixed point y* = P(y*) when that motion is periodic; a
period-N orbit (N revolutions) is a fixed point of P^N. On the flow of
`tbsjax.periodic` (``_flow``):

* [`periodic_orbit_fixed`][tbsjax.periodic.periodic_orbit_fixed] — pure, jit/vmap-able, never raises: Newton on P^N
  (``optimistix.root_find`` with ``ImplicitAdjoint``, so ``jax.jacfwd`` of any function of
  the orbit with respect to Params is dy*/dθ = (I − ∂P/∂y)⁻¹ ∂P/∂θ), or the chord
  iteration with a monodromy kept fixed (the caller's, e.g. the previous fit iterate's,
  so a warm start costs one plain revolution per iteration); the multipliers, residual
  and a status code.
* [`floquet_multipliers`][tbsjax.periodic.floquet_multipliers] and [`orbit_sensitivities`][tbsjax.periodic.orbit_sensitivities] — from a monodromy.
* [`periodic_orbit`][tbsjax.periodic.periodic_orbit] — the user's entry point: validates, settles a few cycles,
  tries N = 1 and then N = 2..max_period from further settled states, returns a
  [`PeriodicOrbit`][tbsjax.periodic.PeriodicOrbit].

Statuses are int32 codes of [`tbsjax.solve.STATUS_NAMES`][tbsjax.solve.STATUS_NAMES]: 0 a stable orbit,
``not_converged``, ``unstable`` (|m| ≥ 1), or the solver's own failure code. States use
the layout of `tbsjax.model`; "scaled" means divided by
[`tbsjax.model.state_scale`][tbsjax.model.state_scale] (0.1 mm at each lever arm, ×100/s for rates).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._compat import traced_without_callbacks
from .._errors import InputError
from ..model._equations import n_states, state_scale
from ..model._params import Params
from ..model._scene import Scene
from ..solve._config import SolverConfig
from ..solve._simulate import NOT_CONVERGED, UNSTABLE, initial_y, status_name
from ._flow import DEFAULT_SOLVER, _check_names, check_scene, monodromy, revolution_map, settle

METHODS = ("newton", "chord")
#: a PeriodicOrbit's fields: jax arrays from the pure core, numpy from periodic_orbit
Array = jax.Array | np.ndarray


def default_tol(solver: SolverConfig) -> float:
    """Newton's default tolerance on the scaled step and residual (max norm).

    It is 0.1 × the solver's tolerance.

    The map computed by an adaptive solve is smooth only down to ~1e-2 of the solver's
    tolerance (accept/reject decisions move with y), so a tighter fixed-point tolerance
    would chase that noise (docs/periodic.md measures the floor).

    Args:
        solver: the solver of the map.

    Returns:
        float: 0.1 × max(solver.rtol, solver.atol).
    """
    return 0.1 * max(solver.rtol, solver.atol)


class AbstractOrbit(eqx.Module):
    """What every orbit result reports beside its fields.

    Its status as a word and its largest multiplier (the fields are the concrete class's).
    """

    multipliers: eqx.AbstractVar[Array]
    status: eqx.AbstractVar[Array]

    @property
    def status_name(self) -> str:
        """The status as a word (unbatched orbits only)."""
        return status_name(self.status)

    @property
    def max_multiplier(self):
        """|m|max: the factor a deviation from the orbit grows (≥ 1) or contracts by per N revolutions."""
        return jnp.max(jnp.abs(self.multipliers), axis=-1)


class PeriodicOrbit(AbstractOrbit):
    """A periodic steady state (arrays; batched by vmap; ``np.asarray`` works on fields).

    Attributes:
        y0: (n_states,) state at t = 0 (crank angle params.theta10), tbsjax.model layout.
        period: () int32 revolutions N of the orbit (1, 2, ...); 0 when none was found.
        multipliers: (n_states,) complex Floquet multipliers, eigenvalues of ∂P^N/∂y at
            y0 sorted by decreasing modulus (NaN when not computed or no orbit found).
        status: () int32 code of [`tbsjax.solve.STATUS_NAMES`][tbsjax.solve.STATUS_NAMES] (0: a stable orbit).
        ok: () bool, status == 0.
        residual: () ‖P^N(y0) − y0‖∞ in units of the state scales.
        newton_iterations: () int32 iterations of the fixed-point method.
    """

    y0: Array
    period: Array
    multipliers: Array
    status: Array
    ok: Array
    residual: Array
    newton_iterations: Array


def floquet_multipliers(jac):
    """Eigenvalues of a monodromy, sorted by decreasing modulus (pure; jit/vmap-able).

    Args:
        jac: (n, n) ∂P^N/∂y (non-finite entries, from a failed solve, count as 0).

    Returns:
        (n,) complex multipliers.
    """
    jac = jnp.where(jnp.isfinite(jac), jac, 0.0)
    m = jnp.linalg.eigvals(jac)
    return m[jnp.argsort(-jnp.abs(m))]


@traced_without_callbacks
def orbit_sensitivities(
    params: Params,
    y0,
    *,
    period: int = 1,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
    wrt=("K", "mu"),
):
    """dy*/dθ at a fixed point y0 of P^N by the implicit function theorem.

    dy*/dθ = (I − ∂P/∂y)⁻¹ ∂P/∂θ, both factors from one
    [`monodromy`][tbsjax.periodic.monodromy] solve (pure; jit/vmap-able; never raises).

    With the record's own tangents from y0 the model's Jacobian is
    dys/dθ = dys_dy0 @ dy*/dθ + dys_dparams[θ], without differentiating Newton.

    Args:
        params: the parameters (traced).
        y0: (n,) an orbit's state at t = 0.
        period: revolutions N (static).
        scene: the scene (static).
        solver: an explicit solver (static).
        wrt: static tuple of Params field names.

    Returns:
        (dy_dtheta, jac, status): {name: (n,)}; jac (n, n) = ∂P^N/∂y at y0; status ()
        int32 (0 = successful).

    Raises:
        InputError: an implicit solver or an unknown parameter name.
    """
    wrt = _check_names(wrt, "wrt")
    k = len(wrt)
    dtheta = {name: jnp.zeros(k).at[i].set(1.0) for i, name in enumerate(wrt)}
    _, jac, dp, status = monodromy(params, y0, dtheta, period=period, scene=scene, solver=solver)
    dy = jnp.linalg.solve(jnp.eye(jac.shape[0]) - jac, dp)
    return {name: dy[:, i] for i, name in enumerate(wrt)}, jac, status


def _chord(p, y_guess, jac, *, period, scene, solver, tol, max_iter):
    """The chord iteration y ← y + (I − Φ)⁻¹ (P^N(y) − y) with Φ = `jac` fixed.

    One plain revolution map per iteration. Stops when the scaled residual at y is ≤ 10·tol
    (status 0), when it does not at least halve (``not_converged``: stalled, a fresh
    Newton is due), on a solver failure (its code), or after max_iter iterations.
    Returns (y, residual at y, iterations, status).
    """
    scale = state_scale(scene, p)
    lu = jax.scipy.linalg.lu_factor(jnp.eye(jac.shape[0]) - jac)

    def cond(c):
        k, _, _, _, _, stop = c
        return (~stop) & (k < max_iter)

    def body(c):
        k, y, prev, _, _, _ = c
        y1, code = revolution_map(p, y, period=period, scene=scene, solver=solver)
        g = y1 - y
        err = jnp.where(code == 0, jnp.max(jnp.abs(g / scale)), jnp.inf)
        converged = err <= 10 * tol
        stalled = ~jnp.isfinite(err) | (err > 0.5 * prev)
        stop = converged | stalled
        status = jnp.where(converged, 0, jnp.where(code != 0, code, NOT_CONVERGED))
        step = jax.scipy.linalg.lu_solve(lu, jnp.where(jnp.isfinite(g), g, 0.0))
        return k + 1, jnp.where(stop, y, y + step), err, err, status.astype(jnp.int32), stop

    init = (
        jnp.zeros((), jnp.int32),
        y_guess,
        jnp.inf,
        jnp.inf,
        jnp.int32(NOT_CONVERGED),
        jnp.zeros((), bool),
    )
    k, y, _, err, status, stop = jax.lax.while_loop(cond, body, init)
    return y, err, k, jnp.where(stop, status, NOT_CONVERGED).astype(jnp.int32)


def _newton(p, y_guess, *, period, scene, solver, tol, max_iter):
    """Newton on the scaled offset from y_guess.

    optimistix, ImplicitAdjoint: y is differentiable with respect to p. Returns
    (y, iterations, converged, solver code).
    """

    def residual(z, args):
        q, yg = args
        scale = state_scale(scene, q)
        y = yg + scale * z
        y1, code = revolution_map(q, y, period=period, scene=scene, solver=solver)
        return (y1 - y) / scale, code

    root: optx.Solution = optx.root_find(
        residual,
        optx.Newton(rtol=tol, atol=tol, norm=optx.max_norm),
        jnp.zeros_like(y_guess),
        args=(p, y_guess),
        has_aux=True,
        max_steps=max_iter,
        throw=False,
    )
    y = y_guess + state_scale(scene, p) * root.value
    iterations = jnp.asarray(root.stats["num_steps"], jnp.int32)
    return y, iterations, root.result == optx.RESULTS.successful, root.aux


@traced_without_callbacks
def periodic_orbit_fixed(
    params: Params,
    y_guess,
    *,
    method: str = "newton",
    period: int = 1,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
    tol: float | None = None,
    max_newton: int = 10,
    monodromy_guess=None,
    multipliers: bool = True,
) -> PeriodicOrbit:
    """The fixed point of P^N near y_guess for a static period N.

    Pure; jit/vmap-able; never raises: the status says what happened.

    ``method="newton"``: optimistix Newton on the scaled offset z = (y − y_guess)/scale,
    stopping when both its step and the residual are ≤ tol in the max norm; the map's
    Jacobian (n + 1 sensitivity directions) at every iteration. y0 is differentiable by
    the implicit function theorem (optimistix ImplicitAdjoint): ``jax.jacfwd`` of any
    function of ``orbit.y0`` with respect to Params is cheap.

    ``method="chord"``: y ← y + (I − Φ)⁻¹ (P^N(y) − y) with one monodromy Φ for all
    iterations — `monodromy_guess` (the caller's last, e.g. the previous fit iterate's
    or a sweep neighbour's) or, without it, Φ at y_guess — one plain revolution per
    iteration; it stops at a scaled residual ≤ 10·tol, or as ``not_converged`` when the
    residual does not at least halve (then a fresh Newton is due). Converges linearly
    at a rate ~ the change of Φ between y_guess and y*. Its y0 carries no derivative.

    Args:
        params: the parameters (traced).
        y_guess: (n,) start (a warm start usually converges in one or two iterations).
        method: static, ``"newton"`` or ``"chord"``.
        period: revolutions N (static, ≥ 1).
        scene: the scene (static).
        solver: the solver (static; the chord and the multipliers need an explicit one).
        tol: fixed-point tolerance on the scaled residual (default [`default_tol`][tbsjax.periodic.default_tol]).
        max_newton: iterations at most (static).
        monodromy_guess: (n, n) Φ for the chord (None: computed at y_guess).
        multipliers: static; False skips the Floquet multipliers (one more sensitivity
            solve at y*): they are then NaN and a converged orbit has status 0 without
            a stability check.

    Returns:
        PeriodicOrbit: status 0 (stable), ``unstable``, ``not_converged`` or the
        solver's failure code; period N when a fixed point was found, else 0.

    Raises:
        InputError: bad scene, method or period.
    """
    check_scene(scene, solver)
    if method not in METHODS:
        raise InputError(f"method: must be 'newton' or 'chord', got {method!r}")
    period = int(period)
    if period < 1:
        raise InputError(f"period: must be an integer >= 1, got {period!r}")
    tol = default_tol(solver) if tol is None else float(tol)
    y_guess = jnp.asarray(y_guess, jnp.float64)
    kw = dict(period=period, scene=scene, solver=solver)
    scale = jax.lax.stop_gradient(state_scale(scene, params))
    res = None
    if method == "newton":
        y_star, iterations, converged, code = _newton(params, y_guess, tol=tol, max_iter=max_newton, **kw)
    else:
        p0, y0 = jax.lax.stop_gradient((params, y_guess))
        jac = monodromy(p0, y0, **kw)[1] if monodromy_guess is None else jnp.asarray(monodromy_guess)
        y_star, res, iterations, code = _chord(
            p0, y0, jax.lax.stop_gradient(jac), tol=tol, max_iter=max_newton, **kw
        )
        converged = code == 0
        code = jnp.where(code == NOT_CONVERGED, 0, code)  # the solver's own code, 0 if it ran
    p_, y_ = jax.lax.stop_gradient((params, y_star))
    code_m = jnp.zeros((), jnp.int32)
    mult = jnp.full(y_star.shape, jnp.nan + 0j)
    if multipliers:
        y1, jac_star, _, code_m = monodromy(p_, y_, **kw)
        mult = floquet_multipliers(jac_star)
        res = jnp.max(jnp.abs((y1 - y_) / scale))
    elif res is None:  # Newton's residual at its last iterate (the chord's is known)
        y1, code_m = revolution_map(p_, y_, **kw)
        res = jnp.max(jnp.abs((y1 - y_) / scale))
    converged = converged & jnp.isfinite(res) & (res <= 10 * tol)
    solver_code = jnp.where(code != 0, code, code_m)
    stable = (jnp.max(jnp.abs(mult)) < 1.0) if multipliers else jnp.asarray(True)
    status = jnp.where(
        solver_code != 0,
        solver_code,
        jnp.where(~converged, NOT_CONVERGED, jnp.where(stable, 0, UNSTABLE)),
    ).astype(jnp.int32)
    found = (status == 0) | (status == UNSTABLE)
    return PeriodicOrbit(
        y0=y_star,
        period=jnp.where(found, period, 0).astype(jnp.int32),
        multipliers=jnp.where(found, mult, jnp.nan + 0j),
        status=status,
        ok=status == 0,
        residual=res,
        newton_iterations=iterations,
    )


# --- the user-facing entry point -----------------------------------------------------------


@functools.cache
def _compiled_fixed(scene, solver, period, tol, max_newton, method="newton", multipliers=True):
    return jax.jit(
        functools.partial(
            periodic_orbit_fixed,
            period=period,
            scene=scene,
            solver=solver,
            tol=tol,
            max_newton=max_newton,
            method=method,
            multipliers=multipliers,
        )
    )


@functools.cache
def _compiled_settle(scene, solver):
    return jax.jit(functools.partial(settle, scene=scene, solver=solver))


def _check_count(name, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
        raise InputError(f"{name}: must be an integer in [{lo}, {hi}], got {v!r}")


def periodic_orbit(
    params: Params,
    *,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
    y_guess=None,
    settle_cycles: int = 5,
    max_period: int = 4,
    tol: float | None = None,
    max_newton: int = 10,
    method: str = "newton",
) -> PeriodicOrbit:
    """The settled periodic motion of the mechanism at constant crank speed.

    Tries N = 1 after `settle_cycles` revolutions from y_guess; if that fails (no
    convergence, |m| ≥ 1), N = 2..max_period, each from max(settle_cycles, 5) further
    settled revolutions (a failed warm start is retried from 5). Never raises for a
    motion that is not periodic. Differentiate with [`periodic_orbit_fixed`][tbsjax.periodic.periodic_orbit_fixed] at
    the found period, warm-started from orbit.y0.

    Args:
        params: the parameters (concrete; validated).
        scene: the scene (static).
        solver: the solver (static).
        y_guess: (n,) start (default: the paper's centred start); a warm start (a
            neighbour's or the previous iterate's orbit.y0) with settle_cycles=0 skips
            the settling.
        settle_cycles: revolutions simulated from y_guess before the fixed point
            (Newton from 2 settled cycles can diverge, from 5 it converges in 2–3
            iterations).
        max_period: the longest period N tried.
        tol: the fixed-point tolerance (see [`default_tol`][tbsjax.periodic.default_tol]).
        max_newton: iterations at most per period.
        method: ``"newton"`` or ``"chord"`` (see [`periodic_orbit_fixed`][tbsjax.periodic.periodic_orbit_fixed]).

    Returns:
        PeriodicOrbit (unbatched numpy fields): the first stable orbit found; otherwise
        the first unstable one; otherwise status ``not_converged`` (or the solver's
        failure code) with period 0 and y0 the last settled state.

    Raises:
        InputError: bad input (the message names the field).
    """
    if not isinstance(params, Params):
        raise InputError(f"params: must be a tbsjax.Params, got {type(params).__name__}")
    check_scene(scene, solver)
    params.validate()
    _check_count("settle_cycles", settle_cycles, 0, 10_000)
    _check_count("max_period", max_period, 1, 64)
    _check_count("max_newton", max_newton, 1, 1000)
    tol = default_tol(solver) if tol is None else tol
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 1e-15 <= tol <= 1e-2:
        raise InputError(f"tol: must be a number in [1e-15, 0.01], got {tol!r}")
    if method not in METHODS:
        raise InputError(f"method: must be 'newton' or 'chord', got {method!r}")
    n = n_states(scene)
    y = initial_y(params, scene) if y_guess is None else jnp.asarray(y_guess, jnp.float64)
    if y.shape != (n,) or not bool(jnp.all(jnp.isfinite(y))):
        raise InputError(
            f"y_guess: must be {n} finite numbers (state layout of tbsjax.model), got shape {tuple(y.shape)}"
        )
    settle_fn = _compiled_settle(scene, solver)
    first_bad: PeriodicOrbit | None = None
    for N in range(1, max_period + 1):
        cycles = settle_cycles if N == 1 else max(settle_cycles, 5)
        if cycles > 0:
            y, st = settle_fn(params, y, float(cycles))
            if int(st) != 0:
                return _failed(n, y, int(st))
        orbit = _compiled_fixed(scene, solver, N, float(tol), int(max_newton), method)(params, y)
        orbit = jax.tree_util.tree_map(np.asarray, orbit)
        if bool(orbit.ok):
            return orbit
        if first_bad is None or (int(first_bad.status) != UNSTABLE and int(orbit.status) == UNSTABLE):
            first_bad = orbit
        if int(orbit.status) not in (NOT_CONVERGED, UNSTABLE):  # the solver failed
            break
    assert first_bad is not None  # the loop ran at least once (max_period >= 1)
    if int(first_bad.status) == UNSTABLE:
        return first_bad
    return _failed(n, y, int(first_bad.status), first_bad)


def _failed(n, y, code, orbit=None):
    return PeriodicOrbit(
        y0=np.asarray(y),
        period=np.asarray(0, np.int32),
        multipliers=np.full(n, np.nan + 0j),
        status=np.asarray(code, np.int32),
        ok=np.asarray(False),
        residual=np.asarray(np.nan if orbit is None else orbit.residual),
        newton_iterations=np.asarray(0 if orbit is None else orbit.newton_iterations, np.int32),
    )
