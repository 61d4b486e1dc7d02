"""What an interval must also hold, and where the information came from.

* **The solver's own error.** An estimate is a function of the solver that made the
  model. At the optimum each record's residuals are evaluated once more with the
  solver's tolerances TIGHTER × smaller, and the Gauss–Newton step those residuals call
  for,

      δz = −(JᵀJ)⁻¹ Jᵀ (r_tight − r_fit),

  is the estimate's shift with the solver. With a global error proportional to the
  tolerance, the fit's own error is δz / (1 − TIGHTER). ``solver_error_rel`` (the error
  in ln K, ln μ: relative) is reported always; where it exceeds SHIFT_NOTICE of the
  statistical sd the interval is widened by it in quadrature (cov += εεᵀ) and the
  reason is said.
* **Cycle statistics do not give an interval that holds.** The statistics of a
  rattling record's cycles are fitted against a model run of a few cycles whose own
  cycle-to-cycle sampling spread, and the noise of the central difference of its
  averages, are not in the covariance; on the shipped stand-ins μ came out 6 % off with
  a 95 % interval [1.028, 1.093]× the truth. A parameter that draws more than
  STATISTICS_SHARE_MAX of its information from such records is therefore reported not
  identifiable, with that reason (the estimate is still printed).
* **Where each parameter's information comes from**: each record's share of the Fisher
  information of ln K and ln μ, the diagonal of its own block JᵢᵀJᵢ over the total's.
  Records share only K and μ (a periodic orbit's state is fixed by the orbit condition,
  already inside J), so these add to 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import coords as C
from ..models import LOCAL, Problem, RecordModel, map_records
from ._uncertainty import Z95, Uncertainty, analyse, analyse_free, insensitivity_reasons, profiled_jacobian

__all__ = [
    "SHIFT_NOTICE",
    "STATISTICS_SHARE_MAX",
    "TIGHTER",
    "SolverError",
    "assess",
    "flag_statistics",
    "information_shares",
    "solver_error",
    "solver_shift",
    "tightened",
    "widen",
]

#: the check solve's tolerances relative to the fit's
TIGHTER = 0.1
#: a solver error above this many statistical sd (in ln K or ln μ) widens the interval
#: (below it the quadrature sum changes the sd by < 2 %)
SHIFT_NOTICE = 0.2
#: a parameter drawing more than this share of its information from records fitted by
#: cycle statistics is not identifiable
STATISTICS_SHARE_MAX = 0.01


def tightened(model: RecordModel, factor: float = TIGHTER) -> tuple[RecordModel | None, float]:
    """The same record model with its solver `factor` × tighter, and the fit's rtol.

    See [`RecordModel.tightened`][identify.RecordModel.tightened]; None for cycle
    statistics, flagged by `flag_statistics` instead.
    """
    return model.tightened(factor), model.solver_rtol


@dataclass
class SolverError:
    """The estimate's shift when every record is solved TIGHTER × more tightly.

    Attributes:
        shift_z: (P,) the Gauss–Newton shift of the fit coordinates θ (z_K, z_D, then
            any per-record parameters).
        factor: the check's tolerance over the fit's.
        rtol_fit: the fit's relative tolerance (the loosest over records).
        skipped: labels of records not re-solved (cycle statistics).
    """

    shift_z: np.ndarray
    factor: float
    rtol_fit: float
    skipped: list[str]

    @property
    def error_z(self) -> np.ndarray:
        """(P,) the fit's own solver error in θ: the shift over (1 − factor)."""
        return self.shift_z / (1.0 - self.factor)

    @property
    def error_log(self) -> np.ndarray:
        """(2,) the fit's own solver error in (ln K, ln μ)."""
        return C.LOG_JACOBIAN @ self.error_z[:2]


def solver_shift(J: np.ndarray, dr: np.ndarray) -> np.ndarray:
    """δz = −(JᵀJ)⁻¹Jᵀ Δr (P,): the Gauss–Newton shift of z for a change Δr of the residuals.

    Δr (R,) is the change of the weighted residuals, J (R, P) their Jacobian.
    """
    return -np.linalg.lstsq(J, dr, rcond=None)[0]


def solver_error(problem: Problem, z, J: np.ndarray, r: np.ndarray, factor: float = TIGHTER) -> SolverError:
    """Re-solve every record at `factor` × the tolerance at z and the estimate's shift.

    Args:
        problem: the fitted problem.
        z: (P,) the optimum θ.
        J: (n_used, P) the Jacobian there, weighted rows only (FitResult.jacobian).
        r: (n_used,) the residuals there, weighted rows only.
        factor: the check's tolerance over the fit's.

    Returns:
        SolverError (shift 0 and a note when no record could be re-solved).
    """
    z = np.asarray(z, float)

    def one(km):
        k, m = km
        tight, rtol = tightened(m, factor)
        if tight is None:
            return None, rtol
        zk = problem.model_z(k, z)
        r_tight = np.asarray(tight.residuals(zk))[m.used()]
        if not np.all(np.isfinite(r_tight)) and getattr(tight, "state", None) is not None:
            # the fit's orbit as the warm start did not converge at the tighter tolerance
            # (the chord stalls where the map is stiff): find the orbit afresh
            tight.state = None
            r_tight = np.asarray(tight.residuals(zk))[m.used()]
        if not np.all(np.isfinite(r_tight)):
            raise RuntimeError(f"{m.record.label}: the model failed at {factor:g} × the fit's tolerance")
        return r_tight, rtol

    pieces, skipped, rtols = [], [], []
    for m, (r_tight, rtol), (a, b) in zip(
        problem.models,
        map_records(one, list(enumerate(problem.models)), getattr(problem, "threads", None)),
        _used_blocks(problem),
    ):
        if r_tight is None:
            skipped.append(m.record.label)
            pieces.append(np.zeros(b - a))
            continue
        rtols.append(rtol)
        pieces.append(r_tight - r[a:b])
    dr = np.concatenate(pieces) if pieces else np.zeros(0)
    shift = solver_shift(J, dr) if rtols else np.zeros(J.shape[1])
    return SolverError(shift, factor, max(rtols) if rtols else math.nan, skipped)


def _used_blocks(problem: Problem) -> list[tuple[int, int]]:
    """(start, stop) of each model's weighted rows in the fit's used-rows-only vectors."""
    out, k = [], 0
    for m in problem.models:
        n = int(m.used().sum())
        out.append((k, k + n))
        k += n
    return out


def widen(unc: Uncertainty, err: SolverError) -> Uncertainty:
    """Fold the solver error into unc (in place).

    Each parameter gets ``solver_error_rel`` and, where the error exceeds SHIFT_NOTICE
    of its sd, an interval
    widened in quadrature and the reason (``widened``). Nothing is set when no record
    could be re-solved (all cycle statistics): their parameters are flagged instead.
    """
    if not math.isfinite(err.rtol_fit):
        return unc
    e_log = err.error_log
    for i, est in enumerate((unc.K, unc.mu)):
        e = float(abs(e_log[i]))
        est.solver_error_rel = e
        sd = est.sd_log
        if math.isfinite(sd) and e > SHIFT_NOTICE * sd:
            total = math.hypot(sd, e)
            est.ci95 = (est.estimate * math.exp(-Z95 * total), est.estimate * math.exp(Z95 * total))
            est.widened = (
                f"interval widened by the solver's own error {e:.2g} (relative; the estimate "
                f"moved {e * (1 - err.factor):.2g} when re-solved at {err.factor:g} × the fit's "
                f"rtol {err.rtol_fit:g}), {e / sd:.2g}× its statistical sd {sd:.2g}"
            )
            est.sd_log = total
    e2 = err.error_z[:2]
    unc.cov_z = unc.cov_z + np.outer(e2, e2)
    unc.cov_log = C.LOG_JACOBIAN @ unc.cov_z @ C.LOG_JACOBIAN.T
    for k, est in enumerate(unc.local, start=2):  # per-record parameters: in quadrature
        e = float(abs(err.error_z[k])) * LOCAL[est.name.split("@")[0]].scale
        if e > SHIFT_NOTICE * est.sd:
            est.sd = math.hypot(est.sd, e)
            est.ci95 = (est.estimate - Z95 * est.sd, est.estimate + Z95 * est.sd)
    return unc


def information_shares(problem: Problem, J: np.ndarray) -> list[dict]:
    """Each record's share of the Fisher information of ln K and ln μ.

    Args:
        problem: the fitted problem (its models in the order of J's rows).
        J: (n_used, 2) the Jacobian at the optimum, weighted rows only.

    Returns:
        [{"record", "method", "K", "mu"}]: shares in [0, 1] summing to 1 over records
        (NaN when the total is 0).
    """
    J_log = J @ np.linalg.inv(C.LOG_JACOBIAN)  # columns ∂r/∂ln K, ∂r/∂ln μ
    total = np.sum(J_log**2, axis=0)
    out, k = [], 0
    for m in problem.models:
        n = int(m.used().sum())
        own = np.sum(J_log[k : k + n] ** 2, axis=0)
        k += n
        share = [float(own[i] / total[i]) if total[i] > 0 else math.nan for i in range(2)]
        out.append({"record": m.record.label, "method": m.method, "K": share[0], "mu": share[1]})
    return out


def flag_statistics(unc: Uncertainty, shares: list[dict]) -> Uncertainty:
    """Flag not identifiable (in place) each parameter informed mostly by cycle statistics.

    Mostly: more than STATISTICS_SHARE_MAX of its information comes from records fitted
    by cycle statistics.
    """
    for name, est in (("K", unc.K), ("mu", unc.mu)):
        s = sum(d[name] for d in shares if d["method"] == "statistics" and math.isfinite(d[name]))
        if s > STATISTICS_SHARE_MAX:
            who = ", ".join(d["record"] for d in shares if d["method"] == "statistics")
            why = (
                f"{s:.0%} of its information comes from the cycle statistics of {who}, whose "
                f"interval is not shown to hold (the model's own cycle-to-cycle spread is not "
                f"in it: on stand-ins of known truth its 95% interval excluded the truth); "
                f"fit records that repeat, or run-ups, for an interval that holds"
            )
            est.identifiable = False
            est.reason = f"{est.reason}; {why}" if est.reason else why
    return unc


def assess(result, *, budget: bool = True) -> Uncertainty:
    """The analysis a fit is reported with.

    Intervals and identifiability (identify.analysis.analyse, with the words of
    insensitivity_reasons), the statistics rule, the information shares and the
    solver's error budget.

    Args:
        result: an identify.fitting.FitResult.
        budget: re-solve at TIGHTER × the tolerance (one more solve per record; compiles
            the tighter model once per configuration).

    Returns:
        Uncertainty, with ``information_shares`` set and each parameter's
        ``solver_error_rel`` (None when budget is False).
    """
    J_full, r, problem = result.jacobian, result.residuals, result.problem
    if np.size(result.z) > 2:  # per-record parameters free: K and μ with them profiled out
        unc = analyse_free(problem, result.z, J_full, r)
        J = profiled_jacobian(J_full[:, :2], J_full[:, 2:])
    else:
        J = J_full
        unc = analyse(result.z, J, r)
    words = insensitivity_reasons(problem, J, unc)
    for name, est in (("K", unc.K), ("mu", unc.mu)):
        if name in words:
            est.reason = f"{est.reason}; {words[name]}" if est.reason else words[name]
    unc.information_shares = information_shares(problem, J)
    flag_statistics(unc, unc.information_shares)
    if budget:
        widen(unc, solver_error(problem, result.z, J_full, r))
    return unc
