"""Period-N orbits by multiple shooting.

N one-revolution segments, each with its own start state, joined by continuity
conditions, solved by a damped Newton whose step is condensed to one n × n system.

The vector field is T-periodic (T = 2π/ω), so the segment from s_i at t = i·T is the
plain one-revolution map P of `tbsjax.periodic`. With S = (s_0, ..., s_{N-1}) the
residuals are

    c_i = P(s_i) − s_{(i+1) mod N},       i = 0..N−1,

and the Jacobian has the monodromies M_i = ∂P/∂y(s_i) on the block diagonal and −I on
the cyclic super-diagonal. Newton on P^N ([`tbsjax.periodic.periodic_orbit_fixed`][tbsjax.periodic.periodic_orbit_fixed]
with period N) differentiates one N-revolution solve, whose map is far more nonlinear
(and, through the impacts, less smooth) than each revolution; shooting keeps every
segment one revolution long, so a Newton step is accurate over a wider neighbourhood.

The step ΔS of J ΔS = −c is found by condensing: row i reads Δs_{i+1} = M_i Δs_i + c_i,
so Δs_i = Φ_i Δs_0 + a_i with Φ_0 = I, a_0 = 0, Φ_{i+1} = M_i Φ_i, a_{i+1} = M_i a_i + c_i,
and closing the cycle (Δs_N = Δs_0) gives (I − Φ_N) Δs_0 = a_N, Φ_N = M_{N-1}…M_0 the
monodromy of P^N at s_0 (its eigenvalues are the orbit's Floquet multipliers). One
n × n solve per step, never the (N·n)² matrix. Everything is in the scaled states
y / [`tbsjax.model.state_scale`][tbsjax.model.state_scale].

* [`shooting_orbit_fixed`][tbsjax.periodic.shooting_orbit_fixed] — pure, jit/vmap-able, never raises: the damped Newton
  from given start states, the N segment solves vmapped into one program.
* [`shooting_orbit`][tbsjax.periodic.shooting_orbit] — the user's entry point: validates, settles to build the
  start states, returns a [`ShootingOrbit`][tbsjax.periodic.ShootingOrbit] of numpy arrays.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._compat import traced_without_callbacks
from .._errors import InputError
from ..model._equations import n_states, state_scale
from ..model._params import Params
from ..model._scene import Scene
from ..solve._config import SolverConfig
from ..solve._simulate import NOT_CONVERGED, UNSTABLE, initial_y
from ._flow import DEFAULT_SOLVER, _check_explicit, check_scene, monodromy, revolution_map, settle
from ._orbit import AbstractOrbit, _check_count, default_tol, floquet_multipliers

#: the longest period [`shooting_orbit`][tbsjax.periodic.shooting_orbit] accepts: the condensed step multiplies N
#: monodromies, whose product loses accuracy as fast as it grows along unstable
#: directions
MAX_PERIOD = 8
#: step halvings of the line search before a step is declared failed (λ ≥ 2⁻¹⁰)
MAX_BACKTRACKS = 10
#: sufficient decrease of the merit ‖c‖∞ (scaled), the norm the status is judged in: along
#: the Newton direction c(S + λΔ) ≈ (1 − λ) c, so ‖c‖∞ falls by λ·‖c‖∞ to first order (a
#: sum of squares can fall while the largest residual grows on this nonsmooth map)
ARMIJO = 1e-4

Array = jax.Array | np.ndarray


class ShootingOrbit(AbstractOrbit):
    """A period-N orbit found by multiple shooting (arrays; ``np.asarray`` works on fields).

    Attributes:
        states: (N, n_states) the orbit's state at the start of each revolution,
            states[i] at t = i·T (crank angle params.theta10), tbsjax.model layout.
        multipliers: (n_states,) complex Floquet multipliers of the orbit, eigenvalues
            of M_{N-1}…M_0 = ∂P^N/∂y at states[0], sorted by decreasing modulus (NaN
            when no orbit was found).
        status: () int32 code of [`tbsjax.solve.STATUS_NAMES`][tbsjax.solve.STATUS_NAMES]: 0 a stable orbit,
            ``unstable`` (|m| ≥ 1), ``not_converged``, or a solver failure code.
        ok: () bool, status == 0.
        residual: () max_i ‖P(s_i) − s_{i+1}‖∞ in units of the state scales.
        iterations: () int32 Newton iterations taken.
        history: (max_iter + 1,) the scaled residual at the start and after each
            iteration (NaN after the last).
    """

    states: Array
    multipliers: Array
    status: Array
    ok: Array
    residual: Array
    iterations: Array
    history: Array

    @property
    def period(self) -> int:
        """N, the revolutions of the orbit (the number of segments)."""
        return int(np.shape(self.states)[-2])

    @property
    def y0(self):
        """The state at t = 0, states[..., 0, :] (a fixed point of P^N)."""
        return self.states[..., 0, :]


def _condensed_step(jacs, c):
    """The Newton step of the cyclic shooting system by condensing (pure).

    Solves M_i Δ_i − Δ_{(i+1) mod N} = −c_i for all i with one n × n solve.

    Args:
        jacs: (N, n, n) the segment monodromies M_i.
        c: (N, n) the residuals c_i.

    Returns:
        (delta, phi): delta (N, n) the step; phi (n, n) = M_{N-1}…M_0.
    """
    n = c.shape[-1]

    def forward(carry, mc):
        phi, a = carry
        m, ci = mc
        return (m @ phi, m @ a + ci), (phi, a)

    (phi, a_n), (phis, a) = jax.lax.scan(forward, (jnp.eye(n), jnp.zeros(n)), (jacs, c))
    delta0 = jnp.linalg.solve(jnp.eye(n) - phi, a_n)
    return jnp.einsum("iab,b->ia", phis, delta0) + a, phi


def _first_failure(codes):
    """The first nonzero solver code of the segments (0 when all succeeded)."""
    return codes[jnp.argmax(codes != 0)].astype(jnp.int32)


@traced_without_callbacks
def shooting_orbit_fixed(
    params: Params,
    S_guess,
    *,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
    tol: float | None = None,
    max_iter: int = 20,
) -> ShootingOrbit:
    """The period-N orbit through the N start states nearest S_guess.

    By damped Newton on the multiple-shooting residuals (pure; jit/vmap-able; never
    raises: the status says what happened).

    Each iteration solves the N segments (vmapped: one compiled solve for all), takes
    the condensed Newton step and backtracks it (halving, at most
    `MAX_BACKTRACKS` times) until ‖c‖∞ (scaled) falls by a sufficient
    decrease, with plain revolution maps; the monodromies are computed at
    the accepted point only. The map is nonsmooth where an impact appears or
    disappears, so a full step can overshoot; the line search keeps every accepted
    iterate closer to continuity. It stops when the scaled residual is ≤ tol (or the
    step is ≤ tol with the residual ≤ 10·tol: the map's noise floor), when the line
    search fails, on a solver failure, or after max_iter iterations. The states carry
    no derivative; for dy*/dθ warm-start [`tbsjax.periodic.periodic_orbit_fixed`][tbsjax.periodic.periodic_orbit_fixed]
    (period N) from ``states[0]``.

    Args:
        params: the parameters (traced).
        S_guess: (N, n) start states, S_guess[i] at t = i·T (N static, ≥ 1).
        scene: the scene (static).
        solver: an explicit solver (static).
        tol: tolerance on the scaled residual, max norm (default [`default_tol`][tbsjax.periodic.default_tol]).
        max_iter: Newton iterations at most (static).

    Returns:
        ShootingOrbit: status 0 (a stable orbit), ``unstable``, ``not_converged``
        (residual > 10·tol at the end) or the solver's failure code.

    Raises:
        InputError: a bad scene, an implicit solver, or S_guess not of shape (N, n).
    """
    check_scene(scene, solver)
    _check_explicit(solver)
    tol = default_tol(solver) if tol is None else float(tol)
    max_iter = int(max_iter)
    n = n_states(scene)
    p, S_guess = jax.lax.stop_gradient((params, jnp.asarray(S_guess, jnp.float64)))
    if S_guess.ndim != 2 or S_guess.shape[1] != n or S_guess.shape[0] < 1:
        raise InputError(f"S_guess: must have shape (N, {n}) with N >= 1, got {tuple(S_guess.shape)}")
    scale = state_scale(scene, p)
    kw = dict(scene=scene, solver=solver)

    def residual(S, y1):
        return (y1 - jnp.roll(S, -1, axis=0)) / scale

    def linearise(S):
        y1, jac, _, codes = jax.vmap(lambda s: monodromy(p, s, **kw))(S)
        # the monodromies in scaled states: D⁻¹ M D
        jacs = jac * scale[None, None, :] / scale[None, :, None]
        c = residual(S, y1)
        return c, jnp.where(jnp.isfinite(jacs), jacs, 0.0), _first_failure(codes)

    def trial(S):
        y1, codes = jax.vmap(lambda s: revolution_map(p, s, **kw))(S)
        merit = jnp.max(jnp.abs(residual(S, y1)))
        return jnp.where((_first_failure(codes) == 0) & jnp.isfinite(merit), merit, jnp.inf)

    def cond(carry):
        k, *_, stop = carry
        return (~stop) & (k < max_iter)

    def body(carry):
        k, S, c, jacs, _, history, _, _ = carry
        delta, _ = _condensed_step(jacs, c)
        delta = jnp.where(jnp.isfinite(delta), delta, 0.0)
        merit0 = jnp.max(jnp.abs(c))

        def ls_cond(ls):
            j, _, accepted = ls
            return (~accepted) & (j <= MAX_BACKTRACKS)

        def ls_body(ls):
            j, _, _ = ls
            lam = jnp.exp2(-j.astype(jnp.float64))
            merit = trial(S + lam * scale * delta)
            return j + 1, lam, merit <= (1.0 - ARMIJO * lam) * merit0

        _, lam, accepted = jax.lax.while_loop(
            ls_cond, ls_body, (jnp.int32(0), jnp.float64(1.0), jnp.asarray(False))
        )
        step = jnp.where(accepted, lam, 0.0) * delta
        S_new = S + scale * step
        c_new, jacs_new, code = linearise(S_new)
        res = jnp.max(jnp.abs(c_new))
        converged = (res <= tol) | ((jnp.max(jnp.abs(step)) <= tol) & (res <= 10 * tol))
        stop = converged | ~accepted | (code != 0) | ~jnp.isfinite(res)
        return k + 1, S_new, c_new, jacs_new, code, history.at[k + 1].set(res), res, stop

    c0, jacs0, code0 = linearise(S_guess)
    res0 = jnp.max(jnp.abs(c0))
    history0 = jnp.full(max_iter + 1, jnp.nan).at[0].set(res0)
    init = (
        jnp.zeros((), jnp.int32),
        S_guess,
        c0,
        jacs0,
        code0,
        history0,
        res0,
        (code0 != 0) | (res0 <= tol) | ~jnp.isfinite(res0),
    )
    k, S, _, jacs, code, history, res, _ = jax.lax.while_loop(cond, body, init)
    _, phi = _condensed_step(jacs, jnp.zeros_like(S))
    mult = floquet_multipliers(phi)
    converged = jnp.isfinite(res) & (res <= 10 * tol)
    status = jnp.where(
        code != 0,
        code,
        jnp.where(~converged, NOT_CONVERGED, jnp.where(jnp.max(jnp.abs(mult)) < 1.0, 0, UNSTABLE)),
    ).astype(jnp.int32)
    found = (status == 0) | (status == UNSTABLE)
    return ShootingOrbit(
        states=S,
        multipliers=jnp.where(found, mult, jnp.nan + 0j),
        status=status,
        ok=status == 0,
        residual=res,
        iterations=k,
        history=history,
    )


# --- the user-facing entry point -----------------------------------------------------------


@functools.cache
def _compiled_shooting(scene, solver, tol, max_iter):
    return jax.jit(
        functools.partial(shooting_orbit_fixed, scene=scene, solver=solver, tol=tol, max_iter=max_iter)
    )


@functools.cache
def _compiled_settle_each(scene, solver, cycles):
    return jax.jit(functools.partial(settle, cycles=cycles, save_each=True, scene=scene, solver=solver))


def shooting_orbit(
    params: Params,
    y_guess=None,
    *,
    period: int,
    scene: Scene = Scene(),
    solver: SolverConfig = DEFAULT_SOLVER,
    settle_cycles: int | None = None,
    tol: float | None = None,
    max_iter: int = 20,
) -> ShootingOrbit:
    """A period-N orbit of the mechanism at constant crank speed by multiple shooting.

    From a single state the start states are built by simulation: `settle_cycles`
    revolutions from y_guess give s_0, each further revolution the next s_i (the
    settled motion's own consecutive states). Then [`shooting_orbit_fixed`][tbsjax.periodic.shooting_orbit_fixed].

    Args:
        params: the parameters (concrete; validated).
        y_guess: None (the paper's centred start), an (n,) state at t = 0, or
            (period, n) start states used as they are (a warm start, e.g. a
            neighbour's ``orbit.states``).
        period: N, revolutions of the orbit (integer in [1, 8]).
        scene: the scene (static).
        solver: an explicit solver (static).
        settle_cycles: revolutions simulated before s_0 (integer in [0, 10000]);
            default 20 from a single state, and it must be 0 (or None) with
            (period, n) start states.
        tol: tolerance on the scaled residual, in [1e-15, 0.01] (default
            [`default_tol`][tbsjax.periodic.default_tol]).
        max_iter: Newton iterations at most (integer in [1, 1000]).

    Returns:
        ShootingOrbit (unbatched numpy fields). When the settling fails, its solver
        code, with the states settled so far (NaN) and no iterations.

    Raises:
        InputError: bad input (the message names the field and the allowed range).
    """
    if not isinstance(params, Params):
        raise InputError(f"params: must be a tbsjax.Params, got {type(params).__name__}")
    check_scene(scene, solver)
    _check_explicit(solver)
    params.validate()
    _check_count("period", period, 1, MAX_PERIOD)
    _check_count("max_iter", max_iter, 1, 1000)
    tol = default_tol(solver) if tol is None else tol
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 1e-15 <= tol <= 1e-2:
        raise InputError(f"tol: must be a number in [1e-15, 0.01], got {tol!r}")
    n = n_states(scene)
    y = initial_y(params, scene) if y_guess is None else np.asarray(y_guess, dtype=np.float64)
    if np.shape(y) not in ((n,), (period, n)) or not np.all(np.isfinite(y)):
        raise InputError(
            f"y_guess: must be {n} finite numbers (state layout of tbsjax.model) or start states of "
            f"shape ({period}, {n}), got shape {np.shape(y)}"
        )
    if np.ndim(y) == 2:
        if settle_cycles not in (None, 0):
            raise InputError(f"settle_cycles: must be 0 with (period, n) start states, got {settle_cycles!r}")
        S = jnp.asarray(y)
    else:
        settle_cycles = 20 if settle_cycles is None else settle_cycles
        _check_count("settle_cycles", settle_cycles, 0, 10_000)
        S = jnp.asarray(y)[None]
        cycles = settle_cycles + period - 1
        if cycles > 0:
            ys, st = _compiled_settle_each(scene, solver, cycles)(params, S[0])
            if int(st) != 0:
                return _failed(period, n, max_iter, int(st))
            S = jnp.concatenate([S, ys])[settle_cycles:]
    orbit = _compiled_shooting(scene, solver, float(tol), int(max_iter))(params, S)
    return jax.tree_util.tree_map(np.asarray, orbit)


def _failed(period, n, max_iter, code):
    return ShootingOrbit(
        states=np.full((period, n), np.nan),
        multipliers=np.full(n, np.nan + 0j),
        status=np.asarray(code, np.int32),
        ok=np.asarray(False),
        residual=np.asarray(np.nan),
        iterations=np.asarray(0, np.int32),
        history=np.full(max_iter + 1, np.nan),
    )
