"""Gauss–Newton (Fisher) covariance at the optimum, 95% intervals and identifiability.

With residuals r = (measured − model)/σ of independent Gaussian noise, the Fisher
information of the fit coordinates z is F = JᵀJ (J = ∂r/∂z from the fit's last
forward-mode evaluation) and Cov(ẑ) ≈ s²·F⁻¹. s² = max(1, χ²/(n − 2)): when the
residuals are larger than the stated noise (model error, wrong σ) the intervals
widen by the reduced χ², never shrink. z maps linearly to (ln K, ln μ)
(identify.coords.LOG_JACOBIAN), so intervals are symmetric in log space:
K·exp(±1.96 sd), asymmetric in K.

A parameter is reported **not identifiable** when its 95% interval spans more than a
factor MAX_RATIO, when the information is near-singular (condition number above
MAX_CONDITION), when the estimate sits on the search box, or — for both parameters —
when the fit is poor (χ²_red > MAX_CHI2_REDUCED: the optimum does not reproduce the
traces, so its local curvature says nothing about the uncertainty); μ also when an
impact at the estimate loses < MIN_ENERGY_LOSS of its energy. The reason is given.
For μ the reason also quotes the damping force of one impact, μ·δ·v with the
Hertz deflection δ = (m g / K)^{2/3} of the slider's weight and v = 1 cm/s, and the
energy that impact loses (tbsjax.model.energy_loss).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from tbsjax import Params

from .. import coords as C
from ..models import LOCAL, MAX_CHI2_REDUCED

__all__ = [
    "CONFOUNDED",
    "MAX_CHI2_REDUCED",
    "MAX_CONDITION",
    "MAX_RATIO",
    "MIN_ENERGY_LOSS",
    "Z95",
    "LocalEstimate",
    "ParameterEstimate",
    "Uncertainty",
    "analyse",
    "analyse_free",
    "covariance",
    "damping_force",
    "energy_loss_of",
    "insensitivity_reasons",
    "profiled_information",
    "profiled_jacobian",
]

Z95 = 1.959963984540054
MAX_RATIO = 3.0
MAX_CONDITION = 1e12
#: below this energy loss per 1 cm/s impact, damping changes a rebound by < 0.5%, under
#: the 2–4% sensor noise of any one bounce: μ is indistinguishable from zero damping
MIN_ENERGY_LOSS = 0.01
SLIDER_MASS_KG = 1.05
IMPACT_SPEED = 0.01  # m/s


@dataclass
class ParameterEstimate:
    """One parameter's estimate and its interval.

    Attributes:
        name: "K" or "mu".
        estimate: SI (N/m^1.5, N·s/m²).
        ci95: the 95% interval, symmetric in the log.
        identifiable: False when a rule of `analyse` flags it.
        reason: why not (empty when identifiable).
        sd_log: standard deviation of ln(parameter) (with the solver's error once
            identify.analysis.widen folded it in).
        solver_error_rel: the estimate's own solver error, relative (None: not
            assessed; identify.analysis).
        widened: why the interval was widened by the solver's error (empty: it was not).
        optimizer_error_rel: how far (relative) the optimizer stopped from the optimum of
            the re-solved model, beyond the solver's error (None: not assessed).
        withheld: why no interval is reported (empty: ``ci95`` is the interval). Set
            when the fit did not reach an optimum that reproduces the traces: ``ci95`` is
            then only the loss's local curvature there, which says nothing about where
            the truth is, and is written as ``ci95_local``.
        profile: for a parameter flagged not identifiable, its profile likelihood
            (identify.analysis.assess): {"ci95_ellipse": the Gauss–Newton interval it
            replaced, "rtol_factor", "jitter", "values", "delta_loss", "threshold",
            "words"}; ``ci95`` is then the profile's, ±inf where it does not close (None
            in the JSON). Also set where `check_intervals` found the loss below the
            threshold at an end of the ellipse (``ci95`` is then the union of the two).
            None: the ellipse is the interval.
        interval_check: the loss at the interval's ends (identify.analysis.check_intervals):
            {"delta_loss_at_ends", "threshold", "rtol_factor", "profiled"}; None: not
            checked.
    """

    name: str
    estimate: float
    ci95: tuple[float, float]
    identifiable: bool
    reason: str
    sd_log: float
    solver_error_rel: float | None = None
    widened: str = ""
    withheld: str = ""
    optimizer_error_rel: float | None = None
    profile: dict | None = None
    interval_check: dict | None = None

    def to_dict(self, truth: float | None = None):
        """JSON-ready fields; with a truth also its relative error and coverage."""
        d = {
            "estimate": self.estimate,
            **_interval_fields(self.ci95, self.withheld),
            "identifiable": self.identifiable,
            "sd_log": self.sd_log,
        }
        if self.profile is not None:
            d["interval_from"] = "profile"
            d["profile"] = self.profile
        if self.interval_check is not None:
            d["interval_check"] = self.interval_check
        if self.reason:
            d["reason"] = self.reason
        if self.solver_error_rel is not None:
            d["solver_error_rel"] = self.solver_error_rel
        if self.optimizer_error_rel is not None:
            d["optimizer_error_rel"] = self.optimizer_error_rel
        if self.widened:
            d["widened"] = self.widened
        if truth is not None:
            d["truth"] = truth
            d["relative_error"] = self.estimate / truth - 1.0
            d["covers_truth"] = _covers(self.ci95, self.withheld, truth)
        return d


def _interval_fields(ci95, withheld: str) -> dict:
    """The JSON interval: ``ci95``, or null with the local curvature and the reason."""
    if withheld:
        return {"ci95": None, "ci95_local": _ends(ci95), "withheld": withheld}
    return {"ci95": _ends(ci95)}


def _ends(ci95) -> list:
    """An interval's ends for JSON: None where it is open (a profile that does not close)."""
    return [float(v) if math.isfinite(v) else None for v in ci95]


def _covers(ci95, withheld: str, truth: float) -> bool | None:
    """Whether the reported interval holds the truth (None: no interval reported)."""
    return None if withheld else bool(ci95[0] <= truth <= ci95[1])


@dataclass
class Uncertainty:
    """The analysis of a fit at its optimum (`analyse`).

    Attributes:
        K: the stiffness estimate.
        mu: the damping estimate.
        correlation: corr(ln K, ln μ).
        cov_log: (2, 2) covariance of (ln K, ln μ).
        cov_z: (2, 2) covariance of the fit coordinates.
        chi2_reduced: χ²/(n − 2).
        scale: s² = max(1, χ²_red) applied to F⁻¹.
        condition: condition number of F = JᵀJ.
        energy_loss_1cm_s: energy fraction a 1 cm/s impact loses at the estimate.
        information_shares: per record {"record", "method", "K", "mu"}: its share of
            the information of ln K and ln μ (identify.analysis; empty: not assessed).
        local: LocalEstimate of each per-record parameter fitted (identify.models).
        names: the fitted parameters, "K", "mu", then "name@record stem".
        correlation_matrix: correlations of (ln K, ln μ, the per-record parameters).
        confounded: words for each pair with |corr| ≥ CONFOUNDED.
    """

    K: ParameterEstimate
    mu: ParameterEstimate
    correlation: float
    cov_log: np.ndarray
    cov_z: np.ndarray
    chi2_reduced: float
    scale: float
    condition: float
    energy_loss_1cm_s: float
    information_shares: list = field(default_factory=list)
    local: list = field(default_factory=list)
    names: list = field(default_factory=lambda: ["K", "mu"])
    correlation_matrix: np.ndarray | None = None
    confounded: list = field(default_factory=list)


def damping_force(K, mu, n=1.0):
    """Damping force of one impact (N): μ δ^n v at the slider-weight Hertz deflection."""
    delta = (SLIDER_MASS_KG * 9.81 / K) ** (2.0 / 3.0)
    return mu * delta**n * IMPACT_SPEED


@functools.cache
def _energy_loss_fn():
    import jax

    from tbsjax.model import energy_loss

    # compiled once (K, μ traced): eagerly, each call traced its impact solve anew
    return jax.jit(lambda K, mu: energy_loss(Params(K=K, mu=mu)))


def energy_loss_of(K, mu):
    """Energy fraction a 1 cm/s impact of the slider loses at (K, μ) (tbsjax.model)."""
    return float(_energy_loss_fn()(float(K), float(mu)))


def covariance(J: np.ndarray, r: np.ndarray, n_params: int | None = None):
    """The Gauss–Newton covariance of the fit coordinates.

    Args:
        J: (R, p) weighted Jacobian at the optimum.
        r: (R,) weighted residuals there.
        n_params: parameters fitted, for χ²'s degrees of freedom (None: p).

    Returns:
        (cov_z (2, 2), chi2_reduced, scale, condition): a near-singular F gets an
        infinite variance along its null direction.
    """
    F = J.T @ J
    n = r.size - (J.shape[1] if n_params is None else n_params)
    chi2_red = float(r @ r) / max(n, 1)
    scale = max(1.0, chi2_red)
    w = np.linalg.eigvalsh(F)
    cond = float(w[-1] / w[0]) if w[0] > 0 else math.inf
    if cond < 1e15:
        cov = scale * np.linalg.inv(F)
    else:  # singular: infinite variance along the null direction
        cov = scale * np.linalg.pinv(F)
        _, vecs = np.linalg.eigh(F)
        v = vecs[:, 0]
        cov = cov + 1e30 * np.outer(v, v)
    return cov, chi2_red, scale, cond


def poor_fit_reasons(chi2_red: float, converged: bool = True) -> list[str]:
    """The poor-fit rule, the same for every parameter of a fit (K, μ and per record).

    Args:
        chi2_red: the fit's reduced χ².
        converged: whether the optimizer met its stopping rule (False: it stopped at
            its iteration limit, or after rejected steps in a row while the predicted
            decrease left was above the loss's jitter).

    Returns:
        [] when the optimizer reached an optimum that reproduces the traces, else the
        reasons, one string each. A parameter with any of them has its interval
        withheld (`withheld_reasons`).
    """
    reasons = []
    if not converged:
        reasons.append(
            "the optimizer did not converge (iteration limit, or no step it tried lowered "
            "the loss while the Gauss-Newton model still predicted a decrease above the "
            "loss's jitter), so this is not an optimum"
        )
    if chi2_red > MAX_CHI2_REDUCED:
        reasons.append(
            f"poor fit: reduced chi2 {chi2_red:.3g} > {MAX_CHI2_REDUCED:g}, the "
            f"model does not reproduce the traces at this optimum (a local minimum "
            f"or a wrong model), so its interval cannot be trusted"
        )
    return reasons


#: the start of each reason that withholds an interval: the curvature of the loss at a
#: point that is not an optimum reproducing the traces (or is pinned by the box) says
#: nothing about where the truth is, and an interval drawn from it excludes the truth
#: as often as not (a 6 µm wrong clearance with r0 fixed: K 4.28e8 ± 0.1 %, truth 2e9)
WITHHOLDING = (
    "the optimizer did not converge",
    "poor fit",
    "estimate on the search box edge",
    "estimate on its box's edge",
    "K's estimate is on the search box edge",
)


def withheld_reasons(reasons: list[str]) -> str:
    """The reasons among `reasons` that withhold a parameter's interval, joined ("" if none)."""
    return "; ".join(r for r in reasons if r.startswith(WITHHOLDING))


def analyse(z, J, r, n_params: int | None = None, converged: bool = True) -> Uncertainty:
    """Intervals and identifiability of K and μ at an optimum (the rules of the module docstring).

    Args:
        z: (2,) fit coordinates at the optimum, or a fit's (P,) θ with per-record
            parameters after them (identify.models): their columns of J are profiled out
            (`profiled_jacobian`), so K's and μ's intervals are the marginal ones
            (their own estimates: `analyse_free`).
        J: (R, 2) or (R, P) weighted Jacobian there (rows that carry weight).
        r: (R,) weighted residuals there.
        n_params: parameters fitted (χ²'s degrees of freedom; None: J's columns).
        converged: whether the optimizer met its stopping rule (`poor_fit_reasons`).

    Returns:
        Uncertainty.
    """
    J = np.asarray(J, float)
    n_params = J.shape[1] if n_params is None else n_params
    if J.shape[1] > 2:
        J = profiled_jacobian(J[:, :2], J[:, 2:])
        z = np.asarray(z, float)[:2]
    cov_z, chi2_red, scale, cond = covariance(J, r, n_params)
    A = C.LOG_JACOBIAN
    # the weakest direction of the information in (ln K, ln μ): who is near-singular
    J_log = J @ np.linalg.inv(A)
    w, vecs = np.linalg.eigh(J_log.T @ J_log)
    weak = np.abs(vecs[:, 0])
    cov_log = A @ cov_z @ A.T
    K, mu = (float(v) for v in C.to_physical(np.asarray(z)))
    sd = np.sqrt(np.maximum(np.diag(cov_log), 0.0))
    corr = (
        float(cov_log[0, 1] / (sd[0] * sd[1]))
        if sd[0] > 0 and sd[1] > 0 and np.isfinite(sd).all()
        else float("nan")
    )
    at_bound = (np.asarray(z) <= C.Z_LOWER + 1e-6) | (np.asarray(z) >= C.Z_UPPER - 1e-6)
    loss_1cm = energy_loss_of(K, mu)
    ests = []
    for i, (name, value) in enumerate((("K", K), ("mu", mu))):
        s = float(sd[i])
        lo, hi, saturated = C.log_interval(value, Z95 * s)
        ratio = C.log_interval(1.0, 2 * Z95 * s)[1]  # the factor the interval spans
        reasons = []
        if saturated or not ratio <= MAX_RATIO:
            reasons.append(f"95% interval spans a factor {ratio:.3g} (> {MAX_RATIO:g})")
        if cond > MAX_CONDITION and weak[i] > 0.3:
            reasons.append(f"Fisher information near-singular (condition {cond:.2g})")
        # K = K_REF e^{z_K} moves with z_K only; μ = μ_REF e^{z_D + 0.8 z_K} with both, so a
        # z_K pinned on the box pins μ's estimate too
        if at_bound[i] or (i == 1 and at_bound[0]):
            reasons.append("estimate on the search box edge")
        reasons += poor_fit_reasons(chi2_red, converged)
        if name == "mu" and abs(loss_1cm) < MIN_ENERGY_LOSS:
            reasons.append(f"damping too weak to see (< {MIN_ENERGY_LOSS:g} energy loss per impact)")
        if reasons and name == "mu":
            reasons.append(
                f"damping force of a 1 cm/s impact ~{damping_force(K, mu):.1g} N; it "
                f"loses {abs(loss_1cm):.1g} of its energy: the traces cannot see it"
            )
        ests.append(
            ParameterEstimate(
                name, value, (lo, hi), not reasons, "; ".join(reasons), s, withheld=withheld_reasons(reasons)
            )
        )
    return Uncertainty(ests[0], ests[1], corr, cov_log, cov_z, chi2_red, scale, cond, loss_1cm)


def profiled_information(J_theta: np.ndarray, J_states: np.ndarray) -> np.ndarray:
    """Fisher information of the parameters with nuisance states profiled out.

    J_theta (R, p): ∂r/∂θ; J_states (R, q): ∂r/∂s of nuisance unknowns (segment initial
    states of multiple shooting, or an orbit's initial state fitted freely). With
    F = [[A, B], [Bᵀ, C]] = [J_θ J_s]ᵀ[J_θ J_s], the information on θ after
    minimising over s is the Schur complement A − B C⁻¹ Bᵀ (its inverse is the θ block
    of F⁻¹). Computed from a QR of J_s (no normal equations on s): the part of J_θ
    orthogonal to the columns of J_s. A periodic orbit's initial state needs none of
    this: the orbit condition y* = P(y*; θ) fixes it, and dy*/dθ by the implicit function
    theorem is already in J_θ (identify.models).

    Args:
        J_theta: (R, p) ∂r/∂θ.
        J_states: (R, q) ∂r/∂s of the nuisance unknowns (q may be 0).

    Returns:
        (p, p) the profiled information.
    """
    P = profiled_jacobian(J_theta, J_states)
    return P.T @ P


def profiled_jacobian(J_theta: np.ndarray, J_states: np.ndarray) -> np.ndarray:
    """The part of J_θ (R, p) orthogonal to the columns of J_s (R, q).

    Its Gram matrix is the information on θ with s profiled out
    (`profiled_information`), so the analysis of θ alone (`analyse`) on it gives θ's
    marginal intervals.
    """
    J_theta = np.asarray(J_theta, float)
    J_states = np.asarray(J_states, float)
    if J_states.size == 0:
        return J_theta
    Q, R = np.linalg.qr(J_states)
    keep = np.abs(np.diag(R)) > 1e-12 * max(np.max(np.abs(np.diag(R))), 1e-300)
    Q = Q[:, keep]
    return J_theta - Q @ (Q.T @ J_theta)


#: a record alone that leaves a parameter's ln-sd above half of ln(MAX_RATIO)/1.96 is
#: named as insensitive to it
MAX_RATIO_FOR_WORDS = 3.0


def insensitivity_reasons(problem, J: np.ndarray, unc: Uncertainty) -> dict:
    """Words for a parameter that is not identifiable: which records carry (almost) no information on it.

    Args:
        problem: the fitted identify.models.Problem (its models in order).
        J: (n_residuals, 2) the Jacobian at the optimum, weighted rows only, stacked in
            the problem's order.
        unc: the analysis of that fit.

    Returns:
        {"K": str, "mu": str} for the parameters not identifiable (empty otherwise).
    """
    J_log = J @ np.linalg.inv(C.LOG_JACOBIAN)  # columns: ∂r/∂ln K, ∂r/∂ln μ
    out = {}
    for i, (name, est, word) in enumerate((("K", unc.K, "stiffness"), ("mu", unc.mu, "damping"))):
        if est.identifiable:
            continue
        k = 0
        parts = []
        for model in problem.models:
            n = int(model.used().sum())
            info = float(np.sum(J_log[k : k + n, i] ** 2))
            k += n
            sd = 1.0 / math.sqrt(info) if info > 0 else math.inf
            tr = model.record.trace
            what = {"periodic": "settled orbit", "statistics": "cycle statistics"}.get(model.method, "run-up")
            if sd > 0.5 * math.log(MAX_RATIO_FOR_WORDS) / 1.96:
                parts.append(
                    f"the {what} at {tr.rpm:g} rpm ({tr.clearance_mm:g} mm) "
                    f"is insensitive to {word} (alone: sd of ln {name} {sd:.2g})"
                )
        if parts:
            out[name] = f"{'μ' if name == 'mu' else name}: " + "; ".join(parts)
    return out


#: a pair of fitted parameters this correlated is named as confounded
CONFOUNDED = 0.9


@dataclass
class LocalEstimate:
    """A per-record parameter's estimate (identify.models), SI.

    Attributes:
        name: "name@record stem".
        unit: its SI unit.
        estimate: the value (r0: m; an offset: its channel's unit; a gain: 1 + …).
        ci95: estimate ± 1.96 sd.
        sd: its standard deviation (with the solver's error once widened).
        stated: the sidecar's value (r0), 0 (an offset) or 1 (a gain).
        identifiable: False when its interval is wider than half its box or it sits on
            the box's edge.
        reason: why not.
        withheld: why no interval is reported (as ParameterEstimate's).
    """

    name: str
    unit: str
    estimate: float
    ci95: tuple[float, float]
    sd: float
    stated: float
    identifiable: bool
    reason: str = ""
    withheld: str = ""

    def to_dict(self, truth: float | None = None) -> dict:
        d = {
            "estimate": self.estimate,
            **_interval_fields(self.ci95, self.withheld),
            "sd": self.sd,
            "stated": self.stated,
            "unit": self.unit,
            "identifiable": self.identifiable,
        }
        if self.reason:
            d["reason"] = self.reason
        if truth is not None:
            d["truth"] = truth
            d["covers_truth"] = _covers(self.ci95, self.withheld, truth)
        return d


def analyse_free(problem, theta, J: np.ndarray, r: np.ndarray, converged: bool = True) -> Uncertainty:
    """`analyse` of a fit whose θ carries per-record parameters (identify.models).

    K's and μ's intervals with those profiled out (the Schur complement of the
    information, `profiled_jacobian`: their marginal intervals), each per-record
    parameter's from the full covariance, and the correlation matrix with the pairs that
    are confounded in words.

    Args:
        problem: the fitted identify.models.Problem (θ's layout).
        theta: (P,) the optimum.
        J: (R, P) weighted Jacobian there (rows that carry weight).
        r: (R,) weighted residuals there.
        converged: whether the optimizer met its stopping rule (`poor_fit_reasons`).

    Returns:
        Uncertainty: K's and μ's marginal intervals, each per-record parameter's and the
        correlations.
    """
    theta = np.asarray(theta, float)
    P = theta.size
    unc = analyse(theta, J, r, converged=converged)
    cov, _, _, _ = covariance(J, r)
    lo, hi = problem.bounds()
    names = problem.names()
    values = problem.local_values(theta)
    scales = np.ones(P)
    for k, name in enumerate(names[2:], start=2):
        lp = LOCAL[name.split("@")[0]]
        scales[k] = lp.scale
        sd = math.sqrt(max(cov[k, k], 0.0)) * lp.scale
        est = values[name]
        u = theta[k]
        stated = est - u * lp.scale
        reasons = []
        if 2 * Z95 * sd > 0.5 * (hi[k] - lo[k]) * lp.scale:
            reasons.append(f"95% interval ±{Z95 * sd:.3g} {lp.unit} wider than half its box")
        if u <= lo[k] + 1e-6 or u >= hi[k] - 1e-6:
            reasons.append("estimate on its box's edge (widen the bound, e.g. --r0-tol-um)")
        # a per-record parameter fitted beside a K and μ that do not reproduce the traces
        # absorbs what the model lacks: its small interval would mislead as much as theirs
        reasons += poor_fit_reasons(unc.chi2_reduced, converged)
        if "estimate on the search box edge" in unc.K.reason:
            reasons.append("K's estimate is on the search box edge (the fit did not find the basin)")
        withheld = withheld_reasons(reasons)
        unc.local.append(
            LocalEstimate(
                name,
                lp.unit,
                est,
                (est - Z95 * sd, est + Z95 * sd),
                sd,
                stated,
                not reasons,
                "; ".join(reasons),
                withheld,
            )
        )
    T = np.diag(scales)
    T[:2, :2] = C.LOG_JACOBIAN
    cov_phys = T @ cov @ T.T
    sd = np.sqrt(np.maximum(np.diag(cov_phys), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov_phys / np.outer(sd, sd)
    unc.names = ["ln K", "ln mu"] + names[2:]
    unc.correlation_matrix = corr
    for i in range(P):
        for j in range(i + 1, P):
            if np.isfinite(corr[i, j]) and abs(corr[i, j]) >= CONFOUNDED:
                unc.confounded.append(f"{unc.names[i]} and {unc.names[j]}: corr {corr[i, j]:.3f}")
    return unc
