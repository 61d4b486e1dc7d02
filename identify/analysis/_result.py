"""One result: a fit that carries its records and its analysis, and reads as the command line's.

[`fit`][identify.fit] is identify.fitting.fit returning a [`Fit`][identify.Fit]: the
FitResult with the records it was fitted to and, computed on first use and kept, the
analysis the command line reports (`assess` with its defaults). So

    result = fit([read_trace(p) for p in paths])
    print(result.report())

prints what ``identify fit PATHS...`` prints, ``result.to_dict()`` is its ``--json``,
and `assess(result)` afterwards returns the analysis already made.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..fitting import FitResult
from ..fitting import fit as fit_records
from ..models import CompiledRunup, FreeSet, Problem, SteadyConfig
from ..records import MeasuredTrace
from ._assess import assess as assess_once
from ._report import fit_status, result_dict, table
from ._uncertainty import LocalEstimate, ParameterEstimate, Uncertainty

__all__ = ["Fit", "assess", "fit"]


@dataclass(kw_only=True, repr=False)
class Fit(FitResult):
    """A [`FitResult`][identify.FitResult] with its records and its analysis: what [`fit`][identify.fit] returns.

    ``K`` and ``mu`` stay the estimates (floats). The analysis (`uncertainty`:
    [`assess`][identify.assess] with its defaults, one re-solve per record and the
    profiles it needs) is computed on first use of `uncertainty`, `parameters`,
    `status`, `message`, `information_shares`, `report` or `to_dict`, and kept; it
    is made again only if ``z``, ``converged``, ``problem``, ``jacobian`` or
    ``residuals`` were replaced since.

    Attributes:
        records: the MeasuredTraces fitted, in order (the report's truth, sources and
            faults).
        z: (P,) fit coordinates at the optimum, K's and μ's first (as FitResult's).
        K: the estimate, N/m^1.5.
        mu: the estimate, N·s/m² (n = 1).
        loss: ½Σr² over all records.
        n_residuals: residuals that carry weight.
        iterations: optimizer iterations over all stages and starts.
        seconds: wall time of the fit (the analysis not included).
        kind: "runup" or "quasi_steady".
        history: one entry per optimizer iteration.
        stages: the stages, in order.
        starts: the outcome of each start.
        jacobian: (n_residuals, P) at the optimum, weighted rows only.
        residuals: (n_residuals,).
        noise_source: where the noise std came from.
        converged: the last stage met its stopping rule.
        problem: the fitted Problem.
        lattice: the run-up start lattice (None: quasi-steady).
        optimizer: "lbfgs" or "lm".
        evaluations: model evaluations, {"residuals", "jacobian"}.
        masked: per record, samples not fitted per channel.
        faults: per record, what screening and the fit found.
        polish: quasi-steady: the polish at the tighter tolerance (as FitResult's).
    """

    records: list[MeasuredTrace] = field(default_factory=list)

    def __post_init__(self):
        # (what the analysis was of, the Uncertainty): see `_inputs`
        self._assessed: tuple[tuple, Uncertainty] | None = None

    def _inputs(self) -> tuple:
        """What the analysis depends on: a copy of z, converged and the objects it reads."""
        return (np.array(self.z, copy=True), self.converged, self.problem, self.jacobian, self.residuals)

    def _is_current(self, inputs: tuple) -> bool:
        z, converged, *objects = inputs
        now = self._inputs()
        return (
            np.array_equal(z, now[0])
            and converged == now[1]
            and all(a is b for a, b in zip(objects, now[2:], strict=True))
        )

    @property
    def uncertainty(self) -> Uncertainty:
        """The analysis the report is made of (`assess` with its defaults), made once."""
        if self._assessed is None or not self._is_current(self._assessed[0]):
            inputs = self._inputs()
            self._assessed = (inputs, assess_once(self))
        return self._assessed[1]

    @property
    def parameters(self) -> dict[str, ParameterEstimate | LocalEstimate]:
        """Each fitted parameter's estimate: {"K", "mu", then "name@record stem"}.

        K's and μ's are ParameterEstimates (estimate, ci95 or ``withheld`` with the
        reason, identifiable and ``reason``, solver_error_rel, optimizer_error_rel); the
        per-record ones (``free``) LocalEstimates.
        """
        unc = self.uncertainty
        return {"K": unc.K, "mu": unc.mu, **{est.name: est for est in unc.local}}

    @property
    def status(self) -> str:
        """One of identify.analysis.STATUSES: "converged", "not identifiable", "poor fit", "not converged"."""
        return fit_status(self, self.uncertainty)[0]

    @property
    def message(self) -> str:
        """The status and why, in one line."""
        return fit_status(self, self.uncertainty)[1]

    @property
    def methods(self) -> list[dict]:
        """Per record {"record", "method", "reason"}: how its model was made and why."""
        return self.problem.methods() if self.problem is not None else []

    @property
    def information_shares(self) -> list[dict]:
        """Per record {"record", "method", "K", "mu"}: its share of the information of ln K and ln μ."""
        return list(self.uncertainty.information_shares)

    def to_dict(self) -> dict:
        """The fit as JSON-ready data: what ``identify fit --json`` writes (`result_dict`)."""
        return result_dict(self, self.uncertainty, self.records)

    def report(self) -> str:
        """The printed table: what ``identify fit`` prints (`table`)."""
        return table(self.to_dict())

    def __str__(self) -> str:
        return self.report()

    def __repr__(self) -> str:
        # what the fit found, not its arrays (a Jacobian of thousands of rows) nor, when
        # the analysis has not been made, a status that would make it
        status = f"status={self.status!r}" if self._assessed is not None else f"converged={self.converged}"
        return (
            f"Fit(K={self.K:.6g}, mu={self.mu:.6g}, {status}, kind={self.kind!r}, "
            f"records={len(self.records)}, loss={self.loss:.6g}, n_residuals={self.n_residuals}, "
            f"iterations={self.iterations}, seconds={self.seconds:.1f})"
        )


# The signature and Args below are identify.fitting.fit's, written out rather than
# forwarded by **kwargs: the API reference is read from the source, and a user's editor
# completes the keywords (tests/test_identify_result.py checks that the two agree).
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
) -> Fit:
    """Fit one (K, μ) to records, choosing the model by their kind.

    Run-up records (sidecar ``start``) by growing windows, quasi-steady ones by their
    periodic orbit or the statistics of their cycles (docs/identify.md). The options
    after ``max_rejection_passes`` apply to one kind of record: None is that kind's
    default, and a value given for records of the other kind is refused.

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
        Fit: the FitResult with its records; its analysis, report and JSON on first use.

    Raises:
        InputError: bad input, records of both kinds, more than one start for
            quasi-steady records, or an option or optimizer that does not apply to this
            kind of record (the message names it).
    """
    result = fit_records(
        traces,
        starts=starts,
        optimizer=optimizer,
        max_iter=max_iter,
        progress=progress,
        noise_std=noise_std,
        screen=screen,
        reject_outliers=reject_outliers,
        max_rejection_passes=max_rejection_passes,
        free=free,
        cfg=cfg,
        force_method=force_method,
        problem=problem,
        scan_start=scan_start,
        windows_s=windows_s,
        lattice=lattice,
        n_refine=n_refine,
        model=model,
    )
    fields = {f.name: getattr(result, f.name) for f in dataclasses.fields(FitResult)}
    return Fit(**fields, records=list(traces))


# the docstring is identify.analysis._assess.assess's, for the same reason as fit's
def assess(result, *, budget: bool = True, profiles: bool = True) -> Uncertainty:
    """The analysis a fit is reported with.

    Intervals and identifiability (identify.analysis.analyse, with the words of
    insensitivity_reasons), the statistics rule, the information shares and the
    solver's error budget. A [`Fit`][identify.Fit]'s analysis with the defaults is made
    once: called again, or after its report, this returns the same Uncertainty.

    Args:
        result: an identify.fitting.FitResult (or a Fit).
        budget: re-solve at TIGHTER × the tolerance (one more solve per record; compiles
            the tighter model once per configuration).
        profiles: with budget, a parameter flagged not identifiable gets the interval
            of its profile likelihood on the records re-solved at TIGHTER × the
            tolerance (`profile_flagged`); an identifiable K or μ whose loss at an end
            of its interval is below the threshold there, the union with its
            profile's (`check_intervals`: two residual evaluations each).

    Returns:
        Uncertainty, with ``information_shares`` set and each parameter's
        ``solver_error_rel`` (None when budget is False).
    """
    if isinstance(result, Fit) and budget and profiles:
        return result.uncertainty
    return assess_once(result, budget=budget, profiles=profiles)
