"""The fit of one (K, μ) to several records: the :class:`Problem` (records → weighted
residuals and Jacobian) and the fit loop :func:`fit_traces`.

Why this shape (numbers in docs/identify.md):

* **Known start, growing window.** A run-up record starts from the paper's §5 state,
  so the model of its first samples is deterministic even at 429 rpm, where the
  settled motion rattles and is not unique. Pointwise residuals over the whole
  0.15 s window have a golf-hole landscape, because every impact's timing moves with
  the parameters; over the first 20 ms the loss is a funnel over two decades in each
  parameter. So the fit solves a sequence of windows (20, 40, 80 ms, then the whole
  trace), each started from the previous optimum.
* **Optimizers** (identify.optimize): optax L-BFGS (default) or optimistix
  Levenberg–Marquardt, both on the exact forward-mode Jacobian. Either way the Jacobian
  at the optimum is the Fisher information of the estimate.
* **Several starts** (identify.start): a 9 × 9 lattice around each start is scored on
  the shortest window (residuals only); the optimizer runs from the three best points
  and the best result continues.
* **Per record**: its own sensor chain (the sidecar's ``sensors`` block; none = ideal
  sensors), only the channels it has, masked samples (NaN cells, spikes rejected by
  identify.faults) carry weight 0.

Everything traced (K, μ, clearance, speed, data, window) goes through two compiled
functions per (sensor chain, number of samples): nothing recompiles between
iterations, starts, windows or records of the same length and chain.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from tbsjax import InputError, Params

from . import faults as FA
from . import loss as L
from .optimize import DEFAULT_OPTIMIZER, OPTIMIZERS, cost, minimise
from .start import physics_start, start_lattice
from .traces import CHANNELS, MeasuredTrace

#: window sequence (s) of the continuation; the last stage always uses the whole trace
DEFAULT_WINDOWS_S = (0.02, 0.04, 0.08)


@dataclass
class StageRecord:
    window_s: float
    iterations: int
    loss: float


@dataclass(kw_only=True)
class FitResult:
    """Outcome of :func:`fit_traces` (SI units). Built by keyword only."""

    z: np.ndarray  # (2,) fit coordinates at the optimum
    K: float
    mu: float
    loss: float  # ½ Σ r² over all records, whole windows
    n_residuals: int  # residuals that carry weight (present channels, unmasked samples)
    iterations: int  # optimizer iterations over all stages and starts
    seconds: float
    history: list[dict] = field(default_factory=list)  # one entry per optimizer iteration
    stages: list[StageRecord] = field(default_factory=list)
    starts: list[dict] = field(default_factory=list)  # stage-1 outcome of each start
    jacobian: np.ndarray | None = None  # (n_residuals, 2) at the optimum, weighted rows only
    residuals: np.ndarray | None = None  # (n_residuals,)
    noise_source: str = "sidecar"
    converged: bool = True
    problem: Problem | None = field(default=None, repr=False)
    lattice: dict | None = None  # {"points", "best_loss"} of the start lattice
    optimizer: str = "lm"  # "lbfgs" (optax) or "lm" (optimistix)
    #: evaluations over all records: {"residuals": n (no Jacobian), "jacobian": n (r and J)}
    evaluations: dict = field(default_factory=dict)
    #: per record: samples masked (NaN cells, rejected spikes) per channel
    masked: list[dict] = field(default_factory=list)
    #: per record: identify.faults.FaultReport.to_dict() (encoder slips, rejected spikes)
    faults: list[dict] = field(default_factory=list)


class Problem:
    """A joint fit of one K and μ to several records (clearance, speed, sensor chain
    and channels per record).

    model: a CompiledModel to use for *every* record (its chain overrides the
    records' own: for tests and benchmarks that share one compiled function). By
    default each record gets the compiled model of its own chain (cached per chain)."""

    def __init__(
        self,
        traces: list[MeasuredTrace],
        *,
        model: L.CompiledModel | None = None,
        base: Params | None = None,
        noise_std: dict | None = None,
    ):
        if not traces:
            raise InputError("traces: need at least one trace to fit")
        self.traces = traces
        self.model = model
        base = base or Params()
        self.noise_source = "sidecar"
        self.evaluations = {"residuals": 0, "jacobian": 0}  # counts over all records
        self.data = []
        self.models = []
        for tr in traces:
            std = dict(noise_std or tr.noise_std or {})
            if any(c not in std for c in tr.present):
                est = estimate_noise(tr)
                std = {**est, **std}
                self.noise_source = "estimated from the data (sidecar has no noise_std)"
            m = model or L.compiled_model(L.ModelConfig(chain=tr.chain))
            self.models.append(m)
            self.data.append(L.TraceData(tr, base, std, m.cfg.chain))

    def residuals(self, z, window_s: float | None = None):
        """Stacked weighted residuals (R,) only (no Jacobian: ~6× cheaper)."""
        self.evaluations["residuals"] += 1
        return np.concatenate([m.residuals(z, d, window_s=window_s) for m, d in zip(self.models, self.data)])

    def evaluate(self, z, window_s: float | None = None):
        """Stacked weighted residuals (R,) and Jacobian (R, 2) over the window."""
        self.evaluations["jacobian"] += 1
        rs, Js = [], []
        for m, d in zip(self.models, self.data):
            r, J = m.residuals_and_jacobian(z, d, window_s=window_s)
            rs.append(r)
            Js.append(J)
        return np.concatenate(rs), np.concatenate(Js)

    def used(self) -> np.ndarray:
        """(R,) bool: the residuals that carry weight over the whole records."""
        return np.concatenate([np.asarray(d.mask, bool).reshape(-1) for d in self.data])


def estimate_noise(trace: MeasuredTrace) -> dict:
    """Noise std per channel from second differences (robust, MAD): for white noise of
    std σ on a smooth signal, Δ²x has std √6 σ. Used only when the sidecar has none.
    Masked (NaN) samples are skipped; a channel the record lacks gets 1.0 (unused)."""
    out = {}
    for c in CHANNELS:
        x = trace.channels.get(c)
        if x is None:
            out[c] = 1.0
            continue
        d2 = np.diff(x, 2)
        d2 = d2[np.isfinite(d2)]
        out[c] = float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0)) or 1e-12
    return out


def fit_traces(
    traces: list[MeasuredTrace],
    *,
    starts: list[tuple[float, float]] | None = None,
    windows_s=DEFAULT_WINDOWS_S,
    max_iter: int = 30,
    progress=None,
    lattice: bool = True,
    model: L.CompiledModel | None = None,
    noise_std: dict | None = None,
    n_refine: int = 3,
    optimizer: str | None = None,
    screen: bool = True,
    reject_outliers: bool = True,
    max_rejection_passes: int = 2,
) -> FitResult:
    """Fit one (K, μ) to all records. starts: list of (K, μ); default [physics_start()].

    1. lattice (if `lattice`): the loss over the shortest window at start_lattice() of
       each start (residuals only, no Jacobian); the n_refine best points become starts.
    2. the optimizer over the shortest window from each start; the best continues
    3. the optimizer over each longer window and finally the whole records, each from the
       last optimum (L-BFGS carries its memory along).

    4. (reject_outliers) samples whose residual at the optimum is an outlier
       (identify.faults.residual_outliers) are masked and step 3's last stage is repeated
       from the optimum, at most max_rejection_passes times.

    screen: before step 1 each record goes through identify.faults.screen (encoder slips
    undone, isolated spikes in α and M_d masked). FitResult.faults reports both.

    optimizer: "lbfgs" (optax.lbfgs, default) or "lm" (optimistix Levenberg–Marquardt).
    """
    optimizer = DEFAULT_OPTIMIZER if optimizer is None else optimizer
    if optimizer not in OPTIMIZERS:
        raise InputError(f"optimizer: must be one of {', '.join(OPTIMIZERS)}, got {optimizer!r}")
    t0 = time.perf_counter()
    if screen:
        traces, reports = screen_records(traces, noise_std)
    else:
        reports = [FA.FaultReport() for _ in traces]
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
        costs = np.array(
            [
                cost(problem.residuals(z, windows[0]))
                for z in _iter_progress(pts, show, f"lattice {tag_of(windows[0])}")
            ]
        )
        if show:
            sys.stderr.write("\n")
        order = np.argsort(costs)
        z_starts = [pts[k] for k in order[:n_refine] if np.isfinite(costs[k])] or z_starts
        lattice_info = {"points": int(len(pts)), "best_loss": float(costs[order[0]])}

    first = []
    total_it = 0
    for k, z0 in enumerate(z_starts):
        carry = {}  # the optax state of this start (unused by LM)
        z, r, J, c, it, conv = minimise(
            optimizer,
            problem,
            z0,
            carry=carry,
            window_s=windows[0],
            max_iter=max_iter,
            loss_tol=0.5,
            history=history,
            progress=show,
            tag=f"start {k + 1} {tag_of(windows[0])}",
        )
        total_it += it
        if show:
            sys.stderr.write("\n")
        K0, mu0 = (float(v) for v in L.to_physical(z0))
        first.append(
            {"K0": K0, "mu0": mu0, "z": z, "loss": c, "iterations": it, "r": r, "J": J, "carry": carry}
        )
    best = min(first, key=lambda s: s["loss"])
    z, carry = best["z"], best["carry"]
    r, J, c = best["r"], best["J"], best["loss"]
    stages = [
        StageRecord(windows[0] if windows[0] else longest, sum(f["iterations"] for f in first), best["loss"])
    ]
    conv = True
    for w in windows[1:]:
        final = w is None
        z, r, J, c, it, conv = minimise(
            optimizer,
            problem,
            z,
            carry=carry,
            window_s=w,
            max_iter=max_iter,
            loss_tol=0.05 if final else 0.5,
            history=history,
            progress=show,
            tag=tag_of(w),
        )
        total_it += it
        if show:
            sys.stderr.write("\n")
        stages.append(StageRecord(w if w else longest, it, c))
    for _ in range(max_rejection_passes if reject_outliers else 0):
        if not _reject_outliers(problem, r, reports):
            break
        z, r, J, c, it, conv = minimise(
            optimizer,
            problem,
            z,
            carry=carry,
            window_s=None,
            max_iter=max_iter,
            loss_tol=0.05,
            history=history,
            progress=show,
            tag="after rejection",
        )
        total_it += it
        if show:
            sys.stderr.write("\n")
        stages.append(StageRecord(longest, it, c))
    used = problem.used()
    K, mu = (float(v) for v in L.to_physical(z))
    return FitResult(
        z=z,
        K=K,
        mu=mu,
        loss=c,
        n_residuals=int(used.sum()),
        iterations=total_it,
        seconds=time.perf_counter() - t0,
        history=history,
        stages=stages,
        starts=[
            {"K0": f["K0"], "mu0": f["mu0"], "loss_stage1": f["loss"], "iterations": f["iterations"]}
            for f in first
        ],
        jacobian=J[used],
        residuals=r[used],
        noise_source=problem.noise_source,
        converged=conv,
        problem=problem,
        lattice=lattice_info,
        optimizer=optimizer,
        evaluations=dict(problem.evaluations),
        masked=[d.masked_counts() for d in problem.data],
        faults=[rep.to_dict() for rep in reports],
    )


def screen_records(traces, noise_std: dict | None = None):
    """identify.faults.screen on every record, with its noise std (the sidecar's, else
    estimated): ([screened records], [FaultReport]). For any fit of records."""
    out, reports = [], []
    for tr in traces:
        std = {**estimate_noise(tr), **dict(noise_std or tr.noise_std or {})}
        tr, rep = FA.screen(tr, std)
        out.append(tr)
        reports.append(rep)
    return out, reports


def reject_outliers(data, r, reports) -> bool:
    """Mask (in each record's ``mask``, (3, N) bool) the samples whose weighted residual
    in r (all records' (3, N) residuals flattened and stacked, as Problem.evaluate
    returns them) is an outlier (identify.faults.residual_outliers); count them in the
    records' FaultReport. True if any was masked (then the caller refits)."""
    return _reject_outliers_data(data, r, reports)


def _reject_outliers(problem: Problem, r, reports) -> bool:
    return _reject_outliers_data(problem.data, r, reports)


def _reject_outliers_data(data, r, reports) -> bool:
    found = False
    start = 0
    for d, rep in zip(data, reports):
        size = d.mask.size
        flag = FA.residual_outliers(r[start : start + size].reshape(d.mask.shape), d.mask)
        start += size
        if flag.any():
            found = True
            d.mask &= ~flag
            for i, ch in enumerate(CHANNELS):
                if flag[i].any():
                    rep.outliers_fit[ch] = rep.outliers_fit.get(ch, 0) + int(flag[i].sum())
    return found


def _iter_progress(items, show, tag):
    n = len(items)
    for k, item in enumerate(items):
        yield item
        if show:
            show(tag, k + 1, n, math.nan, math.nan, math.nan)
