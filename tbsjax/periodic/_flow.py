"""The flow from a given state, and its forward sensitivities integrated with the primal.

One module: six public functions whose docstrings state their arrays, shapes and
statuses, and the one sensitivity rule they all use.

At constant crank speed the vector field is periodic in time with the crank period
T = 2π/ω. Everything here starts from y(0) = y0 at t = 0 (crank angle θ10) and solves
forward through [`tbsjax.solve.stepping`][tbsjax.solve.stepping], the one controller-and-solver factory.

**The one way forward sensitivities are computed in tbsjax.** [`flow`][tbsjax.periodic.flow] is a
`jax.custom_jvp` whose rule integrates one tangent s = ∂y/∂(y0, θ)·(dy0, dθ) with
the primal in the same diffeqsolve, ds/dt = J s + (∂f/∂θ) dθ (a JVP of the vector field
per stage: CVODES's simultaneous corrector for explicit solvers). The step-size
controller measures the primal's error only (`tbsjax.solve.primal_norm`), so the
steps and the states are exactly those of a plain solve, and the rule differentiates f
with respect to exactly the inputs that carry a tangent (symbolic zeros tell which).
Under ``jax.vmap`` of ``jax.jvp`` (``jax.jacfwd``, optimistix's Newton) the rule's tangent
solve has its own batching rule (``jax.custom_batching.custom_vmap``): one solve carries
all directions, with the field linearised once per stage; [`flow_with_tangents`][tbsjax.periodic.flow_with_tangents] and
[`monodromy`][tbsjax.periodic.monodromy] call that solve directly. Everything else here is this flow under
JAX's forward mode:

* [`flow_with_tangents`][tbsjax.periodic.flow_with_tangents] — states and their derivatives along m caller-given
  directions in the initial state and any ``Params`` fields;
* [`flow_with_sensitivities`][tbsjax.periodic.flow_with_sensitivities] — the full matrices ∂y/∂y0 and ∂y/∂θ;
* [`revolution_map`][tbsjax.periodic.revolution_map] (P^N) and [`monodromy`][tbsjax.periodic.monodromy] (P, ∂P/∂y, ∂P/∂θ);
* [`settle`][tbsjax.periodic.settle] — revolutions by plain simulation.

Every function returns a status, an int32 code of [`tbsjax.solve.STATUS_NAMES`][tbsjax.solve.STATUS_NAMES]
(0 = successful), and NaN states where it is not 0. States use the layout of
[`tbsjax.model.vector_field`][tbsjax.model.vector_field].
"""

from __future__ import annotations

import functools

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from .._compat import result_code, traced_without_callbacks
from .._errors import InputError
from ..model._equations import n_states, vector_field
from ..model._params import Params
from ..model._scene import Scene
from ..solve._config import SolverConfig
from ..solve._factory import primal_norm, stepping

#: The solver used when none is given: Tsit5 at rtol = atol = 1e-6 (explicit, so the
#: sensitivity rule applies).
DEFAULT_SOLVER = SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=200_000)


def check_scene(scene: Scene, solver: SolverConfig) -> None:
    """Refuse a scene whose motion has no periodic orbit to look for.

    Args:
        scene: the scene (static).
        solver: the solver (static).

    Raises:
        InputError: not a Scene/SolverConfig, or the scene is not a clearance joint at
            constant crank speed without the energy audit's accumulating states.
    """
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


def _solve(p: Params, saveat, t1, state, *, scene, solver, term=None, args=None):
    """One diffeqsolve from t = 0 with the error control on the primal states only.

    throw=False, forward-mode adjoint.
    """
    ctrl, stepper = stepping(p, scene, solver, reverse=False, norm=primal_norm)
    return diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field) if term is None else term,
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


#: up to this many tangents ride as a tuple of (n,) vectors, more as one (m, n) array
TUPLE_TANGENTS = 2


def _tangent_term(names: tuple[str, ...], scene: Scene):
    """ODETerm of (y, S), S the m tangents: ds_j/dt = J s_j + (∂f/∂θ) dθ_j.

    The tangents are along the Params fields `names`. The field is linearised once per
    stage (``jax.linearize``) and the
    linear map applied to every direction. args = (params, scene, dθ {name: (m,)}).

    S is a tuple of m vectors (n,) for m ≤ TUPLE_TANGENTS, else one (m, n) array: on CPU
    the solve with two tangents as a tuple took 2.6× a plain solve, as an (m, n) array
    (what batching a solve over its tangents makes) 5–8×, while from four tangents on the
    array was the faster (``tools/jacobian_layouts.py``).
    """

    def field(t, state, args):
        p, _, dtheta = args
        y, S = state
        theta = {k: getattr(p, k) for k in names}

        def f(yy, th):
            return vector_field(t, yy, (p.replace(**th) if th else p, scene))

        fy, lin = jax.linearize(f, y, theta)
        if isinstance(S, tuple):
            return fy, tuple(jax.vmap(lin)(jnp.stack(S), dtheta))
        return fy, jax.vmap(lin)(S, dtheta)

    return diffrax.ODETerm(field)


def _solve_tangents(p, y0, ts, S0, dtheta, *, names, scene, solver):
    """One solve of the primal with m tangents S0 (m, n).

    Returns ys (M, n), dys (m, M, n) and the status; NaN outputs unless the status is 0.
    """
    S = tuple(S0) if S0.shape[0] <= TUPLE_TANGENTS else S0
    sol = _solve(
        p,
        diffrax.SaveAt(ts=ts),
        ts[-1],
        (y0, S),
        scene=scene,
        solver=solver,
        term=_tangent_term(names, scene),
        args=(p, scene, dtheta),
    )
    status = result_code(sol.result)
    ys, dys = sol.ys
    dys = jnp.stack(dys) if isinstance(dys, tuple) else jnp.swapaxes(dys, 0, 1)
    bad = status != 0
    return jnp.where(bad, jnp.nan, ys), jnp.where(bad, jnp.nan, dys), status


@functools.cache
def _tangent_fn(names: tuple[str, ...], scene: Scene, solver: SolverConfig):
    """(p, y0, ts, s0 (n,), dθ {name: ()}) -> (ys, dys (M, n), status): one tangent's solve.

    Its batching over tangents (``jax.vmap`` of ``jax.jvp``: jacfwd,
    [`flow_with_tangents`][tbsjax.periodic.flow_with_tangents], Newton's Jacobian) is one solve with all of them as a
    tuple (`_solve_tangents`) instead of JAX's batched while loop, which carries an
    (m, n) array. A batched primal (vmap over parameter sets) falls back to one solve
    per set.
    """
    many = functools.partial(_solve_tangents, names=names, scene=scene, solver=solver)

    def one(p, y0, ts, s0, dtheta):
        ys, dys, status = many(p, y0, ts, s0[None], {k: v[None] for k, v in dtheta.items()})
        return ys, dys[0], status

    fn = jax.custom_batching.custom_vmap(one)

    @fn.def_vmap
    def _rule(axis_size, in_batched, p, y0, ts, s0, dtheta):
        p_b, y_b, t_b, s_b, d_b = in_batched

        def full(x, b):
            return x if b else jnp.broadcast_to(x, (axis_size, *jnp.shape(x)))

        if any(jax.tree_util.tree_leaves((p_b, y_b, t_b))):
            args = jax.tree_util.tree_map(full, (p, y0, ts, s0, dtheta), tuple(in_batched))
            return jax.vmap(one)(*args), (True, True, True)
        S = full(s0, s_b)
        D = {k: full(v, d_b[k]) for k, v in dtheta.items()}
        return many(p, y0, ts, S, D), (False, True, False)

    return fn


def _check_explicit(solver: SolverConfig):
    if solver.implicit:
        raise InputError(
            f"solver: forward sensitivities need an explicit solver (e.g. 'Tsit5'), got {solver.name!r}"
        )


def _check_names(names, what: str):
    names = (names,) if isinstance(names, str) else tuple(names)
    fields = set(Params.__dataclass_fields__)
    for k in names:
        if k not in fields:
            raise InputError(f"{what}: unknown parameter {k!r}; allowed: {', '.join(sorted(fields))}")
    if len(set(names)) != len(names):
        raise InputError(f"{what}: names a parameter twice: {names!r}")
    return names


def _is_zero(t):
    return isinstance(t, jax.custom_derivatives.SymbolicZero)


def _float0_zero():
    return np.zeros((), dtype=jax.dtypes.float0)


@functools.cache
def _flow_fn(scene: Scene, solver: SolverConfig):
    """(params, y0, t_save) -> (ys (M, n), status () int32) for static (scene, solver).

    The sensitivity rule is its JVP (explicit solvers; an implicit one is
    differentiated through diffrax in forward mode). Save times that carry a tangent
    (a revolution's end T = N·2π/ω moves with ω) add f(t_i, y_i) dt_i.
    """

    def primal(p, y0, ts):
        sol = _solve(p, diffrax.SaveAt(ts=ts), ts[-1], y0, scene=scene, solver=solver)
        status = result_code(sol.result)
        return jnp.where(status == 0, sol.ys, jnp.nan), status

    if solver.implicit:
        return primal

    mapped = jax.custom_jvp(primal)

    @functools.partial(mapped.defjvp, symbolic_zeros=True)
    def _jvp(primals, tangents):
        p, y0, ts = primals
        dp, dy0, dts = tangents
        names = tuple(k for k in Params.__dataclass_fields__ if not _is_zero(getattr(dp, k)))
        dtheta = {k: getattr(dp, k) for k in names}
        s0 = jnp.zeros_like(y0) if _is_zero(dy0) else dy0
        # the primal by its own solve: under jax.linearize (optimistix's Newton) the
        # primal outputs must not depend on the tangent solve, which is staged out and
        # then batched over every direction at once (_tangent_fn)
        ys, status = primal(p, y0, ts)
        dys = _tangent_fn(names, scene, solver)(p, y0, ts, s0, dtheta)[1]
        if not _is_zero(dts):
            rates = jax.vmap(lambda t, y: vector_field(t, y, (p, scene)))(ts, ys)
            dys = dys + rates * dts[:, None]
        return (ys, status), (dys, _float0_zero())

    return mapped


@traced_without_callbacks
def flow(params: Params, y0, t_save, *, scene: Scene = Scene(), solver: SolverConfig = DEFAULT_SOLVER):
    """States at `t_save` from y(0) = y0 at t = 0 (pure; jit/vmap/jacfwd-able; never raises).

    ``jax.jvp``/``jax.jacfwd`` with respect to params, y0 or t_save use the sensitivity
    rule of this module (explicit solvers; implicit ones differentiate through diffrax
    in forward mode).

    Args:
        params: the parameters (traced).
        y0: (n,) state at t = 0 (crank angle params.theta10).
        t_save: (M,) increasing save times > 0, s; the solve ends at the last.
        scene: the scene (static).
        solver: the solver (static).

    Returns:
        (ys, status): ys (M, n) the states (NaN unless status is 0); status () int32
        code of [`tbsjax.solve.STATUS_NAMES`][tbsjax.solve.STATUS_NAMES].
    """
    return _flow_fn(scene, solver)(params, jnp.asarray(y0, jnp.float64), jnp.asarray(t_save, jnp.float64))


@traced_without_callbacks
def flow_with_tangents(
    params: Params,
    y0,
    t_save,
    dy0,
    dtheta: dict | None = None,
    *,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
):
    """States at `t_save` and their derivatives along m given directions, in one solve.

    Pure; jit/vmap-able; never raises.

    Direction j moves the initial state by ``dy0[j]`` and each named Params field by
    ``dtheta[name][j]``; the tangents ride in the primal's steps (the module's rule).

    Args:
        params: the parameters (traced).
        y0: (n,) state at t = 0.
        t_save: (M,) increasing save times > 0, s.
        dy0: (m, n) initial-state part of each direction.
        dtheta: {Params field: (m,)} parameter part of each direction (None: none).
        scene: the scene (static).
        solver: an explicit solver (static).

    Returns:
        (ys, dys, status): ys (M, n); dys (M, m, n) with dys[i, j] = dy(t_i) along
        direction j; status () int32 (0 = successful; NaN outputs otherwise).

    Raises:
        InputError: an implicit solver, an unknown field name, or shapes that disagree.
    """
    check_scene(scene, solver)
    _check_explicit(solver)
    dtheta = dict(dtheta or {})
    _check_names(tuple(dtheta), "dtheta")
    y0 = jnp.asarray(y0, jnp.float64)
    dy0 = jnp.asarray(dy0, jnp.float64)
    if dy0.ndim != 2 or dy0.shape[1] != y0.shape[0]:
        raise InputError(f"dy0: must have shape (m, {y0.shape[0]}), got {tuple(dy0.shape)}")
    dtheta = {k: jnp.asarray(v, jnp.float64) for k, v in dtheta.items()}
    for k, v in dtheta.items():
        if v.shape != (dy0.shape[0],):
            raise InputError(f"dtheta.{k}: must have shape ({dy0.shape[0]},), got {tuple(v.shape)}")
    ts = jnp.asarray(t_save, jnp.float64)
    ys, dys, status = _solve_tangents(
        params, y0, ts, dy0, dtheta, names=tuple(dtheta), scene=scene, solver=solver
    )
    return ys, jnp.swapaxes(dys, 0, 1), status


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
    """States and their full forward sensitivities at `t_save`, in one solve.

    Pure; jit/vmap-able; never raises: [`flow_with_tangents`][tbsjax.periodic.flow_with_tangents]
    along every initial-state axis and every named parameter.

    Args:
        params: the parameters (traced).
        y0: (n,) state at t = 0.
        t_save: (N,) increasing times > 0, s.
        scene: the scene (static).
        solver: an explicit solver (static).
        wrt: static tuple of Params field names.

    Returns:
        (ys, dys_dy0, dys_dparams, status): ys (N, n); dys_dy0 (N, n, n) with
        [i, a, b] = ∂y_a(t_i)/∂y0_b; dys_dparams {name: (N, n)} at fixed t_save;
        status () int32 (0 = successful; NaN outputs otherwise).

    Raises:
        InputError: an implicit solver or an unknown parameter name.
    """
    wrt = _check_names(wrt, "wrt")
    n = n_states(scene)
    m = n + len(wrt)
    dy0 = jnp.eye(m, n)  # the state axes, then zeros for the parameter directions
    dtheta = {k: jnp.zeros(m).at[n + i].set(1.0) for i, k in enumerate(wrt)}
    ys, dys, status = flow_with_tangents(params, y0, t_save, dy0, dtheta, scene=scene, solver=solver)
    return ys, jnp.swapaxes(dys[:, :n], 1, 2), {k: dys[:, n + i] for i, k in enumerate(wrt)}, status


@traced_without_callbacks
def revolution_map(
    params: Params, y0, *, period: int = 1, scene: Scene = Scene(), solver: SolverConfig = DEFAULT_SOLVER
):
    """P^N(y0): the state after N = `period` crank revolutions from y0 at t = 0.

    Pure; jit/vmap/jacfwd-able; never raises. Derivatives as [`flow`][tbsjax.periodic.flow]
    (the end time N·2π/ω carries ω's tangent).

    Args:
        params: the parameters (traced).
        y0: (n,) state at t = 0.
        period: revolutions N (static).
        scene: the scene (static).
        solver: the solver (static).

    Returns:
        (y1, status): y1 (n,) (NaN unless status is 0); status () int32.
    """
    ys, status = _flow_fn(scene, solver)(
        params, jnp.asarray(y0, jnp.float64), (int(period) * params.period)[None]
    )
    return ys[0], status


@traced_without_callbacks
def monodromy(
    params: Params,
    y0,
    dtheta: dict | None = None,
    *,
    period: int = 1,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
):
    """The map P^N at y0, its monodromy ∂P^N/∂y and its derivative along parameter directions.

    One solve with n + k tangents (pure; jit/vmap-able; never raises).

    Args:
        params: the parameters (traced).
        y0: (n,) state at t = 0.
        dtheta: {Params field: (k,)} k parameter directions (None: none). The end
            time N·2π/ω moves with ω along a direction that includes 'omega'.
        period: revolutions N (static).
        scene: the scene (static).
        solver: an explicit solver (static).

    Returns:
        (y1, jac, dp, status): y1 (n,) = P^N(y0); jac (n, n) = ∂P^N/∂y at y0 (its
        eigenvalues are the Floquet multipliers); dp (n, k) the derivative of P^N along
        each parameter direction; status () int32 (0 = successful).

    Raises:
        InputError: an implicit solver or an unknown field name.
    """
    check_scene(scene, solver)
    _check_explicit(solver)
    dtheta = {k: jnp.asarray(v, jnp.float64) for k, v in dict(dtheta or {}).items()}
    _check_names(tuple(dtheta), "dtheta")
    y0 = jnp.asarray(y0, jnp.float64)
    n = y0.shape[0]
    k = len(next(iter(dtheta.values()))) if dtheta else 0
    directions_y = jnp.eye(n + k, n)
    directions_p = {name: jnp.concatenate([jnp.zeros(n), v]) for name, v in dtheta.items()}
    theta = {name: getattr(params, name) for name in dtheta}

    def end(th):
        return int(period) * params.replace(**th).period

    T = end(theta)
    ys, dys, status = _solve_tangents(
        params, y0, T[None], directions_y, directions_p, names=tuple(dtheta), scene=scene, solver=solver
    )
    y1, dy1 = ys[0], dys[:, 0, :].T  # (n,), (n, n + k)
    if dtheta:  # the end time N·2π/ω moves with ω
        dT = jax.vmap(lambda d: jax.jvp(end, (theta,), (d,))[1])(directions_p)
        dy1 = dy1 + vector_field(T, y1, (params, scene))[:, None] * dT[None, :]
    return y1, dy1[:, :n], dy1[:, n:], status


@traced_without_callbacks
def settle(
    params: Params,
    y0,
    cycles,
    *,
    save_each: bool = False,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
):
    """Integrate `cycles` revolutions from y0 by plain simulation (pure; never raises).

    Args:
        params: the parameters (traced).
        y0: (n,) state at t = 0.
        cycles: revolutions (traced; static with save_each).
        scene: the scene (static).
        solver: the solver (static).
        save_each: static; also return the state after each revolution.

    Returns:
        (y, status): y (n,) the state after `cycles` revolutions, or with save_each
        (cycles, n) the states after each; status () int32 (NaN states unless 0).
    """
    y0 = jnp.asarray(y0, jnp.float64)
    if save_each:
        ts = params.period * jnp.arange(1, int(cycles) + 1)
        sol = _solve(params, diffrax.SaveAt(ts=ts), ts[-1], y0, scene=scene, solver=solver)
        ys = sol.ys
    else:
        t1 = jnp.asarray(cycles, jnp.float64) * params.period
        sol = _solve(params, diffrax.SaveAt(t1=True), t1, y0, scene=scene, solver=solver)
        ys = sol.ys[-1]
    status = result_code(sol.result)
    return jnp.where(status == 0, ys, jnp.nan), status
