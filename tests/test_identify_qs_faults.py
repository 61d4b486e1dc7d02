"""Rig faults in quasi-steady records (identify.records, identify.records, identify.records,
through identify.fitting).

Independent references: the shipped stand-ins data/qs_* and records made here by
identify.synth's quasi-steady generator (the fused Kvaerno5 at 1e-9, not the fit's
periodic orbit); the faults are injected by this file, so what the reader and the fit
report is checked against what was put in.
"""

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tbsjax.identify import coords as L
from tbsjax.identify import fit
from tbsjax.identify.analysis import assess
from tbsjax.identify.fitting import quasi_steady_problem
from tbsjax.identify.models import Problem, RecordModel
from tbsjax.identify.records import (
    CHANNELS,
    REQUIRED,
    MeasuredTrace,
    TraceError,
    prepare,
    read_trace,
    reject_outliers,
    screen,
    write_trace,
)

DATA = Path(__file__).resolve().parents[1] / "data"
TRUE_K, TRUE_MU = 2.0e9, 7.83e7
Q = 2 * np.pi / 4096  # the stand-ins' encoder: 4096 counts per revolution


def _rewrite(src: Path, dst: Path, *, theta1=None, channels=None, keep=None) -> Path:
    """A copy of the record src with θ1 and/or channels replaced and only the rows `keep`."""
    tr = read_trace(src)
    side = json.loads(src.with_suffix(".json").read_text())
    th = tr.theta1 if theta1 is None else theta1
    ch = dict(tr.channels) if channels is None else channels
    keep = np.arange(tr.n) if keep is None else keep
    write_trace(
        dst,
        t=tr.t[keep],
        theta1=th[keep],
        channels={c: ch[c][keep] for c in CHANNELS},
        clearance_mm=tr.clearance_mm,
        rpm=tr.rpm,
        sidecar={k: v for k, v in side.items() if k not in ("samples", "sample_rate_hz")},
        digits_time=12,
    )
    return dst


# --- fast: the reader and the screen, no solves ----------------------------------------------


def test_slip_gap_and_dropout_in_a_record_from_another_solver(tmp_path):
    """data/qs_070um_075rpm (1 kHz: 5.12 counts per sample): a 6-count drop half-way makes
    θ1 step back; 5 rows missing and 12 samples of M_d dropped out. Read back: θ1 is the
    original, the slip and the gap are reported, the missing and dropped samples masked."""
    src = DATA / "qs_070um_075rpm.csv"
    tr0 = read_trace(src)
    n, k = tr0.n, tr0.n // 2
    bad_th = tr0.theta1 - 6 * Q * (np.arange(n) >= k)
    assert np.diff(bad_th).min() < 0  # today's reader refused this record
    ch = {c: np.array(v, float) for c, v in tr0.channels.items()}
    ch["Md"][300:312] = np.nan
    keep = np.setdiff1d(np.arange(n), np.arange(1200, 1205))
    tr = read_trace(_rewrite(src, tmp_path / "bad.csv", theta1=bad_th, channels=ch, keep=keep))
    assert tr.n == n and tr.gaps == [(1200, 5)] and tr.encoder_counts == 4096
    assert [(s, round(a / Q)) for s, a in tr.encoder_slips] == [(k, 6)]
    # the CSV prints θ1 to 1e-7 rad; the missing rows' θ1 is on the line (not quantised)
    rows = np.setdiff1d(np.arange(n), np.arange(1200, 1205))
    np.testing.assert_allclose(tr.theta1[rows], tr0.theta1[rows], rtol=0, atol=1e-6)
    np.testing.assert_allclose(tr.theta1[1200:1205], tr0.theta1[1200:1205], rtol=0, atol=Q)
    np.testing.assert_allclose(tr.t, tr0.t, rtol=0, atol=1e-8)
    screened, rep = screen(tr, tr.noise_std)
    assert rep.to_dict()["missing_rows"] == 5 and rep.to_dict()["slips"][0]["counts"] == 6
    assert sum(rep.spikes_data.values()) == 0  # noise alone is no spike
    # a fall of 6.5 counts is no encoder's slip: refused with the message of today
    half = tr0.theta1 - 6.5 * Q * (np.arange(n) >= k)
    with pytest.raises(TraceError, match=rf"row {k + 2}, column 'theta1_rad': crank angle decreases"):
        read_trace(_rewrite(src, tmp_path / "half.csv", theta1=half))


def _spiky(tr, rng, per_channel=3):
    """tr with `per_channel` samples of each channel moved by ±50 σ (not adjacent)."""
    ch = {c: np.array(v, float) for c, v in tr.channels.items()}
    where = {}
    for c in CHANNELS:
        idx = 5 + 7 * rng.choice((tr.n - 10) // 7, per_channel, replace=False)
        ch[c][idx] += 50 * tr.noise_std[c] * rng.choice([-1.0, 1.0], per_channel)
        where[c] = np.sort(idx)
    return replace(tr, channels=ch), where


class _Known(RecordModel):
    """A record model whose prediction is a given (3, N) signal (the judge of the samples
    without a solve)."""

    method, reason = "periodic", "known signal"

    def __init__(self, record, signal):
        self.record, self.signal = record, signal

    def residuals(self, z, window_s=None):
        return (self.record.weight * (self.record.measured - self.signal)).reshape(-1)

    def residuals_and_jacobian(self, z, window_s=None, exact=False):
        r = self.residuals(z)
        return r, np.zeros((r.size, 2))

    def used(self):
        return self.record.mask.reshape(-1)

    def prediction(self, z):
        return self.signal


def test_held_out_impacts_kept_spikes_masked_without_a_solve():
    """One-sample impacts in ÿ3 look like spikes to the screen: held out, then the model
    (which has them) puts them back; the spikes it does not have stay masked, and an
    outlier the screen missed (two adjacent spikes) is masked after the fit."""
    rng = np.random.default_rng(3)
    n, sd = 400, 0.01
    t = 10.0 + np.arange(n) / 2000.0
    signal = np.zeros((3, n))
    signal[0] = 1e-3 * np.sin(2 * np.pi * 5 * t)
    signal[2] = 0.1 + 0.01 * np.cos(2 * np.pi * 5 * t)
    impacts = [60, 260]
    signal[1, impacts] = [3.0, -2.5]  # 300 σ, one sample wide
    std = {"alpha": 1e-6, "y3_ddot": sd, "Md": 1e-4}
    meas = signal + np.array([std[c] for c in CHANNELS])[:, None] * rng.standard_normal((3, n))
    spikes = [30, 150, 333]
    meas[1, spikes] += 50 * sd * np.array([1.0, -1.0, 1.0])
    meas[1, [200, 201]] += 50 * sd  # adjacent: the data screen cannot tell, the fit can
    side = {"noise_std": {REQUIRED[c]: std[c] for c in CHANNELS}}
    tr = MeasuredTrace(
        Path("k.csv"), t, 0.3 + 31.4 * (t - t[0]), dict(zip(CHANNELS, meas)), 0.07, 300.0, side
    )
    screened, rep = screen(tr, std)
    assert set(np.flatnonzero(screened.held_out["y3_ddot"])) == set(impacts + spikes)
    problem = Problem([_Known(prepare(screened, std), signal)])
    z = np.zeros(2)
    assert reject_outliers(problem, z, problem.residuals(z), [rep])
    d = rep.to_dict()
    assert d["spikes_before_fit"]["y3_ddot"] == 3 and d["kept_after_fit"] == {"y3_ddot": 2}
    assert d["outliers_after_fit"] == {"y3_ddot": 2} and d["rejected_samples"] == 5
    assert set(np.flatnonzero(~problem.records[0].mask[1])) == set(spikes + [200, 201])
    assert problem.records[0].mask[[0, 2]].all()
    from tbsjax.identify.analysis._report import _fault_line

    assert _fault_line({"file": "k.csv", **d}) == (
        "k.csv: 5 samples rejected as spikes/outliers (before fit ÿ3 3; after fit ÿ3 2); "
        "held out and kept (the model explains them) ÿ3 2"
    )


def test_y3_spikes_are_judged_by_the_model_and_real_samples_kept():
    """data/qs_070um_300rpm (default chain): 3 spikes of ±50 σ in each channel. α and M_d
    spikes are masked from the data; the ÿ3 ones are held out and the fitted model (here
    at the truth) rejects them, while 2 real ÿ3 samples held out as if they were spikes
    go back into the fit. At the truth χ²_red is the noise's."""
    rng = np.random.default_rng(7)
    tr, where = _spiky(read_trace(DATA / "qs_070um_300rpm.csv"), rng)
    screened, rep = screen(tr, tr.noise_std)
    assert {c: rep.spikes_data[c] for c in CHANNELS} == {"alpha": 3, "y3_ddot": 3, "Md": 3}
    held = screened.held_out["y3_ddot"].copy()
    assert set(np.flatnonzero(held)) == set(where["y3_ddot"])
    real = np.array([100, 401])  # real samples, held out as a screen unsure of an impact would
    held[real] = True
    rep.spikes_data["y3_ddot"] += 2
    problem = quasi_steady_problem([replace(screened, held_out={"y3_ddot": held})])
    z = L.from_physical(TRUE_K, TRUE_MU)
    r = problem.residuals(z)
    assert reject_outliers(problem, z, r, [rep])  # 2 samples back in: refit
    mask = problem.records[0].mask
    for i, c in enumerate(CHANNELS):
        assert set(np.flatnonzero(~mask[i])) == set(where[c]), c
    d = rep.to_dict()
    assert d["spikes_before_fit"] == {"alpha": 3, "Md": 3, "y3_ddot": 3}
    assert d["kept_after_fit"] == {"y3_ddot": 2} and d["outliers_after_fit"] == {}
    r = problem.residuals(z)[problem.used()]
    assert 0.8 < r @ r / r.size < 1.25
    # judged again at the same point: nothing changes, no refit
    assert not reject_outliers(problem, z, problem.residuals(z), [rep])


# --- stress: the must-show fits, records made here by another solver ------------------------

RATE_HZ = 2000.0


#: the clean records, shipped (identify.synth's quasi-steady generator at 2 kHz through
#: ideal sensors, 0.07 mm): `python tests/test_identify_qs_faults.py data` writes them
IDEAL_RECORDS = {rpm: DATA / f"qsi_070um_{int(rpm):03d}rpm.csv" for rpm in (300.0, 75.0)}


def write_ideal_records(out: Path) -> list[Path]:
    """The clean records of `qs_ideal`, made by identify.synth (Kvaerno5 at 1e-9)."""
    from tbsjax.identify.records import IDEAL
    from tbsjax.identify.synth import make_quasi_steady_files

    paths = []
    for rpm in IDEAL_RECORDS:
        paths += make_quasi_steady_files(
            out,
            conditions=[(0.07, rpm)],
            sample_rate_hz=RATE_HZ,
            chain=IDEAL,
            prefix="qsi",
            command="python tests/test_identify_qs_faults.py data",
            progress=lambda *a: None,
        )
    return paths


@pytest.fixture(scope="module")
def qs_ideal(tmp_path_factory):
    """{rpm: (clean path, faulty path, injected spikes per channel, slip sample)}: 0.07 mm,
    ideal sensors, 2 kHz, by identify.synth (Kvaerno5 at 1e-9; shipped in data/); the
    faulty copy has 0.5 % of each channel's samples moved by ±50 σ and a 3-count slip
    half-way (at 75 rpm, 2.56 counts per sample, one that makes θ1 step back)."""
    out = tmp_path_factory.mktemp("qs_faults")
    recs = {}
    for rpm, clean in IDEAL_RECORDS.items():
        tr = read_trace(clean)
        assert tr.sample_rate_hz == pytest.approx(RATE_HZ) and tr.rpm == rpm
        rng = np.random.default_rng(int(rpm))
        ch = {c: np.array(v, float) for c, v in tr.channels.items()}
        m = int(round(0.005 * tr.n))
        for c in CHANNELS:
            idx = rng.choice(tr.n, m, replace=False)
            ch[c][idx] += 50 * tr.noise_std[c] * rng.choice([-1.0, 1.0], m)
        # half-way, where the crank advances less than 3 counts if it does (75 rpm): the
        # slip then makes θ1 step back
        k = tr.n // 2 + int(np.argmax(np.diff(tr.theta1)[tr.n // 2 - 1 :] < 2.5 * Q))
        th = tr.theta1 - 3 * Q * (np.arange(tr.n) >= k)
        bad = _rewrite(clean, out / f"bad_{int(rpm)}.csv", theta1=th, channels=ch)
        recs[rpm] = (clean, bad, m, k)
    return recs


@pytest.mark.stress
@pytest.mark.parametrize("rpm", [300.0, 75.0])
def test_faulty_quasi_steady_record_fits_as_the_clean_one(qs_ideal, rpm):
    """The must-show: K within 1 %, χ²_red ≤ 1.3, μ as honest as on the clean record
    (flagged with the same reason, or inside the clean fit's 95 % interval and covering
    the truth when that does), every injected spike rejected and the slip undone."""
    clean, bad, m, k = qs_ideal[rpm]
    ref = fit([read_trace(clean)])
    res = fit([read_trace(bad)])
    u0, u = assess(ref), assess(res)  # as reported: sensitivities converged, solver error in
    assert abs(res.K / TRUE_K - 1) < 0.01 and u.chi2_reduced <= 1.3
    for est in (u0.K, u.K):
        assert est.identifiable and est.ci95[0] <= TRUE_K <= est.ci95[1]
    for est in (u0.mu, u.mu):  # flagged or not, an interval that excludes the truth misleads
        assert est.ci95[0] <= TRUE_MU <= est.ci95[1], est
    if u0.mu.identifiable:  # as on the clean record: inside its interval
        assert u.mu.identifiable and u0.mu.ci95[0] <= res.mu <= u0.mu.ci95[1]
    else:  # flagged by the same rule (its numbers aside)
        rule = lambda reason: re.sub(r"[0-9.]+", "#", reason.split(";")[0])  # noqa: E731
        assert not u.mu.identifiable and rule(u.mu.reason) == rule(u0.mu.reason)
    f = res.faults[0]
    assert [(s["sample"], s["counts"]) for s in f["slips"]] == [(k, 3)]
    for c in CHANNELS:
        found = f["spikes_before_fit"].get(c, 0) + f["outliers_after_fit"].get(c, 0)
        assert m - 1 <= found <= m + 1, (c, f)


if __name__ == "__main__":  # the shipped clean records of qs_ideal
    import sys

    import tbsjax

    tbsjax.configure()  # float64 (conftest does it under pytest)
    for path in write_ideal_records(Path(sys.argv[1] if len(sys.argv) > 1 else ".")):
        print(f"wrote {path} and {path.with_suffix('.json')}")
