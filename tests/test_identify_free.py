"""Free parameters beside K and μ (identify.models): names and errors (fast), the profiled
analysis against closed forms (fast), and on shipped records the per-record columns of
the Jacobian and the fit of a record whose sidecar states the wrong clearance (stress)."""

import json
from pathlib import Path

import numpy as np
import pytest

import tbsjax
from tbsjax.identify.analysis import _uncertainty as U
from tbsjax.identify.cli import main
from tbsjax.identify.models import SteadyRecord
from tbsjax.identify.models import _free as F

DATA = Path(__file__).resolve().parents[1] / "data"
TRUE_K, TRUE_MU = 2.0e9, 7.83e7


# --- names and errors ----------------------------------------------------------------------


def test_parse_free_orders_names_and_refuses_bad_ones():
    fs = F.parse_free("mu, Md_gain,K,r0", r0_tol_um=4.0)
    assert fs.local == ("r0", "Md_gain") and fs.bound("r0") == 4.0 and fs.bound("Md_gain") == 200.0
    assert F.parse_free(None).local == ()
    for text, needle in (
        ("K,mu,n", "unknown parameter 'n'"),
        ("K,r0", "mu must be free"),
        ("K,mu,r0,r0", "named twice"),
    ):
        with pytest.raises(tbsjax.InputError, match=f"^free: .*{needle}"):
            F.parse_free(text)
    with pytest.raises(tbsjax.InputError, match=r"^r0_tol_um: must be in \(0, 50\]"):
        F.parse_free("K,mu,r0", r0_tol_um=0.0)


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--free", "K,mu,clearance"], "--free: unknown parameter 'clearance'"),
        (["--free", "K,r0"], "--free: mu must be free"),
        (["--free", "K,mu,r0", "--r0-tol-um", "-1"], "--r0-tol-um: must be in"),
        (["--r0-tol-um", "5"], "--r0-tol-um: applies with --free"),
    ],
)
def test_free_flag_errors_exit_2_one_line_nothing_written(tmp_path, capsys, extra, needle):
    out = tmp_path / "r.json"
    rc = main(["fit", str(DATA / "qs_070um_183rpm.csv"), "--json", str(out), "--quiet", *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and needle in err[0] and not out.exists()


def test_free_on_run_up_records_is_refused(capsys):
    rc = main(["fit", str(DATA / "rig_070um_75rpm.csv"), "--free", "K,mu,r0", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].startswith("identify: error: --free: applies to quasi-steady records only")


def test_local_bounds_keep_r0_positive():
    lo, hi = F.local_bounds(F.FreeSet(("r0",), 50.0), ("r0",), 20e-6)
    assert lo[0] == pytest.approx(-18.0) and hi[0] == 50.0


# --- the profiled analysis against closed forms ---------------------------------------------------


def test_profiled_jacobian_gives_the_marginal_block_of_the_inverse():
    """θ's information with s profiled out is the inverse of θ's block of (JᵀJ)⁻¹."""
    rng = np.random.default_rng(3)
    J = rng.standard_normal((400, 5)) @ np.diag([1.0, 3.0, 0.2, 10.0, 1.0])
    J[:, 2] += 0.8 * J[:, 0]  # a nuisance correlated with θ_0
    P = U.profiled_jacobian(J[:, :2], J[:, 2:])
    block = np.linalg.inv(J.T @ J)[:2, :2]
    np.testing.assert_allclose(np.linalg.inv(P.T @ P), block, rtol=1e-10)
    np.testing.assert_allclose(U.profiled_information(J[:, :2], J[:, 2:]), P.T @ P, rtol=1e-12)


class _LinearProblem:
    """θ = (z_K, z_D, r0 of one record, α offset of it) in a linear Gaussian model."""

    def __init__(self, J):
        self.J = J

    def bounds(self):
        return np.array([-5.0, -5.0, -10.0, -1000.0]), np.array([5.0, 5.0, 10.0, 1000.0])

    def names(self):
        return ["K", "mu", "r0@rec", "alpha_offset@rec"]

    def local_values(self, theta):
        return {"r0@rec": 70e-6 + theta[2] * 1e-6, "alpha_offset@rec": theta[3] * 1e-6}


def test_analyse_free_intervals_and_confounded_pairs_of_a_linear_model():
    """On a linear model with unit noise: K's ln-sd is the marginal sd of z_K (the full
    covariance's block, not the conditional one); r0's sd is sqrt(cov) × 1 µm; a nuisance
    made almost collinear with z_K is named confounded with ln K; χ² counts 4 parameters."""
    rng = np.random.default_rng(5)
    R = 3000
    J = rng.standard_normal((R, 4)) * np.array([0.05, 0.02, 0.03, 0.01])
    J[:, 2] = 0.95 * J[:, 0] / 0.05 * 0.03 + 0.01 * rng.standard_normal(R)
    r = rng.standard_normal(R)
    theta = np.array([0.7, 2.0, 1.5, -3.0])
    unc = U.analyse_free(_LinearProblem(J), theta, J, r)
    cov = np.linalg.inv(J.T @ J) * max(1.0, float(r @ r) / (R - 4))
    assert unc.K.sd_log == pytest.approx(np.sqrt(cov[0, 0]), rel=1e-9)
    assert unc.K.sd_log > 2 * np.sqrt(1.0 / (J[:, 0] @ J[:, 0]))  # widened by the nuisance
    r0 = unc.local[0]
    assert r0.name == "r0@rec" and r0.estimate == pytest.approx(71.5e-6)
    assert r0.sd == pytest.approx(np.sqrt(cov[2, 2]) * 1e-6, rel=1e-9)
    assert r0.ci95[1] - r0.ci95[0] == pytest.approx(2 * U.Z95 * r0.sd)
    assert r0.stated == pytest.approx(70e-6)
    assert [w.split(": corr")[0] for w in unc.confounded] == ["ln K and r0@rec"]
    assert abs(unc.correlation_matrix[0, 2]) > 0.9
    assert unc.chi2_reduced == pytest.approx(float(r @ r) / (R - 4))
    M = unc.correlation_matrix
    np.testing.assert_allclose(np.diag(M), 1.0)
    np.testing.assert_allclose(M, M.T)


def test_a_poor_fit_flags_the_per_record_parameters_too():
    """The same linear model with residuals 2× the noise (χ²/n ≈ 4, above the poor-fit
    limit 2): K, μ and r0 are all not identifiable, each for the poor fit; at unit
    residuals r0 is identifiable (its interval is small: only the fit's quality flags it)."""
    rng = np.random.default_rng(6)
    R = 3000
    J = rng.standard_normal((R, 4)) * np.array([0.5, 0.3, 0.03, 0.01])
    theta = np.array([0.7, 2.0, 1.5, -3.0])
    good = U.analyse_free(_LinearProblem(J), theta, J, rng.standard_normal(R))
    assert good.local[0].identifiable and good.K.identifiable
    poor = U.analyse_free(_LinearProblem(J), theta, J, 2.0 * rng.standard_normal(R))
    assert poor.chi2_reduced == pytest.approx(4.0, rel=0.1)
    for est in (poor.K, poor.mu, poor.local[0]):
        assert not est.identifiable and "poor fit: reduced chi2" in est.reason, est


# --- on shipped records (solves) ---------------------------------------------------------------


@pytest.mark.stress
def test_per_record_columns_agree_with_differences_and_with_the_base():
    """On data/qs_070um_183rpm with r0, α's offset and M_d's gain free: each column of J
    agrees with central differences (α, where the adaptive solver's jitter is smallest;
    the offset's and gain's columns on their own channels), and moving r0's coordinate by
    6 units gives the residuals of a model whose base clearance is 6 µm larger."""
    from tbsjax.identify import coords as L
    from tbsjax.identify.models import Problem
    from tbsjax.identify.models import _periodic as S
    from tbsjax.identify.records import prepare, read_trace

    tr = read_trace(DATA / "qs_070um_183rpm.csv")
    part = S.PeriodicRecordModel(SteadyRecord(prepare(tr)), free=F.parse_free("K,mu,r0,alpha_offset,Md_gain"))
    prob = Problem([part], threads=1)
    assert prob.names()[2:] == [
        "r0@qs_070um_183rpm",
        "alpha_offset@qs_070um_183rpm",
        "Md_gain@qs_070um_183rpm",
    ]
    z = prob.extend(L.from_physical(TRUE_K, TRUE_MU))
    r, J = prob.evaluate(z, exact=True)
    n = tr.n
    for k, h, ch in ((2, 0.5, 0), (3, 1.0, 0), (4, 1.0, 2)):
        e = np.zeros(z.size)
        e[k] = h
        fd = (prob.residuals(z + e) - prob.residuals(z - e)) / (2 * h)
        a = J[ch * n : (ch + 1) * n, k]
        assert np.linalg.norm(a) > 0
        assert np.linalg.norm(fd[ch * n : (ch + 1) * n] - a) <= 1e-3 * np.linalg.norm(a)
    assert np.all(J[n : 3 * n, 3] == 0) and np.all(J[: 2 * n, 4] == 0)  # own channel only
    e = np.zeros(z.size)
    e[2] = 6.0
    rec = SteadyRecord(prepare(tr))
    rec.base = rec.base.replace(r0=rec.base.r0 + 6e-6)
    r_base = S.PeriodicRecordModel(rec).residuals(z[:2])
    r_u = prob.residuals(z + e)
    assert np.max(np.abs(r_u - r)) > 50  # 6 µm moves the residuals by far more than the noise
    assert np.max(np.abs(r_u - r_base)) < 1e-2


@pytest.mark.stress
def test_wrong_clearance_is_found_with_r0_free(tmp_path):
    """data/qsr0_070um_075rpm was simulated at 0.076 mm; its sidecar says 0.070. With the
    README's 183 and 300 rpm records and --free K,mu,r0: its r0 within 2 µm of 76 µm, the
    others' within 2 µm of 70, K's and μ's intervals holding the truth; the JSON names
    the per-record parameters as r0@<stem>, in metres."""
    files = [DATA / "qsr0_070um_075rpm.csv", DATA / "qs_070um_183rpm.csv", DATA / "qs_070um_300rpm.csv"]
    out = tmp_path / "r.json"
    rc = main(["fit", *map(str, files), "--free", "K,mu,r0", "--json", str(out), "--quiet"])
    assert rc == 0
    d = json.loads(out.read_text())
    assert abs(d["r0@qsr0_070um_075rpm"]["estimate"] - 76e-6) < 2e-6
    assert d["r0@qsr0_070um_075rpm"]["stated"] == pytest.approx(70e-6)
    for stem in ("qs_070um_183rpm", "qs_070um_300rpm"):
        assert abs(d[f"r0@{stem}"]["estimate"] - 70e-6) < 2e-6
    for name, truth in (("K", TRUE_K), ("mu", TRUE_MU)):
        lo, hi = d[name]["ci95"]
        assert lo <= truth <= hi, (name, d[name])
    assert d["correlation"]["names"][:2] == ["ln K", "ln mu"] and len(d["correlation"]["matrix"]) == 5


@pytest.mark.stress
def test_wrong_clearance_with_r0_free_from_a_bad_start_gets_there_or_flags_everything(tmp_path):
    """The records of the test above from a start 10× too stiff and 5× too damped: the fit
    either reaches the optimum (χ²/n ≤ 1.1, each r0 within 2 µm, every interval holding
    the truth) or reports no parameter identifiable and withholds every interval; a
    narrow interval at a point that is not the optimum is the one outcome refused."""
    files = [DATA / "qsr0_070um_075rpm.csv", DATA / "qs_070um_183rpm.csv", DATA / "qs_070um_300rpm.csv"]
    out = tmp_path / "r.json"
    rc = main(
        ["fit", *map(str, files), "--free", "K,mu,r0", "--start", "2e10,4e8", "--json", str(out), "--quiet"]
    )
    assert rc == 0
    d = json.loads(out.read_text())
    names = ["K", "mu"] + [f"r0@{f.stem}" for f in files]
    truths = {"K": TRUE_K, "mu": TRUE_MU, "r0@qsr0_070um_075rpm": 76e-6}
    if d["chi2_reduced"] <= 1.1 and d["converged"]:
        for name in names:
            lo, hi = d[name]["ci95"]
            truth = truths.get(name, 70e-6)
            assert lo <= truth <= hi, (name, d[name])
            if name.startswith("r0@"):
                assert abs(d[name]["estimate"] - truth) < 2e-6, (name, d[name])
    else:
        for name in names:
            assert not d[name]["identifiable"] and d[name]["ci95"] is None, (name, d[name])


@pytest.mark.stress
def test_wrong_clearance_with_r0_fixed_masks_nothing_and_says_the_model_does_not_fit(tmp_path):
    """data/qsr0_070um_075rpm (simulated at 0.076 mm, its sidecar says 0.070) fitted with r0
    fixed: the model cannot reproduce it, so the post-fit outlier pass masks nothing and the
    record's faults say why; the poor fit flags K and μ."""
    out = tmp_path / "r.json"
    rc = main(["fit", str(DATA / "qsr0_070um_075rpm.csv"), "--json", str(out), "--quiet"])
    assert rc == 0
    d = json.loads(out.read_text())
    f = d["faults"][0]
    assert "does not fit" in f["not_judged"]
    assert sum(f["outliers_after_fit"].values()) == 0
    assert d["chi2_reduced"] > 1.5
    assert not d["K"]["identifiable"] and not d["mu"]["identifiable"]
    # its curvature says K 4.28e8 ± 0.1 % (truth 2e9): no interval is reported
    for name in ("K", "mu"):
        assert d[name]["ci95"] is None and "poor fit" in d[name]["withheld"]
        assert d[name]["covers_truth"] is None
    assert not d["K"]["ci95_local"][0] <= d["K"]["truth"] <= d["K"]["ci95_local"][1]


# --- the profile likelihood ----------------------------------------------------------------------


class _CurvedProblem:
    """r = (y − f(θ))/σ, f_i = exp(θ_0 x_i) + θ_1 x_i: the profile in θ_0 (= ln K − ln K_REF)
    is known exactly (θ_1 enters linearly: its optimum at each θ_0 is a closed form)."""

    def __init__(self, sigma=0.1, seed=2):
        rng = np.random.default_rng(seed)
        self.x = np.linspace(0.0, 1.0, 50)
        self.sigma = sigma
        self.y = np.exp(1.0 * self.x) + 0.5 * self.x + sigma * rng.standard_normal(self.x.size)
        self.evaluations = {"residuals": 0, "jacobian": 0}

    def bounds(self):
        return np.array([-20.0, -50.0]), np.array([20.0, 50.0])

    def names(self):
        return ["K", "mu"]

    def used(self):
        return np.ones(self.x.size, bool)

    def evaluate(self, th, window_s=None, exact=False):
        self.evaluations["jacobian"] += 1
        e = np.exp(th[0] * self.x)
        r = (self.y - e - th[1] * self.x) / self.sigma
        J = -np.stack([self.x * e, self.x], axis=1) / self.sigma
        return r, J

    def exact_profile(self, t0):
        w = self.y - np.exp(t0 * self.x)
        t1 = (self.x @ w) / (self.x @ self.x)
        r = (w - t1 * self.x) / self.sigma
        return 0.5 * r @ r


def test_profile_matches_the_exact_profile_of_a_curved_model():
    """The profile's 95 % interval against the exact one (root of the closed-form profile),
    within 5 % of its half-width on each side; its points lie on the exact profile (to LM's
    stopping rule); the
    Gauss–Newton interval is the symmetric one of the covariance."""
    from scipy.optimize import brentq, least_squares

    from tbsjax.identify import coords as L
    from tbsjax.identify.analysis import profile

    prob = _CurvedProblem()
    fit = least_squares(
        lambda t: prob.evaluate(t)[0], np.array([0.5, 0.0]), jac=lambda t: prob.evaluate(t)[1]
    )
    th = fit.x
    r, J = prob.evaluate(th)
    prof = profile(prob, th, J, r, "K")
    loss = 0.5 * r @ r
    scale = max(1.0, r @ r / (r.size - 2))
    thr = 0.5 * 3.841458820694124 * scale
    assert prof.threshold == pytest.approx(thr)
    sd = np.sqrt(np.linalg.inv(J.T @ J)[0, 0] * scale)
    f = lambda t: prob.exact_profile(t) - loss - thr  # noqa: E731
    exact = (brentq(f, th[0] - 10 * sd, th[0]), brentq(f, th[0], th[0] + 10 * sd))
    got = [np.log(v / L.K_REF) for v in prof.ci95_profile]
    for g, e in zip(got, exact):
        assert abs(g - e) < 0.05 * abs(e - th[0]), (got, exact)
    for v, d in zip(prof.values, prof.delta_loss):
        # each point's LM stops once less than 0.05 in ½χ² is left to gain
        assert d == pytest.approx(prob.exact_profile(np.log(v / L.K_REF)) - loss, abs=0.05)
    gn = [np.log(v / L.K_REF) for v in prof.ci95_gauss_newton]
    assert gn == pytest.approx([th[0] - U.Z95 * sd, th[0] + U.Z95 * sd], rel=1e-9)


def test_profile_of_a_name_not_fitted_is_refused():
    from tbsjax.identify.analysis import profile

    prob = _CurvedProblem()
    r, J = prob.evaluate(np.zeros(2))
    with pytest.raises(tbsjax.InputError, match="^profile: 'r0@x' is not fitted here; fitted: K, mu"):
        profile(prob, np.zeros(2), J, r, "r0@x")


# --- experiment design -----------------------------------------------------------------------


def test_greedy_d_optimal_matches_brute_force_on_a_first_pick_and_a_pair():
    """Greedy picks the single best condition exactly (brute force over one), and for two
    picks reaches at least 90 % of the best pair's log-det gain on random information."""
    import itertools

    from tbsjax.identify.analysis import greedy

    rng = np.random.default_rng(7)
    infos = []
    for _ in range(8):
        a = rng.standard_normal((2, 2)) * rng.uniform(0.1, 3.0, size=(1, 2))
        infos.append(a @ a.T + 1e-3 * np.eye(2))
    have = np.diag([0.5, 0.01])
    one = greedy(infos, 1, "D", have)
    best_one = max(range(8), key=lambda i: np.linalg.slogdet(have + infos[i])[1])
    assert one == [best_one]
    two = greedy(infos, 2, "D", have)
    gain = lambda idx: np.linalg.slogdet(have + sum(infos[i] for i in idx))[1]  # noqa: E731
    best = max(itertools.combinations(range(8), 2), key=gain)
    assert gain(two) >= gain(best) - 0.1 * abs(gain(best) - np.linalg.slogdet(have)[1])
    a_pick = greedy(infos, 1, "A", have)
    assert a_pick == [min(range(8), key=lambda i: np.trace(np.linalg.inv(have + infos[i])))]
    assert greedy([None, infos[0]], 2) == [1]  # an excluded condition is never picked


@pytest.mark.parametrize(
    "extra, needle",
    [
        ([], "--K, --mu: the guess is needed"),
        (["--K", "2e9", "--mu", "7.83e7", "--rpm", "75:429"], "--rpm: a range must be start:stop:count"),
        (
            ["--K", "2e9", "--mu", "7.83e7", "--clearance-mm", "0.07,-0.13"],
            "--clearance-mm: must be positive",
        ),
        (["--K", "2e9", "--mu", "7.83e7", "--rpm", "1:500:300"], "--rpm: at most 200 values"),
        (["--K", "2e9", "--mu", "7.83e7", "--best", "99"], "--best: must be in [1, 16]"),
        (["--K", "2e9", "--mu", "7.83e7", "--cycles", "0.5"], "cycles: must be in [1, 50]"),
        (["--K", "2e9", "--mu", "7.83e7", "--json", "x.txt"], "--json: must be a .json path"),
    ],
)
def test_design_argument_errors_exit_2_one_line(tmp_path, monkeypatch, capsys, extra, needle):
    monkeypatch.chdir(tmp_path)
    assert main(["design", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


@pytest.mark.stress
def test_design_predicts_the_stand_ins_noise_and_the_readme_fits_interval(tmp_path):
    """A virtual record of 0.07 mm at 183 rpm gets the noise the stand-in generator gave
    data/qs_070um_183rpm (2/2/4 % of each channel's range, computed there from the
    Kvaerno5 1e-9 solve; here from the fit's model through the sensor chain) to 0.5 %;
    the predicted μ interval of the README's three conditions is within 0.7–1.4 of the
    statistical interval the README's fit achieves (docs/identify.md)."""
    from tbsjax.identify.analysis import Condition, design

    conds = [Condition(0.07, r, 2.0 if r == 75.0 else 3.0) for r in (75.0, 183.0, 300.0)]
    d = design(conds, TRUE_K, TRUE_MU, k=3)
    side = json.loads((DATA / "qs_070um_183rpm.json").read_text())["noise_std"]
    got = d.conditions[1]["noise_std"]
    for c, key in (("alpha", "alpha_rad"), ("y3_ddot", "y3_ddot_m_s2"), ("Md", "Md_Nm")):
        assert got[c] == pytest.approx(side[key], rel=5e-3)
    assert sorted(d.best["D"]["indices"]) == [0, 1, 2]
    pred = d.best["D"]["ci95_rel"]["mu"]
    # the README fit's statistical interval of μ: [7.28e7, 9.37e7] around 8.26e7 (±0.126 in ln)
    assert 0.7 < 0.5 * np.log(9.366e7 / 7.279e7) / pred < 1.4
