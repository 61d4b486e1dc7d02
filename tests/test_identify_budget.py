"""The error budget and the information shares (identify.analysis), against independent
computations: the solver shift against the exact refit of a linear model, the shares
against finite differences of the coordinates, the widening on a run-up whose noise is
far below the solver's error (truth from a 1e5× tighter solve), and the statistics rule
on the shipped rattling stand-in."""

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import make_trace

from tbsjax import SolverConfig
from tbsjax.identify import coords as C
from tbsjax.identify import fit
from tbsjax.identify.analysis import _assess as B
from tbsjax.identify.analysis import _uncertainty as U
from tbsjax.identify.models import CompiledRunup, ModelConfig, RunupRecordModel
from tbsjax.identify.records import prepare, read_trace

K_TRUE, MU_TRUE = 2.0e9, 7.83e7
DATA = Path(__file__).resolve().parents[1] / "data"


class _Block:
    """A stand-in record model: only what the shares need (its rows and method)."""

    def __init__(self, n, method, label):
        self._n, self.method = n, method
        self.record = SimpleNamespace(label=label)

    def used(self):
        return np.ones(self._n, bool)


def test_solver_shift_is_the_exact_refit_of_a_linear_model():
    # r(z) = J z − y is linear: the least-squares optimum moves exactly by the shift
    rng = np.random.default_rng(0)
    J = rng.standard_normal((40, 2))
    y = rng.standard_normal(40)
    dr = 1e-3 * rng.standard_normal(40)
    z0 = np.linalg.lstsq(J, y, rcond=None)[0]
    z1 = np.linalg.lstsq(J, y - dr, rcond=None)[0]  # r + Δr = J z − (y − Δr)
    np.testing.assert_allclose(B.solver_shift(J, dr), z1 - z0, rtol=1e-10, atol=1e-15)


def test_information_shares_against_finite_differences_in_ln_k_and_ln_mu():
    rng = np.random.default_rng(1)
    sizes, methods = (30, 5, 12), ("periodic", "statistics", "periodic")
    J = rng.standard_normal((sum(sizes), 2)) * np.array([1.0, 0.01])
    problem = SimpleNamespace(
        models=[_Block(n, m, f"rec{k}") for k, (n, m) in enumerate(zip(sizes, methods))]
    )
    shares = B.information_shares(problem, J)
    # ∂r/∂ln K and ∂r/∂ln μ of r(z) = J z by differences of the coordinates themselves
    h = 1e-6
    z0 = C.from_physical(K_TRUE, MU_TRUE)
    dK = (C.from_physical(K_TRUE * math.exp(h), MU_TRUE) - z0) / h
    dmu = (C.from_physical(K_TRUE, MU_TRUE * math.exp(h)) - z0) / h
    cols = np.stack([J @ dK, J @ dmu], axis=1)
    edges = np.cumsum((0, *sizes))
    for k, d in enumerate(shares):
        own = np.sum(cols[edges[k] : edges[k + 1]] ** 2, axis=0) / np.sum(cols**2, axis=0)
        assert d["record"] == f"rec{k}" and d["method"] == methods[k]
        assert d["K"] == pytest.approx(own[0], rel=1e-6)
        assert d["mu"] == pytest.approx(own[1], rel=1e-6)
    assert sum(d["K"] for d in shares) == pytest.approx(1.0, rel=1e-12)
    assert sum(d["mu"] for d in shares) == pytest.approx(1.0, rel=1e-12)


def _analysed(sd=(0.01, 0.02)):
    J = np.diag(1.0 / np.asarray(sd)) @ np.linalg.inv(C.LOG_JACOBIAN).T  # F_log = diag(1/sd²)
    J = np.vstack([J, np.zeros((48, 2))])
    r = np.random.default_rng(2).standard_normal(50) * 0.9
    return U.analyse(C.from_physical(K_TRUE, MU_TRUE), J, r)


def test_widen_adds_the_solver_error_in_quadrature_and_says_so():
    unc = _analysed()
    sd0 = (unc.K.sd_log, unc.mu.sd_log)
    # an error of 3 sd in ln μ, 0.1 sd in ln K: only μ is widened
    e_log = np.array([0.1 * sd0[0], 3.0 * sd0[1]])
    err = B.SolverError(np.linalg.solve(C.LOG_JACOBIAN, e_log) * (1 - B.TIGHTER), B.TIGHTER, 1e-6, [])
    B.widen(unc, err)
    assert unc.K.solver_error_rel == pytest.approx(e_log[0], rel=1e-9)
    assert unc.mu.solver_error_rel == pytest.approx(e_log[1], rel=1e-9)
    assert not unc.K.widened and unc.K.sd_log == sd0[0]
    assert "solver's own error" in unc.mu.widened and "rtol 1e-06" in unc.mu.widened
    assert unc.mu.sd_log == pytest.approx(math.hypot(sd0[1], e_log[1]), rel=1e-12)
    lo, hi = unc.mu.ci95
    assert math.log(hi / lo) == pytest.approx(2 * U.Z95 * math.hypot(sd0[1], e_log[1]), rel=1e-9)
    d = unc.mu.to_dict(MU_TRUE)
    assert d["solver_error_rel"] == unc.mu.solver_error_rel and d["widened"] == unc.mu.widened
    # the covariance carries it too (ln μ variance grew by e²)
    assert unc.cov_log[1, 1] == pytest.approx(sd0[1] ** 2 + e_log[1] ** 2, rel=1e-9)


def test_an_estimate_short_of_the_optimum_is_widened_by_its_distance_to_it():
    """A linear model, the estimate 3 sd short of the optimum in ln μ (LM's rule stops
    once the decrease left is below the loss's jitter): the interval around the
    estimate misses the optimum; widened by `distance_z` (the re-solved model's
    Gauss–Newton step, its solver error added) it holds it, and the optimizer's part
    is reported beside the solver's."""
    sd = (0.01, 0.05)
    J = np.diag(1.0 / np.asarray(sd)) @ C.LOG_JACOBIAN  # ∂r/∂z = ∂r/∂ln θ · ∂ln θ/∂z
    J = np.vstack([J, np.zeros((48, 2))])
    z_opt = C.from_physical(K_TRUE, MU_TRUE)
    noise = np.random.default_rng(3).standard_normal(50) * 0.9
    noise[:2] = 0.0  # the optimum of ½‖J(z − z_opt) + noise‖² is z_opt itself
    z_est = z_opt + np.linalg.solve(C.LOG_JACOBIAN, [0.0, 3.0 * sd[1]])  # 3 sd off in ln μ
    r_fit = J @ (z_est - z_opt) + noise
    dr = np.zeros(50)
    dr[1] = 0.3  # the re-solve moves the μ row a little: a solver error of 0.3 sd
    shift = B.solver_shift(J, dr)
    to_opt = -np.linalg.lstsq(J, r_fit + dr, rcond=None)[0]
    err = B.SolverError(shift, B.TIGHTER, 1e-7, [], J, B.TIGHTER, np.ones(2, bool), to_opt)
    # the re-solved model's optimum, exactly: z_opt moved by the shift
    np.testing.assert_allclose(z_est + to_opt, z_opt + shift, rtol=0, atol=1e-12)
    unc = U.analyse(z_est, J, r_fit)
    assert unc.mu.sd_log == pytest.approx(sd[1] * math.sqrt(unc.scale), rel=1e-9)
    lo, hi = unc.mu.ci95
    assert not lo <= MU_TRUE <= hi  # 3 sd off: the bare interval misses the optimum
    B.widen(unc, err)
    d_log = C.LOG_JACOBIAN @ err.distance_z
    assert unc.mu.solver_error_rel == pytest.approx(abs((C.LOG_JACOBIAN @ err.error_z)[1]), rel=1e-9)
    assert unc.mu.optimizer_error_rel == pytest.approx(abs(d_log[1]) - unc.mu.solver_error_rel, rel=1e-6)
    assert unc.mu.optimizer_error_rel == pytest.approx(3.0 * sd[1], rel=0.01)
    lo, hi = unc.mu.ci95
    assert lo <= MU_TRUE <= hi and "optimizer's step left" in unc.mu.widened
    assert not unc.K.widened  # K sits at its optimum


def test_a_parameter_resting_on_cycle_statistics_is_not_identifiable():
    unc = _analysed()
    assert unc.mu.identifiable and unc.K.identifiable
    shares = [
        {"record": "a", "method": "periodic", "K": 0.999, "mu": 0.5},
        {"record": "b", "method": "statistics", "K": 0.001, "mu": 0.5},
    ]
    B.flag_statistics(unc, shares)
    assert unc.K.identifiable  # 0.1 % of K's information: below STATISTICS_SHARE_MAX
    assert not unc.mu.identifiable and "cycle statistics of b" in unc.mu.reason


# -- a run-up whose noise is far below the solver's error --------------------------------

N = 30
RPM = 183.0
# 3e-4: the solver's error in μ (1.2 %) is 20× the noise-limited sd (0.06 %), so the bare
# interval misses the truth by construction, not by the draw (at 1e-4 the two are equal)
LOOSE = SolverConfig(name="Tsit5", rtol=3e-4, atol=3e-4, max_steps=200_000)
TIGHT = SolverConfig(name="Tsit5", rtol=1e-10, atol=1e-10, max_steps=2_000_000)


#: the run-up record of these tests (make_trace's other defaults: 0.07 mm, 1 kHz from 1 ms)
RECORD = dict(rpm=RPM, start="paper §5", path="synthetic_budget.csv")


@pytest.mark.stress  # a 1e-10 reference solve and a fit: 17 s of the default run's busiest process
def test_runup_interval_below_the_solver_error_is_widened_and_holds():
    # truth channels from a solve 1e6× tighter than the fit's; noise 1e-6 of each range
    ones = {"alpha": 1.0, "y3_ddot": 1.0, "Md": 1.0}
    zeros = {c: np.zeros(N) for c in ones}
    truth_model = RunupRecordModel(
        prepare(make_trace(zeros, ones, **RECORD)), model=CompiledRunup(ModelConfig(solver=TIGHT))
    )
    clean = -truth_model.residuals(C.from_physical(K_TRUE, MU_TRUE)).reshape(3, N)
    std = {c: 1e-6 * float(np.ptp(clean[i])) for i, c in enumerate(ones)}
    rng = np.random.default_rng(5)
    trace = make_trace(
        {c: clean[i] + std[c] * rng.standard_normal(N) for i, c in enumerate(ones)}, std, **RECORD
    )
    loose = CompiledRunup(ModelConfig(solver=LOOSE))
    # a start inside the loose model's basin: at rtol 3e-4 its loss is rugged, and from
    # (1.1, 0.8) × the truth LM stopped on one CPU at μ 0.78 × the truth, a stationary
    # point of the discrete solve 20× above the loss near the truth (and flagged a poor fit)
    res = fit(
        [trace],
        starts=[(1.02 * K_TRUE, 0.97 * MU_TRUE)],
        windows_s=(),
        model=loose,
        lattice=False,
        max_iter=30,
    )
    bare = U.analyse(res.z, res.jacobian, res.residuals)
    unc = B.assess(res)
    # the noise-limited interval alone excludes the truth (the solver's error dominates) ...
    assert not bare.mu.ci95[0] <= MU_TRUE <= bare.mu.ci95[1]
    # ... the reported one holds it, and says why it is wider
    assert unc.mu.ci95[0] <= MU_TRUE <= unc.mu.ci95[1]
    assert unc.K.ci95[0] <= K_TRUE <= unc.K.ci95[1]
    assert "solver's own error" in unc.mu.widened
    assert unc.mu.solver_error_rel > 3 * bare.mu.sd_log
    # the loose model misses the traces by its own error, 1e3 noise sd: a poor fit, whose
    # intervals are computed (above) but withheld from the report
    assert unc.chi2_reduced > 1e4 and "poor fit" in unc.mu.withheld
    assert unc.information_shares[0]["mu"] == pytest.approx(1.0)


# -- the shipped rattling stand-in ---------------------------------------------------------


def test_shipped_rattling_record_is_never_reported_identifiable_by_cycle_statistics():
    from tbsjax.identify.fitting import quasi_steady_problem

    # the 0.07 mm 429 rpm stand-in repeats, but the model has no stable period-1 orbit
    # near the truth, so a fit falls back to the statistics of its cycles
    tr = read_trace(DATA / "qs_070um_429rpm.csv")
    problem = quasi_steady_problem([tr], force_method="statistics")
    assert [m.method for m in problem.models] == ["statistics"]
    z = C.from_physical(tr.truth["K"], tr.truth["mu"])
    r, J = problem.evaluate(z, exact=True)
    used = problem.used()
    res = SimpleNamespace(z=z, jacobian=J[used], residuals=r[used], problem=problem, converged=True)
    unc = B.assess(res, budget=False)
    assert unc.information_shares[0]["method"] == "statistics"
    for est in (unc.K, unc.mu):
        assert not est.identifiable and "cycle statistics" in est.reason


def test_interval_coverage_of_a_linear_gaussian_model_where_the_truth_is_known():
    """r(z) = (y − X z)/σ with known z_true and Gaussian noise: over 400 noise draws the
    exact least-squares estimate's 95 % intervals (analyse, then widen with a zero solver
    error) cover each parameter's truth 95 % of the time (binomial sd 1.1 %)."""
    rng = np.random.default_rng(7)
    z_true = C.from_physical(K_TRUE, MU_TRUE)
    X = rng.standard_normal((60, 2)) * np.array([0.05, 0.02]) * 60  # sd of ln K, ln μ ~ few %
    covered = np.zeros(2)
    draws = 400
    for _ in range(draws):
        y = X @ z_true + rng.standard_normal(60)
        z = np.linalg.lstsq(X, y, rcond=None)[0]
        unc = U.analyse(z, -X, y - X @ z)
        B.widen(unc, B.SolverError(np.zeros(2), B.TIGHTER, 1e-7, []))
        covered += [unc.K.ci95[0] <= K_TRUE <= unc.K.ci95[1], unc.mu.ci95[0] <= MU_TRUE <= unc.mu.ci95[1]]
        assert not unc.K.widened and unc.K.solver_error_rel == 0.0
    frac = covered / draws
    assert np.all((frac > 0.92) & (frac < 0.99)), frac
