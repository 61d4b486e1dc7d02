"""Trace I/O and validation (identify.traces) and the sensor chain (identify.sensors).

No ODE solves here: these run in well under a second."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import tbsjax
from tbsjax.identify import sensors
from tbsjax.identify.traces import TraceError, read_trace, write_trace

RPM = 75.0


def _write(tmp_path, name="run.csv", n=50, rpm=RPM, **side):
    t = np.arange(1, n + 1) * 1e-3
    theta1 = rpm * tbsjax.RPM * t
    ch = {"alpha": 1e-3 * np.sin(40 * t), "y3_ddot": np.cos(30 * t), "Md": 0.1 + 0 * t}
    sidecar = {"noise_std": {"alpha_rad": 1e-5, "y3_ddot_m_s2": 0.01, "Md_Nm": 0.001},
               "truth": {"K": 2e9, "mu": 7e7}}
    sidecar.update(side)
    paths = write_trace(tmp_path / name, t=t, theta1=theta1, channels=ch, clearance_mm=0.07,
                        rpm=rpm, sidecar=sidecar)
    return paths, t, ch


def _edit_csv(path, fn):
    lines = path.read_text().splitlines()
    lines = fn(lines)
    path.write_text("\n".join(lines) + "\n")


def test_round_trip(tmp_path):
    (csv, js), t, ch = _write(tmp_path)
    tr = read_trace(csv)
    assert tr.n == 50 and tr.clearance_mm == 0.07 and tr.rpm == RPM
    np.testing.assert_allclose(tr.t, t, rtol=1e-6)
    np.testing.assert_allclose(tr.channels["alpha"], ch["alpha"], rtol=1e-6, atol=1e-12)
    assert tr.sample_rate_hz == pytest.approx(1000.0, rel=1e-6)
    assert abs(tr.theta10) < 1e-6
    assert tr.noise_std == {"alpha": 1e-5, "y3_ddot": 0.01, "Md": 0.001}
    assert tr.truth == {"K": 2e9, "mu": 7e7}


def test_sidecar_with_only_required_keys(tmp_path):
    (csv, js), _, _ = _write(tmp_path)
    js.write_text(json.dumps({"clearance_mm": 0.13, "rpm": RPM}))
    tr = read_trace(csv)
    assert tr.clearance_mm == 0.13 and tr.noise_std is None and tr.truth is None


def test_atomic_write_leaves_nothing_on_error(tmp_path):
    with pytest.raises(tbsjax.InputError, match="missing 'Md_Nm'"):
        write_trace(tmp_path / "x.csv", t=np.arange(10.0), theta1=np.arange(10.0),
                    channels={"alpha": np.zeros(10), "y3_ddot": np.zeros(10)}, clearance_mm=0.07, rpm=75)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("edit, pattern", [
    (lambda L: [L[0].replace("Md_Nm", "torque_Nm")] + L[1:], r"row 1 \(header\): missing column 'Md_Nm'"),
    (lambda L: [L[0].replace("alpha_rad", "alpha_deg")] + L[1:], r"row 1 \(header\), column 3 'alpha_deg': wrong unit, expected 'alpha_rad'"),
    (lambda L: [L[0].replace("t_s", "t_ms")] + L[1:], r"column 1 't_ms': wrong unit, expected 't_s'"),
    (lambda L: L[:5] + [L[5].replace(L[5].split(",")[2], "nan", 1)] + L[6:], r"row 6, column 'alpha_rad': must be finite, got nan"),
    (lambda L: L[:7] + [L[7].replace(L[7].split(",")[3], "inf", 1)] + L[8:], r"row 8, column 'y3_ddot_m_s2': must be finite"),
    (lambda L: L[:4] + [L[4].replace(L[4].split(",")[4], "abc", 1)] + L[5:], r"row 5, column 'Md_Nm': not a number: 'abc'"),
    (lambda L: L[:10] + [L[9]] + L[11:], r"row 11, column 't_s': duplicated time"),
    (lambda L: L[:10] + [L[11], L[10]] + L[12:], r"row 12, column 't_s': time not increasing \(0.01 s after 0.011 s\)"),
    (lambda L: L[:20] + L[21:], r"row 21, column 't_s': uneven sampling"),
    (lambda L: L[:3] + [L[3] + ",1"] + L[4:], r"row 4: has 6 cells, the header has 5"),
    (lambda L: L[:4], r"has 3 data rows, needs at least 8"),
    (lambda L: [""], r"empty file"),
    (lambda L: [L[0] + ",alpha_rad"] + [x + ",0" for x in L[1:]], r"column 6 'alpha_rad': duplicated column name"),
])
def test_csv_errors_name_file_row_column(tmp_path, edit, pattern):
    (csv, _), _, _ = _write(tmp_path)
    _edit_csv(csv, edit)
    with pytest.raises(TraceError, match=pattern) as info:
        read_trace(csv)
    msg = str(info.value)
    assert "\n" not in msg and str(csv) in msg
    assert isinstance(info.value, tbsjax.InputError)


@pytest.mark.parametrize("side, pattern", [
    (None, r"sidecar missing \(needs the keys 'clearance_mm' and 'rpm'\)"),
    ("{not json", r"not valid JSON"),
    ({"rpm": 75.0}, r"key 'clearance_mm': must be a finite number"),
    ({"clearance_mm": 0.07}, r"key 'rpm': must be a finite number"),
    ({"clearance_mm": -1, "rpm": 75.0}, r"key 'clearance_mm': must be in \(0, 100\] mm, got -1"),
    ({"clearance_mm": 0.07, "rpm": 150.0}, r"key 'rpm' = 150 does not match run.csv column 'theta1_rad', whose slope gives 75 rpm"),
    ({"clearance_mm": 0.07, "rpm": 75.0, "samples": 49}, r"key 'samples' = 49 does not match run.csv, which has 50"),
    ({"clearance_mm": 0.07, "rpm": 75.0, "sample_rate_hz": 500}, r"key 'sample_rate_hz' = 500 does not match"),
    ({"clearance_mm": 0.07, "rpm": 75.0, "noise_std": {"alpha_rad": -1}}, r"noise_std.alpha_rad': must be a number > 0"),
    ([1, 2], r"must be a JSON object"),
])
def test_sidecar_errors(tmp_path, side, pattern):
    (csv, js), _, _ = _write(tmp_path)
    if side is None:
        js.unlink()
    else:
        js.write_text(side if isinstance(side, str) else json.dumps(side))
    with pytest.raises(TraceError, match=pattern):
        read_trace(csv)


def test_missing_file(tmp_path):
    with pytest.raises(TraceError, match="file not found"):
        read_trace(tmp_path / "nope.csv")


# --- sensor chain -----------------------------------------------------------------------

def test_fine_times_cover_each_sample_interval():
    t = np.arange(1, 6) * 1e-3
    tf = np.asarray(sensors.fine_times(t, 4))
    np.testing.assert_allclose(tf[:4], [0.25e-3, 0.5e-3, 0.75e-3, 1e-3], rtol=1e-12)
    assert tf.shape == (20,) and np.all(np.diff(tf) > 0)


def test_block_mean_of_a_ramp_is_the_interval_midpoint_value():
    # mean of x = t at the 4 points of (t_i − Δ, t_i] = t_i − Δ·3/8
    t = np.arange(1, 11) * 1e-3
    tf = sensors.fine_times(t, 4)
    np.testing.assert_allclose(np.asarray(sensors.block_mean(tf, 4)), t - 1e-3 * 3 / 8, rtol=1e-12)


def test_lowpass_gain_at_cutoff_is_one_over_root_two():
    fc, dt = 50.0, 1e-5
    tt = np.arange(0, 0.2, dt)
    y = np.asarray(sensors.first_order_lowpass(jnp.sin(2 * np.pi * fc * tt), dt, fc))
    amp = np.max(np.abs(y[tt > 0.1]))  # after the transient (τ = 3.2 ms)
    assert amp == pytest.approx(1 / math.sqrt(2), rel=2e-3)
    # DC passes with unit gain
    y0 = np.asarray(sensors.first_order_lowpass(jnp.ones(100), dt, fc))
    np.testing.assert_allclose(y0, 1.0, rtol=1e-12)


def test_alpha_noise_from_two_eddy_sensors():
    chain = sensors.SensorChain(eddy_spacing_m=0.1)
    assert sensors.alpha_noise_from_eddy(1e-6, chain) == pytest.approx(math.sqrt(2) * 1e-5)
    rng = np.random.default_rng(1)
    d1, d2 = 1e-6 * rng.standard_normal((2, 200_000))
    assert np.std((d2 - d1) / 0.1) == pytest.approx(math.sqrt(2) * 1e-5, rel=0.01)


def test_measure_alpha_is_sine_and_torque_lags():
    chain = sensors.SensorChain(oversample=2, torque_cutoff_hz=10.0)
    n = 400
    dt = 1e-3
    fine = {"alpha": jnp.full(2 * n, 0.5), "y3_ddot": jnp.zeros(2 * n),
            "Md": jnp.concatenate([jnp.zeros(2), jnp.ones(2 * n - 2)])}
    out = sensors.measure(fine, dt / 2, chain)
    np.testing.assert_allclose(np.asarray(out["alpha"]), math.sin(0.5), rtol=1e-12)
    md = np.asarray(out["Md"])
    # step response 1 − exp(−t/τ), τ = 1/(2π·10 Hz) = 15.9 ms: ~63% after τ
    k = int(round(1 / (2 * np.pi * 10) / dt))
    assert md[k] == pytest.approx(1 - math.exp(-1), abs=0.03)
    assert md[-1] == pytest.approx(1.0, abs=1e-6)


def test_sensor_chain_validation():
    with pytest.raises(tbsjax.InputError, match="oversample"):
        sensors.SensorChain(oversample=0)
    with pytest.raises(tbsjax.InputError, match="torque_cutoff_hz"):
        sensors.SensorChain(torque_cutoff_hz=-1.0)
