"""The fit of one (K, μ) to run-up records: start lattice, growing windows, rejection.

Why this shape (numbers in docs/identify.md):

* **Known start, growing window.** A run-up record starts from the paper's §5 state,
  so the model of its first samples is deterministic even at 429 rpm, where the
  settled motion rattles and is not unique. Pointwise residuals over the whole
  0.15 s window have a golf-hole landscape, because every impact's timing moves with
  the parameters; over the first 20 ms the loss is a funnel over two decades in each
  parameter. So the fit solves a sequence of windows (20, 40, 80 ms, then the whole
  trace), each started from the previous optimum.
* **Optimizers** (identify.fitting): optax L-BFGS (default) or optimistix
  Levenberg–Marquardt, both on the exact forward-mode Jacobian. Either way the Jacobian
  at the optimum is the Fisher information of the estimate.
* **Several starts** (identify.fitting): a 9 × 9 lattice around each start is scored on
  the shortest window (residuals only); the optimizer runs from the three best points
  and the best result continues.
* **Per record**: its own sensor chain (the sidecar's ``sensors`` block; none = ideal
  sensors), only the channels it has; masked samples (NaN cells, spikes rejected by
  identify.records, outliers after the fit) carry weight 0.
"""

from __future__ import annotations

import math

import numpy as np

from .. import coords as C
from ..models import CompiledRunup, Problem, RunupRecordModel
from ..records import FaultReport, MeasuredTrace, prepare, screen_records
from ..records import reject_outliers as mask_outliers
from ._optimize import cost, minimise
from ._progress import end_stage
from ._start import start_lattice
from ._timings import stage

__all__ = ["DEFAULT_WINDOWS_S", "fit_runup", "runup_problem"]

#: window sequence (s) of the continuation; the last stage always uses the whole trace
DEFAULT_WINDOWS_S = (0.02, 0.04, 0.08)


def runup_problem(traces: list[MeasuredTrace], *, model=None, base=None, noise_std=None) -> Problem:
    """The run-up models of records, stacked.

    Args:
        traces: run-up records.
        model: a CompiledRunup for *every* record (its chain overrides the records'
            own: for tests and benchmarks that share one compiled function); default:
            each record the model of its own chain.
        base: Params of the mechanism (default Params()).
        noise_std: {channel: σ} overriding the sidecars'.

    Returns:
        Problem of RunupRecordModels.
    """
    return Problem([RunupRecordModel(prepare(tr, noise_std), base, model) for tr in traces])


def fit_runup(
    traces: list[MeasuredTrace],
    *,
    starts: list[tuple[float, float]],
    optimizer: str,
    max_iter: int = 30,
    progress=None,
    noise_std: dict | None = None,
    screen: bool = True,
    windows_s=DEFAULT_WINDOWS_S,
    lattice: bool = True,
    n_refine: int = 3,
    model: CompiledRunup | None = None,
    reject_outliers: bool = True,
    max_rejection_passes: int = 2,
) -> dict:
    """The run-up strategy (called by [`identify.fit`][identify.fit], which validates).

    1. lattice (if `lattice`): the loss over the shortest window at start_lattice() of
       each start (residuals only, no Jacobian); the n_refine best points become starts.
    2. the optimizer over the shortest window from each start; the best continues.
    3. the optimizer over each longer window and finally the whole records, each from the
       last optimum (L-BFGS carries its memory along).
    4. (reject_outliers) the held-out samples are judged and samples whose residual at
       the optimum is an outlier are masked (identify.records.reject_outliers); if that
       changed the fitted samples the last stage is repeated from the optimum, at most
       max_rejection_passes times.

    Args:
        traces: run-up records.
        starts: [(K, μ)] starts.
        optimizer: "lbfgs" or "lm".
        max_iter: optimizer iterations per stage.
        progress: a progress callback (identify.fitting.text_progress) or None.
        noise_std: {channel: σ} overriding the sidecars'.
        screen: screen each record for rig faults first (identify.records.screen).
        windows_s: the window sequence, s.
        lattice: score the start lattice first.
        n_refine: lattice points the optimizer starts from.
        model: one compiled model for every record (see `runup_problem`).
        reject_outliers: reject outliers after the fit and refit.
        max_rejection_passes: rejection passes at most.

    Returns:
        The fields of the FitResult this strategy decides (z, loss, stages, ...).
    """
    if screen:
        traces, reports = screen_records(traces, noise_std, hold_suspects=False)
    else:
        reports = [FaultReport() for _ in traces]
    problem = runup_problem(traces, model=model, noise_std=noise_std)
    longest = max(float(tr.t[-1]) for tr in traces)
    windows = [w for w in windows_s if w < longest] + [None]
    history: list[dict] = []
    z_starts = [C.from_physical(K, mu) for K, mu in starts]

    def tag_of(w):
        return f"window {'all' if w is None else f'{w * 1e3:.0f} ms'}"

    def run(z0, w, tag, carry, loss_tol=0.5):
        kw = dict(carry=carry, window_s=w, max_iter=max_iter, loss_tol=loss_tol, tag=tag)
        with stage(f"{optimizer} {tag}"):
            out = minimise(optimizer, problem, z0, history=history, progress=progress, **kw)
        end_stage(progress)
        return out

    lattice_info = None
    if lattice:
        pts = np.concatenate([start_lattice(z) for z in z_starts])
        with stage("start lattice"):
            costs = np.array(
                [
                    cost(problem.residuals(z, windows[0]))
                    for z in _iter_progress(pts, progress, f"lattice {tag_of(windows[0])}")
                ]
            )
        end_stage(progress)
        order = np.argsort(costs)
        z_starts = [pts[k] for k in order[:n_refine] if np.isfinite(costs[k])] or z_starts
        lattice_info = {"points": int(len(pts)), "best_loss": float(costs[order[0]])}

    first = []
    for k, z0 in enumerate(z_starts):
        carry = {}  # the optax state of this start (unused by LM)
        z, r, J, c, it, conv = run(z0, windows[0], f"start {k + 1} {tag_of(windows[0])}", carry)
        K0, mu0 = (float(v) for v in C.to_physical(z0))
        first.append(
            {"K0": K0, "mu0": mu0, "z": z, "loss": c, "iterations": it, "r": r, "J": J, "carry": carry}
        )
    best = min(first, key=lambda s: s["loss"])
    z, carry, r, J, c = best["z"], best["carry"], best["r"], best["J"], best["loss"]
    total_it = sum(f["iterations"] for f in first)
    stages = [(windows[0] if windows[0] else longest, total_it, best["loss"])]
    conv = True
    for w in windows[1:]:
        z, r, J, c, it, conv = run(z, w, tag_of(w), carry, 0.05 if w is None else 0.5)
        total_it += it
        stages.append((w if w else longest, it, c))
    for _ in range(max_rejection_passes if reject_outliers else 0):
        if not mask_outliers(problem, z, r, reports):
            break
        z, r, J, c, it, conv = run(z, None, "after rejection", carry, 0.05)
        total_it += it
        stages.append((longest, it, c))
    used = problem.used()
    return dict(
        z=z,
        loss=c,
        iterations=total_it,
        history=history,
        stages=stages,
        starts=[
            {"K0": f["K0"], "mu0": f["mu0"], "loss_stage1": f["loss"], "iterations": f["iterations"]}
            for f in first
        ],
        jacobian=J[used],
        residuals=r[used],
        converged=conv,
        problem=problem,
        lattice=lattice_info,
        masked=[rec.masked_counts() for rec in problem.records],
        faults=[rep.to_dict() for rep in reports],
    )


def _iter_progress(items, show, tag):
    n = len(items)
    for k, item in enumerate(items):
        yield item
        if show:
            show(tag, k + 1, n, math.nan, math.nan, math.nan)
