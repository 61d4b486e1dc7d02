"""The quasi-steady models and fit (identify.models, identify.models,
identify.fitting).

Independent references: the shipped stand-ins data/qs_* (made by identify.synth with the
fused Kvaerno5 at 1e-9, not by this code), the sensor chain run over many revolutions
(the model runs it over one, from the orbit's phases), closed-form linear algebra,
finite differences.
"""

import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import make_trace

import tbsjax
from tbsjax.identify import coords as L
from tbsjax.identify import fit
from tbsjax.identify.analysis import _uncertainty as U
from tbsjax.identify.fitting import _quasi_steady as FS
from tbsjax.identify.models import SteadyRecord
from tbsjax.identify.models import _periodic as S
from tbsjax.identify.models import _statistics as ST
from tbsjax.identify.records import SensorChain, measure, prepare, read_trace

DATA = Path(__file__).resolve().parents[1] / "data"
TRUE_K, TRUE_MU = 2.0e9, 7.83e7


# --- fast: no solves ----------------------------------------------------------------------


def test_box_edge_of_zK_flags_mu_too():
    """μ = μ_ref e^{z_D + 0.8 z_K} moves with z_K: a z_K on the box flags μ too (a rule
    that read z_D's flag twice never did)."""
    z = np.array([L.Z_LOWER[0], 0.0])  # K on its lower edge, z_D inside
    J = np.array([[1.0, 0.2], [0.1, 1.0], [0.3, 0.4]]) * 100.0
    r = np.ones(3) * 0.1
    unc = U.analyse(z, J, r)
    assert not unc.K.identifiable and "box edge" in unc.K.reason
    assert not unc.mu.identifiable and "box edge" in unc.mu.reason
    z = np.array([0.5, L.Z_UPPER[1]])  # z_D on the edge: μ only
    unc = U.analyse(z, J, r)
    assert "box edge" not in unc.K.reason and "box edge" in unc.mu.reason


def test_profiled_information_is_the_schur_complement():
    """Profiling nuisance states out: the θ block of F⁻¹ inverted (direct inverse)."""
    rng = np.random.default_rng(1)
    Jt, Js = rng.standard_normal((50, 2)), rng.standard_normal((50, 7))
    F = np.concatenate([Jt, Js], 1).T @ np.concatenate([Jt, Js], 1)
    want = np.linalg.inv(np.linalg.inv(F)[:2, :2])
    got = U.profiled_information(Jt, Js)
    np.testing.assert_allclose(got, want, rtol=1e-10)
    # states that do not see θ's directions change nothing; no states: JᵀJ
    np.testing.assert_allclose(U.profiled_information(Jt, np.zeros((50, 0))), Jt.T @ Jt)


#: the in-memory quasi-steady records of these tests (make_trace; 0.07 mm, no "start")
QS = dict(theta0=0.3, path="mem.csv")


def test_cycle_spread_separates_repeating_from_rattling():
    """A periodic signal plus white noise has spread ≈ 1 (noise only); cycles that differ
    by more than the noise have spread ≫ 1."""
    rng = np.random.default_rng(0)
    rpm = 300.0
    w = rpm * tbsjax.RPM
    t = 4.0 + np.arange(600) / 1000.0  # 3 cycles at 1 kHz
    clean = np.sin(w * t) + 0.3 * np.sin(3 * w * t)
    sd = 0.02
    rep = ST.cycle_spread(
        make_trace({"alpha": clean + sd * rng.standard_normal(t.size)}, t=t, rpm=rpm, **QS), {"alpha": sd}
    )
    assert 0.85 < rep["alpha"] < 1.25
    rattle = clean + 0.2 * np.sin(2.3 * w * t)  # not T-periodic
    rat = ST.cycle_spread(
        make_trace({"alpha": rattle + sd * rng.standard_normal(t.size)}, t=t, rpm=rpm, **QS), {"alpha": sd}
    )
    assert rat["alpha"] > 3 * ST.REPEAT_SPREAD_MAX


def test_record_chain_matches_the_sensor_chain_on_a_periodic_signal():
    """SteadyRecord.chain_apply (the orbit's phases mapped onto the record's grid, the
    filters warmed over one preceding revolution) against identify.records.measure run
    over 8 revolutions of the same periodic signal on the record's own time grid: the
    filters' periodic state agrees once the start-up transient is gone."""
    rpm = 183.0
    w = rpm * tbsjax.RPM
    T = 2 * np.pi / w
    chain = SensorChain()
    dt = 1e-3
    t = 4.0 + dt * np.arange(int(2.5 * T / dt))  # the record: 2.5 cycles
    tr = make_trace(
        {"alpha": 0 * t, "y3_ddot": 0 * t, "Md": 0 * t},
        {"alpha": 1.0, "y3_ddot": 1.0, "Md": 1.0},
        t=t,
        rpm=rpm,
        **QS,
    )
    tr.sidecar["sensors"] = chain.to_dict()
    rec = SteadyRecord(prepare(tr))

    def signal(tau):  # a T-periodic signal with sharp features, phase tau (s)
        ph = w * tau
        return np.stack([0.01 * np.sin(ph), np.exp(3 * np.cos(ph)), np.sign(np.sin(2 * ph))])

    ts = np.asarray(rec.save_ts)
    model, _ = rec.chain_apply(signal(ts))
    # reference: 8 revolutions before the record's first sample, same ADC grid
    m = chain.oversample
    n_pre = int(np.ceil(8 * T / dt))
    t_rel = dt * np.arange(-n_pre, t.size)
    offs = -dt * (m - 1 - np.arange(m)) / m
    fine = (t_rel[:, None] + offs[None, :]).reshape(-1)
    x = signal(fine)
    ref = measure(
        {"alpha": jnp.asarray(x[0]), "y3_ddot": jnp.asarray(x[1]), "Md": jnp.asarray(x[2])}, dt / m, chain
    )
    for i, c in enumerate(("alpha", "y3_ddot", "Md")):
        want = np.asarray(ref[c])[n_pre:]
        np.testing.assert_allclose(model[i], want, atol=1e-9 * np.ptp(want) + 1e-15)
    # the derivative through the chain (for the Jacobian) against central differences
    x0 = signal(ts)
    dx = np.stack([x0, np.cos(x0), np.ones_like(x0)], axis=-1)  # three directions
    _, d = rec.chain_apply(x0, dx)
    h = 1e-6
    for k in range(3):
        fd = (rec.chain_apply(x0 + h * dx[..., k])[0] - rec.chain_apply(x0 - h * dx[..., k])[0]) / (2 * h)
        np.testing.assert_allclose(d[..., k], fd, rtol=1e-6, atol=1e-8 * np.max(np.abs(fd)))


def test_record_shorter_than_a_cycle_is_refused():
    t = 4.0 + np.arange(100) / 1000.0  # 0.1 s < 0.2 s at 300 rpm
    tr = make_trace({"alpha": 0 * t}, {"alpha": 1.0}, t=t, rpm=300.0, **QS)
    with pytest.raises(tbsjax.InputError, match="less than one crank cycle"):
        SteadyRecord(prepare(tr))


# --- solves: on the shipped stand-ins (made by identify.synth, another solver) ------------


@pytest.mark.stress
def test_periodic_model_reproduces_a_record_it_did_not_make():
    """At the truth the periodic orbit through the chain leaves residuals of the stated
    noise (χ²_red ≈ 1) on data/qs_070um_183rpm (Kvaerno5 at 1e-9, 20 settling cycles);
    at K × 1.05 it does not. Its Jacobian agrees with central differences over ±0.01 in
    z on α (ÿ3's differences are dominated by the adaptive solver's jitter)."""
    tr = read_trace(DATA / "qs_070um_183rpm.csv")
    rec = SteadyRecord(prepare(tr))
    part = S.PeriodicRecordModel(rec)
    z = L.from_physical(TRUE_K, TRUE_MU)
    r, J = part.residuals_and_jacobian(z, exact=True)
    n_used = rec.prepared.mask.sum()
    assert 0.85 < r @ r / n_used < 1.2
    r5 = part.residuals(z + np.array([np.log(1.05), 0.0]))
    assert r5 @ r5 / n_used > 1.5
    h = 1e-2
    n = tr.n
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        fd = (part.residuals(z + e) - part.residuals(z - e)) / (2 * h)
        a = J[:n, k]
        assert np.linalg.norm(fd[:n] - a) <= 0.02 * np.linalg.norm(a)
    mult = np.abs(part.state.multipliers)
    assert mult.max() < 1.0


@pytest.mark.stress
def test_fit_75_183_300_rpm_finds_the_truth():
    """The must-show: jointly on the 0.07 mm stand-ins at 75, 183, 300 rpm K within 5 %,
    its 95 % interval covering the truth; μ within 20 % (interval covering) or flagged
    with a reason."""
    trs = [read_trace(DATA / f"qs_070um_{r:03d}rpm.csv") for r in (75, 183, 300)]
    res = fit(trs)
    prob = res.problem
    unc = U.analyse(res.z, res.jacobian, res.residuals)
    assert abs(res.K / TRUE_K - 1) < 0.05
    assert unc.K.ci95[0] <= TRUE_K <= unc.K.ci95[1]
    if unc.mu.identifiable:
        assert abs(res.mu / TRUE_MU - 1) < 0.20
        assert unc.mu.ci95[0] <= TRUE_MU <= unc.mu.ci95[1]
    else:
        assert unc.mu.reason
    assert res.kind == "quasi_steady" and res.optimizer == "lm"
    assert all(m["method"] == "periodic" for m in prob.methods())


def test_a_record_that_repeats_at_no_lag_is_fitted_by_statistics():
    """Cycles that differ by more than the noise after 1, 2 and 3 revolutions: statistics,
    with the spread at each lag in the reason (no solve: the model is built only)."""
    rng = np.random.default_rng(1)
    rpm = 300.0
    w = rpm * tbsjax.RPM
    t = 4.0 + np.arange(900) / 1000.0  # 4.5 cycles
    sd = 0.02
    x = np.sin(w * t) + 0.2 * np.sin(2.3 * w * t) + sd * rng.standard_normal(t.size)
    tr = make_trace({"alpha": x}, {"alpha": sd}, t=t, rpm=rpm, **QS)
    N, first, worst = FS.repeat_period(tr, {"alpha": sd}, max_period=4)
    assert N == 0 and set(worst) == {1, 2, 3} and min(worst.values()) > ST.REPEAT_SPREAD_MAX
    m = FS.quasi_steady_problem([tr], max_period=4).methods()[0]
    assert m["method"] == "statistics" and "does not repeat" in m["reason"] and "after 3" in m["reason"]


def test_a_record_that_repeats_every_two_revolutions_gets_period_two():
    """A signal of period 2T (a subharmonic) does not repeat after one revolution but does
    after two: the period-2 orbit, its phases taken modulo 2T."""
    rng = np.random.default_rng(2)
    rpm = 300.0
    w = rpm * tbsjax.RPM
    t = 4.0 + np.arange(700) / 1000.0  # 3.5 cycles
    sd = 0.02
    x = np.sin(w * t) + 0.3 * np.sin(0.5 * w * t) + sd * rng.standard_normal(t.size)
    tr = make_trace({"alpha": x}, {"alpha": sd}, t=t, rpm=rpm, **QS)
    N, first, worst = FS.repeat_period(tr, {"alpha": sd}, max_period=4)
    assert N == 2 and worst[1] > 3 * ST.REPEAT_SPREAD_MAX and worst[2] < 1.3
    rec = SteadyRecord(prepare(tr), period=2)
    T = 2 * np.pi / w
    assert float(np.max(rec.save_ts)) > 1.5 * T and float(np.max(rec.save_ts)) < 2 * T
    # every fine point's phase is its time modulo 2T (ideal chain: one point per sample)
    ph = np.asarray(rec.save_ts)[np.asarray(rec.inverse)]
    np.testing.assert_allclose(ph, np.mod(t - t[0], 2 * T), atol=1e-9 * T)


def test_the_130um_429rpm_stand_in_repeats_after_two_revolutions_and_goes_to_statistics():
    """data/qs_130um_429rpm never settled by its generator's cycle-to-cycle criterion
    (sidecar: settled false) but repeats after two revolutions; until the period-N model
    is chosen automatically it is fitted by statistics, with the reason (no solve)."""
    tr = read_trace(DATA / "qs_130um_429rpm.csv")
    std = dict(zip(("alpha", "y3_ddot", "Md"), prepare(tr).sigma))
    N, first, worst = FS.repeat_period(tr, std, max_period=4)
    assert N == 2 and worst[1] > 2 * ST.REPEAT_SPREAD_MAX and worst[2] < 1.2
    m = FS.quasi_steady_problem([tr]).methods()[0]
    assert m["method"] == "statistics" and "does not repeat" in m["reason"]
    part = FS.quasi_steady_problem([tr], max_period=4).models[0]
    assert part.method == "periodic" and part.N == 2 and "every 2 revolutions" in part.reason


@pytest.mark.stress
def test_period_two_model_follows_the_record_at_the_truth():
    """data/qs_130um_429rpm repeats after two revolutions, not one. Its period-2 model
    (first orbit by two shooting segments, branch chosen by χ²) at the generator's truth
    reproduces the record made by the generator's own solver (Kvaerno5 1e-9) to its
    noise; the wrong branch, or a period-1 orbit, would leave χ²/n ≈ 35."""
    tr = read_trace(DATA / "qs_130um_429rpm.csv")
    model = FS.quasi_steady_problem([tr], max_period=2).models[0]
    assert model.method == "periodic" and model.N == 2
    z = np.asarray(L.from_physical(2e9, 7.83e7), float)
    r = model.residuals(z)
    used = model.used()
    assert np.isfinite(r).all()
    assert np.sum(r[used] ** 2) / used.sum() < 1.3
    assert model.state is not None and model.accepts(model.state.multipliers)
    assert np.max(np.abs(model.state.multipliers)) > 1.0  # the orbit is unstable here


def test_scan_minimum_is_refined_at_the_vertex_between_its_neighbours():
    """`refined_minimum` against a closed form: costs exp(q(z_K)) with q a parabola (the
    dip in ln(cost)) give q's vertex exactly, in any order of the points; the best point
    at an end of the scan, a neighbour whose solve failed or a concave triple give none."""
    q = lambda z: 8.0 + 3.0 * (z + 2.3) ** 2  # noqa: E731
    pts = [(z, 0.4, math.exp(q(z))) for z in (0.0, -1.0, -2.0, -3.0, -4.0)]
    assert FS.refined_minimum(pts) == pytest.approx(-2.3, abs=1e-12)
    assert FS.refined_minimum(pts[::-1] + [(-2.3, 0.4, math.exp(q(-2.3)))]) is None  # at it
    assert FS.refined_minimum(pts[:3]) is None  # the best point (-2) is the scan's end
    failed = [(z, w, c if z != -3.0 else math.nan) for z, w, c in pts]
    assert FS.refined_minimum(failed) is None  # no parabola across a failed solve
    # unequal neighbours: the vertex leans to the lower one, -1 − ½ (y₀ − y₋₂)/(y₀ + y₋₂)
    uneven = [(0.0, 0, 2.0), (-1.0, 0, 1.0), (-2.0, 0, 1.5), (-3.0, 0, 1.6)]
    lean = 0.5 * (math.log(2.0) - math.log(1.5)) / (math.log(2.0) + math.log(1.5))
    assert FS.refined_minimum(uneven) == pytest.approx(-1.0 - lean, abs=1e-12)
    assert FS.refined_minimum([(0.0, 0, 1.0), (-1.0, 0, 2.0), (-2.0, 0, 3.0)]) is None
