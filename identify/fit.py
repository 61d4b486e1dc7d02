"""Fit K and μ to one or more traces: optax L-BFGS (or Levenberg–Marquardt) on
window-grown residuals.

Why this shape (numbers in docs/identify.md):

* **Known start, growing window.** Each trace is the run-up from the paper's §5 state,
  so the model of its first samples is deterministic even at 429 rpm, where the
  settled motion rattles and is not unique. Pointwise residuals over the whole
  0.15 s window have a golf-hole landscape (the loss is flat and rugged beyond a
  factor ~1.5 in K or μ/K^0.8), because every impact's timing moves with the
  parameters. Over the first 20 ms (the shaft's first fall and bounces) the loss is
  a funnel over two decades in each parameter. So the fit solves a sequence of
  windows (20, 40, 80 ms, then the whole trace), each started from the previous
  optimum, which stays inside the next window's basin.
* **optax.lbfgs (default, ``optimizer="lbfgs"``)** with its zoom (strong-Wolfe) line
  search, on ½‖r‖² with the exact gradient g = Jᵀr from the forward-mode Jacobian
  (jax.jacfwd through a diffrax ForwardMode solve: two tangents; measured cheaper than
  reverse mode through a checkpointed solve, and identical to it). The optax step is
  jitted once; the objective reaches the compiled solves through jax.pure_callback.
  L-BFGS's memory is carried from one window to the next. It stops on the Gauss–Newton
  estimate of the remaining decrease. **Levenberg–Marquardt (``optimizer="lm"``)** uses
  the same Jacobian for Gauss–Newton steps and cheap residual-only trial steps; it is
  ~3–4× faster here (two parameters, a least-squares loss) and kept as the option.
  Either way the Jacobian at the optimum is the Fisher information of the estimate.
* **Several starts.** Around each start (by default Hertz's stiffness at a target
  restitution) a 9 × 9 lattice over four decades of K and ±5 in the restitution
  coordinate is scored on the shortest window (residuals only); the optimizer runs from
  the three best points and the best result continues.

Everything traced (K, μ, clearance, speed, data, window) goes through two compiled
functions per number of samples (residuals; residuals + Jacobian): nothing recompiles
between iterations, starts, windows or traces of the same length.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax

import tbsjax
from tbsjax import InputError, Params

from . import loss as L
from .traces import CHANNELS, MeasuredTrace

#: window sequence (s) of the continuation; the last stage always uses the whole trace
DEFAULT_WINDOWS_S = (0.02, 0.04, 0.08)
#: start lattice: K from 1/1000 to 10× the start's (real joints are softer than Hertz's
#: rigid-support value by the compliance of pins and bearings), z_D ± 5 (restitution
#: from nearly elastic to overdamped); 9 × 9 points
LATTICE_K_DECADES = (-3.0, 1.0)
LATTICE_D_SPAN = 5.0
LATTICE_SHAPE = (9, 9)
#: restitution that sets the start value of μ (an impact at 1 cm/s loses 1 − e² = 19%)
START_RESTITUTION = 0.9
#: Hertz contact of a steel ball in a steel circular groove (assumed radii: MODEL.md gives
#: none): ball radius 8 mm, groove radius 1.04 × that (osculation 0.52 as in ball bearings)
BALL_RADIUS_M = 8.0e-3
GROOVE_RADIUS_M = 1.04 * BALL_RADIUS_M
YOUNG_PA = 210e9
POISSON = 0.3


def hertz_stiffness(ball_radius_m=BALL_RADIUS_M, groove_radius_m=GROOVE_RADIUS_M,
                    young_pa=YOUNG_PA, poisson=POISSON):
    """K (N/m^1.5) of F = K δ^{3/2} for a ball in a conforming cylindrical groove.

    Principal relative radii R' = (1/R_b − 1/R_g)⁻¹ across the groove and R'' = R_b along
    it; K = (4/3) E* R_e^{1/2}, R_e = √(R'R''), E* = E / (2(1 − ν²)) for two equal materials
    (the ellipticity correction, ~10% here, is ignored: this is only a start value)."""
    if not groove_radius_m > ball_radius_m > 0:
        raise InputError("groove_radius_m: must exceed ball_radius_m > 0 for a conforming groove")
    e_star = young_pa / (2.0 * (1.0 - poisson**2))
    r_across = 1.0 / (1.0 / ball_radius_m - 1.0 / groove_radius_m)
    r_eff = math.sqrt(r_across * ball_radius_m)
    return 4.0 / 3.0 * e_star * math.sqrt(r_eff)


def mu_for_start(K, restitution=START_RESTITUTION):
    """μ giving the target restitution at stiffness K (tbsjax.restitution, 1.05 kg, 1 cm/s)."""
    from tbsjax.restitution import mu_for_restitution

    return float(mu_for_restitution(restitution, Params(K=K)))


def physics_start() -> tuple[float, float]:
    """(K, μ): Hertz's K for the ball in its groove and the μ that gives
    START_RESTITUTION at that K."""
    K = hertz_stiffness()
    return K, mu_for_start(K)


@dataclass
class StageRecord:
    window_s: float
    iterations: int
    loss: float


@dataclass
class FitResult:
    """Outcome of :func:`fit` (SI units)."""

    z: np.ndarray  # (2,) fit coordinates at the optimum
    K: float
    mu: float
    loss: float  # ½ Σ r² over all traces, whole windows
    n_residuals: int
    iterations: int  # optimizer iterations over all stages and starts
    seconds: float
    history: list[dict] = field(default_factory=list)  # one entry per optimizer iteration
    stages: list[StageRecord] = field(default_factory=list)
    starts: list[dict] = field(default_factory=list)  # stage-1 outcome of each start
    jacobian: np.ndarray | None = None  # (n_residuals, 2) at the optimum
    residuals: np.ndarray | None = None
    noise_source: str = "sidecar"
    converged: bool = True
    problem: "Problem | None" = field(default=None, repr=False)
    lattice: dict | None = None  # {"points", "best_loss"} of the start lattice
    optimizer: str = "lm"  # "lbfgs" (optax) or "lm"
    #: evaluations over all traces: {"residuals": n (no Jacobian), "jacobian": n (r and J)}
    evaluations: dict = field(default_factory=dict)


class Problem:
    """A joint fit of one K and μ to several traces (clearance, speed per trace)."""

    def __init__(self, traces: list[MeasuredTrace], *, model: L.CompiledModel | None = None,
                 base: Params | None = None, noise_std: dict | None = None):
        if not traces:
            raise InputError("traces: need at least one trace to fit")
        self.model = model or L.CompiledModel()
        self.traces = traces
        base = base or Params()
        self.noise_source = "sidecar"
        self.evaluations = {"residuals": 0, "jacobian": 0}  # counts over all traces
        self.data = []
        for tr in traces:
            std = noise_std or tr.noise_std
            if std is None:
                std = estimate_noise(tr)
                self.noise_source = "estimated from the data (sidecar has no noise_std)"
            self.data.append(L.TraceData(tr, base, std, self.model.cfg.chain))

    def residuals(self, z, window_s: float | None = None):
        """Stacked weighted residuals (R,) only (no Jacobian: ~6× cheaper)."""
        self.evaluations["residuals"] += 1
        return np.concatenate([self.model.residuals(z, d, window_s=window_s) for d in self.data])

    def evaluate(self, z, window_s: float | None = None):
        """Stacked weighted residuals (R,) and Jacobian (R, 2) over the window."""
        self.evaluations["jacobian"] += 1
        rs, Js = [], []
        for d in self.data:
            r, J = self.model.residuals_and_jacobian(z, d, window_s=window_s)
            rs.append(r)
            Js.append(J)
        return np.concatenate(rs), np.concatenate(Js)


def estimate_noise(trace: MeasuredTrace) -> dict:
    """Noise std per channel from second differences (robust, MAD): for white noise of
    std σ on a smooth signal, Δ²x has std √6 σ. Used only when the sidecar has none."""
    out = {}
    for c in CHANNELS:
        d2 = np.diff(trace.channels[c], 2)
        out[c] = float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0)) or 1e-12
    return out


def _cost(r):
    return 0.5 * float(np.dot(r, r)) if np.all(np.isfinite(r)) else math.inf


def levenberg_marquardt(problem: Problem, z0, *, window_s=None, max_iter=30, xtol=1e-4,
                        ftol=0.0, loss_tol=0.05, max_step=1.0, max_rejections=3, history=None,
                        progress=None, tag=""):
    """Minimise ½‖r(z)‖² from z0: trial steps cost a residual evaluation, accepted ones
    also a forward-mode Jacobian.

    Marquardt scaling (λ·diag(JᵀJ)), a trust bound max_step on |Δz|∞ (a factor e in K or
    μ/K^0.8), the box identify.loss.Z_LOWER/Z_UPPER. Stopping rule: an accepted step
    that lowers the cost by less than loss_tol (0.05: a tenth of the Δ(½χ²) = 0.5 of one
    standard deviation, i.e. statistically nothing) or by less than ftol relative, or
    moves |Δz|∞ < xtol; or max_rejections rejected steps in a row (the adaptive solve
    makes the cost jitter at the 1e-5 relative level, below which no step can descend);
    or max_iter evaluations."""
    z = np.clip(np.asarray(z0, float), L.Z_LOWER, L.Z_UPPER)
    r, J = problem.evaluate(z, window_s)
    cost = _cost(r)
    if not math.isfinite(cost):
        raise tbsjax.SimulationError(f"fit: the model failed at the start K = {L.to_physical(z)[0]:.3g}")
    lam = 1e-3
    it = 0
    rejected_in_row = 0
    converged = False
    while it < max_iter:
        g = J.T @ r
        H = J.T @ J
        D = np.diag(np.maximum(np.diag(H), 1e-12 * max(np.max(np.diag(H)), 1e-300)))
        step = -np.linalg.solve(H + lam * D, g)
        s_inf = np.max(np.abs(step))
        if s_inf > max_step:
            step *= max_step / s_inf
        z_new = np.clip(z + step, L.Z_LOWER, L.Z_UPPER)
        # trial with residuals only (~1/7 of a Jacobian pass); the Jacobian only if accepted
        cost_new = _cost(problem.residuals(z_new, window_s))
        it += 1
        accepted = cost_new < cost
        if accepted:
            r_new, J_new = problem.evaluate(z_new, window_s)
            cost_new = _cost(r_new)
            rel = (cost - cost_new) / max(cost, 1e-300)
            dz = np.max(np.abs(z_new - z))
            decrease = cost - cost_new
            z, r, J, cost = z_new, r_new, J_new, cost_new
            lam = max(lam / 3.0, 1e-9)
            rejected_in_row = 0
        else:
            lam = min(lam * 4.0, 1e9)
            rejected_in_row += 1
        K, mu = (float(v) for v in L.to_physical(z))
        if history is not None:
            history.append({"stage": tag, "iteration": it, "loss": cost, "K": K, "mu": mu,
                            "lambda": lam, "accepted": bool(accepted)})
        if progress is not None:
            progress(tag, it, max_iter, cost, K, mu)
        if accepted and (dz < xtol or rel < ftol or decrease < loss_tol):
            converged = True
            break
        if rejected_in_row >= max_rejections:
            converged = True  # at the cost's jitter floor: no descent left to find
            break
    return z, r, J, cost, it, converged


#: optimizers of :func:`fit` (``optimizer=``): optax L-BFGS or the numpy LM below
OPTIMIZERS = ("lbfgs", "lm")
DEFAULT_OPTIMIZER = "lbfgs"
#: L-BFGS memory (pairs) and trials per zoom line search. Each trial costs one residual +
#: Jacobian evaluation; a search that finds no acceptable step in 10 ends the stage.
LBFGS_MEMORY = 10
LBFGS_LINESEARCH_STEPS = 10


class _HostObjective:
    """½‖r(z)‖² and its gradient Jᵀr over one window of a Problem, for the jitted optax
    step (called through jax.pure_callback).

    The gradient is exact: J is the forward-mode Jacobian (jax.jacfwd through a
    ForwardMode solve) that LM and the covariance use, so each line-search trial costs one
    residual-and-Jacobian evaluation in the Problem's already compiled functions, and the
    optax step itself compiles once per process (it contains no solve). Outside the box
    Z_LOWER..Z_UPPER, or where the solve fails, the value is +inf: the zoom line search
    then shrinks its step. Evaluations are cached by z, so the optimum's r and J come
    back without another solve."""

    active: "_HostObjective | None" = None

    def __init__(self, problem: Problem, window_s):
        self.problem = problem
        self.window_s = window_s
        self.evaluations = 0
        self.cache: dict[bytes, tuple] = {}

    def evaluate(self, z):
        """(r, J, cost) at z (cost = inf and r = J = None outside the box / on failure)."""
        z = np.asarray(z, float)
        key = z.tobytes()
        if key not in self.cache:
            if not (np.all(np.isfinite(z)) and np.all(z >= L.Z_LOWER) and np.all(z <= L.Z_UPPER)):
                entry = (None, None, math.inf)
            else:
                r, J = self.problem.evaluate(z, self.window_s)
                self.evaluations += 1
                entry = (r, J, _cost(r))
            if len(self.cache) >= 64:
                self.cache.clear()
            self.cache[key] = entry
        return self.cache[key]

    def __call__(self, z):
        r, J, cost = self.evaluate(z)
        if not math.isfinite(cost):
            return np.float64(math.inf), np.zeros(2)
        return np.float64(cost), np.asarray(J.T @ r, np.float64)


def _host_value_and_grad(z):
    return _HostObjective.active(z)


def _objective_callback(z):
    shapes = (jax.ShapeDtypeStruct((), jnp.float64), jax.ShapeDtypeStruct((2,), jnp.float64))
    return jax.pure_callback(_host_value_and_grad, shapes, z)


@jax.custom_vjp
def _objective(z):
    """½‖r(z)‖² of the active _HostObjective; reverse mode returns its Jᵀr."""
    return _objective_callback(z)[0]


def _objective_fwd(z):
    value, grad = _objective_callback(z)
    return value, grad


def _objective_bwd(grad, cotangent):
    return (cotangent * grad,)


_objective.defvjp(_objective_fwd, _objective_bwd)


def _lbfgs_optimizer():
    return optax.lbfgs(memory_size=LBFGS_MEMORY, linesearch=optax.scale_by_zoom_linesearch(
        max_linesearch_steps=LBFGS_LINESEARCH_STEPS, initial_guess_strategy="one"))


@jax.jit
def _lbfgs_step(z, state):
    """One optax L-BFGS iteration (direction + zoom line search) from z with the value and
    gradient the previous line search left in the state. Compiled once per process."""
    opt = _lbfgs_optimizer()
    value, grad = optax.value_and_grad_from_state(_objective)(z, state=state)
    updates, state = opt.update(grad, state, z, value=value, grad=grad, value_fn=_objective)
    z_new = optax.apply_updates(z, updates)
    info = optax.tree.get(state, "info")
    return z_new, state, optax.tree.get(state, "value"), optax.tree.get(state, "grad"), \
        info.num_linesearch_steps


def gauss_newton_decrement(r, J) -> float:
    """½ gᵀ(JᵀJ)⁻¹g with g = Jᵀr: the Gauss–Newton estimate of how far ½‖r‖² is above the
    minimum of its local linearisation (the decrease one exact GN step would give)."""
    g = J.T @ r
    H = J.T @ J
    try:
        return float(0.5 * g @ np.linalg.solve(H, g))
    except np.linalg.LinAlgError:
        return math.inf


def lbfgs(problem: Problem, z0, *, window_s=None, max_iter=30, loss_tol=0.05, history=None,
          progress=None, tag="", carry: dict | None = None):
    """Minimise ½‖r(z)‖² from z0 with optax.lbfgs (zoom line search, strong Wolfe).

    Same contract as :func:`levenberg_marquardt`: returns (z, r, J, cost, iterations,
    converged) with r, J at the returned z. The gradient is g = Jᵀr from the exact
    forward-mode Jacobian (see _HostObjective).

    Stopping rule: the Gauss–Newton estimate of the remaining decrease,
    ½gᵀ(JᵀJ)⁻¹g (gauss_newton_decrement, from the J the line search already computed),
    is below loss_tol (0.05: a tenth of the Δ(½χ²) = 0.5 of one standard deviation,
    i.e. statistically nothing left to gain), checked also before the first iteration;
    or the line search finds no lower cost (the adaptive solve makes the cost jitter at
    ~1e-5 relative, below which no step descends) even after forgetting the L-BFGS
    memory once and restarting from a gradient step; or max_iter iterations. (A rule on
    the last step's decrease, as LM uses, stops L-BFGS early: its steps can be short
    while the optimum is still several sd away.)

    carry: a dict; the optax state (the L-BFGS memory) is read from carry["state"] if
    present and written back, so the next window starts with the curvature pairs of this
    one instead of a unit-length gradient step that its line search has to shrink."""
    z = np.clip(np.asarray(z0, float), L.Z_LOWER, L.Z_UPPER)
    host = _HostObjective(problem, window_s)
    r, J, cost = host.evaluate(z)
    if not math.isfinite(cost):
        raise tbsjax.SimulationError(f"fit: the model failed at the start K = {L.to_physical(z)[0]:.3g}")
    opt = _lbfgs_optimizer()
    zj = jnp.asarray(z)
    state = carry.get("state") if carry else None
    if state is None:
        state = opt.init(zj)
    # the first iteration reuses the start's evaluation: put it into the state
    state = optax.tree.set(state, value=jnp.asarray(cost), grad=jnp.asarray(J.T @ r))
    previous, _HostObjective.active = _HostObjective.active, host
    converged = gauss_newton_decrement(r, J) < loss_tol
    it = 0
    fresh = carry is None or carry.get("state") is None  # memory empty: a gradient step
    try:
        while it < max_iter and not converged:
            z_new, new_state, value, _, n_ls = _lbfgs_step(zj, state)
            it += 1
            value = float(value)
            accepted = math.isfinite(value) and value < cost
            restart = False
            if accepted:
                zj, cost, state = z_new, value, new_state
                r, J, _ = host.evaluate(np.asarray(zj))  # cached: the line search's last trial
                predicted = gauss_newton_decrement(r, J)
                fresh = False
            elif not fresh:
                # the curvature memory (e.g. carried from a shorter window) gave a direction
                # the line search could not descend along: forget it and retry once from a
                # (unit-bounded) gradient step before calling this the jitter floor
                state = optax.tree.set(opt.init(zj), value=jnp.asarray(cost),
                                       grad=jnp.asarray(J.T @ r))
                fresh = restart = True
            K, mu = (float(v) for v in L.to_physical(np.asarray(zj)))
            if history is not None:
                history.append({"stage": tag, "iteration": it, "loss": cost, "K": K, "mu": mu,
                                "linesearch_steps": int(n_ls), "evaluations": host.evaluations,
                                "gn_decrement": predicted if accepted else None,
                                "restart": restart, "accepted": bool(accepted)})
            if progress is not None:
                progress(tag, it, max_iter, cost, K, mu)
            if (not accepted and not restart) or (accepted and predicted < loss_tol):
                converged = True
    finally:
        _HostObjective.active = previous
    if carry is not None:
        carry["state"] = state
    z = np.asarray(zj, float)
    r, J, cost = host.evaluate(z)  # cached
    return z, r, J, cost, it, converged


def _minimise(optimizer, problem, z0, carry=None, **kw):
    if optimizer == "lbfgs":
        return lbfgs(problem, z0, carry=carry, **kw)
    if optimizer == "lm":
        return levenberg_marquardt(problem, z0, **kw)
    raise InputError(f"optimizer: must be one of {', '.join(OPTIMIZERS)}, got {optimizer!r}")


def text_progress(stream=sys.stderr, width=24):
    """A one-line progress bar with the loss, redrawn in place."""
    def show(tag, it, total, cost, K, mu):
        n = int(width * it / max(total, 1))
        tail = "" if math.isnan(cost) else f" loss {cost:12.6g}  K {K:9.3e}  mu {mu:9.3e}"
        stream.write(f"\r{tag:<22} [{'#' * n}{'.' * (width - n)}] {it:>3}/{total}{tail}")
        stream.flush()
    return show


def start_lattice(z_start, *, k_decades=LATTICE_K_DECADES, d_span=LATTICE_D_SPAN,
                  shape=LATTICE_SHAPE) -> np.ndarray:
    """(M, 2) lattice of fit coordinates around a start: K from 10^k_decades[0] to
    10^k_decades[1] times the start's, z_D (restitution coordinate) ± d_span."""
    a = np.linspace(k_decades[0] * math.log(10.0), k_decades[1] * math.log(10.0), shape[0])
    b = np.linspace(-d_span, d_span, shape[1])
    pts = np.stack(np.meshgrid(a, b, indexing="ij"), axis=-1).reshape(-1, 2) + np.asarray(z_start)
    return np.clip(pts, L.Z_LOWER, L.Z_UPPER)


def fit(traces: list[MeasuredTrace], *, starts: list[tuple[float, float]] | None = None,
        windows_s=DEFAULT_WINDOWS_S, max_iter: int = 30, progress=None, lattice: bool = True,
        model: L.CompiledModel | None = None, noise_std: dict | None = None,
        n_refine: int = 3, optimizer: str = None) -> FitResult:
    """Fit one (K, μ) to all traces. starts: list of (K, μ); default [physics_start()].

    1. lattice (if `lattice`): the loss over the shortest window at start_lattice() of
       each start (residuals only, no Jacobian); the n_refine best points become starts.
    2. the optimizer over the shortest window from each start; the best continues
    3. the optimizer over each longer window and finally the whole traces, each from the
       last optimum (L-BFGS carries its memory along).

    optimizer: "lbfgs" (optax.lbfgs, default) or "lm" (levenberg_marquardt) for steps 2–3.
    """
    optimizer = DEFAULT_OPTIMIZER if optimizer is None else optimizer
    if optimizer not in OPTIMIZERS:
        raise InputError(f"optimizer: must be one of {', '.join(OPTIMIZERS)}, got {optimizer!r}")
    t0 = time.perf_counter()
    problem = Problem(traces, model=model, noise_std=noise_std)
    starts = [physics_start()] if starts is None else list(starts)
    for K, mu in starts:
        Params.from_rig(K=K, mu=mu)  # validates (InputError names the field)
    longest = max(float(tr.t[-1]) for tr in traces)
    windows = [w for w in windows_s if w < longest] + [None]
    history: list[dict] = []
    show = progress

    def tag_of(w):
        return f"window {'all' if w is None else f'{w * 1e3:.0f} ms'}"

    z_starts = [L.from_physical(K, mu) for K, mu in starts]
    lattice_info = None
    if lattice:
        pts = np.concatenate([start_lattice(z) for z in z_starts])
        costs = np.array([_cost(problem.residuals(z, windows[0])) for z in _iter_progress(
            pts, show, f"lattice {tag_of(windows[0])}")])
        if show:
            sys.stderr.write("\n")
        order = np.argsort(costs)
        z_starts = [pts[k] for k in order[:n_refine] if np.isfinite(costs[k])] or z_starts
        lattice_info = {"points": int(len(pts)), "best_loss": float(costs[order[0]])}

    first = []
    total_it = 0
    for k, z0 in enumerate(z_starts):
        carry = {}  # the optax state of this start (unused by LM)
        z, r, J, cost, it, conv = _minimise(
            optimizer, problem, z0, carry=carry, window_s=windows[0], max_iter=max_iter, loss_tol=0.5,
            history=history, progress=show, tag=f"start {k + 1} {tag_of(windows[0])}")
        total_it += it
        if show:
            sys.stderr.write("\n")
        K0, mu0 = (float(v) for v in L.to_physical(z0))
        first.append({"K0": K0, "mu0": mu0, "z": z, "loss": cost, "iterations": it, "r": r, "J": J,
                      "carry": carry})
    best = min(first, key=lambda s: s["loss"])
    z = best["z"]
    carry = best["carry"]
    stages = [StageRecord(windows[0] if windows[0] else longest, sum(f["iterations"] for f in first),
                          best["loss"])]
    conv = True
    for w in windows[1:]:
        final = w is None
        z, r, J, cost, it, conv = _minimise(
            optimizer, problem, z, carry=carry, window_s=w, max_iter=max_iter,
            loss_tol=0.05 if final else 0.5,
            history=history, progress=show, tag=tag_of(w))
        total_it += it
        if show:
            sys.stderr.write("\n")
        stages.append(StageRecord(w if w else longest, it, cost))
    if len(windows) == 1:
        r, J, cost = best["r"], best["J"], best["loss"]
    K, mu = (float(v) for v in L.to_physical(z))
    out = FitResult(z, K, mu, cost, r.size, total_it, time.perf_counter() - t0, history, stages,
                    [{"K0": f["K0"], "mu0": f["mu0"], "loss_stage1": f["loss"],
                      "iterations": f["iterations"]} for f in first],
                    J, r, problem.noise_source, conv, problem)
    out.lattice = lattice_info
    out.optimizer = optimizer
    out.evaluations = dict(problem.evaluations)
    return out


def _iter_progress(items, show, tag):
    n = len(items)
    for k, item in enumerate(items):
        yield item
        if show:
            show(tag, k + 1, n, math.nan, math.nan, math.nan)
