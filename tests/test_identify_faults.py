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


# --- the post-fit outlier pass judges only a fit that reproduces the record --------------


def _residuals(seed, systematic=0.0, spikes=0, share=0.0):
    """Weighted residuals (3, 400) of a fit: unit noise, a systematic misfit of this
    amplitude (a wrong model), `spikes` 20-σ samples in α, and a `share` of α at 12 σ."""
    rng = np.random.default_rng(seed)
    r = rng.standard_normal((3, 400)) + systematic * np.sin(np.linspace(0, 12, 400))[None, :]
    r[0, 5 : 5 + spikes] = 20.0
    k = int(share * 400)
    r[0, 100 : 100 + k] = 12.0
    return r


class _Model:
    def __init__(self, rec, r):
        self.record, self._r = rec, r

    def residuals(self, z):
        return self._r.reshape(-1)


class _Problem:
    def __init__(self, model):
        self.models = [model]

    def blocks(self):
        return [(0, self.models[0].record.mask.size)]


def _judge(r, held=None):
    """reject_outliers on one record with residuals r: (changed, record, report)."""
    from tbsjax.identify.records import FaultReport, PreparedRecord, reject_outliers

    held = np.zeros(r.shape, bool) if held is None else held
    rec = PreparedRecord(None, np.zeros(r.shape), ~held, np.ones(3), "sidecar", held.copy())
    rep = FaultReport(spikes_data={c: int(held[i].sum()) for i, c in enumerate(CHANNELS)})
    changed = reject_outliers(_Problem(_Model(rec, r)), np.zeros(2), r.reshape(-1), [rep])
    return changed, rec, rep


def test_a_good_fit_masks_exactly_its_spikes():
    from tbsjax.identify.records import misfit_reason, residual_outliers

    r = _residuals(0, spikes=3)
    mask = np.ones(r.shape, bool)
    flag = residual_outliers(r, mask)
    assert flag.sum() == 3 and flag[0, 5:8].all()
    assert misfit_reason(r, mask, flag) is None
    changed, rec, rep = _judge(r)
    assert changed and rep.outliers_fit == {"alpha": 3} and rep.not_judged is None
    assert (~rec.mask).sum() == 3


def test_a_poor_fit_masks_nothing_and_says_so():
    """A wrong model (systematic misfit, χ²/n > 5) with 6 held-out suspects: nothing is
    masked after the fit, the suspects stay out, the report names the misfit."""
    r = _residuals(1, systematic=3.0, spikes=6)
    held = np.zeros(r.shape, bool)
    held[0, 5:11] = True
    changed, rec, rep = _judge(r, held)
    assert not changed
    assert rep.outliers_fit == {} and rep.kept_after_fit == {}
    import re

    assert "does not fit" in rep.not_judged
    assert float(re.search(r"reduced chi2 ([\d.]+)", rep.not_judged).group(1)) > 5.0
    assert (~rec.mask).sum() == 6 and rec.held_out[0, 5:11].all()
    assert rep.to_dict()["not_judged"] == rep.not_judged


def test_more_outliers_than_a_sensor_makes_is_the_models_misfit():
    """8 % of α at 12 σ: the kept samples fit (χ²/n ≈ 1) but a channel would lose more
    than MAX_OUTLIER_FRACTION (5 %), so nothing is masked."""
    from tbsjax.identify.records import residual_outliers

    r = _residuals(2, share=0.08)
    assert residual_outliers(r, np.ones(r.shape, bool)).sum() == 32
    changed, rec, rep = _judge(r)
    assert not changed and rec.mask.all()
    assert "8.0% of channel 0" in rep.not_judged
