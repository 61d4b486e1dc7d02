"""The fit, its covariance and the identifiability flag on a short, cheap configuration.

One trace: 0.07 mm at 183 rpm, the first 30 ms at 1 kHz (30 samples, 120 model
points). All tests share one compiled residual-and-Jacobian function (module
fixture). The synthetic "measurement" is made with that same model (inverse crime on
purpose: these tests are about the optimizer and the statistics; the shipped data
use a 1000× tighter solver, see docs/identify.md)."""

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import make_trace

import tbsjax
from tbsjax.identify import coords as L
from tbsjax.identify import fit
from tbsjax.identify.analysis import _uncertainty as U
from tbsjax.identify.fitting import _optimize as O
from tbsjax.identify.fitting import _start as S
from tbsjax.identify.fitting import runup_problem
from tbsjax.identify.models import CompiledRunup, RunupRecordModel
from tbsjax.identify.records import MeasuredTrace, estimate_noise, prepare

K_TRUE, MU_TRUE = 2.0e9, 7.83e7
N = 30
RPM = 183.0
#: the run-up record of these tests (make_trace: 0.07 mm unless given, 1 kHz from 1 ms)
RUNUP = dict(rpm=RPM, start="paper §5")


@pytest.fixture(scope="module")
def model():
    return CompiledRunup()


def _clean(model, K, mu, clearance_mm=0.07):
    """Noise-free model channels (3, N) from the compiled residuals (measured = 0, σ = 1)."""
    zeros = {c: np.zeros(N) for c in ("alpha", "y3_ddot", "Md")}
    tr = make_trace(zeros, {"alpha": 1.0, "y3_ddot": 1.0, "Md": 1.0}, clearance_mm=clearance_mm, **RUNUP)
    d = RunupRecordModel(prepare(tr), model=model)
    r, _ = d.residuals_and_jacobian(L.from_physical(K, mu))
    return -r.reshape(3, N)


def _noisy(clean, seed, frac=(0.02, 0.02, 0.04)):
    rng = np.random.default_rng(seed)
    std = {c: f * np.ptp(clean[i]) for i, (c, f) in enumerate(zip(("alpha", "y3_ddot", "Md"), frac))}
    ch = {c: clean[i] + std[c] * rng.standard_normal(N) for i, c in enumerate(std)}
    return ch, std


@pytest.fixture(scope="module")
def truth_trace(model):
    clean = _clean(model, K_TRUE, MU_TRUE)
    ch, std = _noisy(clean, seed=3)
    return make_trace(ch, std, **RUNUP)


@pytest.mark.parametrize("optimizer", ["lm", "lbfgs"])
def test_fit_recovers_truth_from_moderate_offset(model, truth_trace, optimizer):
    # start 25% too stiff and with 40% less damping; windows 10, 20 ms, then all 30 ms
    res = fit(
        [truth_trace],
        starts=[(1.25 * K_TRUE, 0.6 * MU_TRUE)],
        windows_s=(0.01, 0.02),
        model=model,
        max_iter=25,
        lattice=False,
        optimizer=optimizer,
    )
    assert res.optimizer == optimizer
    if optimizer == "lbfgs":
        # optax's zoom line search asks for value and gradient at every trial: r+J solves only
        assert res.evaluations["residuals"] == 0 and res.evaluations["jacobian"] > res.iterations
    unc = U.analyse(res.z, res.jacobian, res.residuals)
    assert res.K == pytest.approx(K_TRUE, rel=0.05)
    assert res.mu == pytest.approx(MU_TRUE, rel=0.10)
    # the estimate agrees with the truth within its own 95% interval (this seed)
    assert unc.K.ci95[0] < K_TRUE < unc.K.ci95[1]
    assert unc.mu.ci95[0] < MU_TRUE < unc.mu.ci95[1]
    assert unc.K.identifiable and unc.mu.identifiable
    # a noise-consistent fit: reduced chi² near 1 (3N − 2 = 88 dof: sd 0.15)
    assert 0.6 < unc.chi2_reduced < 1.5
    assert res.iterations < 60 and res.converged


def test_lbfgs_gradient_is_jacobian_transpose_residual(model, truth_trace):
    # the optax objective's reverse-mode gradient (custom_vjp over the host callback) must be
    # the forward-mode Jᵀr, and agree with central differences of ½Σr² along each coordinate
    import jax

    problem = runup_problem([truth_trace], model=model)
    z = L.from_physical(1.1 * K_TRUE, 0.9 * MU_TRUE)
    with O.HostObjective(problem, None) as host:
        value, grad = jax.value_and_grad(O.objective)(jax.numpy.asarray(z), host.handle)
    r, _ = problem.evaluate(z)
    assert float(value) == pytest.approx(0.5 * r @ r, rel=1e-12)
    # (no comparison with J.T @ r here: the custom_vjp returns that product by construction;
    # the independent check is the finite differences below)
    # FD step 0.01 in z: smaller steps see the adaptive solve's step-size jitter (at 1e-3 the
    # quotients scatter by ~10%, at 1e-4 by 15–500%); at 0.01 they agree with Jᵀr to 1.5/5%
    h = 1e-2
    fd = [
        (O.cost(problem.residuals(z + h * e)) - O.cost(problem.residuals(z - h * e))) / (2 * h)
        for e in np.eye(2)
    ]
    np.testing.assert_allclose(np.asarray(grad), fd, rtol=0.15)


def test_unknown_optimizer_is_input_error(truth_trace, model):
    with pytest.raises(tbsjax.InputError, match="optimizer: must be one of lbfgs, lm"):
        fit([truth_trace], model=model, optimizer="adam", lattice=False)


def test_covariance_matches_finite_difference_hessian(model, truth_trace):
    res = fit(
        [truth_trace], starts=[(K_TRUE, MU_TRUE)], windows_s=(), model=model, max_iter=20, lattice=False
    )
    problem = res.problem
    z0 = res.z
    cost = lambda z: O.cost(problem.evaluate(z)[0])  # noqa: E731
    # Hessian of ½Σr² by central differences at ~1 sd of each coordinate
    cov_gn = np.linalg.inv(res.jacobian.T @ res.jacobian)
    h = np.sqrt(np.diag(cov_gn))
    H = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * h[i], np.eye(2)[j] * h[j]
            H[i, j] = (cost(z0 + ei + ej) - cost(z0 + ei - ej) - cost(z0 - ei + ej) + cost(z0 - ei - ej)) / (
                4 * h[i] * h[j]
            )
    cov_fd = np.linalg.inv(H)
    # Gauss–Newton drops Σ r ∇²r (small at a noise-level optimum): agree to 25%
    np.testing.assert_allclose(np.sqrt(np.diag(cov_fd)), np.sqrt(np.diag(cov_gn)), rtol=0.25)


def test_covariance_linear_model_closed_form():
    # r = (y − A z)/σ with σ = 1: Cov(ẑ) = (AᵀA)⁻¹ exactly and 95% intervals cover ~95%
    rng = np.random.default_rng(0)
    A = rng.standard_normal((200, 2)) * [3.0, 0.5] + [0.0, 1.0]
    cov, chi2, scale, cond = U.covariance(-A, rng.standard_normal(200))
    np.testing.assert_allclose(cov / scale, np.linalg.inv(A.T @ A), rtol=1e-10)
    hits = 0
    z_true = np.array([0.3, -0.2])
    for seed in range(400):
        y = A @ z_true + np.random.default_rng(seed).standard_normal(200)
        z_hat = np.linalg.lstsq(A, y, rcond=None)[0]
        c, _, _, _ = U.covariance(-A, y - A @ z_hat)
        hits += abs(z_hat[0] - z_true[0]) < U.Z95 * math.sqrt(c[0, 0])
    assert 0.92 < hits / 400 < 0.99  # max(1, χ²) keeps it at or a bit above 95%


def test_paper_mu_flagged_not_identifiable(model):
    clean = _clean(model, 1.0e9, 2.0)
    ch, std = _noisy(clean, seed=5)
    tr = make_trace(ch, std, **RUNUP)
    problem = runup_problem([tr], model=model)
    z = L.from_physical(1.0e9, 2.0)
    r, J = problem.evaluate(z)
    unc = U.analyse(z, J, r)
    assert not unc.mu.identifiable
    assert "damping force" in unc.mu.reason and "cannot see it" in unc.mu.reason
    assert unc.mu.ci95[1] > 1e3 * unc.mu.ci95[0]  # a factor above 1e3, or saturated to (0, inf)
    assert unc.K.identifiable  # stiffness is still seen: the impacts are elastic
    assert U.damping_force(1.0e9, 2.0) < 1e-6


def test_hertz_start_and_restitution_start():
    # K = 4/3 E* sqrt(Re): steel ball 8 mm in an 8.32 mm groove
    e_star = 210e9 / (2 * (1 - 0.3**2))
    re = math.sqrt(1 / (1 / 8e-3 - 1 / 8.32e-3) * 8e-3)
    assert S.hertz_stiffness() == pytest.approx(4 / 3 * e_star * math.sqrt(re), rel=1e-12)
    assert 1e10 < S.hertz_stiffness() < 1e11
    K0, mu0 = S.physics_start()
    assert K0 == S.hertz_stiffness()
    from tbsjax.model import restitution

    e = float(restitution(tbsjax.Params(K=K0, mu=mu0)))
    assert e == pytest.approx(S.START_RESTITUTION, abs=0.02)


def test_noise_estimate_from_second_differences():
    # smooth signal + white noise of known std: the MAD of Δ² recovers σ (√6 σ for Δ²)
    t = np.linspace(0, 1, 4000)
    rng = np.random.default_rng(7)
    ch = {
        "alpha": 1e-3 * np.sin(6 * t) + 2e-5 * rng.standard_normal(t.size),
        "y3_ddot": 5 * np.cos(4 * t) + 0.3 * rng.standard_normal(t.size),
        "Md": 0.2 * t + 0.01 * rng.standard_normal(t.size),
    }
    tr = MeasuredTrace(path=Path("x.csv"), t=t, theta1=t, channels=ch, clearance_mm=0.07, rpm=75.0)
    est = estimate_noise(tr)
    assert est["alpha"] == pytest.approx(2e-5, rel=0.05)
    assert est["y3_ddot"] == pytest.approx(0.3, rel=0.05)
    assert est["Md"] == pytest.approx(0.01, rel=0.05)
