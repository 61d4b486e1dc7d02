"""simulate(): the diffrax set-up, status checks and the quasi-steady cycle.

(One module: the pure solve and its checked entry point are the two
halves of one job, and the contract between them (a status becomes an error with
advice) reads in one place.)

Two layers:

* ``solve_cycles`` — pure and jit/vmap/grad-friendly: parameters in, a
  ``RawSolution`` pytree out (saved states, observables, step counts and an
  integer status). It never raises: a member that did not reach its end has
  ``ok == False`` and NaN (not inf) observables, so a batch is not spoiled.
* ``simulate`` — the user's entry point: validates input, reuses compiled code
  (in-process and JAX's persistent compilation cache), checks the status and raises
  ``SimulationError`` with the limit that was hit, and returns a ``Trace``
  of numpy arrays.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._compat import RESULT_NAMES, result_code, traced_without_callbacks
from .._errors import InputError, SimulationError
from ..model import _nominal as nominal
from ..model._equations import vector_field
from ..model._observe import figures_of_merit, observe, observe_ideal
from ..model._params import Params
from ..model._scene import Scene
from ._config import SolverConfig
from ._factory import stepping

NOT_CONVERGED = 64
"""Status code of a fixed-point iteration (Newton, chord) that stopped before its tolerance
(clear of diffrax's codes 0–13 and of any it adds)."""
UNSTABLE = 65
"""Status code of a fixed point found with a Floquet multiplier on or outside the unit circle."""
BUDGET_EXHAUSTED = 66
"""Status code of a sweep member whose chunk ran out of its step budget before the member
finished (the `budget` of tbsjax.solve.run_pool); not a diffrax code."""
STATUS_NAMES = {
    **RESULT_NAMES,
    NOT_CONVERGED: "not_converged",
    UNSTABLE: "unstable",
    BUDGET_EXHAUSTED: "budget_exhausted",
}
"""The one status enumeration of tbsjax: int code -> name. Every status in tbsjax is an
int32 code of this map (0 = ``"successful"``; 1–13 diffrax's RESULTS, e.g.
``"max_steps_reached"``; 64 ``"not_converged"``, 65 ``"unstable"``,
66 ``"budget_exhausted"``); containers add ``ok``
(bool, status == 0)."""
STATUS = {name: code for code, name in STATUS_NAMES.items()}
"""Name -> int code, the inverse of STATUS_NAMES."""
_ADVICE = {
    "max_steps_reached": "raise SolverConfig(max_steps=...) or loosen rtol/atol; stiff contact "
    "(large K) and many cycles need more steps",
    "nonlinear_divergence": "the implicit solver's Newton iteration diverged; try newton='newton' "
    "or a smaller dt0",
    "nonlinear_max_steps_reached": "the implicit solver's Newton iteration did not converge; try "
    "newton='newton' or tighter tolerances",
    "singular": "the mass matrix became singular: check masses, inertias and lengths",
    "dt_min_reached": "the step size collapsed: the contact may be too stiff for the tolerances",
}


def status_name(code) -> str:
    """The name of a status code.

    Args:
        code: a status (an int or a () array), e.g. a [`RawSolution`][tbsjax.RawSolution]'s
            or a ``PeriodicOrbit``'s ``status``.

    Returns:
        str: its name in STATUS_NAMES, e.g. ``"max_steps_reached"``; ``"unknown(c)"``
        for a code tbsjax does not have.
    """
    return STATUS_NAMES.get(int(code), f"unknown({int(code)})")


class RawSolution(eqx.Module):
    """Pure output of [`solve_cycles`][tbsjax.solve_cycles] (arrays; batched by vmap).

    Attributes:
        t: (N,) saved times, s.
        y: (N, n_states) saved states (NaN when the solve failed).
        observables: name -> (N,) observable (NaN when the solve failed).
        merit: ``'delta_alpha'`` (rad) and ``'eta_Md'`` (N·m) -> () figures of merit.
        steps: () accepted + rejected steps.
        rejected_steps: () rejected steps.
        status: () diffrax RESULTS code (0 = successful; ``tbsjax.solve.status_name``
            names it).
        ok: () bool, ``status == 0``.
    """

    t: jnp.ndarray
    y: jnp.ndarray
    observables: dict
    merit: dict
    steps: jnp.ndarray
    rejected_steps: jnp.ndarray
    status: jnp.ndarray
    ok: jnp.ndarray


def initial_y(p: Params, scene: Scene):
    """The state of paper §5's start: the nominal mechanism at θ10, the shaft centred.

    Args:
        p: the [`Params`][tbsjax.Params].
        scene: the [`Scene`][tbsjax.Scene] (which coordinates are states).

    Returns:
        jax.Array: (n_states,) the initial state (energy-audit states 0).
    """
    q0, u0 = nominal.initial_state(p)
    free = jnp.array(scene.free_coordinates)
    parts = [q0[free], u0[free]]
    if scene.energy_audit:
        parts.append(jnp.zeros(2))
    return jnp.concatenate(parts)


def sample_times(p: Params, cycles, samples: int):
    """The save times of the last cycle: evenly spaced crank angles.

    Args:
        p: the [`Params`][tbsjax.Params] (the period 2π/ω).
        cycles: revolutions integrated (≥ 1; may be traced).
        samples: N, the number of save times (static).

    Returns:
        jax.Array: (N,) times (s) from (cycles − 1)·T, spaced T/N.
    """
    T = p.period
    return (cycles - 1.0) * T + T * jnp.arange(samples) / samples


@traced_without_callbacks
def solve_cycles(
    p: Params,
    cycles,
    *,
    scene: Scene = Scene(),
    solver: SolverConfig = SolverConfig(),
    samples: int = 720,
    t_save=None,
    adjoint: str = "recursive",
    y0=None,
    tolerances=None,
    batched: bool = False,
) -> RawSolution:
    """Integrate `cycles` crank revolutions and observe the last one (pure; jit-able).

    Never raises on a failed solve: the returned status says what happened, and a member
    that did not reach its end has ``ok == False`` and NaN observables.

    Args:
        p: the parameters (traced).
        cycles: number of revolutions (a traced scalar, ≥ 1).
        scene: what is modelled (static).
        solver: the solver and its tolerances (static).
        samples: number of saved samples over the last cycle (static).
        t_save: optional (N,) array of save times overriding the last-cycle grid.
        adjoint: ``"recursive"`` (checkpointed reverse mode: ``jax.grad`` works) or
            ``"forward"`` (forward mode: ``jax.jvp``/``jacfwd`` work, ``jax.grad`` does
            not). With the default fused Kvaerno, ``"forward"`` also runs its Newton
            loops as plain while loops, cheaper per step: use it whenever no reverse
            mode is needed (simulate, sweeps, identify and the report do).
        y0: optional (n_states,) initial state (the layout of ``tbsjax.model``)
            replacing the paper's centred start, e.g. rollers already pressed into the
            grooves.
        tolerances: optional traced (2,) array (rtol, atol) replacing
            ``solver.rtol``/``solver.atol``, so a tolerance sweep compiles once.
        batched: static; True when this solve will run under ``jax.vmap`` (as in
            ``tbsjax.sweep``): the fused Kvaerno then avoids data-dependent branches.

    Returns:
        RawSolution: saved states, observables, figures of merit, step counts and the
            diffrax status code, 0 = successful ([`RawSolution`][tbsjax.RawSolution]).
    """
    if adjoint not in ("recursive", "forward"):
        raise InputError(f"adjoint: must be 'recursive' or 'forward', got {adjoint!r}")
    if isinstance(cycles, (int, float, np.integer, np.floating)) and not cycles >= 1:
        raise InputError(f"cycles: must be >= 1 (the last cycle is saved), got {cycles!r}")
    cycles = jnp.asarray(cycles, jnp.float64)
    ts = sample_times(p, cycles, samples) if t_save is None else jnp.asarray(t_save)
    if scene.joint == "ideal":  # closed form, no ODE at all
        th1 = p.theta10 + p.omega * ts
        obs = jax.vmap(lambda a: observe_ideal(a, p, scene))(th1)
        zero = jnp.zeros((), jnp.int32)
        return RawSolution(ts, th1[:, None], obs, figures_of_merit(obs), zero, zero, zero, jnp.ones((), bool))
    t_end = cycles * p.period if t_save is None else ts[-1]
    y_start = initial_y(p, scene) if y0 is None else jnp.asarray(y0, jnp.float64)
    rtol, atol = (solver.rtol, solver.atol) if tolerances is None else (tolerances[0], tolerances[1])
    controller, stepper = stepping(
        p, scene, solver, rtol, atol, reverse=adjoint == "recursive", batched=batched
    )
    adj = diffrax.ForwardMode() if adjoint == "forward" else diffrax.RecursiveCheckpointAdjoint()
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field),
        stepper,
        t0=0.0,
        t1=t_end,
        dt0=solver.dt0,
        y0=y_start,
        args=(p, scene),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=solver.max_steps,
        throw=False,
        adjoint=adj,
    )
    return finish(
        p,
        scene,
        ts,
        sol.ys,
        y_start,
        result_code(sol.result),
        sol.stats["num_steps"],
        sol.stats["num_accepted_steps"],
    )


def finish(p: Params, scene: Scene, ts, ys, y_start, status, steps, accepted) -> RawSolution:
    """The RawSolution of a finished solve: observables, figures of merit, status.

    A failed solve's states and observables become NaN; the observables are evaluated
    on a finite placeholder so no inf or NaN enters the traced graph.

    Args:
        p: the [`Params`][tbsjax.Params] solved.
        scene: the [`Scene`][tbsjax.Scene] solved.
        ts: (N,) save times (s).
        ys: (N, n_states) saved states (inf where a failed solve did not reach them).
        y_start: (n_states,) the initial state (the placeholder).
        status: () diffrax RESULTS code the solve ended with (0 = successful).
        steps: () steps taken, accepted and rejected.
        accepted: () accepted steps.

    Returns:
        RawSolution: as [`solve_cycles`][tbsjax.solve_cycles] returns it.
    """
    ok = status == 0
    # throw=False leaves inf in unreached outputs: replace them by NaN explicitly and
    # evaluate the observables on a finite placeholder so no inf/NaN enters the graph.
    y_safe = jnp.where(ok, ys, y_start[None, :])
    obs = jax.vmap(lambda t, y: observe(t, y, p, scene))(ts, y_safe)
    nan = jnp.asarray(jnp.nan)
    obs = {k: jnp.where(ok, v, nan) for k, v in obs.items()}
    ys = jnp.where(ok, ys, nan)
    return RawSolution(
        ts, ys, obs, figures_of_merit(obs), steps, steps - accepted, jnp.asarray(status, jnp.int32), ok
    )


# --- the user-facing entry point ---------------------------------------------------------


@dataclass
class SolveStats:
    """What a [`simulate`][tbsjax.simulate] call's solve cost and how it ended (``Trace.solver``).

    Attributes:
        name: the diffrax solver's class name.
        rtol: relative tolerance.
        atol: absolute tolerance (state-scale units).
        steps: steps taken, accepted and rejected.
        rejected_steps: rejected steps.
        compile_s: compile time (s; 0 when the compiled solve was reused).
        run_s: run time of the solve (s).
        status: the status name (``"successful"``).
    """

    name: str
    rtol: float
    atol: float
    steps: int
    rejected_steps: int
    compile_s: float
    run_s: float
    status: str

    def to_dict(self):
        """The fields as a plain dict (for a JSON sidecar).

        Returns:
            dict: field name -> value.
        """
        return {
            k: getattr(self, k)
            for k in ("name", "rtol", "atol", "steps", "rejected_steps", "compile_s", "run_s", "status")
        }


@dataclass
class Trace:
    """One simulated quasi-steady cycle (numpy arrays, SI units).

    ``trace[name]`` is ``trace.observables[name]``.

    Attributes:
        t: (N,) saved times, s.
        observables: name -> (N,) observable (docs/conventions.md names and units).
        delta_alpha: δ_α, rad (paper eq. 20), None where the scene has no α.
        eta_Md: η_Md, N·m (paper eq. 21), None where the scene has no M_d.
        solver: the solver's name, tolerances, step counts, compile and run seconds and
            status.
        params: the parameters simulated.
        scene: the scene simulated.
        cycles: crank revolutions integrated (the last is saved).
        states: (N, n_states) saved states.
    """

    t: np.ndarray
    observables: dict[str, np.ndarray]
    delta_alpha: float | None
    eta_Md: float | None
    solver: SolveStats
    params: Params
    scene: Scene
    cycles: int
    states: np.ndarray | None = field(repr=False, default=None)

    def __getitem__(self, name):
        return self.observables[name]

    @property
    def crank_angle_deg(self):
        """Crank angle within the cycle, degrees in [0, 360)."""
        return (
            np.degrees(np.mod(self.observables["theta1"], 2 * np.pi))
            if "theta1" in self.observables
            else np.degrees(np.mod(float(self.params.theta10) + float(self.params.omega) * self.t, 2 * np.pi))
        )


_COMPILED: dict = {}


def _compiled_solver(scene, solver, samples, adjoint, p, cycles):
    key = (scene, solver, samples, adjoint)
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    fn = jax.jit(
        lambda pp, cc: solve_cycles(pp, cc, scene=scene, solver=solver, samples=samples, adjoint=adjoint)
    )
    t0 = time.perf_counter()
    compiled = fn.lower(p, cycles).compile()
    dt = time.perf_counter() - t0
    _COMPILED[key] = compiled
    return compiled, dt


def check_run_args(cycles, samples):
    """Check the revolutions and samples of a run (simulate, sweep, the CLIs).

    Args:
        cycles: crank revolutions, an integer in [1, 10000].
        samples: saved samples per cycle, an integer in [2, 1000000].

    Raises:
        InputError: naming the field and its range.
    """
    if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
        raise InputError(f"cycles: must be an integer >= 1, got {cycles!r}")
    if cycles > 10_000:
        raise InputError(f"cycles: must be <= 10000, got {cycles}")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise InputError(f"samples: must be an integer >= 2, got {samples!r}")
    if samples > 1_000_000:
        raise InputError(f"samples: must be <= 1000000, got {samples}")


def simulate(
    params: Params | None = None,
    *,
    scene: Scene | None = None,
    solver: SolverConfig | None = None,
    cycles: int = 5,
    samples: int = 720,
) -> Trace:
    """Simulate the mechanism and return the last (quasi-steady) crank cycle.

    Changing parameter values reuses the compiled solve; changing scene, solver or
    samples compiles once.

    Args:
        params: the traced parameters (default: the paper's at 0.07 mm, 75 rpm).
        scene: what is modelled (default: clearance joint, gravity, rotating groove,
            paper damping).
        solver: the solver and its tolerances (default: Kvaerno5 with the fused stage
            solve; see docs/accuracy.md).
        cycles: crank revolutions to integrate (≥ 1); the last is saved.
        samples: evenly spaced crank angles saved over the last cycle (≥ 2).

    Returns:
        Trace: the last cycle's observables, δ_α and η_Md, and the solver's statistics
            ([`Trace`][tbsjax.Trace]).

    Raises:
        InputError: bad input (the message names the field and its allowed range).
        SimulationError: the solver did not reach the end (the message names the limit
            that was hit and what to change).
    """
    params = Params.paper() if params is None else params
    scene = Scene() if scene is None else scene
    solver = SolverConfig() if solver is None else solver
    if not isinstance(params, Params):
        raise InputError(f"params: must be a tbsjax.Params, got {type(params).__name__}")
    if not isinstance(scene, Scene):
        raise InputError(f"scene: must be a tbsjax.Scene, got {type(scene).__name__}")
    if not isinstance(solver, SolverConfig):
        raise InputError(f"solver: must be a tbsjax.SolverConfig, got {type(solver).__name__}")
    params.validate()
    check_run_args(cycles, samples)
    cyc = jnp.asarray(float(cycles))
    compiled, compile_s = _compiled_solver(scene, solver, samples, "forward", params, cyc)  # primal only
    t0 = time.perf_counter()
    raw = compiled(params, cyc)
    raw = jax.block_until_ready(raw)
    run_s = time.perf_counter() - t0
    status = status_name(raw.status)
    steps = int(raw.steps)
    if not bool(raw.ok):
        hint = _ADVICE.get(status, "see diffrax's message")
        raise SimulationError(
            f"solver {solver.name} stopped before the end of {cycles} cycles: {status} after "
            f"{steps} steps (max_steps={solver.max_steps}, rtol={solver.rtol:g}, "
            f"atol={solver.atol:g}); {hint}",
            status=status,
            steps=steps,
        )
    obs = {k: np.asarray(v) for k, v in raw.observables.items()}
    merit = {k: float(v) for k, v in raw.merit.items()}
    stats = SolveStats(
        solver.name,
        solver.rtol,
        solver.atol,
        steps,
        int(raw.rejected_steps),
        round(compile_s, 3),
        round(run_s, 3),
        status,
    )
    return Trace(
        np.asarray(raw.t),
        obs,
        merit.get("delta_alpha"),
        merit.get("eta_Md"),
        stats,
        params,
        scene,
        int(cycles),
        np.asarray(raw.y),
    )
