"""The one factory of step-size controller and diffrax solver for every solve."""

from __future__ import annotations

import diffrax
import optimistix as optx

from ..model._equations import state_scale
from ..model._params import Params
from ..model._scene import Scene
from ._config import SOLVERS_IMPLICIT, SolverConfig


def primal_norm(err):
    """Error norm of a state augmented with tangents, ``(y, S)``: the primal's only (RMS,
    as diffrax's default); a plain state's RMS otherwise (CVODES' simultaneous corrector
    with errconS = false)."""
    return optx.rms_norm(err[0]) if isinstance(err, tuple) else optx.rms_norm(err)


def make_solver(cfg: SolverConfig, rtol=None, atol=None, reverse: bool = True, batched: bool = False):
    """The diffrax solver of `cfg`; rtol () and atol (n_states,) are the step-size
    controller's tolerances (default cfg.rtol, cfg.atol), from which an implicit
    solver's root finder takes its own.

    Diffrax solves each implicit stage for the stage derivative f_i = dy/dt, and its
    ``with_stepsize_controller_tols`` measures that iteration with the controller's
    tolerances on y: for the rate rows it asks for accelerations to ~1e-8 rad/s², so a
    Chord iteration (Jacobian kept over the step) never converges and Newton must
    re-linearise at every iteration. The stage value is y_i = … + γ h f_i, so a
    tolerance on y is one on f_i times 1/(γh); ``root_tol_factor`` (1/s) states it in
    the units of the states per 1/root_tol_factor seconds (docs/accuracy.md).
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
    """(step-size controller, diffrax solver) of one solve: the PID controller with the
    configured coefficients and per-state absolute tolerances atol × state_scale, and the
    solver of `cfg` with the same tolerances (:func:`make_solver`). Every solve of tbsjax
    (simulate, the pool, periodic orbits) gets both here.

    norm: the controller's error norm (default RMS over the state). For a state augmented
    with sensitivities, ``(y, S)``, :func:`primal_norm` steers the steps by the primal
    alone, so they are exactly those of a plain solve."""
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
