"""The claim computations of the paper study (tbsjax.studies), each against an independent answer:
synthetic signals with a known lead / extent / trend, hand statics for the load line,
finite differences for the change-angle gradients and for α̈, and the clearance bound
on the tilt of a shaft lying across its bearing stations."""

import math

import numpy as np
import pytest

import tbsjax
from tbsjax.studies import loads, metrics, runs

ANG = np.arange(1440) * 0.25  # deg, uniform over one cycle
TH = np.radians(ANG)


# --- pure metrics on synthetic signals -------------------------------------------------------


def test_crossings_of_a_sine_at_half():
    got = loads.crossings_deg(ANG, np.sin(TH), 0.5)
    assert got == pytest.approx([30.0, 150.0], abs=0.01)


def test_phase_lead_of_a_shifted_waveform():
    # cos(θ + 10°) peaks at θ = −10°: 10° earlier than cos θ, i.e. it leads by 10°
    ref = 0.3 * np.cos(TH) + 0.05 * np.cos(2 * TH)
    sig = 0.3 * np.cos(TH + math.radians(10)) + 0.05 * np.cos(2 * (TH + math.radians(10)))
    assert metrics.harmonic_phase_lead_deg(sig, ref) == pytest.approx(10.0, abs=1e-9)
    assert metrics.harmonic_phase_lead_deg(ref, sig) == pytest.approx(-10.0, abs=1e-9)
    lead, corr = metrics.xcorr_lead_deg(sig, ref)
    assert lead == pytest.approx(10.0, abs=0.25)
    assert corr == pytest.approx(1.0, abs=1e-6)


def test_lowpass_keeps_low_harmonics_only():
    x = 1.0 + np.cos(TH) + 0.2 * np.sin(30 * TH)
    assert metrics.lowpass(x, 5) == pytest.approx(1.0 + np.cos(TH), abs=1e-12)


def test_change_angle_finds_a_sudden_tilt_under_rattling_ripple():
    # a tilt of 4 mrad within ~20° at 113°, a slow return over 230°..360°, plus ripple
    rise = 2e-3 * (1.0 + np.tanh((ANG - 113.0) / 8.0))
    back = np.where(ANG > 230.0, 4e-3 * (ANG - 230.0) / 130.0, 0.0)
    alpha = rise - back + 3e-4 * np.sin(40 * TH)
    assert metrics.change_angle(ANG, alpha) == pytest.approx(113.0, abs=3.0)
    assert metrics.fastest_tilt_angle(ANG, -np.exp(-(((ANG - 200.0) / 3) ** 2))) == pytest.approx(
        200.0, abs=0.3
    )


def test_angular_measures_of_force_directions():
    up_down = np.where(ANG < 180, np.pi / 2, -np.pi / 2)  # straight up, then straight down
    force = np.ones_like(ANG)
    assert metrics.angular_support_deg(up_down, force) <= 4.0
    assert metrics.angular_extent_deg(up_down, force) == pytest.approx(180.5, abs=1.0)  # one arc spans both
    uniform = TH.copy()
    assert metrics.angular_support_deg(uniform, force) == pytest.approx(342.0, abs=2.0)  # 95% of 360°
    lobe = np.radians(30.0 + 10.0 * (ANG / 360.0 - 0.5))  # evenly spread over 25°..35°
    assert metrics.angular_extent_deg(lobe, force) == pytest.approx(9.5, abs=1.0)
    assert math.isnan(metrics.angular_support_deg(uniform, np.zeros_like(ANG)))


def test_ripple_groups_trend_and_eta_shape():
    ref = 10.0 + np.cos(TH)
    r = metrics.ripple(ref + 0.11 * np.sin(50 * TH), ref)
    assert r["rms_rel"] == pytest.approx(0.11 / math.sqrt(2) / 11.0, rel=1e-3)
    assert r["max_rel"] == pytest.approx(0.01, rel=1e-3)
    g = metrics.groups_in_contact(
        [np.ones(8), np.r_[np.ones(4), np.zeros(4)], np.r_[np.zeros(6), np.ones(2)]]
    )
    assert (g["min_groups"], g["frac_below_two"], g["frac_breakaway"]) == (1, 0.25, 0.0)
    rpm = np.array([60, 100, 200, 400, 800, 1500.0])
    assert metrics.trend(rpm, 1 / rpm)["spearman"] == pytest.approx(-1.0)
    assert metrics.trend(rpm, rpm)["frac_falling"] == 0.0
    e = metrics.eta_shape(rpm, [9.0, 4.0, 3.0, 1.0, 2.0, 3.0])
    assert (e["rpm_min"], e["fall_ratio"], e["rise_ratio"]) == (400.0, 9.0, 3.0)


# --- the closed-form load line and its gradients ---------------------------------------------


def test_load_line_matches_hand_statics_at_rest():
    """θ1 = 0, ω → 0, ζg = 0: the link (weight at ρ2 from O2) hangs half on the slider.
    Shaft: link force −m2 g ρ2/l2 at −l3, weight −m3 g at ρ3 − l3, sleeve force N at x_F."""
    p = tbsjax.Params.paper(rpm=1e-3)
    g = float(p.g)
    f_link = -float(p.m2) * g * float(p.rho2) / float(p.l2)
    N = float(p.m3) * g - f_link
    x_hand = ((float(p.rho3) - float(p.l3)) * float(p.m3) * g + float(p.l3) * f_link) / N
    assert loads.load_line(p, ANG)[0] == pytest.approx(x_hand, rel=1e-9)  # ANG[0] = 0°
    nl = loads.nominal_loads(0.0, p)
    assert float(nl["Fy"]) == pytest.approx(N, rel=1e-9)


def test_tuned_change_angle_and_its_sensitivity_by_finite_differences():
    p0 = tbsjax.Params.paper(zeta_g=0.3)
    p, hist = loads.tune_change_angle(p0)
    assert abs(hist[-1][1]) < 1e-12
    assert loads.load_line(p, ANG)[452] == pytest.approx(-float(p.b), abs=1e-12)  # ANG[452] = 113°
    pred = loads.predicted_change_angles(p)
    assert min(abs(a - 113.0) for a in pred) < 0.05
    # dθ*/dl3 from jax.grad vs the predicted angle after moving l3 by ±0.1 mm
    sens = loads.change_angle_sensitivity(p, 113.0)["l3"]
    h = 1e-4

    def angle_near_113(pp):
        return min(loads.predicted_change_angles(pp), key=lambda a: abs(a - 113.0))

    fd = (angle_near_113(p.replace(l3=p.l3 + h)) - angle_near_113(p.replace(l3=p.l3 - h))) / (2 * h)
    assert sens == pytest.approx(fd, rel=0.03)
    # the predictor never sees the clearance
    assert loads.predicted_change_angles(p.replace(r0=0.13e-3)) == pytest.approx(pred)


# --- one short simulation -------------------------------------------------------------------


@pytest.fixture(scope="module")
def damped_cycle():
    p = runs.paper_params("damped")
    return runs.solve_batch([p], 3.0, ["damped"], samples=720)[0]


def test_damped_shaft_lies_across_its_clearance_with_all_groups_in_contact(damped_cycle):
    c = damped_cycle
    assert c.ok
    m = metrics.cycle_metrics(c)
    assert m["min_groups"] == 3 and m["frac_breakaway"] == 0.0  # claim 2 on the damped run
    # tilted across the bearing stations: α ≈ (r0 + Hertz penetration)/b, a few % over r0/b
    ratio = m["alpha_mean_rad"] * float(c.params.b) / float(c.params.r0)
    assert 1.0 < ratio < 1.15
    assert m["predicted_change_deg"] == []  # default geometry at 75 rpm: no change angle


def test_alpha_ddot_from_the_equations_matches_differenced_alpha_dot(damped_cycle):
    c = damped_cycle
    t = np.radians(c.angle_deg) / float(c.params.omega)
    fd = np.gradient(c["alpha_dot"], t)
    a = c["alpha_ddot"]
    assert np.corrcoef(fd, a)[0, 1] > 0.99
    assert np.median(np.abs(fd - a)) < 0.02 * np.median(np.abs(a))


def test_nominal_torque_and_force_of_the_cycle_match_the_ideal_scene(damped_cycle):
    c = damped_cycle
    ideal = tbsjax.simulate(
        c.params, scene=tbsjax.Scene(joint="ideal", outputs=("theta1", "Md", "F1y")), cycles=3, samples=720
    )
    order = np.argsort(np.mod(ideal["theta1"], 2 * np.pi))
    # M_d0 = dE/dθ1 of the nominal mechanism's energy written out by hand in test_core
    # (central differences), not nominal.input_torque again (a test that restates the
    # code under test cannot fail)
    from test_core import _nominal_energy_numpy

    w, h = float(c.params.omega), 1e-5
    th = np.radians(np.asarray(c.angle_deg))
    dE = np.array([(_nominal_energy_numpy(a + h, w) - _nominal_energy_numpy(a - h, w)) / (2 * h) for a in th])
    np.testing.assert_allclose(c.nominal["Md0"], dE, rtol=0, atol=1e-8 * np.abs(dE).max() + 1e-10)
    assert c.nominal["F1y"] == pytest.approx(ideal["F1y"][order], abs=1e-9)


def test_report_cli_rejects_a_file_as_output_folder(tmp_path, capsys):
    from tbsjax.cli import build_parser, run_cli

    f = tmp_path / "not_a_folder"
    f.write_text("x")
    assert run_cli(build_parser(), ["report", "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tbsjax: error: --out: must be a folder") and "Traceback" not in err
    assert f.read_text() == "x"


@pytest.mark.stress
def test_tuned_geometry_tilts_where_the_load_line_predicts_for_both_clearances(damped_cycle):
    """Claim 1 on the tuned geometry: the simulated tilt onset (steepest rise of low-passed
    α) lies within ~45° after the predicted 113° for 0.07 and 0.13 mm in every one of
    cycles 6–9, and their medians agree within 25°. The onset moves by ±15–20° from cycle
    to cycle (impacts: the cycle is not periodic; measured 112–154°), and rounding-level
    changes of the code move a given cycle's onset by as much (cycle 8 of 0.13 mm: 132.5° →
    153.5° after the 2026-12-16 vector-field rewrite), so single-cycle comparisons at 15°
    are not resolved (docs/paper.md)."""
    geo, _ = loads.tuned_geometry()
    ps = [runs.paper_params("damped", clearance_mm=r0, **geo) for r0 in (0.07, 0.13)]
    onsets = []
    for cycles in (6.0, 7.0, 8.0, 9.0):
        batch = runs.solve_batch(ps, cycles, ["0.07", "0.13"], samples=720)
        assert all(c.ok for c in batch)
        onsets.append([metrics.change_angle(c.angle_deg, c["alpha"], direction=+1) for c in batch])
        if cycles == 8.0:
            last = batch
    onsets = np.array(onsets)
    assert np.all((onsets > 105.0) & (onsets < 160.0)), onsets
    med = np.median(onsets, axis=0)
    assert abs(med[0] - med[1]) < 25.0, onsets
    # before the predicted onset the shaft lies nearly flat (the rocking left from the last
    # tilt has decayed to < 35% of the clearance tilt r0/b); after it, it tilts across
    for c in last:
        tilt = float(c.params.r0 / c.params.b)
        before = c["alpha"][(c.angle_deg > 60) & (c.angle_deg < 105)]
        after = c["alpha"][(c.angle_deg > 113) & (c.angle_deg < 180)]
        assert np.ptp(before) < 0.35 * tilt
        assert np.max(after) > 0.8 * tilt
