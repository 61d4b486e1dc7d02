"""The one factory of step-size controller and diffrax solver for every solve."""

from __future__ import annotations

import diffrax
import optimistix as optx

from ..model._equations import state_scale
from ..model._params import Params
from ..model._scene import Scene
from ._config import SOLVERS_IMPLICIT, SolverConfig


def primal_norm(err):
    """Error norm of a state augmented with tangents, ``(y, S)``: the primal's only.

    RMS, as diffrax's default; a plain state's RMS otherwise (CVODES' simultaneous
    corrector with errconS = false).
    """
    return optx.rms_norm(err[0]) if isinstance(err, tuple) else optx.rms_norm(err)


def make_solver(cfg: SolverConfig, rtol=None, atol=None, reverse: bool = True, batched: bool = False):
    """The diffrax solver of a configuration, with an implicit solver's stage solve set up.

    Diffrax solves each implicit stage for the stage derivative f_i = dy/dt, and its
    ``with_stepsize_controller_tols`` measures that iteration with the controller's
    tolerances on y: for the rate rows it asks for accelerations to ~1e-8 rad/s², so a
    Chord iteration (Jacobian kept over the step) never converges and Newton must
    re-linearise at every iteration. The stage value is y_i = … + γ h f_i, so a
    tolerance on y is one on f_i times 1/(γh); ``root_tol_factor`` (1/s) states it in
    the units of the states per 1/root_tol_factor seconds (docs/accuracy.md).

    Args:
        cfg: the [`SolverConfig`][tbsjax.SolverConfig].
        rtol: () the step-size controller's relative tolerance (default ``cfg.rtol``).
        atol: () or (n_states,) its absolute tolerance (default ``cfg.atol``); an
            implicit solver's stage solve takes its own from these.
        reverse: the solve will be reverse-mode differentiated (the fused Kvaerno then
            uses a bounded loop).
        batched: the solve runs under ``jax.vmap`` ([`FusedKvaerno`][tbsjax.solve.FusedKvaerno]'s ``batched``).

    Returns:
        diffrax.AbstractSolver: an explicit solver as is; an implicit one with its root
        finder, or a [`FusedKvaerno`][tbsjax.solve.FusedKvaerno].
    """
    cls = getattr(diffrax, cfg.name)
    if not cfg.implicit:
        return cls()
    rtol = cfg.rtol if rtol is None else rtol
    atol = cfg.atol if atol is None else atol
    if cfg.newton == "fused" and cfg.name in SOLVERS_IMPLICIT:
        from ._fused_kvaerno import FusedKvaerno

        return FusedKvaerno(
            rtol=rtol,
            atol=atol,
            kappa=cfg.kappa,
            order_=int(cfg.name[-1]),
            max_iters=cfg.max_iters,
            loop="bounded" if reverse else "lax",
            batched=batched,
        )
    if cfg.newton == "verychord":  # diffrax's default, kept for comparison
        return cls(root_finder=diffrax.with_stepsize_controller_tols(diffrax.VeryChord)())
    finder = optx.Chord if cfg.newton == "chord" else optx.Newton
    return cls(root_finder=finder(rtol=rtol, atol=atol * cfg.root_tol_factor))


def stepping(
    p: Params,
    scene: Scene,
    solver: SolverConfig,
    rtol=None,
    atol=None,
    *,
    reverse: bool = False,
    batched: bool = False,
    norm=None,
):
    """The step-size controller and the diffrax solver of one solve.

    The PID controller has the configured coefficients and per-state absolute tolerances
    atol × [`state_scale`][tbsjax.model.state_scale]; the solver ([`make_solver`][tbsjax.solve.make_solver]) the same
    tolerances. Every solve of tbsjax (simulate, the pool, periodic orbits) gets both
    here.

    Args:
        p: the [`Params`][tbsjax.Params] (the state scales' lever arms).
        scene: the [`Scene`][tbsjax.Scene] (the state layout).
        solver: the [`SolverConfig`][tbsjax.SolverConfig].
        rtol: relative tolerance (default ``solver.rtol``).
        atol: absolute tolerance in state-scale units (default ``solver.atol``).
        reverse: the solve will be reverse-mode differentiated.
        batched: the solve runs under ``jax.vmap``.
        norm: the controller's error norm (default RMS over the state). For a state
            augmented with sensitivities, ``(y, S)``, ``primal_norm`` steers the steps
            by the primal alone, so they are exactly those of a plain solve.

    Returns:
        tuple: (``diffrax.PIDController``, ``diffrax.AbstractSolver``).
    """
    rtol = solver.rtol if rtol is None else rtol
    atol = solver.atol if atol is None else atol
    atol_states = atol * state_scale(scene, p)
    controller = diffrax.PIDController(
        rtol=rtol,
        atol=atol_states,
        pcoeff=solver.pcoeff,
        icoeff=solver.icoeff,
        dcoeff=solver.dcoeff,
        **({} if norm is None else {"norm": norm}),
    )
    return controller, make_solver(solver, rtol, atol_states, reverse=reverse, batched=batched)
