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
  a 95 % interval [1.028, 1.093]× the truth, and profiles over the statistics model
  excluded the truth too. A parameter that draws more than STATISTICS_SHARE_MAX of its
  information from such records is therefore reported not identifiable and its interval
  withheld, with the reason and what to record instead (the estimate is still printed).
* **Where each parameter's information comes from**: each record's share of the Fisher
  information of ln K and ln μ, the diagonal of its own block JᵢᵀJᵢ over the total's.
  Records share only K and μ (a periodic orbit's state is fixed by the orbit condition,
  already inside J), so these add to 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import tbsjax

from .. import coords as C
from ..fitting import stage
from ..models import LOCAL, TIGHTER, Problem, map_records
from ._profile import CHECK_BELOW, loss_at_ends, profile
from ._shares import STATISTICS_SHARE_MAX, flag_statistics, information_shares
from ._uncertainty import Z95, Uncertainty, analyse, analyse_free, insensitivity_reasons, profiled_jacobian

__all__ = [
    "SHIFT_NOTICE",
    "STATISTICS_SHARE_MAX",
    "TIGHTER",
    "JACOBIAN_AGREE",
    "CHECK_MIN_HALF_WIDTH",
    "CHECK_SHARE_MIN",
    "SolverError",
    "assess",
    "check_intervals",
    "flag_statistics",
    "information_shares",
    "marginal_sd",
    "profile_fit",
    "profile_flagged",
    "solver_error",
    "solver_shift",
    "widen",
]

#: a solver error above this many statistical sd (in ln K or ln μ) widens the interval
#: (below it the quadrature sum changes the sd by < 2 %)
SHIFT_NOTICE = 0.2


@dataclass
class SolverError:
    """The estimate's shift when every record is solved TIGHTER × more tightly.

    Attributes:
        shift_z: (P,) the Gauss–Newton shift of the fit coordinates θ (z_K, z_D, then
            any per-record parameters).
        factor: the check's tolerance over the fit's.
        rtol_fit: the fit's relative tolerance (the loosest over records).
        skipped: labels of records not re-solved (cycle statistics).
        jacobian: (n_used, P) the Jacobian at the optimum from the re-solve (the
            skipped records' rows from the fit), None where none was re-solved. A
            sensitivity far smaller than the residuals' own solver error converges
            only at tighter tolerances (μ's on a slow record: 10× too large at the fit's
            1e-7), so the intervals are computed from it (`assess`).
        jacobian_factor: the tolerance factor that Jacobian is from (the check goes one
            level tighter where the two levels disagree, `JACOBIAN_AGREE`).
        jacobian_converged: (P,) False for a coordinate whose sd from the tightest level
            still disagreed with the level before it: its sensitivity has not converged
            with the tolerance.
        to_optimum_z: (P,) −(J_tᵀJ_t)⁻¹J_tᵀ r_t, the re-solved model's Gauss–Newton step
            from the estimate (None: no Jacobian re-solved); see `distance_z`.
    """

    shift_z: np.ndarray
    factor: float
    rtol_fit: float
    skipped: list[str]
    jacobian: np.ndarray | None = None
    jacobian_factor: float = 1.0
    jacobian_converged: np.ndarray | None = None
    to_optimum_z: np.ndarray | None = None

    @property
    def error_z(self) -> np.ndarray:
        """(P,) the fit's own solver error in θ: the shift over (1 − factor)."""
        return self.shift_z / (1.0 - self.factor)

    @property
    def error_log(self) -> np.ndarray:
        """(2,) the fit's own solver error in (ln K, ln μ)."""
        return C.LOG_JACOBIAN @ self.error_z[:2]

    @property
    def distance_z(self) -> np.ndarray:
        """(P,) from the estimate to the accurate model's optimum: the solver's error plus the optimizer's.

        The Gauss–Newton step of the re-solved residuals with their Jacobian,
        −(J_tᵀJ_t)⁻¹J_tᵀ r_t, with the re-solve's own solver error added (shift ×
        factor/(1 − factor)): where LM stopped short of the optimum (its rule stops once
        the decrease left is below the loss's jitter, up to 2 in ½χ², i.e. up to ~2 sd
        along a weakly seen parameter), that part is the optimizer's. The error_z alone
        where no Jacobian was re-solved.
        """
        if self.to_optimum_z is None:
            return self.error_z
        return self.to_optimum_z + self.shift_z * self.factor / (1.0 - self.factor)

    @property
    def distance_log(self) -> np.ndarray:
        """(2,) `distance_z` in (ln K, ln μ)."""
        return C.LOG_JACOBIAN @ self.distance_z[:2]


def solver_shift(J: np.ndarray, dr: np.ndarray) -> np.ndarray:
    """δz = −(JᵀJ)⁻¹Jᵀ Δr (P,): the Gauss–Newton shift of z for a change Δr of the residuals.

    Δr (R,) is the change of the weighted residuals, J (R, P) their Jacobian.
    """
    return -np.linalg.lstsq(J, dr, rcond=None)[0]


def marginal_sd(J: np.ndarray) -> np.ndarray:
    """(P,) each fit coordinate's sd from the information JᵀJ (at χ²_red 1), inf where singular."""
    try:
        return np.sqrt(np.maximum(np.diag(np.linalg.inv(J.T @ J)), 0.0))
    except np.linalg.LinAlgError:
        return np.full(J.shape[1], math.inf)


def _resolve(problem: Problem, z, factor: float):
    """Every record re-solved at `factor` × its tolerance at z: [(r_tight, J_tight, rtol)].

    On `Problem.tightened`'s models (warm from the fit's orbits, or from the fit's polish
    at the same factor, whose exact evaluation at z is read instead of solved again). The
    residuals and the Jacobian come from one forward-sensitivity solve (the residuals
    are its by-product). (None, None, rtol) for a record that has no tighter model (cycle
    statistics).
    """
    tight = problem.tightened(factor)
    done = None if tight is None else tight.exact_parts(z)

    def one(k):
        m = problem.models[k]
        rtol = m.solver_rtol
        if tight is None or not tight.tight_records[k]:
            return None, None, rtol
        t = tight.models[k]
        zk = problem.model_z(k, z)

        def run():
            r_t, J_t = t.residuals_and_jacobian(zk, None, True)
            return np.asarray(r_t)[m.used()], np.asarray(J_t)[m.used()]

        r_tight, J_tight = (done[k][0][m.used()], done[k][1][m.used()]) if done is not None else run()
        if not np.all(np.isfinite(r_tight)) and getattr(t, "state", None) is not None:
            # the fit's orbit as the warm start did not converge at the tighter tolerance
            # (the chord stalls where the map is stiff): find the orbit afresh
            t.state = None
            r_tight, J_tight = run()
        if not np.all(np.isfinite(r_tight)):
            raise RuntimeError(f"{m.record.label}: the model failed at {factor:g} × the fit's tolerance")
        return r_tight, J_tight, rtol

    return map_records(one, range(len(problem.models)), getattr(problem, "threads", None))


def _jacobian_rows(problem: Problem, J: np.ndarray, parts) -> np.ndarray:
    """The full Jacobian from the re-solved records' rows (the fit's for the others)."""
    rows = []
    for cols, (_, J_tight, _), (a, b) in zip(problem.columns(), parts, _used_blocks(problem)):
        if J_tight is None:
            rows.append(J[a:b])
            continue
        block = np.zeros((b - a, J.shape[1]))
        block[:, cols] = J_tight
        rows.append(block)
    return np.concatenate(rows) if rows else J


#: two tolerance levels' Jacobians agree when every fit coordinate's sd from them differs by
#: less than this (relative); otherwise the check goes one level (10×) tighter, at most
#: JACOBIAN_LEVELS levels below the fit's (μ's on data/qsi_070um_075rpm: sd 0.090 at the
#: fit's 1e-7, 0.664 at 1e-8, 0.837 at 1e-9, 0.838 at 1e-10)
JACOBIAN_AGREE = 0.1
JACOBIAN_LEVELS = 3


def solver_error(problem: Problem, z, J: np.ndarray, r: np.ndarray, factor: float = TIGHTER) -> SolverError:
    """Re-solve every record at `factor` × the tolerance at z: the estimate's shift and a converged Jacobian.

    The residuals' change gives the shift; the re-solve's Jacobian (the orbit
    tangents converged, ``exact``) is compared with the fit's by the sd each gives every
    coordinate: where they differ by more than JACOBIAN_AGREE, the Jacobian is computed
    once more `factor` × tighter, and the tightest one is returned.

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
    parts = _resolve(problem, z, factor)
    pieces, skipped, rtols = [], [], []
    for m, (r_tight, _, rtol), (a, b) in zip(problem.models, parts, _used_blocks(problem)):
        if r_tight is None:
            skipped.append(m.record.label)
            pieces.append(np.zeros(b - a))
            continue
        rtols.append(rtol)
        pieces.append(r_tight - r[a:b])
    if not rtols:
        return SolverError(np.zeros(J.shape[1]), factor, math.nan, skipped)
    dr = np.concatenate(pieces)
    J_tight = _jacobian_rows(problem, J, parts)
    shift = solver_shift(J_tight, dr)
    used_factor, agree = factor, _agree(J, J_tight)
    for _ in range(JACOBIAN_LEVELS - 1):
        if agree.all():
            break
        used_factor *= factor
        J_deeper = _jacobian_rows(problem, J, _resolve(problem, z, used_factor))
        agree, J_tight = _agree(J_tight, J_deeper), J_deeper
    r_tight = np.concatenate(
        [rt if rt is not None else r[a:b] for (rt, _, _), (a, b) in zip(parts, _used_blocks(problem))]
    )
    to_optimum = -np.linalg.lstsq(J_tight, r_tight, rcond=None)[0]
    return SolverError(shift, factor, max(rtols), skipped, J_tight, used_factor, agree, to_optimum)


def _agree(J_a: np.ndarray, J_b: np.ndarray) -> np.ndarray:
    """(P,) whether two Jacobians give each coordinate the same sd within JACOBIAN_AGREE."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(marginal_sd(J_b) / marginal_sd(J_a) - 1.0) < JACOBIAN_AGREE


def _used_blocks(problem: Problem) -> list[tuple[int, int]]:
    """(start, stop) of each model's weighted rows in the fit's used-rows-only vectors."""
    out, k = [], 0
    for m in problem.models:
        n = int(m.used().sum())
        out.append((k, k + n))
        k += n
    return out


def widen(unc: Uncertainty, err: SolverError) -> Uncertainty:
    """Fold the estimate's distance to the accurate optimum into unc (in place).

    Each parameter gets ``solver_error_rel`` and ``optimizer_error_rel`` and, where their
    sum (`SolverError.distance_z`) exceeds SHIFT_NOTICE of its sd, an interval widened in
    quadrature and the reason (``widened``). Nothing is set when no record
    could be re-solved (all cycle statistics): their parameters are flagged instead.
    """
    if not math.isfinite(err.rtol_fit):
        return unc
    e_log, d_log = err.error_log, err.distance_log
    for i, est in enumerate((unc.K, unc.mu)):
        e, d = float(abs(e_log[i])), float(abs(d_log[i]))
        est.solver_error_rel = e
        est.optimizer_error_rel = float(abs(d_log[i] - e_log[i]))
        sd = est.sd_log
        if math.isfinite(sd) and d > SHIFT_NOTICE * sd:
            total = math.hypot(sd, d)
            lo, hi, saturated = C.log_interval(est.estimate, Z95 * total)
            est.ci95 = (lo, hi)
            if saturated and est.identifiable:  # a spread past the floats says nothing
                est.identifiable = False
                est.reason = f"95% interval spans a factor {math.inf:g} once widened by the solver's error"
            est.widened = (
                f"interval widened by the estimate's distance {d:.2g} (relative) to the optimum of "
                f"the model re-solved at {err.factor:g} × the fit's rtol {err.rtol_fit:g}: the "
                f"solver's own error {e:.2g} and the optimizer's step left "
                f"{est.optimizer_error_rel:.2g}; {d / sd:.2g}× its statistical sd {sd:.2g}"
            )
            est.sd_log = total
    e2 = err.distance_z[:2]
    unc.cov_z = unc.cov_z + np.outer(e2, e2)
    unc.cov_log = C.LOG_JACOBIAN @ unc.cov_z @ C.LOG_JACOBIAN.T
    for k, est in enumerate(unc.local, start=2):  # per-record parameters: in quadrature
        e = float(abs(err.distance_z[k])) * LOCAL[est.name.split("@")[0]].scale
        if e > SHIFT_NOTICE * est.sd:
            est.sd = math.hypot(est.sd, e)
            est.ci95 = (est.estimate - Z95 * est.sd, est.estimate + Z95 * est.sd)
    return unc


def assess(result, *, budget: bool = True, profiles: bool = True) -> Uncertainty:
    """The analysis a fit is reported with.

    Intervals and identifiability (identify.analysis.analyse, with the words of
    insensitivity_reasons), the statistics rule, the information shares and the
    solver's error budget.

    Args:
        result: an identify.fitting.FitResult.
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
    J_full, r, problem = result.jacobian, result.residuals, result.problem
    err = None
    if budget:
        with stage("re-solve at 10x tighter tolerance (solver error, Jacobian)"):
            err = solver_error(problem, result.z, J_full, r)
        if err.jacobian is not None:  # the intervals from the converged sensitivities
            sd_fit = marginal_sd(J_full)
            J_full = err.jacobian
    if np.size(result.z) > 2:  # per-record parameters free: K and μ with them profiled out
        unc = analyse_free(problem, result.z, J_full, r, converged=result.converged)
        J = profiled_jacobian(J_full[:, :2], J_full[:, 2:])
    else:
        J = J_full
        unc = analyse(result.z, J, r, converged=result.converged)
    words = insensitivity_reasons(problem, J, unc)
    for name, est in (("K", unc.K), ("mu", unc.mu)):
        if name in words:
            est.reason = f"{est.reason}; {words[name]}" if est.reason else words[name]
    unc.information_shares = information_shares(problem, J)
    flag_statistics(unc, unc.information_shares)
    if err is not None:
        widen(unc, err)
        if err.jacobian is not None:
            _say_jacobian_change(unc, sd_fit, marginal_sd(err.jacobian), err)
        if profiles:
            profile_flagged(result, unc, J_full)
            check_intervals(result, unc, J_full)
    return unc


def _walked(result):
    """The problem profiles and checks walk (TIGHTER × the tolerance where it exists), its residuals at the estimate and that factor."""
    problem = result.problem
    tight = problem.tightened(TIGHTER)
    walked = tight if tight is not None else problem
    r = walked.residuals_at(result.z)[problem.used()]
    return walked, r, (TIGHTER if tight is not None else 1.0)


def _walk(walked, result, J, r, est, factor: float, why: str):
    """The profile of est on `walked` and its JSON record: (Profile, info)."""
    with stage(f"profile of {est.name} ({why})"):
        prof = profile(walked, result.z, J, r, est.name, max_iter=6)
    info = {
        "ci95_ellipse": [float(v) if math.isfinite(v) else None for v in est.ci95],  # JSON: no inf
        "rtol_factor": factor,
        "jitter": prof.jitter if math.isfinite(prof.jitter) else None,
        "values": prof.values,
        "delta_loss": prof.delta_loss,
        "threshold": prof.threshold,
        "words": prof.words,
    }
    return prof, info


def profile_fit(result, name: str, *, progress=None):
    """The profile likelihood of a fitted parameter, on the records the flagged profiles use.

    `identify fit --profile NAME`: identify.analysis.profile on the records re-solved at
    TIGHTER × the tolerance (warm from the fit's polish), where the loss is smooth enough
    for a profile to read (its jitter at the fit's tolerance is of the order of the 95 %
    threshold), walked in steps of the fit's Gauss–Newton sd.

    Args:
        result: the identify.fitting.FitResult.
        name: "K", "mu" or a per-record name ("r0@<record stem>").
        progress: a progress callback or None.

    Returns:
        Profile, with ``rtol_factor`` the tolerance factor it was walked at.

    Raises:
        InputError: a name the fit does not have.
    """
    walked, r, factor = _walked(result)
    prof = profile(walked, result.z, result.jacobian, r, name, progress=progress)
    prof.rtol_factor = factor
    return prof


def profile_flagged(result, unc: Uncertainty, J: np.ndarray) -> None:
    """Replace a flagged parameter's ellipse by its profile likelihood's interval (in place).

    A parameter flagged not identifiable has a Gauss–Newton interval that the loss need
    not follow (a weakly seen μ: far from quadratic in ln μ, or open on one side), and a
    flag beside a wrong interval still misleads. Its profile (identify.analysis.profile:
    the loss minimised over the other parameters with it held, walked out to 3 sd each
    way) on the records re-solved at TIGHTER × the tolerance, where the loss is smooth
    enough to read (`Problem.tightened`; the fit's polish left its orbits and its
    evaluation at the estimate there), gives the interval: where the profile rises by
    ½ · 3.84 · s², ±inf on a side where it does not within the walk (a steep crossing
    refined by bisection). A profile at the loss's jitter floor
    (`Profile.at_jitter_floor`: its crossings are the adaptive solve's) only widens: the
    interval is then its union with the ellipse (``union_with_ellipse`` in ``profile``).
    Where it cannot be walked on both sides, the interval is withheld instead. Only for a
    fit that converged and whose intervals are not already withheld.

    Args:
        result: the identify.fitting.FitResult.
        unc: its Uncertainty (after the error budget).
        J: (n_used, P) the Jacobian the intervals came from (the re-solve's).
    """
    todo = [e for e in (unc.K, unc.mu) if not e.identifiable and not e.withheld]
    if not todo or not result.converged:
        return
    walked, r, factor = _walked(result)
    for est in todo:
        try:
            prof, info = _walk(walked, result, J, r, est, factor, "not identifiable")
        except (tbsjax.SimulationError, np.linalg.LinAlgError) as exc:
            est.withheld = f"not identifiable, and its profile could not be walked ({exc})"
            continue
        est.profile = info
        if len(prof.values) < 3:
            est.withheld = (
                f"not identifiable, and its profile at {factor:g} × the fit's rtol could not be "
                f"walked on both sides of the estimate: no interval can be given"
            )
            continue
        lo, hi = prof.ci95_profile
        lo = max(lo, 0.0) if math.isfinite(lo) else -math.inf
        if prof.at_jitter_floor:  # its crossings are the jitter's: it may widen, never narrow
            info["union_with_ellipse"] = True
            lo, hi = min(lo, est.ci95[0]), max(hi, est.ci95[1])
        est.ci95 = (lo, hi)


#: an interval narrower than this (relative half-width) is not checked: over ±1 % of a
#: parameter the loss is quadratic in this model (K's profiles on the README records
#: agree with the ellipse to 1e-5 of K), and the check costs two solves
CHECK_MIN_HALF_WIDTH = 0.01
#: the check solves the records holding at least this share of the parameter's
#: information; the others' change is their Gauss–Newton model's (`loss_at_ends`)
CHECK_SHARE_MIN = 0.05


def check_intervals(result, unc: Uncertainty, J: np.ndarray) -> None:
    """Walk the profile where the loss says an interval is too narrow (in place).

    For K and μ with an interval of their own (identifiable, not withheld, not a
    profile's already) at least CHECK_MIN_HALF_WIDTH wide: the loss at its two ends on
    the records re-solved at TIGHTER × the tolerance, the other parameter at its
    Gauss–Newton response (`loss_at_ends`: two residual evaluations of each record
    holding CHECK_SHARE_MIN of its information or more; an upper bound of the profile
    there). On a loss quadratic over the interval both are at the threshold
    ½ · 3.84 · s² or above (above where the solver's error widened it); below
    CHECK_BELOW of it on a side, the profile's end lies beyond the interval's there by
    more than DISAGREE of its half-width, and the profile is walked: the interval
    becomes the union of the two (the ellipse holds the solver's and optimizer's
    error, the profile the loss's shape) and ``profile`` is set. Every checked
    parameter gets ``interval_check`` = {"delta_loss_at_ends", "threshold", "profiled"}.

    Args:
        result: the identify.fitting.FitResult (converged, else nothing is checked).
        unc: its Uncertainty (after the error budget and `profile_flagged`).
        J: (n_used, P) the Jacobian the intervals came from.
    """
    todo = [
        e
        for e in (unc.K, unc.mu)
        if e.identifiable
        and not e.withheld
        and e.profile is None
        and all(math.isfinite(v) and v > 0 for v in e.ci95)
        and math.log(e.ci95[1] / e.ci95[0]) / 2 >= CHECK_MIN_HALF_WIDTH
    ]
    if not todo or not result.converged:
        return
    walked, r, factor = _walked(result)
    for est in todo:
        with stage(f"interval check of {est.name}"):
            try:
                shares = [d[est.name] for d in unc.information_shares or []]
                records = [k for k, v in enumerate(shares) if not v < CHECK_SHARE_MIN] or None
                deltas, threshold = loss_at_ends(walked, result.z, J, r, est.name, est.ci95, records)
            except (tbsjax.SimulationError, np.linalg.LinAlgError):
                continue
        flat = [d < CHECK_BELOW * threshold for d in deltas if math.isfinite(d)]
        est.interval_check = {
            "delta_loss_at_ends": [d if math.isfinite(d) else None for d in deltas],
            "threshold": threshold,
            "rtol_factor": factor,
            "profiled": any(flat),
        }
        if not any(flat):
            continue
        try:
            prof, info = _walk(walked, result, J, r, est, factor, "the loss at its interval's end is low")
        except (tbsjax.SimulationError, np.linalg.LinAlgError) as exc:
            est.withheld = (
                f"the loss at an end of its interval is below the 95 % threshold, and its profile "
                f"could not be walked ({exc})"
            )
            continue
        est.profile = info
        lo, hi = prof.ci95_profile
        est.ci95 = (min(est.ci95[0], max(lo, 0.0)) if math.isfinite(lo) else -math.inf, max(est.ci95[1], hi))


def _say_jacobian_change(
    unc: Uncertainty, sd_fit: np.ndarray, sd_tight: np.ndarray, err: SolverError
) -> None:
    """Say where the fit tolerance's Jacobian would have given another interval."""
    for i, est in enumerate((unc.K, unc.mu)):
        ratio = float(sd_tight[i] / sd_fit[i]) if sd_fit[i] > 0 else math.inf
        if abs(ratio - 1.0) >= JACOBIAN_AGREE:
            note = (
                f"interval from the sensitivities re-solved at {err.jacobian_factor:g} × the fit's "
                f"rtol {err.rtol_fit:g}: its sd is {ratio:.3g}× the one the fit's tolerance gives"
            )
            est.widened = f"{est.widened}; {note}" if est.widened else note
        if err.jacobian_converged is not None and not err.jacobian_converged[i]:
            why = (
                f"its sensitivity has not converged with the solver's tolerance (the sd moved by more "
                f"than {JACOBIAN_AGREE:.0%} from {err.jacobian_factor / err.factor:g}× to "
                f"{err.jacobian_factor:g}× the fit's rtol)"
            )
            est.identifiable = False
            est.reason = f"{est.reason}; {why}" if est.reason else why
