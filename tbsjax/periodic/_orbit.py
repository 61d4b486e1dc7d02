"""Periodic steady states: the stroboscopic map, its fixed point by Newton, Floquet
multipliers, and forward sensitivities integrated with the primal.

At constant crank speed the vector field is periodic in time with the crank period
T = 2π/ω (θ1 = θ10 + ωt enters only through sin and cos). The stroboscopic map

    P(y; θ) = y(T)  of the solve from y(0) = y at t = 0 (crank angle θ10)

has the settled motion as a fixed point y* = P(y*) when that motion is periodic; a
period-N orbit (N revolutions) is a fixed point of P^N. Three layers:

* :func:`flow_with_sensitivities` — the state and its forward sensitivities
  S = ∂y(t)/∂(y0, θ) from one diffeqsolve of the augmented ODE
  dS/dt = J S + ∂f/∂θ (CVODES's simultaneous corrector idea for explicit solvers):
  the step-size controller measures the error of the primal states only, so the
  primal's steps are exactly those of a plain solve, and S costs a batched JVP of
  :func:`tbsjax.model.vector_field` per stage instead of ``jax.jacfwd`` through an
  adaptive solve (docs/periodic.md measures both).
* :func:`flow` and :func:`revolution_map` (P^N) — wrapped in :func:`jax.custom_jvp`
  whose rule integrates the tangent with the primal under the primal's step-size
  control, for exactly the inputs that carry a tangent (symbolic zeros tell which), so
  optimistix's Newton Jacobian and the implicit-function-theorem adjoint use it and
  only the tangents are batched under ``jax.jacfwd``'s vmap.
* :func:`periodic_orbit_fixed` — pure, jit/vmap-able, never raises: Newton on P^N for a
  static N (``optimistix.root_find`` with ``ImplicitAdjoint``, so ``jax.jacfwd`` of any
  function of the orbit with respect to Params is dy*/dθ = (I − ∂P/∂y)⁻¹ ∂P/∂θ), with
  the multipliers, residual and a status code (:data:`ORBIT_STATUS`).
* :func:`periodic_orbit` — the user's entry point: validates, settles a few cycles,
  tries N = 1 and then N = 2..max_period from further settled states, returns a
  :class:`PeriodicOrbit`.

States use the layout of :mod:`tbsjax.model`; "scaled" means divided by
:func:`tbsjax.model.state_scale` (0.1 mm at each lever arm, ×100/s for rates).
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
from ..model._equations import n_states, state_scale, vector_field
from ..model._params import Params
from ..model._scene import Scene
from ..solve._config import SolverConfig
from ..solve._simulate import initial_y

#: status codes of :class:`PeriodicOrbit` (``orbit.status``); 0 is the only ok one
from ._flow import DEFAULT_SOLVER, _check_wrt, check_scene, flow_with_sensitivities, revolution_map, settle

ORBIT_STATUS = {"periodic": 0, "not_converged": 1, "unstable": 2, "solver_failed": 3}
ORBIT_STATUS_NAMES = {v: k for k, v in ORBIT_STATUS.items()}


def default_tol(solver: SolverConfig) -> float:
    """Newton's default tolerance on the scaled step and residual (max norm): 0.1 ×
    the solver's tolerance. The map computed by an adaptive solve is smooth only down to
    ~1e-2 of the solver's tolerance (accept/reject decisions move with y): at Tsit5 1e-6
    Newton's residual stalls at ~1e-8 and settling by simulation at ~3e-7
    (docs/periodic.md), so a tighter Newton tolerance is noise."""
    return 0.1 * max(solver.rtol, solver.atol)


class PeriodicOrbit(eqx.Module):
    """A periodic steady state (arrays; batched by vmap; ``np.asarray`` works on fields).

    y0           (n_states,) state at t = 0 (crank angle params.theta10), equations.py layout
    period       () int: revolutions N of the orbit (1, 2, ...); 0 when none was found
    multipliers  (n_states,) complex: Floquet multipliers, eigenvalues of ∂P^N/∂y at y0,
                 sorted by decreasing modulus (NaN when no orbit was found)
    status       () int code, names in ORBIT_STATUS
    ok           () bool: status == periodic (a stable orbit, |m| < 1)
    residual     () ‖P^N(y0) − y0‖∞ in units of the state scales
    newton_iterations  () int
    """

    y0: jnp.ndarray
    period: jnp.ndarray
    multipliers: jnp.ndarray
    status: jnp.ndarray
    ok: jnp.ndarray
    residual: jnp.ndarray
    newton_iterations: jnp.ndarray

    @property
    def status_name(self) -> str:
        """The status as a word (unbatched orbits only)."""
        return ORBIT_STATUS_NAMES.get(int(self.status), f"unknown({int(self.status)})")

    @property
    def max_multiplier(self):
        """|m|max, the contraction factor per N revolutions of a stable orbit."""
        return jnp.max(jnp.abs(self.multipliers), axis=-1)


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
    """dy*/dθ at a fixed point y0 of P^N (an orbit's y0) by the implicit function
    theorem, dy*/dθ = (I − ∂P/∂y)⁻¹ ∂P/∂θ, both factors from one
    flow_with_sensitivities solve over the N revolutions (pure; jit/vmap-able; never
    raises).

    Returns ({name: (n,)}, jac (n, n) = ∂P^N/∂y at y0 (its eigenvalues are the Floquet
    multipliers), status () diffrax RESULTS code). With the record's own sensitivities
    from y0 (flow_with_sensitivities over the record's times) the model's Jacobian is
    dys/dθ = dys_dy0 @ dy*/dθ + dys_dparams[θ]: two sensitivity solves in all, the
    Gauss–Newton Jacobian of the quasi-steady fit without differentiating Newton.
    """
    wrt = _check_wrt(wrt)
    t1 = int(period) * params.period
    ys, dy0, dp, status = flow_with_sensitivities(params, y0, t1[None], scene=scene, solver=solver, wrt=wrt)
    jac = dy0[0]
    A = jnp.eye(jac.shape[0]) - jac
    out = {}
    for k in wrt:
        rhs = dp[k][0]
        if k == "omega":  # the N revolutions' end moves with ω
            rhs = rhs + vector_field(t1, ys[0], (params, scene)) * (-t1 / params.omega)
        out[k] = jnp.linalg.solve(A, rhs)
    return out, jac, status


def _multipliers(p, y0, period, scene, solver):
    """(P^N(y0), eigenvalues of ∂P^N/∂y at y0 sorted by |m| descending, failed)."""
    p, y0 = jax.lax.stop_gradient((p, y0))

    def step(y):
        y1, code = revolution_map(p, y, period=period, scene=scene, solver=solver)
        return y1, (y1, code)

    J, (y1, failed) = jax.jacfwd(step, has_aux=True)(y0)
    J = jnp.where(jnp.isfinite(J), J, 0.0)
    m = jnp.linalg.eigvals(J)
    m = m[jnp.argsort(-jnp.abs(m))]
    return y1, m, failed


@traced_without_callbacks
def periodic_orbit_fixed(
    params: Params,
    y_guess,
    *,
    period: int = 1,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
    tol: float | None = None,
    max_newton: int = 10,
    method: str = "newton",
    multipliers: bool = True,
) -> PeriodicOrbit:
    """Newton on P^N(y) = y from y_guess for a static period N (pure; jit/vmap-able;
    never raises: the status says what happened).

    The unknown is the scaled offset z = (y − y_guess)/state_scale; Newton stops when
    both its step and the residual (P^N(y) − y)/state_scale are ≤ tol in the max norm
    (default :func:`default_tol`, 0.1 × the solver's tolerance).
    y0 is differentiable by the implicit function theorem (optimistix ImplicitAdjoint):
    ``jax.jacfwd`` of any function of ``orbit.y0`` with respect to Params is cheap.
    A warm start (the previous optimizer iterate's or a sweep neighbour's y0) usually
    converges in one or two iterations.

    method       static: 'newton' (optimistix Newton: the map's Jacobian, n + 1
                 sensitivity directions, at every iteration) or 'chord' (optimistix
                 Chord: the Jacobian once, at y_guess, then one plain revolution per
                 iteration; converges linearly at a rate ~ the change of the Jacobian
                 between y_guess and y*, cheaper from a good warm start)
    multipliers  static: False skips the Floquet multipliers (one more sensitivity solve
                 at y*); they are then NaN and a converged orbit counts as 'periodic'
                 without a stability check
    """
    check_scene(scene, solver)
    if method not in ("newton", "chord"):
        raise InputError(f"method: must be 'newton' or 'chord', got {method!r}")
    period = int(period)
    if period < 1:
        raise InputError(f"period: must be an integer >= 1, got {period!r}")
    tol = default_tol(solver) if tol is None else float(tol)
    y_guess = jnp.asarray(y_guess, jnp.float64)

    def residual(z, args):
        p, yg = args
        scale = state_scale(scene, p)
        y = yg + scale * z
        y1, failed = revolution_map(p, y, period=period, scene=scene, solver=solver)
        return (y1 - y) / scale, failed

    root_finder = optx.Newton if method == "newton" else optx.Chord
    newton = root_finder(rtol=tol, atol=tol, norm=optx.max_norm)
    z0 = jnp.zeros_like(y_guess)
    sol = optx.root_find(
        residual, newton, z0, args=(params, y_guess), has_aux=True, max_steps=max_newton, throw=False
    )
    y_star = y_guess + state_scale(scene, params) * sol.value
    if multipliers:
        y1, mult, failed = _multipliers(params, y_star, period, scene, solver)
    else:
        y1, failed = revolution_map(
            *jax.lax.stop_gradient((params, y_star)), period=period, scene=scene, solver=solver
        )
        mult = jnp.full(y_star.shape, jnp.nan + 0j)
    scale = jax.lax.stop_gradient(state_scale(scene, params))
    res = jnp.max(jnp.abs((y1 - jax.lax.stop_gradient(y_star)) / scale))
    converged = (sol.result == optx.RESULTS.successful) & jnp.isfinite(res) & (res <= 10 * tol)
    solver_failed = (failed > 0) | (sol.aux > 0)
    stable = (jnp.max(jnp.abs(mult)) < 1.0) if multipliers else jnp.asarray(True)
    status = jnp.where(
        solver_failed,
        ORBIT_STATUS["solver_failed"],
        jnp.where(
            ~converged,
            ORBIT_STATUS["not_converged"],
            jnp.where(stable, ORBIT_STATUS["periodic"], ORBIT_STATUS["unstable"]),
        ),
    ).astype(jnp.int32)
    found = (status == ORBIT_STATUS["periodic"]) | (status == ORBIT_STATUS["unstable"])
    mult = jnp.where(converged & ~solver_failed, mult, jnp.nan + 0j)
    return PeriodicOrbit(
        y0=y_star,
        period=jnp.where(found, period, 0).astype(jnp.int32),
        multipliers=mult,
        status=status,
        ok=status == ORBIT_STATUS["periodic"],
        residual=res,
        newton_iterations=jnp.asarray(sol.stats["num_steps"], jnp.int32),
    )


# --- the user-facing entry point -----------------------------------------------------------


@functools.cache
def _compiled_fixed(scene, solver, period, tol, max_newton, method="newton"):
    return jax.jit(
        functools.partial(
            periodic_orbit_fixed,
            period=period,
            scene=scene,
            solver=solver,
            tol=tol,
            max_newton=max_newton,
            method=method,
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

    params         Params (concrete; validated)
    y_guess        (n,) start (default: the paper's centred start, tbsjax.solve.initial_y);
                   a warm start (a neighbour's or the previous iterate's orbit.y0) with
                   settle_cycles=0 skips the settling
    settle_cycles  revolutions simulated from y_guess before Newton (Newton from 2 settling
                   cycles can diverge, from 5 it converges in 2–3 iterations: issue 12)
    max_period     if N = 1 fails (Newton diverges or |m| > 1), N = 2..max_period are tried,
                   each from max(settle_cycles, 5) further settled revolutions
    tol            Newton's tolerance on the scaled step and residual (max norm); default
                   0.1 × the solver's tolerance (see default_tol)
    method         'newton' or 'chord' (see periodic_orbit_fixed)
    Returns a PeriodicOrbit (unbatched). The first stable orbit found is returned;
    otherwise the first unstable one (status 'unstable'); otherwise status
    'not_converged' (or 'solver_failed') with period 0 and y0 the last settled state.
    Never raises for a motion that is not periodic; raises InputError for bad input.
    Differentiate with :func:`periodic_orbit_fixed` at the found period, warm-started
    from orbit.y0.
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
    if method not in ("newton", "chord"):
        raise InputError(f"method: must be 'newton' or 'chord', got {method!r}")
    n = n_states(scene)
    y = initial_y(params, scene) if y_guess is None else jnp.asarray(y_guess, jnp.float64)
    if y.shape != (n,) or not bool(jnp.all(jnp.isfinite(y))):
        raise InputError(
            f"y_guess: must be {n} finite numbers (state layout of tbsjax.model), got shape {tuple(y.shape)}"
        )
    settle_fn = _compiled_settle(scene, solver)
    first_bad = None
    for N in range(1, max_period + 1):
        # a failed warm start (settle_cycles = 0) is retried from 5 settled revolutions
        cycles = settle_cycles if N == 1 else max(settle_cycles, 5)
        if cycles > 0:
            y, st = settle_fn(params, y, float(cycles))
            if int(st) != 0:
                return _failed(n, y, "solver_failed")
        orbit = _compiled_fixed(scene, solver, N, float(tol), int(max_newton), method)(params, y)
        orbit = jax.tree_util.tree_map(np.asarray, orbit)
        if bool(orbit.ok):
            return orbit
        if first_bad is None or (
            int(first_bad.status) != ORBIT_STATUS["unstable"]
            and int(orbit.status) == ORBIT_STATUS["unstable"]
        ):
            first_bad = orbit
        if int(orbit.status) == ORBIT_STATUS["solver_failed"]:
            break
    if int(first_bad.status) == ORBIT_STATUS["unstable"]:
        return first_bad
    return _failed(n, y, ORBIT_STATUS_NAMES[int(first_bad.status)], first_bad)


def _failed(n, y, status, orbit=None):
    code = ORBIT_STATUS[status]
    return PeriodicOrbit(
        y0=np.asarray(y),
        period=np.asarray(0, np.int32),
        multipliers=np.full(n, np.nan + 0j),
        status=np.asarray(code, np.int32),
        ok=np.asarray(False),
        residual=np.asarray(np.nan if orbit is None else orbit.residual),
        newton_iterations=np.asarray(0 if orbit is None else orbit.newton_iterations, np.int32),
    )
