"""The sensor chain (tbsjax.identify.records) and the identified parameters' units, against
closed forms written here.

* Known inputs through ``measure`` — a ramp and a sine on each filtered channel, a ramp
  of α through the eddy pair — against the chain's analytic response: a first-order
  low-pass y' = (x − y)/τ, τ = 1/(2π f_c), driven by the input held over each fine
  interval (t_{j−1}, t_j] (what the chain documents as exact), then the integrating ADC's
  mean over each sample's points; the eddy pair reads sin α. Bounds are relative to the
  response's largest value; the responses are exact, so the measured errors are rounding.
* K and μ at the edges: SI through ``Params.from_rig`` and a sidecar's ``truth`` keys,
  N/m^1.5 and N·s/m² in the fit's JSON and table, and μ's unit tied to physics (the
  energy a 1 cm/s impact loses).
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

import tbsjax
from tbsjax.identify.records import _sensors as S

CHAIN = S.SensorChain()  # 4 points per sample, 500 Hz accelerometer, 25 Hz torque, eddy pair
M, N, DT = CHAIN.oversample, 40, 0.25e-3  # fine points per sample, samples, fine step (s)
TF = DT * np.arange(M * N)  # the fine grid, from 0
#: relative to the response's largest value: measured ≤ 2e-15 (rounding); a 1 % gain
#: error gives 1e-2, a sample late ≥ 3e-2, the ADC window one fine point early ≥ 6e-3, a
#: cutoff 1 % high ≥ 8e-5 (docs/testing.md)
BOUND = 1e-10
CHANNELS = (("y3_ddot", 500.0), ("Md", 25.0))


def _measure(fine: dict, chain=CHAIN) -> dict:
    import jax.numpy as jnp

    full = {"alpha": np.zeros(M * N), "y3_ddot": np.zeros(M * N), "Md": np.zeros(M * N)}
    full.update(fine)
    out = S.measure({k: jnp.asarray(v) for k, v in full.items()}, DT, chain)
    return {k: np.asarray(v) for k, v in out.items()}


def _adc(fine_values):
    """The integrating ADC: sample i is the mean of its M fine points."""
    return np.asarray(fine_values).reshape(N, M).mean(axis=1)


def _rel(got, ref):
    return float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))


def _ramp_response(c, fc):
    """Response at TF of the low-pass to the held ramp x_j = c·t_j from rest on x_0 = 0:
    y_j = c·(t_j − D(1 − a^j)), a = exp(−2π f_c Δt), D = aΔt/(1 − a) (→ τ − Δt/2)."""
    a = math.exp(-2.0 * math.pi * fc * DT)
    D = a * DT / (1.0 - a)
    return c * (TF - D * (1.0 - a ** np.arange(M * N)))


def _sine_response(amp, f, phase, fc):
    """Response at TF to the held sine x_j = A sin(ω t_j + φ), started at rest on x_0:
    y_j = Im(A H e^{i(ω t_j + φ)}) + C a^j with H = (1 − a)/(1 − a e^{−iωΔt}) (the held
    input's transfer function) and C from y_0 = x_0."""
    a = math.exp(-2.0 * math.pi * fc * DT)
    w = 2.0 * math.pi * f
    H = (1.0 - a) / (1.0 - a * np.exp(-1j * w * DT))
    steady = np.imag(amp * H * np.exp(1j * (w * TF + phase)))
    C = amp * math.sin(phase) - steady[0]
    return steady + C * a ** np.arange(M * N)


@pytest.mark.parametrize("key,fc", CHANNELS)
def test_ramp_through_lowpass_and_adc(key, fc):
    c = 3.0e3  # m/s² per s (or N·m per s): 30 over the 10 ms record
    got = _measure({key: c * TF})[key]
    ref = _adc(_ramp_response(c, fc))
    assert _rel(got, ref) < BOUND
    # the lag settles to D = aΔt/(1 − a) = τ − Δt/2 + Δt²/(12τ) − …: the continuous
    # filter's τ, less half the hold
    tau = 1.0 / (2 * math.pi * fc)
    a = math.exp(-DT / tau)
    assert a * DT / (1 - a) == pytest.approx(tau - DT / 2 + DT**2 / (12 * tau), rel=1e-3)


@pytest.mark.parametrize("key,fc", CHANNELS)
def test_sine_through_lowpass_and_adc(key, fc):
    amp, f, phase = 2.0, 180.0, 0.7  # near the accelerometer's cutoff: gain and lag matter
    got = _measure({key: amp * np.sin(2 * math.pi * f * TF + phase)})[key]
    ref = _adc(_sine_response(amp, f, phase, fc))
    assert _rel(got, ref) < BOUND
    # the held input's gain is the continuous filter's 1/√(1 + (f/f_c)²) to O(ωΔt)
    a = math.exp(-2 * math.pi * fc * DT)
    H = (1 - a) / (1 - a * np.exp(-2j * math.pi * f * DT))
    assert abs(H) == pytest.approx(1 / math.hypot(1, f / fc), rel=0.1)


def test_eddy_pair_reads_sine_of_alpha():
    """(d₂ − d₁)/L of two sensors on a rigid shaft is sin α; α ramps to 0.4 rad (where
    sin α and α differ by 2.6 %), no lag; ideal sensors read α itself."""
    alpha = 0.4 * TF / TF[-1]
    got = _measure({"alpha": alpha})["alpha"]
    assert _rel(got, _adc(np.sin(alpha))) < BOUND
    ideal = S.SensorChain(alpha_from_eddy=False)
    assert _rel(_measure({"alpha": alpha}, ideal)["alpha"], _adc(alpha)) < BOUND
    # σ_α of (d₂ − d₁)/L from two independent sensors of σ_d
    assert S.alpha_noise_from_eddy(1e-6, CHAIN) == pytest.approx(math.sqrt(2) * 1e-6 / 0.10, rel=1e-15)


def test_ideal_chain_samples_the_signal_at_the_sample_times():
    """No sensors block: each sample is the physical quantity at t_i (one point, no filter)."""
    import jax.numpy as jnp

    t = 1e-3 * np.arange(1, 11)
    tf = np.asarray(S.fine_times(jnp.asarray(t), S.IDEAL.oversample))
    np.testing.assert_array_equal(tf, t)
    x = np.sin(300.0 * t)
    out = S.measure({k: jnp.asarray(x) for k in ("alpha", "y3_ddot", "Md")}, 1e-3, S.IDEAL)
    for k in ("alpha", "y3_ddot", "Md"):
        np.testing.assert_array_equal(np.asarray(out[k]), x)


# --- the identified parameters' units at the edges -------------------------------------------

K_SI, MU_SI = 2.0e9, 7.83e7  # N/m^1.5, N·s/m² (n = 1): the stand-ins' truth (data/README.md)


def test_K_and_mu_pass_through_the_rig_constructor_in_si():
    """Rig units are mm and rpm only; K and μ are SI on the way in and out."""
    p = tbsjax.Params.from_rig(clearance_mm=0.07, rpm=183.0, K=K_SI, mu=MU_SI)
    assert float(p.K) == K_SI and float(p.mu) == MU_SI
    assert p.to_dict()["K"] == K_SI and p.to_dict()["mu"] == MU_SI
    with pytest.raises(tbsjax.InputError, match=r"^K: must be > 0 N/m\^1\.5, got -1$"):
        tbsjax.Params.from_rig(K=-1.0)


def test_fit_json_and_table_state_K_and_mu_in_si(tmp_path):
    """A sidecar's truth (SI keys K, mu) read back, and the fit's JSON and table at an
    optimum z = (K, μ) in the fit coordinates: the numbers in N/m^1.5 and N·s/m², the
    units named, and μ's value tied to physics (a 1 cm/s impact then loses 25 %)."""
    from tbsjax.identify import analysis as report
    from tbsjax.identify import coords as L
    from tbsjax.identify import read_trace, write_trace
    from tbsjax.identify.analysis import analyse

    t = 1e-3 * np.arange(1, 31)
    zeros = np.zeros_like(t)
    write_trace(
        tmp_path / "r.csv",
        t=t,
        theta1=183.0 * tbsjax.RPM * t,
        channels={"alpha": zeros, "y3_ddot": zeros, "Md": zeros},
        clearance_mm=0.07,
        rpm=183.0,
        sidecar={"start": "at rest", "truth": {"K": K_SI, "mu": MU_SI, "n": 1.0}},
    )
    trace = read_trace(tmp_path / "r.csv")
    assert trace.truth == {"K": K_SI, "mu": MU_SI}
    z = L.from_physical(K_SI, MU_SI)
    K, mu = (float(v) for v in L.to_physical(z))
    assert K == pytest.approx(K_SI, rel=1e-14) and mu == pytest.approx(MU_SI, rel=1e-14)
    rng = np.random.default_rng(0)
    J, r = rng.standard_normal((200, 2)) * 300.0, rng.standard_normal(200)
    unc = analyse(z, J, r)
    result = SimpleNamespace(
        loss=0.5 * float(r @ r),
        n_residuals=200,
        optimizer="lm",
        iterations=3,
        evaluations=4,
        seconds=1.0,
        converged=True,
        noise_source="sidecar",
        stages=[],
        starts=[],
        faults=[],
        problem=None,
    )
    out = report.result_dict(result, unc, [trace])
    assert out["K"]["estimate"] == pytest.approx(K_SI, rel=1e-14)
    assert out["mu"]["estimate"] == pytest.approx(MU_SI, rel=1e-14)
    assert out["K"]["truth"] == K_SI and out["mu"]["truth"] == MU_SI
    assert out["units"]["K"] == "N/m^1.5" and out["units"]["mu"].startswith("N*s/m^2")
    assert out["energy_loss_1cm_s"] == pytest.approx(0.25, abs=0.01)
    text = report.table(out)
    row_K = next(line for line in text.splitlines() if line.startswith("K (N/m^1.5)"))
    row_mu = next(line for line in text.splitlines() if line.startswith("mu (N·s/m²)"))
    assert float(row_K.split()[2]) == pytest.approx(K_SI, rel=1e-3)
    assert float(row_mu.split()[2]) == pytest.approx(MU_SI, rel=1e-3)
