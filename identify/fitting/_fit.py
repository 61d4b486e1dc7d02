"""The one fit entry point, and its result: [`fit`][identify.fit] chooses the model by the records' kind.

A record from a known start (its sidecar has ``start``) is a **run-up**: fitted by the
growing-window strategy of `identify.fitting` on the run-up model. A record of
the settled motion from an unknown state is **quasi-steady**: fitted by the strategy of
`identify.fitting` on its periodic orbit, or the statistics of its cycles when
it does not repeat. One fit shares one (K, μ); records of both kinds in one fit are
refused (their strategies differ). Options that apply to one kind only are refused for
the other, with a one-line message that names the option.
"""

from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field

import numpy as np

from tbsjax import InputError, Params

from .. import coords as C
from ..models import CompiledRunup, FreeSet, Problem, SteadyConfig
from ..records import MeasuredTrace
from ._optimize import DEFAULT_OPTIMIZER, OPTIMIZERS
from ._quasi_steady import fit_quasi_steady
from ._runup import fit_runup
from ._start import physics_start

__all__ = ["KINDS", "FitResult", "StageRecord", "fit", "record_kind"]

#: record kind -> (strategy, its optimizers, the default)
KINDS = {
    "runup": (fit_runup, OPTIMIZERS, DEFAULT_OPTIMIZER),
    "quasi_steady": (fit_quasi_steady, ("lm",), "lm"),
}


#: the kinds in messages
WORDS = {"runup": "run-up", "quasi_steady": "quasi-steady"}


@dataclass
class StageRecord:
    """One stage of a fit.

    Attributes:
        window_s: the fitted window, s (NaN: whole records).
        iterations: optimizer iterations.
        loss: ½Σr² at its end.
    """

    window_s: float
    iterations: int
    loss: float


@dataclass(kw_only=True)
class FitResult:
    """Outcome of [`fit`][identify.fit] (SI units). Built by keyword only.

    Attributes:
        z: (P,) fit coordinates at the optimum: (z_K, z_D) (identify.coords), then
            the per-record parameters fitted beside K and μ (``free``; P = 2 without).
        K: N/m^1.5.
        mu: N·s/m² (n = 1).
        loss: ½Σr² over all records, whole records.
        n_residuals: residuals that carry weight (present channels, unmasked samples).
        iterations: optimizer iterations over all stages and starts.
        seconds: wall time of the fit.
        kind: "runup" or "quasi_steady".
        history: one entry per optimizer iteration.
        stages: the stages, in order.
        starts: the outcome of each start.
        jacobian: (n_residuals, P) at the optimum, weighted rows only (one column per
            entry of ``z``).
        residuals: (n_residuals,).
        noise_source: where the noise std came from.
        converged: the last stage met its stopping rule.
        problem: the fitted Problem (predictions for the plot, methods).
        lattice: {"points", "best_loss"} of the run-up start lattice.
        optimizer: "lbfgs" (optax) or "lm" (optimistix).
        evaluations: {"residuals": n (no Jacobian), "jacobian": n (r and J)}.
        masked: per record, samples not fitted per channel.
        faults: per record, identify.records.FaultReport.to_dict().
        polish: quasi-steady: {"decrement": the Gauss–Newton decrease the records
            re-solved at "factor" × the tolerance predicted at LM's optimum,
            "iterations": LM iterations on them (0: it was below POLISH_DECREMENT and
            none ran), "factor", "lm_converged": whether LM at the fit's tolerance met
            its stopping rule}; None for run-ups. A fit whose LM stalled is converged
            when the re-solved records' decrement at its end is ≤ POLISH_DECREMENT.
    """

    z: np.ndarray
    K: float
    mu: float
    loss: float
    n_residuals: int
    iterations: int
    seconds: float
    kind: str = "runup"
    # the per-iteration log and the arrays are left out of the repr: thousands of numbers
    history: list[dict] = field(default_factory=list, repr=False)
    stages: list[StageRecord] = field(default_factory=list)
    starts: list[dict] = field(default_factory=list)
    jacobian: np.ndarray | None = field(default=None, repr=False)
    residuals: np.ndarray | None = field(default=None, repr=False)
    noise_source: str = "sidecar"
    converged: bool = True
    problem: Problem | None = field(default=None, repr=False)
    lattice: dict | None = None
    optimizer: str = "lm"
    evaluations: dict = field(default_factory=dict)
    masked: list[dict] = field(default_factory=list)
    faults: list[dict] = field(default_factory=list)
    polish: dict | None = None


def record_kind(traces: list[MeasuredTrace]) -> str:
    """The kind all records share ("runup" or "quasi_steady").

    Raises:
        InputError: no records, or records of both kinds (the message names one).
    """
    if not traces:
        raise InputError("traces: need at least one record to fit")
    kinds = [tr.kind for tr in traces]
    if len(set(kinds)) > 1:
        tr = traces[kinds.index("runup")]
        raise InputError(
            f"{tr.path}: a run-up record (its sidecar has 'start') among quasi-steady "
            f"ones; fit the two kinds separately"
        )
    return kinds[0]


def fit(
    traces: list[MeasuredTrace],
    *,
    starts: list[tuple[float, float]] | None = None,
    optimizer: str | None = None,
    max_iter: int = 30,
    progress=None,
    noise_std: dict | None = None,
    screen: bool = True,
    reject_outliers: bool = True,
    max_rejection_passes: int = 2,
    free: FreeSet | None = None,
    cfg: SteadyConfig | None = None,
    force_method: str | None = None,
    problem: Problem | None = None,
    scan_start: bool | None = None,
    windows_s: tuple[float, ...] | None = None,
    lattice: bool | None = None,
    n_refine: int | None = None,
    model: CompiledRunup | None = None,
) -> FitResult:
    """Fit one (K, μ) to records, choosing the model by their kind.

    The options after ``max_rejection_passes`` apply to one kind of record: None is
    that kind's default, and a value given for records of the other kind is refused.

    Args:
        traces: records of one kind (identify.records.read_trace).
        starts: [(K N/m^1.5, μ N·s/m²)] starts (default: [physics_start()]): run-up
            records take several (a start lattice is scored around each), quasi-steady
            ones one (the start scan walks K down from it).
        optimizer: "lbfgs" (optax L-BFGS, the run-up default) or "lm" (optimistix
            Levenberg–Marquardt, the only one for quasi-steady records).
        max_iter: optimizer iterations per stage.
        progress: a progress callback (identify.fitting.text_progress) or None.
        noise_std: {channel: σ} overriding the sidecars'.
        screen: screen each record for rig faults first (identify.records.screen).
        reject_outliers: after the fit, judge the held-out samples, mask the outliers
            (identify.records.reject_outliers) and refit if that changed the fitted
            samples.
        max_rejection_passes: refits after rejection, at most.
        free: quasi-steady: per-record parameters fitted beside K and μ
            (identify.models.parse_free; None: K and μ only).
        cfg: quasi-steady: the static configuration of the models (None:
            identify.models.SteadyConfig()).
        force_method: quasi-steady: "statistics" for every record (None: chosen per
            record, the periodic orbit where the motion repeats).
        problem: quasi-steady: a Problem built already (its orbit states are reused;
            no screening).
        scan_start: quasi-steady: scan z_K from the start before LM (None: True).
        windows_s: run-up: the growing windows, s (None: (0.02, 0.04, 0.08)).
        lattice: run-up: score the start lattice first (None: True).
        n_refine: run-up: lattice points the optimizer starts from (None: 3).
        model: run-up: one compiled model for every record (identify.models.CompiledRunup;
            None: one per record's chain).

    Returns:
        FitResult.

    Raises:
        InputError: bad input, records of both kinds, more than one start for
            quasi-steady records, or an option or optimizer that does not apply to this
            kind of record (the message names it).
    """
    kind = record_kind(traces)
    strategy, optimizers, default = KINDS[kind]
    optimizer = default if optimizer is None else optimizer
    if optimizer not in optimizers:
        if optimizer in OPTIMIZERS:
            raise InputError(
                f"optimizer: {optimizer!r} applies to run-up records only; these are "
                f"quasi-steady (fitted by {', '.join(optimizers)})"
            )
        raise InputError(f"optimizer: must be one of {', '.join(optimizers)}, got {optimizer!r}")
    options = {
        name: value
        for name, value in (
            ("free", free),
            ("cfg", cfg),
            ("force_method", force_method),
            ("problem", problem),
            ("scan_start", scan_start),
            ("windows_s", windows_s),
            ("lattice", lattice),
            ("n_refine", n_refine),
            ("model", model),
        )
        if value is not None
    }
    accepted = set(inspect.signature(strategy).parameters)
    for name in options:
        if name not in accepted:
            other = [k for k, (s, _, _) in KINDS.items() if name in inspect.signature(s).parameters]
            what = f"applies to {WORDS[other[0]]} records only" if other else "unknown option"
            raise InputError(f"{name}: {what}; these are {WORDS[kind]}")
    starts = [physics_start()] if starts is None else list(starts)
    if not starts:
        raise InputError("starts: need at least one (K, mu) start")
    if kind == "quasi_steady" and len(starts) > 1:
        # the quasi-steady strategy scans K down from one start; taking the first and
        # dropping the rest would let a caller believe the others were tried
        raise InputError(
            f"starts: quasi-steady records take one start (the start scan walks K down from it), got {len(starts)}"
        )
    for K, mu in starts:
        Params.from_rig(K=K, mu=mu)  # validates (InputError names the field)
    t0 = time.perf_counter()
    common = dict(
        starts=starts,
        optimizer=optimizer,
        max_iter=max_iter,
        progress=progress,
        noise_std=noise_std,
        screen=screen,
        reject_outliers=reject_outliers,
        max_rejection_passes=max_rejection_passes,
    )
    out = strategy(traces, **common, **options)
    fitted = out["problem"]
    stages = [StageRecord(*s) for s in out.pop("stages", [])]
    K, mu = (float(v) for v in C.to_physical(out["z"]))
    return FitResult(
        **out,
        K=K,
        mu=mu,
        n_residuals=int(fitted.used().sum()),
        seconds=time.perf_counter() - t0,
        kind=kind,
        stages=stages,
        noise_source=fitted.noise_source,
        optimizer=optimizer,
        evaluations=dict(fitted.evaluations),
    )
