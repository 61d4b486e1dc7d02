"""An identifiable parameter whose loss is lower at an end of its Gauss–Newton interval
than the 95 % threshold is reported with the union of that interval and its profile's
(identify.analysis.check_intervals); one whose loss is quadratic keeps its ellipse.

Independent reference: a least-squares problem in closed form (no solver), whose
residual in ln μ is r ∝ (exp(κ v) − 1), v = ln(μ/μ_true): its profile is the loss itself,
and the 95 % ends solve ½ A (exp(κ v) − 1)² = 1.92 exactly.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from tbsjax.identify import coords as C
from tbsjax.identify.analysis import analyse
from tbsjax.identify.analysis._assess import CHECK_MIN_HALF_WIDTH, check_intervals
from tbsjax.identify.analysis._profile import CHECK_BELOW, loss_at_ends

K_TRUE, MU_TRUE = 2.0e9, 8.0e7
SD_K, SD_MU = 1e-3, 0.2  # Gauss–Newton sd of ln K and ln μ at the optimum
REPEAT = 50  # each residual repeated (scaled by 1/√REPEAT): the same loss, degrees of freedom
THRESHOLD = 0.5 * 3.841458820694124


class ClosedForm:
    """A Problem-shaped least-squares problem: r = [u / sd_K, (e^{κv} − 1)/(κ sd_μ)] repeated.

    u, v = ln K, ln μ relative to the truth (linear in the fit coordinates z). κ = 0: the
    μ residual is v/sd_μ, a quadratic loss.
    """

    def __init__(self, kappa: float):
        self.kappa = kappa
        self.z_true = np.asarray(C.from_physical(K_TRUE, MU_TRUE), float)
        self.models = [self]
        self.evaluations = {"jacobian": 0, "residuals": 0}

    def uv(self, z):
        return C.LOG_JACOBIAN @ (np.asarray(z, float)[:2] - self.z_true)

    def _mu_part(self, v):
        k = self.kappa
        if k == 0.0:
            return v / SD_MU, 1.0 / SD_MU
        return math.expm1(k * v) / (k * SD_MU), math.exp(k * v) / SD_MU

    def residuals(self, z, window_s=None):
        self.evaluations["residuals"] += 1
        u, v = self.uv(z)
        rv, _ = self._mu_part(v)
        return np.repeat([u / SD_K, rv], REPEAT) / math.sqrt(REPEAT)

    def evaluate(self, z, window_s=None, exact=False):
        self.evaluations["jacobian"] += 1
        u, v = self.uv(z)
        _, dv = self._mu_part(v)
        J_uv = np.repeat(np.array([[1.0 / SD_K, 0.0], [0.0, dv]]), REPEAT, axis=0) / math.sqrt(REPEAT)
        return self.residuals(z), J_uv @ C.LOG_JACOBIAN

    def bounds(self):
        return C.Z_LOWER, C.Z_UPPER

    def used(self):
        return np.ones(2 * REPEAT, bool)

    def names(self):
        return ["K", "mu"]

    def model_z(self, k, theta):
        return np.asarray(theta, float)

    def tightened(self, factor):
        return None  # closed form: nothing to re-solve

    def residuals_at(self, z):
        return self.residuals(z)


def _checked(kappa):
    prob = ClosedForm(kappa)
    z = prob.z_true.copy()
    r, J = prob.evaluate(z)
    unc = analyse(z, J, r)
    unc.information_shares = None
    result = SimpleNamespace(problem=prob, z=z, converged=True)
    ellipse = tuple(unc.mu.ci95)
    check_intervals(result, unc, J)
    return unc, ellipse


def test_the_loss_at_a_quadratic_intervals_ends_is_the_threshold_and_it_keeps_its_ellipse():
    """κ = 0: the loss at the ellipse's ends is exactly ½·3.84 (the ends are where a
    quadratic crosses it); nothing is walked; K, ±0.2 % wide, is not checked."""
    unc, ellipse = _checked(0.0)
    chk = unc.mu.interval_check
    assert chk is not None and not chk["profiled"]
    assert chk["threshold"] == pytest.approx(THRESHOLD, rel=1e-12)
    assert chk["delta_loss_at_ends"] == pytest.approx([THRESHOLD, THRESHOLD], rel=1e-6)
    assert unc.mu.profile is None and tuple(unc.mu.ci95) == ellipse
    assert math.log(unc.K.ci95[1] / unc.K.ci95[0]) / 2 < CHECK_MIN_HALF_WIDTH
    assert unc.K.interval_check is None
    assert unc.mu.to_dict()["interval_check"]["profiled"] is False


def test_a_loss_flatter_than_its_ellipse_on_one_side_gets_the_profile_end_there():
    """κ sd = 0.25: at the ellipse's lower end (−1.96 sd) the loss is ½·16·(e^{−0.49} − 1)²
    = 1.20, 0.63 of the threshold (< CHECK_BELOW); the profile crosses at
    v = ln(1 − 1.96·0.25)/κ = −0.539 (the ellipse: −0.392). The reported interval is the
    union: the profile's lower end, the ellipse's upper end (the profile's, +0.319, is
    inside it)."""
    kappa = 0.25 / SD_MU
    unc, ellipse = _checked(kappa)
    chk = unc.mu.interval_check
    lo_expected = 0.5 * (1 / 0.25**2) * math.expm1(-1.96 * 0.25) ** 2
    assert chk["delta_loss_at_ends"][0] == pytest.approx(lo_expected, rel=1e-3)
    assert chk["delta_loss_at_ends"][0] < CHECK_BELOW * THRESHOLD < chk["delta_loss_at_ends"][1]
    assert chk["profiled"] and unc.mu.profile is not None
    v_lo = math.log(1 - math.sqrt(2 * THRESHOLD) * 0.25) / kappa
    lo, hi = unc.mu.ci95
    assert math.log(lo / MU_TRUE) == pytest.approx(v_lo, abs=0.01)  # linear between walk points
    assert hi == pytest.approx(ellipse[1], rel=1e-12)
    assert lo < ellipse[0]
    d = unc.mu.to_dict(truth=MU_TRUE)
    assert d["interval_from"] == "profile" and d["covers_truth"]


def test_loss_at_ends_takes_the_gauss_newton_model_of_the_records_it_does_not_solve():
    """With no record solved, the change is the records' Gauss–Newton model's: exactly
    ½·(1.96)² at the ellipse's ends whatever the loss's shape."""
    prob = ClosedForm(0.25 / SD_MU)
    z = prob.z_true.copy()
    r, J = prob.evaluate(z)
    unc = analyse(z, J, r)
    deltas, thr = loss_at_ends(prob, z, J, r, "mu", unc.mu.ci95, records=[])
    assert deltas == pytest.approx([thr, thr], rel=1e-9)
    solved, _ = loss_at_ends(prob, z, J, r, "mu", unc.mu.ci95)
    assert solved[0] < CHECK_BELOW * thr


# --- stress: `--profile` on records re-solved at 0.1 × the fit's rtol ------------------------


@pytest.mark.stress
def test_profile_fit_reads_the_loss_on_the_re_solved_records_and_agrees_with_the_interval():
    """data/qs_070um_300rpm (made by identify.synth's generator, not the fit's model) alone:
    μ's profile is walked at 0.1 × the fit's rtol, where the loss's rms about a parabola is
    well under a quarter of the 95 % threshold (at the fit's own tolerance it was ~1 in
    ½χ², half the threshold, on the README's records); its interval holds the truth and its
    ends are within 20 % of the half-width of the interval `assess` reports."""
    from pathlib import Path

    from tbsjax.identify import fit, read_trace
    from tbsjax.identify.analysis import assess, profile_fit

    tr = read_trace(Path(__file__).resolve().parents[1] / "data" / "qs_070um_300rpm.csv")
    res = fit([tr])
    unc = assess(res)
    prof = profile_fit(res, "mu")
    assert prof.rtol_factor == pytest.approx(0.1)
    assert prof.jitter < 0.25 * prof.threshold
    lo, hi = prof.ci95_profile
    assert lo <= tr.truth["mu"] <= hi
    half = math.log(unc.mu.ci95[1] / unc.mu.ci95[0]) / 2
    assert abs(math.log(lo / unc.mu.ci95[0])) < 0.2 * half
    assert abs(math.log(hi / unc.mu.ci95[1])) < 0.2 * half
    assert prof.to_dict()["rtol_factor"] == pytest.approx(0.1)


class FailsBelow(ClosedForm):
    """ClosedForm whose model fails (NaN residuals, as a solve that finds no orbit) for
    v < −0.3 (1.5 sd below the truth)."""

    def residuals(self, z, window_s=None):
        r = super().residuals(z, window_s)
        return r if self.uv(z)[1] >= -0.3 else np.full_like(r, np.nan)


def test_a_profile_stops_where_the_model_fails_instead_of_raising():
    """A profile point whose LM start fails ends the walk on that side (SimulationError,
    caught): the message about the failed start names K and μ of the full θ, where a held
    problem's own coordinates are one fewer (it raised IndexError from inside the message
    before)."""
    from tbsjax.identify.analysis import profile

    prob = FailsBelow(0.0)
    z = prob.z_true.copy()
    r, J = prob.evaluate(z)
    prof = profile(prob, z, J, r, "mu")
    v = np.log(np.asarray(prof.values) / MU_TRUE)
    assert v.min() == pytest.approx(-SD_MU, rel=1e-6)  # −1 sd walked, −2 sd failed
    assert v.max() == pytest.approx(3 * SD_MU, rel=1e-6)  # the other side walked to its end
    assert math.isinf(prof.ci95_profile[0]) and prof.ci95_profile[0] < 0
