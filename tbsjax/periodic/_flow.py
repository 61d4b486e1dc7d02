"""The stroboscopic map and forward sensitivities integrated with the primal.

At constant crank speed the vector field is periodic in time with the crank period
T = 2π/ω. The flow over given times from y(0) = y0 at t = 0 (crank angle θ10):

* :func:`flow_with_sensitivities` — the state and its forward sensitivities
  S = ∂y(t)/∂(y0, θ) from one diffeqsolve of the augmented ODE dS/dt = J S + ∂f/∂θ
  (CVODES's simultaneous corrector idea for explicit solvers): the step-size controller
  measures the error of the primal states only, so the primal's steps are exactly those
  of a plain solve, and S costs a batched JVP of the vector field per stage instead of
  ``jax.jacfwd`` through an adaptive solve.
* :func:`flow` and :func:`revolution_map` (P^N) — wrapped in :func:`jax.custom_jvp`
  whose rule integrates the tangent with the primal under the primal's step-size
  control, for exactly the inputs that carry a tangent (symbolic zeros tell which), so
  optimistix's Newton Jacobian and the implicit-function-theorem adjoint use it and
  only the tangents are batched under ``jax.jacfwd``'s vmap.
* :func:`settle` — revolutions by plain simulation.

States use the layout of :func:`tbsjax.model.vector_field`.
"""

from __future__ import annotations

import functools

import diffrax
import jax
import jax.numpy as jnp

from .._compat import traced_without_callbacks
from .._errors import InputError
from ..model._equations import vector_field
from ..model._params import Params
from ..model._scene import Scene
from ..solve._config import SolverConfig
from ..solve._factory import primal_norm, stepping

#: status codes of :class:`PeriodicOrbit` (``orbit.status``); 0 is the only ok one

#: the solver used when none is given: the quasi-steady fit's (tbsjax.identify.loss.FIT_SOLVER)
DEFAULT_SOLVER = SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=200_000)


def check_scene(scene: Scene, solver: SolverConfig) -> None:
    """InputError unless a periodic orbit of `scene` is defined (constant crank speed,
    clearance joint, no accumulating audit states)."""
    if not isinstance(scene, Scene):
        raise InputError(f"scene: must be a tbsjax.Scene, got {type(scene).__name__}")
    if not isinstance(solver, SolverConfig):
        raise InputError(f"solver: must be a tbsjax.SolverConfig, got {type(solver).__name__}")
    if scene.joint != "clearance":
        raise InputError(
            "joint: a periodic orbit needs joint = 'clearance' (the ideal joint "
            "has no state; its motion is periodic in closed form)"
        )
    if scene.drive != "constant_speed":
        raise InputError(
            "drive: a periodic orbit needs drive = 'constant_speed' (with the "
            "motor the period is not known in advance)"
        )
    if scene.energy_audit:
        raise InputError(
            "energy_audit: must be false for a periodic orbit (the audit's work "
            "and dissipation grow every cycle, they are not periodic)"
        )


def _solve(p: Params, y0, saveat, t1, *, scene, solver, terms_and_state=None, args=None):
    """One diffeqsolve from t = 0 (throw=False, forward-mode adjoint); the error control
    is on the primal states only (tbsjax.solve.primal_norm)."""
    ctrl, stepper = stepping(p, scene, solver, reverse=False, norm=primal_norm)
    term, state = terms_and_state if terms_and_state is not None else (diffrax.ODETerm(vector_field), y0)
    return diffrax.diffeqsolve(
        term,
        stepper,
        t0=0.0,
        t1=t1,
        dt0=solver.dt0,
        y0=state,
        args=(p, scene) if args is None else args,
        saveat=saveat,
        stepsize_controller=ctrl,
        max_steps=solver.max_steps,
        throw=False,
        adjoint=diffrax.ForwardMode(),
    )


def _tangent_term(names: tuple[str, ...], scene: Scene):
    """ODETerm of (y, s): one tangent s = ∂y/∂(inputs)·(dy0, dθ) integrated with the
    primal, ds/dt = J s + (∂f/∂θ) dθ (a JVP of the vector field). args = (params, scene,
    dθ {name: ()}). Under jax.jacfwd's vmap only s and dθ are batched: the primal, its
    error control and the step sequence stay unbatched (one solve for all directions)."""

    def field(t, state, args):
        p, _, dtheta = args
        y, s = state
        theta = {k: getattr(p, k) for k in names}

        def f(yy, th):
            pp = p.replace(**th) if th else p
            return vector_field(t, yy, (pp, scene))

        return jax.jvp(f, (y, theta), (s, dtheta))

    return diffrax.ODETerm(field)


def _check_sensitivity_solver(solver: SolverConfig):
    if solver.implicit:
        raise InputError(
            f"solver: forward sensitivities need an explicit solver (e.g. 'Tsit5'), got {solver.name!r}"
        )


def _check_wrt(wrt):
    wrt = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    names = set(Params.__dataclass_fields__)
    for k in wrt:
        if k not in names:
            raise InputError(f"wrt: unknown parameter {k!r}; allowed: {', '.join(sorted(names))}")
    if len(set(wrt)) != len(wrt):
        raise InputError(f"wrt: names a parameter twice: {wrt!r}")
    return wrt


@traced_without_callbacks
def flow_with_sensitivities(
    params: Params,
    y0,
    t_save,
    *,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
    wrt=("K", "mu"),
):
    """States and forward sensitivities at `t_save` from y(0) = y0, one diffeqsolve
    (pure; jit/vmap-able; never raises).

    params  Params (traced); y0 (n,) state at t = 0; t_save (N,) increasing times > 0, s
    wrt     static tuple of Params field names
    Returns (ys (N, n), dys_dy0 (N, n, n) with [i, a, b] = ∂y_a(t_i)/∂y0_b,
    dys_dparams {name: (N, n)} at fixed t_save, status () diffrax RESULTS code, 0 = ok).
    Error control is on the primal states only (PIDController's ``norm=``), so the steps
    and ys are those of a plain solve of the same solver and tolerances. Outputs are NaN
    where status != 0.
    """
    check_scene(scene, solver)
    _check_sensitivity_solver(solver)
    wrt = _check_wrt(wrt)
    ts = jnp.asarray(t_save, jnp.float64)
    y0 = jnp.asarray(y0, jnp.float64)
    fn = _flow_fn(scene, solver)

    def states(y, theta):
        ys, code = fn(params.replace(**theta) if theta else params, y, ts)
        return ys, (ys, code)

    # jacfwd of the custom-JVP flow: n + len(wrt) tangents batched over one solve whose
    # primal and steps stay unbatched (a batched JVP is ~2× cheaper than linearize +
    # vmap of one-hot parameter tangents, measured: docs/notes/issue-12.md)
    (dys_dy0, dys_dp), (ys, code) = jax.jacfwd(states, argnums=(0, 1), has_aux=True)(
        y0, {k: getattr(params, k) for k in wrt}
    )
    return ys, dys_dy0, dys_dp, code.astype(jnp.int32)


# --- the stroboscopic map -------------------------------------------------------------


def _is_zero(t):
    return isinstance(t, jax.custom_derivatives.SymbolicZero)


@functools.cache
def _flow_fn(scene: Scene, solver: SolverConfig):
    """(params, y0, t_save) -> (ys (M, n), code) for static (scene, solver); code is the
    diffrax RESULTS code as a float, 0 = success (a float so the custom JVP can give it a
    zero tangent). The JVP rule
    integrates the tangent with the primal in one solve whose error control is on the
    primal only, differentiating f with respect to exactly the Params fields that carry
    tangents (symbolic zeros tell which); under jax.jacfwd's vmap only the tangents are
    batched. Save times that carry a tangent (a revolution's end T = 2π/ω moves with ω)
    add f(t_i, y_i) dt_i."""

    def primal(p, y0, ts):
        sol = _solve(p, y0, diffrax.SaveAt(ts=ts), ts[-1], scene=scene, solver=solver)
        failed = sol.result != diffrax.RESULTS.successful
        return jnp.where(failed, jnp.nan, sol.ys), sol.result._value.astype(jnp.float64)

    if solver.implicit:  # no sensitivity solve: forward mode through diffrax
        return primal

    mapped = jax.custom_jvp(primal)

    @functools.partial(mapped.defjvp, symbolic_zeros=True)
    def _jvp(primals, tangents):
        p, y0, ts = primals
        dp, dy0, dts = tangents
        names = tuple(k for k in Params.__dataclass_fields__ if not _is_zero(getattr(dp, k)))
        dtheta = {k: getattr(dp, k) for k in names}
        s0 = jnp.zeros_like(y0) if _is_zero(dy0) else dy0
        sol = _solve(
            p,
            y0,
            diffrax.SaveAt(ts=ts),
            ts[-1],
            scene=scene,
            solver=solver,
            terms_and_state=(_tangent_term(names, scene), (y0, s0)),
            args=(p, scene, dtheta),
        )
        failed = sol.result != diffrax.RESULTS.successful
        ys, dys = sol.ys  # (M, n), (M, n)
        if not _is_zero(dts):
            rates = jax.vmap(lambda t, y: vector_field(t, y, (p, scene)))(ts, ys)
            dys = dys + rates * dts[:, None]
        ys = jnp.where(failed, jnp.nan, ys)
        dys = jnp.where(failed, jnp.nan, dys)
        return (ys, sol.result._value.astype(jnp.float64)), (dys, jnp.zeros(()))

    return mapped


@traced_without_callbacks
def flow(params: Params, y0, t_save, *, scene: Scene = Scene(), solver: SolverConfig = DEFAULT_SOLVER):
    """States at `t_save` (M,) from y(0) = y0 at t = 0 (pure; jit/vmap/jacfwd-able):
    (ys (M, n), failed () float: the diffrax RESULTS code, 0 = success; ys NaN if
    not). ``jax.jacfwd``/``jax.jvp`` with
    respect to params, y0 or t_save use forward sensitivities integrated with the primal
    (explicit solvers; implicit ones differentiate through diffrax in forward mode). The
    model of a record: the orbit's y0 and the record's times (t = (θ1 − θ10)/ω)."""
    return _flow_fn(scene, solver)(params, jnp.asarray(y0, jnp.float64), jnp.asarray(t_save, jnp.float64))


@traced_without_callbacks
def revolution_map(
    params: Params, y0, *, period: int = 1, scene: Scene = Scene(), solver: SolverConfig = DEFAULT_SOLVER
):
    """P^N(y0): the state after N = `period` crank revolutions from y0 at t = 0 (pure;
    jit/vmap/jacfwd-able). Returns (y1 (n,), failed () float: diffrax RESULTS code, 0 =
    success); y1 is NaN if failed.
    Derivatives as :func:`flow` (the end time N·2π/ω carries ω's tangent)."""
    ys, failed = _flow_fn(scene, solver)(
        params, jnp.asarray(y0, jnp.float64), (int(period) * params.period)[None]
    )
    return ys[0], failed


@traced_without_callbacks
def settle(
    params: Params,
    y0,
    cycles,
    *,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
    save_each: bool = False,
):
    """Integrate `cycles` revolutions from y0 (pure). Returns (y (n,), status) or, with
    save_each (static; cycles then static too), ((cycles, n) states after each revolution,
    status)."""
    y0 = jnp.asarray(y0, jnp.float64)
    if save_each:
        ts = params.period * jnp.arange(1, int(cycles) + 1)
        sol = _solve(params, y0, diffrax.SaveAt(ts=ts), ts[-1], scene=scene, solver=solver)
        ys = sol.ys
    else:
        t1 = jnp.asarray(cycles, jnp.float64) * params.period
        sol = _solve(params, y0, diffrax.SaveAt(t1=True), t1, scene=scene, solver=solver)
        ys = sol.ys[-1]
    ok = sol.result == diffrax.RESULTS.successful
    return jnp.where(ok, ys, jnp.nan), jnp.asarray(sol.result._value, jnp.int32)
