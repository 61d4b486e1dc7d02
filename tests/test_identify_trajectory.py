"""A record's own motion: nodes read from the data, and Bock's constrained Gauss–Newton step.

Independent references: a dense constrained least-squares solve by scipy's null-space
basis (the step the condensed and the KKT forms must both give), the linearised gaps
written out, and a closed-form α(t) passed through the integrating ADC and the eddy pair
by hand (what the nodes must recover within the noise).
"""

import math

import numpy as np
import pytest
from conftest import make_trace

from tbsjax import Params
from tbsjax.identify.models._nodes import nodes_from_data
from tbsjax.identify.models._trajectory import condensed_step, constrained_step


def _problem(M=6, R=7, q=3, p=2, growth=1.6, seed=0):
    rng = np.random.default_rng(seed)
    r = rng.standard_normal((M, R))
    D = rng.standard_normal((M, R, q))
    E = rng.standard_normal((M, R, p))
    c = 0.3 * rng.standard_normal((M - 1, q))
    G = np.stack([growth * np.linalg.qr(rng.standard_normal((q, q)))[0] for _ in range(M - 1)])
    P = 0.5 * rng.standard_normal((M - 1, q, p))
    return r, D, E, c, G, P


def _dense(r, D, E, c, G, P):
    """min ‖r + J x‖ s.t. C x = −c by a particular solution plus scipy's null-space basis."""
    from scipy.linalg import null_space

    M, R, q = D.shape
    p = E.shape[2]
    n = p + M * q
    J = np.zeros((M * R, n))
    C = np.zeros(((M - 1) * q, n))
    for j in range(M):
        J[j * R : (j + 1) * R, :p] = E[j]
        J[j * R : (j + 1) * R, p + j * q : p + (j + 1) * q] = D[j]
    for j in range(M - 1):
        C[j * q : (j + 1) * q, :p] = P[j]
        C[j * q : (j + 1) * q, p + j * q : p + (j + 1) * q] = G[j]
        C[j * q : (j + 1) * q, p + (j + 1) * q : p + (j + 2) * q] = -np.eye(q)
    x_p = np.linalg.lstsq(C, -c.reshape(-1), rcond=None)[0]
    N = null_space(C)
    y = np.linalg.lstsq(J @ N, -(r.reshape(-1) + J @ x_p), rcond=None)[0]
    x = x_p + N @ y
    return x[:p], x[p:].reshape(M, q), J, C


def _gaps_after(step, c, G, P):
    dz, du = step
    return np.stack([c[j] + G[j] @ du[j] + P[j] @ dz - du[j + 1] for j in range(len(c))])


def test_condensed_and_kkt_steps_equal_the_dense_constrained_gauss_newton_step():
    prob = _problem()
    dz_ref, du_ref, _, _ = _dense(*prob)
    dz, du, _, _ = condensed_step(*prob)
    assert dz == pytest.approx(dz_ref, abs=1e-9) and du == pytest.approx(du_ref, abs=1e-9)
    dz2, du2 = constrained_step(*prob)
    assert dz2 == pytest.approx(dz_ref, abs=1e-9) and du2 == pytest.approx(du_ref, abs=1e-9)
    # each step closes every linearised gap
    r, D, E, c, G, P = prob
    assert np.abs(_gaps_after((dz, du), c, G, P)).max() < 1e-10
    assert np.abs(_gaps_after((dz2, du2), c, G, P)).max() < 1e-10


def test_the_step_without_its_continuity_constraints_is_another_step():
    """Dropping the constraints (each segment's own Gauss–Newton step, the nodes apart) leaves
    the gaps open and moves K and μ elsewhere: a step that forgot continuity fails here."""
    r, D, E, c, G, P = _problem(seed=3)
    dz_ref, du_ref, J, _ = _dense(r, D, E, c, G, P)
    x = np.linalg.lstsq(J, -r.reshape(-1), rcond=None)[0]
    dz_free, du_free = x[:2], x[2:].reshape(du_ref.shape)
    assert np.abs(_gaps_after((dz_free, du_free), c, G, P)).max() > 0.1
    assert np.abs(dz_free - dz_ref).max() > 0.05
    # a gap left out of the condensing recursion (a_{j+1} = G_j a_j only) is caught too
    dz0, _, _, _ = condensed_step(r, D, E, np.zeros_like(c), G, P)
    assert np.abs(dz0 - dz_ref).max() > 0.05


def test_a_relaxed_step_closes_its_share_of_each_gap():
    r, D, E, c, G, P = _problem(seed=5)
    for close in (0.0, 0.3):
        dz, du = constrained_step(r, D, E, c, G, P, close=close)
        assert _gaps_after((dz, du), c, G, P) == pytest.approx((1.0 - close) * c, abs=1e-10)


RATE_HZ, M_ADC = 1000.0, 4


def _alpha_record(sigma, seed=1, n=240):
    """α(t) = a sin(2π f t) + b, read as the integrating ADC's mean of sin α over each sample
    (4 points), plus white noise: a record whose α the nodes must recover."""
    rng = np.random.default_rng(seed)
    a, b, f = 1.2e-3, 2e-4, 20.0
    dt = 1.0 / RATE_HZ
    t = np.arange(1, n + 1) * dt
    alpha = lambda s: a * np.sin(2 * np.pi * f * s) + b  # noqa: E731
    alpha_dot = lambda s: a * 2 * np.pi * f * np.cos(2 * np.pi * f * s)  # noqa: E731
    pts = t[:, None] - dt * (M_ADC - 1 - np.arange(M_ADC))[None, :] / M_ADC
    meas = np.sin(alpha(pts)).mean(axis=1) + sigma * rng.standard_normal(n)
    tr = make_trace({"alpha": meas}, {"alpha": sigma}, t=t, rpm=429.0, clearance_mm=0.13, theta0=0.4)
    tr.sidecar["sensors"] = {"oversample": M_ADC, "alpha_from_eddy": True}
    return tr, alpha, alpha_dot


def test_nodes_from_the_data_recover_alpha_within_its_noise_and_theta2_from_the_constraint():
    sigma = 2e-5
    tr, alpha, alpha_dot = _alpha_record(sigma)
    p = Params.from_rig(clearance_mm=0.13, rpm=429.0)
    idx = np.arange(10, 230, 7)
    nodes = nodes_from_data(tr, p, idx)
    err = nodes[:, 1] - alpha(tr.t[idx])
    assert np.sqrt(np.mean(err**2)) < sigma  # within its noise (the polynomial averages it down)
    rate_err = nodes[:, 4] - alpha_dot(tr.t[idx])
    assert np.sqrt(np.mean(rate_err**2)) < 0.1 * 1.2e-3 * 2 * np.pi * 20.0
    # θ2 from the tripod-centre constraint, written out
    omega = 429.0 * 2 * np.pi / 60
    th1 = 0.4 + omega * tr.t[idx]
    th2 = np.arcsin((p.l1 * np.sin(th1) + p.l3 * np.sin(nodes[:, 1])) / p.l2)
    assert nodes[:, 0] == pytest.approx(th2, abs=1e-9)
    assert np.all(nodes[:, [2, 5]] == 0.0)  # the groove's turn: given (0)
    # a node read one sample off misses α by more than the noise: the time base is tested
    shifted = nodes_from_data(tr, p, idx + 1)
    err1 = shifted[:, 1] - alpha(tr.t[idx])
    assert np.sqrt(np.mean(err1**2)) > 3 * sigma


def test_nodes_between_samples_and_before_the_first():
    """A node at a fractional position (τ = t_0 + x·Δ) reads α there; at −1 (where the first
    ADC window opens) it extrapolates by the polynomial."""
    sigma = 1e-6
    tr, alpha, _ = _alpha_record(sigma, seed=2)
    p = Params.from_rig(clearance_mm=0.13, rpm=429.0)
    pos = np.array([-1.0, 20.5, 99.25])
    nodes = nodes_from_data(tr, p, pos)
    t_node = tr.t[0] + pos * (1.0 / RATE_HZ)
    # the quadratic one sample past its window (−1) is off by its curvature's error: ≤ 1.5e-5
    # here, under the stand-ins' α noise (2e-5); inside, the noise's
    assert nodes[:, 1] == pytest.approx(alpha(t_node), abs=1.5e-5)
    assert nodes[1:, 1] == pytest.approx(alpha(t_node[1:]), abs=3e-6)
    assert not math.isnan(nodes[0, 3])
