"""A record's own sensor chain and rig faults, through the fit (identify.fitting).

Short run-up records (0.07 mm, 183 rpm, 30 samples at 1 kHz) as in test_identify_fit.py;
the "measurements" are made by the fit's own model through a chosen chain (on purpose:
these tests are about which chain and which samples the fit uses, not the solver)."""

from pathlib import Path

import numpy as np
import pytest

import tbsjax
from tbsjax.identify import coords as L
from tbsjax.identify import fit
from tbsjax.identify.analysis import analyse
from tbsjax.identify.fitting import runup_problem
from tbsjax.identify.models import ModelConfig, RunupRecordModel, compiled_runup
from tbsjax.identify.records import CHANNELS, REQUIRED, MeasuredTrace, prepare
from tbsjax.identify.records import _sensors as S

K_TRUE, MU_TRUE = 2.0e9, 7.83e7
N, RPM = 30, 183.0
T = np.arange(1, N + 1) * 1e-3


def _clean(chain):
    """Noise-free channels (3, N) of the run-up through `chain`."""
    model = compiled_runup(ModelConfig(chain=chain))
    tr = MeasuredTrace(Path("c.csv"), T, RPM * tbsjax.RPM * T, {c: np.zeros(N) for c in CHANNELS}, 0.07, RPM)
    d = RunupRecordModel(prepare(tr, {c: 1.0 for c in CHANNELS}), model=model)
    return -d.residuals(L.from_physical(K_TRUE, MU_TRUE)).reshape(3, N)


def _record(clean, sensors_block, seed=3, name="r.csv"):
    rng = np.random.default_rng(seed)
    std = {c: f * np.ptp(clean[i]) for i, (c, f) in enumerate(zip(CHANNELS, (0.02, 0.02, 0.04)))}
    ch = {c: clean[i] + std[c] * rng.standard_normal(N) for i, c in enumerate(CHANNELS)}
    side = {"noise_std": {REQUIRED[c]: std[c] for c in CHANNELS}, "start": "paper §5"}
    if sensors_block is not None:
        side["sensors"] = sensors_block
    return MeasuredTrace(Path(name), T, RPM * tbsjax.RPM * T, ch, 0.07, RPM, side)


@pytest.fixture(scope="module")
def ideal_clean():
    return _clean(S.IDEAL)


def test_record_without_sensors_block_is_fitted_with_ideal_sensors(ideal_clean):
    # data from ideal sensors; the sidecar has no `sensors` block
    tr = _record(ideal_clean, None)
    z = L.from_physical(K_TRUE, MU_TRUE)
    p = runup_problem([tr])
    assert p.models[0].model.cfg.chain == S.IDEAL
    chi2_right = float(np.sum(p.residuals(z) ** 2)) / (3 * N)
    # the same data read as if through the default chain (the old behaviour: 25 Hz torque
    # lag, 500 Hz accelerometer, sin α) cannot match at the truth
    wrong = runup_problem([_record(ideal_clean, S.SensorChain().to_dict())])
    assert wrong.models[0].model.cfg.chain == S.SensorChain()
    chi2_wrong = float(np.sum(wrong.residuals(z) ** 2)) / (3 * N)
    assert 0.5 < chi2_right < 1.6
    assert chi2_wrong > 20 * chi2_right


def test_fit_uses_each_records_chain(ideal_clean):
    # two records, one ideal and one declaring a transparent chain (oversample 1, 1 MHz
    # cut-offs): both fitted jointly under their own chains recover the truth
    transparent = {"oversample": 1, "accel_cutoff_hz": 1e6, "torque_cutoff_hz": 1e6, "alpha_from_eddy": False}
    recs = [
        _record(ideal_clean, None, seed=3, name="a.csv"),
        _record(ideal_clean, transparent, seed=4, name="b.csv"),
    ]
    res = fit(
        recs,
        starts=[(1.15 * K_TRUE, 0.85 * MU_TRUE)],
        windows_s=(),
        max_iter=25,
        lattice=False,
        optimizer="lm",
    )
    unc = analyse(res.z, res.jacobian, res.residuals)
    assert res.K == pytest.approx(K_TRUE, rel=0.05)
    assert res.mu == pytest.approx(MU_TRUE, rel=0.20)
    assert unc.K.ci95[0] < K_TRUE < unc.K.ci95[1] and unc.mu.ci95[0] < MU_TRUE < unc.mu.ci95[1]
    assert unc.chi2_reduced < 1.6


def test_spikes_are_rejected_and_counted(ideal_clean):
    tr = _record(ideal_clean, None, seed=5)
    std = tr.noise_std
    ch = {c: np.array(v) for c, v in tr.channels.items()}
    # a run-up leaves ÿ3 to the post-fit outlier pass (identify.records.screen's hold_suspects)
    ch["y3_ddot"][[7, 21]] += 50 * std["y3_ddot"] * np.array([1.0, -1.0])  # found after the fit
    ch["alpha"][12] -= 50 * std["alpha"]  # found from the data alone
    from dataclasses import replace

    spiky = replace(tr, channels=ch)
    kw = dict(
        starts=[(1.15 * K_TRUE, 0.85 * MU_TRUE)], windows_s=(), max_iter=25, lattice=False, optimizer="lm"
    )
    res = fit([spiky], **kw)
    f = res.faults[0]
    assert f["spikes_before_fit"] == {"alpha": 1, "Md": 0}
    assert f["outliers_after_fit"] == {"y3_ddot": 2}
    assert f["rejected_samples"] == 3 and res.n_residuals == 3 * N - 3
    unc = analyse(res.z, res.jacobian, res.residuals)
    assert res.K == pytest.approx(K_TRUE, rel=0.05) and res.mu == pytest.approx(MU_TRUE, rel=0.20)
    assert unc.chi2_reduced < 1.6 and unc.K.identifiable
    # without screening and rejection the spikes dominate: flagged as a poor fit
    raw = fit([spiky], screen=False, reject_outliers=False, **kw)
    unc_raw = analyse(raw.z, raw.jacobian, raw.residuals)
    assert unc_raw.chi2_reduced > 10 and not unc_raw.K.identifiable
