"""A spread in ln-space that is huge, infinite or NaN never raises: every path from an sd
of ln θ to SI bounds (identify.coords.log_interval) gives a flagged, one-sided or
withheld interval.

Independent references: closed forms (exp of the half-width, the factor a symmetric
log interval spans) and problems whose information is known by construction (a Jacobian
column scaled to give sd = 1e3, a zero column, NaN entries); the profile's walk on a
curved model with one parameter it cannot see is checked against the box it must stay in.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from tbsjax.identify import coords as C
from tbsjax.identify.analysis import _assess as B
from tbsjax.identify.analysis import _design as D
from tbsjax.identify.analysis import _uncertainty as U
from tbsjax.identify.analysis import profile


def test_log_interval_closed_form_and_saturation():
    lo, hi, sat = C.log_interval(7.83e7, 0.25)
    assert (lo, hi) == pytest.approx((7.83e7 * math.exp(-0.25), 7.83e7 * math.exp(0.25)), rel=1e-15)
    assert not sat
    # ln(7.83e7) + 700 overflows a float (ln max = 709.78): the upper end saturates
    lo, hi, sat = C.log_interval(7.83e7, 700.0)
    assert sat and hi == math.inf and lo == pytest.approx(7.83e7 * math.exp(-700.0), rel=1e-12)
    for h in (1e3, math.inf, math.nan, -1.0):
        assert C.log_interval(2e9, h) == (0.0, math.inf, True), h
    for v in (0.0, -1.0, math.nan, math.inf):
        assert C.log_interval(v, 0.1) == (0.0, math.inf, True), v


def _jacobian(sd_log_mu: float, n: int = 200, seed: int = 0):
    """J (n, 2) in z whose Gauss–Newton sd of ln μ is `sd_log_mu` (ln K's is 0.01), r ~ N(0, 1)."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((n, 2)))
    J_log = q * np.array([1.0 / 0.01, 1.0 / sd_log_mu])  # orthogonal columns: sd = 1/‖column‖
    return J_log @ C.LOG_JACOBIAN, rng.standard_normal(n)  # ∂r/∂z = ∂r/∂ln θ · d ln θ/dz


@pytest.mark.parametrize("sd", [1e3, 1e5])
def test_analyse_a_huge_sd_is_flagged_not_an_overflow(sd):
    J, r = _jacobian(sd)
    r = r * math.sqrt((r.size - 2) / float(r @ r))  # χ²_red = 1: the scale is 1
    z = C.from_physical(2e9, 7.83e7)
    unc = U.analyse(z, J, r)
    assert unc.mu.sd_log == pytest.approx(sd, rel=1e-6)
    assert unc.K.identifiable and unc.K.sd_log == pytest.approx(0.01, rel=1e-6)
    assert not unc.mu.identifiable and "spans a factor inf" in unc.mu.reason
    assert unc.mu.ci95 == (0.0, math.inf)


def test_analyse_a_parameter_with_no_information_or_nan():
    J, r = _jacobian(1.0)
    z = C.from_physical(2e9, 7.83e7)
    J0 = J.copy()
    J0[:, 1] = 0.0  # μ unseen: F singular, infinite variance along z_D
    unc = U.analyse(z, J0, r)
    assert not unc.mu.identifiable and unc.mu.ci95[0] == 0.0 and unc.mu.ci95[1] == math.inf
    Jn = J.copy()
    Jn[3, 1] = math.nan
    with np.errstate(invalid="ignore"):
        try:
            unc = U.analyse(z, Jn, r)
        except np.linalg.LinAlgError:
            return  # numpy refuses NaN in eigvalsh on some builds: assess catches LinAlgError
    for est in (unc.K, unc.mu):
        assert not est.identifiable or all(math.isfinite(v) for v in est.ci95)
        assert est.ci95[0] >= 0.0


@pytest.mark.parametrize("distance", [1e3, math.inf])
def test_widening_by_a_huge_distance_saturates_and_flags(distance):
    J, r = _jacobian(0.05)
    r = r * math.sqrt((r.size - 2) / float(r @ r))
    z = C.from_physical(2e9, 7.83e7)
    unc = U.analyse(z, J, r)
    assert unc.mu.identifiable
    err = B.SolverError(
        shift_z=np.zeros(2), factor=0.1, rtol_fit=1e-7, skipped=[], to_optimum_z=np.array([0.0, distance])
    )
    B.widen(unc, err)
    assert unc.mu.ci95 == (0.0, math.inf) and not unc.mu.identifiable
    assert "spans a factor inf" in unc.mu.reason
    assert unc.K.identifiable  # z_D alone moved: ln K's interval is K's own


def test_design_factors_of_a_singular_prediction():
    F = np.array([[1e4, 0.0], [0.0, 0.0]])
    h = D.ci95_rel(F)
    f = D.ci95_factors(h)
    assert f["mu"] == [0.0, None]
    F = np.diag([1e4, 1e-300])  # sd of ln μ 1e150: past the floats
    f = D.ci95_factors(D.ci95_rel(F))
    assert f["mu"] == [0.0, None] and f["K"] == pytest.approx([math.exp(-0.0196), math.exp(0.0196)], rel=1e-3)


class _BlindProblem:
    """r = (y − exp(θ_0 x) − c θ_1 x)/σ: θ_1 (ln μ's coordinate) is seen with sd ~1e3 (the
    issue's case: 1.96 sd past exp's range), far past the box; θ_0 (ln K's) is seen well. The
    box is identify.coords' own."""

    def __init__(self, sigma=0.1, seed=5):
        rng = np.random.default_rng(seed)
        self.x = np.linspace(0.0, 1.0, 40)
        self.sigma = sigma
        self.c = 1e-3 * sigma / np.linalg.norm(self.x)  # ‖∂r/∂θ_1‖ = 1e-3: sd of θ_1 ≈ 1e3
        self.y = np.exp(0.3 * self.x) + sigma * rng.standard_normal(self.x.size)
        self.evaluations = {"residuals": 0, "jacobian": 0}
        self.seen = []

    def bounds(self):
        return C.Z_LOWER.copy(), C.Z_UPPER.copy()

    def names(self):
        return ["K", "mu"]

    def used(self):
        return np.ones(self.x.size, bool)

    def evaluate(self, th, window_s=None, exact=False):
        self.evaluations["jacobian"] += 1
        lo, hi = self.bounds()
        assert np.all(th >= lo - 1e-9) and np.all(th <= hi + 1e-9), th  # never asked outside the box
        self.seen.append(np.array(th))
        e = np.exp(th[0] * self.x)
        r = (self.y - e - self.c * th[1] * self.x) / self.sigma
        J = -np.stack([self.x * e, self.c * self.x], axis=1) / self.sigma
        return r, J


def test_profile_of_a_parameter_the_data_cannot_see_walks_to_the_box_and_stays_open():
    """An sd of ~1e3 in ln μ puts the ellipse's ends (ψ̂ ± 1.96 sd) past exp's range (math.exp
    raises OverflowError there): the ellipse saturates to (0, inf), the walk's points lie
    inside the box (its last at the box's end) and the profile is open on both sides."""
    prob = _BlindProblem()
    theta = np.array([0.3, 0.0])
    for _ in range(20):  # Gauss–Newton on θ_0: the profile starts at an optimum
        r, J = prob.evaluate(theta)
        theta[0] -= (J[:, 0] @ r) / (J[:, 0] @ J[:, 0])
    r, J = prob.evaluate(theta)
    prof = profile(prob, theta, J, r, "mu", max_iter=3)
    assert prof.ci95_gauss_newton == (0.0, math.inf)
    assert prof.ci95_profile == (-math.inf, math.inf)
    lo, hi = prob.bounds()
    ln_mu = np.log(np.asarray(prof.values) / C.MU_REF)
    box = (lo[1] + 0.8 * theta[0], hi[1] + 0.8 * theta[0])
    room = box[1] - box[0]
    assert ln_mu.min() == pytest.approx(box[0], abs=2e-3 * room)
    assert ln_mu.max() == pytest.approx(box[1], abs=2e-3 * room)
    assert np.all(np.abs(np.asarray(prof.delta_loss)) < 0.01)  # flat: μ unseen
    assert "search box's end" in prof.words
    # K is seen: its profile closes and agrees with its ellipse
    pk = profile(prob, theta, J, r, "K", max_iter=5)
    assert all(math.isfinite(v) and v > 0 for v in pk.ci95_profile)


# --- the must-shows on shipped records (stress: CI runs them) ---------------------------------

DATA = Path(__file__).resolve().parents[1] / "data"
README_RECORDS = ("qs_070um_075rpm.csv", "qs_070um_183rpm.csv", "qs_070um_300rpm.csv")
RATTLING = ("qs_070um_429rpm.csv", "qs_130um_429rpm.csv")


def _holds_or_withheld(unc, truth: dict) -> None:
    for name, est in (("K", unc.K), ("mu", unc.mu)):
        if est.withheld:
            continue
        lo, hi = est.ci95
        assert lo <= truth[name] <= hi, (name, est.estimate, est.ci95, truth[name], est.reason)


@pytest.mark.stress
def test_joint_fit_with_the_rattling_records_prints_no_interval_that_misses():
    """The README's three records plus both shipped 429 rpm records, fitted jointly: every
    interval printed holds the truth of the sidecars; a parameter drawing more than
    STATISTICS_SHARE_MAX of its information from cycle statistics is withheld (reason and
    what to record instead), in the report and the JSON alike."""
    from tbsjax.identify import fit, read_trace
    from tbsjax.identify.analysis import assess
    from tbsjax.identify.analysis._assess import STATISTICS_SHARE_MAX
    from tbsjax.identify.cli import result_dict, table

    records = [read_trace(DATA / f) for f in README_RECORDS + RATTLING]
    truth = {"K": records[0].truth["K"], "mu": records[0].truth["mu"]}
    res = fit(records)
    unc = assess(res)
    _holds_or_withheld(unc, truth)
    for name, est in (("K", unc.K), ("mu", unc.mu)):
        stats = sum(d[name] for d in unc.information_shares if d["method"] == "statistics")
        if stats > STATISTICS_SHARE_MAX:
            assert "cycle statistics" in est.withheld and "record it where the joint repeats" in est.withheld
        elif est.withheld:  # withheld for the fit's own reason (no optimum, poor fit), not statistics
            assert "cycle statistics" not in est.withheld and (
                "not an optimum" in est.withheld or "poor" in est.withheld
            )
    out = result_dict(res, unc, records)
    text = table(out)
    for name in ("K", "mu"):
        if out[name].get("withheld"):
            assert out[name]["ci95"] is None and f"{name}: no interval reported" in text


def test_sweep_classifies_a_traceback_as_failed_and_an_error_line_as_refused():
    """The sweep's own rule (tests/fit_sweep.py), on the outputs it must tell apart."""
    import fit_sweep as S

    tb = 'Traceback (most recent call last):\n  File "x.py", line 1\nOverflowError: math range error\n'
    assert S.classify("a.csv", 1, "", tb, None, 1.0)["outcome"] == "FAILED"
    assert S.classify("a.csv", 0, "", tb, {}, 1.0)["outcome"] == "FAILED"  # exit 0 does not hide it
    row = S.classify("a.csv", 2, "", "progress\nidentify: error: fit: no stable orbit\n", None, 1.0)
    assert row["outcome"] == "refused" and row["one_line"] and row["line"].endswith("no stable orbit")
    ok = {"K": {"estimate": 2e9, "ci95": [1.9e9, 2.1e9], "identifiable": True, "truth": 2e9}}
    ok["mu"] = {"estimate": 7e7, "ci95": [None, 8e7], "identifiable": False, "truth": 9e7, "reason": "r"}
    row = S.classify("a.csv", 0, "", "", ok, 1.0)
    assert row["outcome"] == "flagged" and row["holds"] == {"K": True, "mu": False}


#: the sweep's records CI fits (each ~1–2 min): the lightly damped 75 rpm record (μ flagged,
#: its profile walked at the jitter floor), its μ/100 sibling (no orbit on the start scan:
#: refused), and the rattling record alone (cycle statistics: withheld)
SWEEP_IN_CI = ("qsl10_070um_075rpm.csv", "qsl100_070um_075rpm.csv", "qs_130um_429rpm.csv")


@pytest.mark.stress
@pytest.mark.parametrize("name", SWEEP_IN_CI)
def test_identify_fit_exits_cleanly_and_prints_no_interval_that_misses(name):
    import fit_sweep as S

    row = S.run_fit(DATA / name)
    assert row["outcome"] != "FAILED", row
    if row["outcome"] == "refused":
        assert row["one_line"], row
    assert all(v is not False for v in row["holds"].values()), row
    for name, prof in row.get("profiles", {}).items():  # a jittery profile never narrows
        if prof["jittery"] and not prof["union"]:
            raise AssertionError(f"{name}: profile at the jitter floor replaced the ellipse: {prof}")
        if prof["union"]:
            lo, hi = (v if v is not None else s * math.inf for v, s in zip(prof["ci95"], (-1, 1)))
            e_lo, e_hi = (v if v is not None else math.inf for v in prof["ellipse"])
            assert lo <= e_lo and hi >= e_hi, prof
