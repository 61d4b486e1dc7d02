"""Trace I/O and validation (identify.records) and the sensor chain (identify.records).

No ODE solves here: these run in well under a second."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import tbsjax
from tbsjax.identify.records import TraceError, read_trace, write_trace
from tbsjax.identify.records import _sensors as sensors

RPM = 75.0


def _write(tmp_path, name="run.csv", n=50, rpm=RPM, **side):
    t = np.arange(1, n + 1) * 1e-3
    theta1 = rpm * tbsjax.RPM * t
    ch = {"alpha": 1e-3 * np.sin(40 * t), "y3_ddot": np.cos(30 * t), "Md": 0.1 + 0 * t}
    sidecar = {
        "noise_std": {"alpha_rad": 1e-5, "y3_ddot_m_s2": 0.01, "Md_Nm": 0.001},
        "truth": {"K": 2e9, "mu": 7e7},
        "start": "known (a run-up: shorter than a cycle)",
    }
    sidecar.update(side)
    paths = write_trace(
        tmp_path / name, t=t, theta1=theta1, channels=ch, clearance_mm=0.07, rpm=rpm, sidecar=sidecar
    )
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
    js.write_text(json.dumps({"clearance_mm": 0.13, "rpm": RPM, "start": "known"}))
    tr = read_trace(csv)
    assert tr.clearance_mm == 0.13 and tr.noise_std is None and tr.truth is None


def test_atomic_write_leaves_nothing_on_error(tmp_path):
    with pytest.raises(tbsjax.InputError, match="missing 'Md_Nm'"):
        write_trace(
            tmp_path / "x.csv",
            t=np.arange(10.0),
            theta1=np.arange(10.0),
            channels={"alpha": np.zeros(10), "y3_ddot": np.zeros(10)},
            clearance_mm=0.07,
            rpm=75,
        )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "edit, pattern",
    [
        (
            lambda L: [L[0].replace("theta1_rad", "crank_rad")] + L[1:],
            r"row 1 \(header\): missing column 'theta1_rad'",
        ),
        (
            lambda L: [L[0].replace("alpha_rad", "alpha_deg")] + L[1:],
            r"row 1 \(header\), column 3 'alpha_deg': wrong unit, expected 'alpha_rad'",
        ),
        (lambda L: [L[0].replace("t_s", "t_ms")] + L[1:], r"column 1 't_ms': wrong unit, expected 't_s'"),
        (
            lambda L: L[:5] + ["nan" + L[5][L[5].index(",") :]] + L[6:],
            r"row 6, column 't_s': must be finite, got nan",
        ),
        (
            lambda L: L[:7] + [L[7].replace(L[7].split(",")[3], "inf", 1)] + L[8:],
            r"row 8, column 'y3_ddot_m_s2': must be finite",
        ),
        (
            lambda L: L[:4] + [L[4].replace(L[4].split(",")[4], "abc", 1)] + L[5:],
            r"row 5, column 'Md_Nm': not a number: 'abc'",
        ),
        (lambda L: L[:10] + [L[9]] + L[11:], r"row 11, column 't_s': duplicated time"),
        (
            lambda L: L[:10] + [L[11], L[10]] + L[12:],
            r"row 12, column 't_s': time not increasing \(0.01 s after 0.011 s\)",
        ),
        (
            lambda L: L[:20] + [L[20].replace(L[20].split(",")[0], "0.0203", 1)] + L[21:],
            r"row 21, column 't_s': uneven sampling",
        ),
        (
            lambda L: L[:20] + [L[20].replace(L[20].split(",")[0], "0.0215", 1)] + L[22:],
            r"row 21, column 't_s': a gap that is not a whole number of steps \(step 0.0025 s",
        ),
        (
            lambda L: L[:5] + L[40:],
            r"row 6, column 't_s': gap in time: 0.036 s after 0.004 s; 35 rows missing in all .*"
            r"more than the 15 recorded",
        ),
        (lambda L: L[:3] + [L[3] + ",1"] + L[4:], r"row 4: has 6 cells, the header has 5"),
        (lambda L: L[:4], r"has 3 data rows, needs at least 8"),
        (lambda L: [""], r"empty file"),
        (
            lambda L: [L[0] + ",alpha_rad"] + [x + ",0" for x in L[1:]],
            r"column 6 'alpha_rad': duplicated column name",
        ),
    ],
)
def test_csv_errors_name_file_row_column(tmp_path, edit, pattern):
    (csv, _), _, _ = _write(tmp_path)
    _edit_csv(csv, edit)
    with pytest.raises(TraceError, match=pattern) as info:
        read_trace(csv)
    msg = str(info.value)
    assert "\n" not in msg and str(csv) in msg
    assert isinstance(info.value, tbsjax.InputError)


@pytest.mark.parametrize(
    "side, pattern",
    [
        (None, r"sidecar missing \(needs the keys 'clearance_mm' and 'rpm'\)"),
        ("{not json", r"not valid JSON"),
        ({"rpm": 75.0}, r"key 'clearance_mm': must be a finite number"),
        ({"clearance_mm": 0.07}, r"key 'rpm': must be a finite number"),
        ({"clearance_mm": -1, "rpm": 75.0}, r"key 'clearance_mm': must be in \(0, 100\] mm, got -1"),
        (
            {"clearance_mm": 0.07, "rpm": 150.0},
            r"key 'rpm' = 150 does not match run.csv column 'theta1_rad', whose slope gives 75 rpm",
        ),
        (
            {"clearance_mm": 0.07, "rpm": 75.0, "samples": 49},
            r"key 'samples' = 49 does not match run.csv, which has 50",
        ),
        (
            {"clearance_mm": 0.07, "rpm": 75.0, "sample_rate_hz": 500},
            r"key 'sample_rate_hz' = 500 does not match",
        ),
        (
            {"clearance_mm": 0.07, "rpm": 75.0, "noise_std": {"alpha_rad": -1}},
            r"noise_std.alpha_rad': must be a number > 0",
        ),
        ([1, 2], r"must be a JSON object"),
    ],
)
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
    fine = {
        "alpha": jnp.full(2 * n, 0.5),
        "y3_ddot": jnp.zeros(2 * n),
        "Md": jnp.concatenate([jnp.zeros(2), jnp.ones(2 * n - 2)]),
    }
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


# --- records as a rig writes them ---------------------------------------------------------


def test_spreadsheet_export_bom_and_crlf_reads_like_numpy(tmp_path):
    (csv, js), t, ch = _write(tmp_path)
    ref = read_trace(csv)
    text = csv.read_text()
    csv.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    tr = read_trace(csv)
    np.testing.assert_array_equal(tr.t, ref.t)
    for c in ref.channels:
        np.testing.assert_array_equal(tr.channels[c], ref.channels[c])


def test_channel_subset_and_masked_samples(tmp_path):
    (csv, js), t, ch = _write(tmp_path)
    lines = csv.read_text().splitlines()
    rows = [ln.split(",") for ln in lines]
    # drop the M_d column, blank one α cell and write "nan" in one ÿ3 cell
    rows = [r[:4] for r in rows]
    rows[3][2] = ""
    rows[7][3] = "nan"
    csv.write_text("\n".join(",".join(r) for r in rows) + "\n")
    tr = read_trace(csv)
    assert tr.present == ("alpha", "y3_ddot")
    assert np.isnan(tr.channels["alpha"][2]) and np.isnan(tr.channels["y3_ddot"][6])
    assert np.isfinite(tr.channels["alpha"]).sum() == tr.n - 1
    assert tr.noise_std == {"alpha": 1e-5, "y3_ddot": 0.01}
    from tbsjax.identify.models import RunupRecordModel
    from tbsjax.identify.records import prepare

    rec = prepare(tr)
    assert rec.mask.sum() == 2 * tr.n - 2 and not rec.mask[2].any()  # M_d row: not fitted
    assert rec.masked_counts() == {"alpha": 1, "y3_ddot": 1}
    w = np.asarray(RunupRecordModel(rec).args(0.02)[-1])
    assert w.shape == (3, tr.n) and w[:, 20:].sum() == 0 and w[0, 2] == 0 and w[0, 3] == 1


QS_RPM, QS_FS = 300.0, 200.0  # 40 samples per cycle


def _write_qs(tmp_path, cycles=2.0, theta_fn=None, t_fn=None, name="qs.csv", drop=(), **side):
    """A quasi-steady record (no `start`) on a rig clock with an arbitrary origin; the
    samples `drop` are left out (missing rows)."""
    n = int(round(cycles * 60 / QS_RPM * QS_FS))
    t = 1234.5 + np.arange(n) / QS_FS
    theta1 = 500.0 + QS_RPM * tbsjax.RPM * (t - t[0])
    if theta_fn:
        theta1 = theta_fn(t, theta1)
    if t_fn:
        t = t_fn(t)
    ch = {"alpha": 1e-3 * np.sin(theta1), "y3_ddot": np.cos(theta1), "Md": 0.1 + 0.01 * np.sin(theta1)}
    keep = np.setdiff1d(np.arange(n), drop)
    t, theta1, ch = t[keep], theta1[keep], {c: x[keep] for c, x in ch.items()}
    write_trace(
        tmp_path / name,
        t=t,
        theta1=theta1,
        channels=ch,
        clearance_mm=0.07,
        rpm=QS_RPM,
        sidecar=side,
        digits=10,
    )
    return tmp_path / name


def test_quasi_steady_record_reads(tmp_path):
    tr = read_trace(_write_qs(tmp_path))
    assert tr.n == 80 and "start" not in tr.sidecar
    # crank angle at the record clock's t = 0, wrapped: θ1 − ω t at any sample, mod 2π
    expect = math.remainder(500.0 - QS_RPM * tbsjax.RPM * 1234.5, 2 * math.pi)
    assert tr.theta10 == pytest.approx(expect, abs=1e-6)
    assert tr.chain == sensors.IDEAL  # no sensors block: ideal sensors


def _drift(frac):
    def fn(t, th):
        # the second cycle turns faster by frac (θ1 continuous)
        w = QS_RPM * tbsjax.RPM
        t0 = t[0] + 60 / QS_RPM
        return th + np.where(t > t0, frac * w * (t - t0), 0.0)

    return fn


@pytest.mark.parametrize(
    "kw, pattern",
    [
        (dict(cycles=0.9), r"row 37, column 't_s': too short: the record covers 0.9 crank cycles"),
        (
            dict(cycles=1.1, drop=np.arange(20, 26)),
            r"row 39, column 't_s': too short: the record covers 0.95 crank cycles \(38 samples "
            r"at 200 Hz, 300 rpm, 6 rows missing\)",
        ),
        (
            dict(theta_fn=lambda t, th: np.where(np.arange(t.size) == 30, th - 0.2, th)),
            r"row 32, column 'theta1_rad': crank angle decreases",
        ),
        (
            dict(theta_fn=_drift(0.03)),
            r"rows 42-81, column 'theta1_rad': crank speed 309 rpm over "
            r"this cycle drifts \+[23].\d\d% from the sidecar's 300 rpm \(tolerance ±1% per cycle\)",
        ),
        (dict(sensors={"oversample": 2, "cutoff_hz": 5}), r"key 'sensors': sensors.cutoff_hz: unknown key"),
    ],
)
def test_quasi_steady_record_errors(tmp_path, kw, pattern):
    path = _write_qs(tmp_path, **kw)
    with pytest.raises(TraceError, match=pattern) as info:
        read_trace(path)
    assert "\n" not in str(info.value) and path.stem in str(info.value)


def test_missing_rows_are_put_back_masked(tmp_path):
    # 3 rows missing after sample 49 and 1 after sample 70 of a 2-cycle record: read on
    # the full grid, the missing samples NaN in every channel, t and θ1 on the line
    tr = read_trace(_write_qs(tmp_path, drop=[50, 51, 52, 71]))
    assert tr.n == 80 and tr.gaps == [(50, 3), (71, 1)]
    np.testing.assert_allclose(tr.t, 1234.5 + np.arange(80) / QS_FS, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.theta1, 500.0 + QS_RPM * tbsjax.RPM * np.arange(80) / QS_FS, atol=1e-7)
    for c in ("alpha", "y3_ddot", "Md"):
        assert set(np.flatnonzero(np.isnan(tr.channels[c]))) == {50, 51, 52, 71}
    from tbsjax.identify.records import prepare, screen

    rec = prepare(screen(tr, {"alpha": 1e-5, "y3_ddot": 1e-2, "Md": 1e-3})[0])
    assert rec.masked_counts() == {"alpha": 4, "y3_ddot": 4, "Md": 4}
    assert screen(tr, {"alpha": 1e-5})[1].to_dict()["missing_rows"] == 4


def test_speed_within_tolerance_and_one_cycle_are_accepted(tmp_path):
    read_trace(_write_qs(tmp_path, theta_fn=_drift(0.004), name="a.csv"))
    read_trace(_write_qs(tmp_path, cycles=1.0, name="b.csv"))


def test_declared_chain_is_the_records(tmp_path):
    declared = {"oversample": 1, "accel_cutoff_hz": 1e6, "torque_cutoff_hz": 1e6}
    tr = read_trace(_write_qs(tmp_path, sensors=declared))
    assert tr.chain == sensors.SensorChain(oversample=1, accel_cutoff_hz=1e6, torque_cutoff_hz=1e6)


def test_ideal_chain_passes_signals_through():
    n = 50
    fine = {
        "alpha": jnp.linspace(0, 0.3, n),
        "y3_ddot": jnp.sin(jnp.arange(n) * 1.0),
        "Md": jnp.cos(jnp.arange(n) * 0.7),
    }
    out = sensors.measure(fine, 1e-3, sensors.IDEAL)
    for k in fine:
        np.testing.assert_array_equal(np.asarray(out[k]), np.asarray(fine[k]))
    # the default chain does not (a 25 Hz lag on M_d, sin on α)
    lag = sensors.measure(fine, 1e-3, sensors.SensorChain(oversample=1))
    assert np.max(np.abs(np.asarray(lag["Md"]) - np.asarray(fine["Md"]))) > 0.1


# --- rig faults (identify.records) ---------------------------------------------------------


def _encoder(n=2000, rpm=183.0, fs=1000.0, counts=4096, seed=0):
    q = 2 * np.pi / counts
    t = np.arange(n) / fs
    th = 7.3 + rpm * tbsjax.RPM * t
    return t, np.round(th / q) * q, q


@pytest.mark.parametrize(
    "rpm, fs",
    [
        (183.0, 1000.0),  # 12.5 counts per sample
        (300.0, 1000.0),  # 20.48: the increments split ~50/50 between 20 and 21 counts
        (75.0, 2000.0),  # 2.56: a 3-count drop makes θ1 step back
        (75.0, 10000.0),  # 0.256: most increments are 0 counts
    ],
)
def test_encoder_slips_found_and_undone(rpm, fs):
    from tbsjax.identify.records import _faults as faults

    t, th, q = _encoder(rpm=rpm, fs=fs)
    assert faults.encoder_quantum(th) == pytest.approx(q, rel=1e-6)
    assert faults.encoder_slips(th, t) == ([], 4096)  # quantisation alone is no slip
    bad = th.copy()
    for k, m in ((300, 3), (1100, -5), (1700, 4)):
        bad[k:] -= m * q  # the encoder dropped (gained) m counts before sample k
    slips, counts = faults.encoder_slips(bad, t)
    assert counts == 4096 and [k for k, _ in slips] == [300, 1100, 1700]
    np.testing.assert_allclose([a for _, a in slips], [3 * q, -5 * q, 4 * q], rtol=1e-9)
    np.testing.assert_allclose(faults.undo_slips(bad, slips), th, atol=1e-9)
    # the same with the count stated (the sidecar's encoder_counts_per_rev) and with
    # rows missing around the slips (φ = θ1 − ω̂t does not care)
    keep = np.setdiff1d(np.arange(th.size), np.r_[290:296, 1102:1110])
    got, _ = faults.encoder_slips(bad[keep], t[keep], counts_per_rev=4096)
    assert [(int(keep[k]), round(a / q)) for k, a in got] == [(300, 3), (1100, -5), (1700, 4)]
    one = th.copy()
    one[500:] -= q  # one count: within the encoder's own resolution, left alone
    assert faults.encoder_slips(one, t)[0] == []


def test_what_is_not_a_slip():
    from tbsjax.identify.records import _faults as faults

    t, th, q = _encoder(rpm=75.0, fs=2000.0)
    glitch = th.copy()
    glitch[400] -= 3 * q  # one sample off and back: a glitch, not a slip
    assert faults.encoder_slips(glitch, t)[0] == []
    half = th.copy()
    half[400:] -= 3.5 * q  # not a whole number of counts: not an encoder's slip
    assert faults.encoder_slips(half, t)[0] == []
    wrapped = np.mod(th, 2 * np.pi)  # a wrapped angle falls by a revolution, not by counts
    assert faults.encoder_slips(wrapped, t)[0] == []
    # an unquantised θ1 (no counts known): a clear step is undone as measured
    smooth = 7.3 + 75.0 * tbsjax.RPM * t
    step = smooth.copy()
    step[900:] -= 0.004
    (k, a), *rest = faults.encoder_slips(step, t)[0]
    assert not rest and k == 900 and a == pytest.approx(0.004, rel=1e-6)


def test_broken_encoder_is_refused():
    from pathlib import Path

    from tbsjax.identify.records import restore_encoder

    t, th, q = _encoder()
    # slips at > 1% of samples and > 5: refused, naming row and column
    broken = th - q * 3 * np.cumsum(np.arange(th.size) % 50 == 0)
    with pytest.raises(
        TraceError, match=r"enc.csv: row 52, column 'theta1_rad': the encoder slips at 39 of 1999"
    ):
        restore_encoder(Path("enc.csv"), t, broken, {})
    fixed, slips, counts = restore_encoder(Path("enc.csv"), t, th - 3 * q * (t > 1.0), {})
    assert len(slips) == 1 and counts == 4096
    np.testing.assert_allclose(fixed, th, atol=1e-9)


def _write_encoder(tmp_path, theta1, t, name="enc.csv", **side):
    ch = {"alpha": 1e-3 * np.sin(theta1), "y3_ddot": np.cos(theta1), "Md": 0.1 + 0 * t}
    write_trace(
        tmp_path / name,
        t=1500.0 + t,
        theta1=theta1,
        channels=ch,
        clearance_mm=0.07,
        rpm=75.0,
        sidecar=side,
        digits_time=12,
    )
    return tmp_path / name


def test_reader_undoes_a_slip_that_makes_theta1_step_back(tmp_path):
    # 75 rpm at 2 kHz: 2.56 counts per sample, so dropping 3 counts makes θ1 step back;
    # the reader undoes it before checking θ1 (with and without the stated count)
    t, th, q = _encoder(n=3201, rpm=75.0, fs=2000.0)
    k = 1600 + int(np.flatnonzero(np.round(np.diff(th)[1599:] / q) == 2)[0])  # a 2-count step
    bad = th - 3 * q * (np.arange(th.size) >= k)
    assert np.diff(bad).min() < 0
    for side in ({}, {"encoder_counts_per_rev": 4096}):
        tr = read_trace(_write_encoder(tmp_path, bad, t, **side))
        assert tr.encoder_slips == [(k, pytest.approx(3 * q, rel=1e-9))] and tr.encoder_counts == 4096
        np.testing.assert_allclose(tr.theta1, th, atol=1e-8)
    # a fall that is not a whole-count slip is refused with the message of today
    for fall in (3.5 * q, 0.2):
        with pytest.raises(TraceError, match=rf"row {k + 2}, column 'theta1_rad': crank angle decreases"):
            read_trace(_write_encoder(tmp_path, th - fall * (np.arange(th.size) >= k), t))
    with pytest.raises(TraceError, match=r"key 'encoder_counts_per_rev': must be an integer"):
        read_trace(_write_encoder(tmp_path, th, t, encoder_counts_per_rev=40.5))


def test_data_spikes_in_smooth_channels():
    from tbsjax.identify.records import _faults as faults

    rng = np.random.default_rng(4)
    n = 2000
    t = np.arange(n) * 1e-3
    clean = 1e-3 * np.sin(2 * np.pi * 3 * t) + 4e-4 * np.sign(np.sin(2 * np.pi * 7 * t))  # steps too
    sigma = 2e-5
    x = clean + sigma * rng.standard_normal(n)
    assert not faults.data_spikes(x, sigma).any()
    idx = rng.choice(np.arange(1, n - 1), 10, replace=False)  # 0.5% of the samples
    x[idx] += 50 * sigma * rng.choice([-1.0, 1.0], 10)
    found = faults.data_spikes(x, sigma)
    assert set(np.flatnonzero(found)) == set(idx)


def test_residual_outliers_against_robust_scale():
    from tbsjax.identify.records import _faults as faults

    rng = np.random.default_rng(1)
    r = rng.standard_normal((3, 500))
    mask = np.ones((3, 500), bool)
    mask[2, :] = False  # a channel not fitted is never flagged
    r[0, 17] = 50.0
    r[1, 300] = -50.0
    r[2, 5] = 80.0
    assert set(zip(*np.nonzero(faults.residual_outliers(r, mask)))) == {(0, 17), (1, 300)}
    # a poor fit (residuals 20× the noise everywhere) does not reject its bulk
    assert faults.residual_outliers(20 * r, mask).sum() <= 2
