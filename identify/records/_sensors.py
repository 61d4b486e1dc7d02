"""The rig's signal chain, shared by data generation and fitting (differentiable).

What a sample of each channel is (a model of the rig, our decisions where the paper
is silent; see docs/identify.md):

* **α** from two eddy-current displacement sensors a distance ``eddy_spacing_m``
  apart along the shaft, each reading the shaft's offset normal to the sleeve axis:
  α_meas = (d₂ − d₁)/L = sin α for a rigid shaft. Their bandwidth (~10 kHz) is far
  above the sampling rate, so no lag. Each sensor's noise σ_d gives
  σ_α = √2 σ_d / L.
* **ÿ3** from an accelerometer on the slider (gravity offset removed by its
  calibration) behind a first-order low-pass at ``accel_cutoff_hz`` (its mounting
  resonance / charge amplifier): impact spikes are smoothed, as on a real rig.
* **M_d** derived from the motor's electrical power, P/ω, which is slower and
  noisier: a first-order lag at ``torque_cutoff_hz``.
* Every channel is then sampled by an integrating ADC: a sample at t_i is the mean
  of the filtered signal over (t_i − Δ, t_i], computed from ``oversample`` points per
  interval. Additive white Gaussian noise (std per channel) comes last, so the
  residuals of a fit are independent with known variances.

Measured data are never smoothed before a fit (the paper's zero-phase 40 Hz smoothing
of its Fig. 14 would correlate the noise and void the Fisher covariance).

This is the one chain: the run-up model, the periodic model (over one preceding
revolution of the orbit, so the filters start in their periodic state), the
statistics model and the stand-ins all pass their signals through `measure`.

Shapes: fine-grid signals (N·m,), sampled signals (N,), with N samples and
m = ``oversample``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import jax
import jax.numpy as jnp

from tbsjax import InputError

__all__ = [
    "IDEAL",
    "SensorChain",
    "alpha_noise_from_eddy",
    "block_mean",
    "fine_times",
    "first_order_lowpass",
    "measure",
]


@dataclass(frozen=True)
class SensorChain:
    """Static description of the signal chain (hashable: part of the compiled fit).

    Attributes:
        oversample: m, model points per sample interval of the integrating ADC.
        eddy_spacing_m: L, the distance between the two eddy-current sensors, m.
        accel_cutoff_hz: the accelerometer's first-order low-pass, Hz (None: no filter).
        torque_cutoff_hz: the torque channel's first-order lag, Hz (None: no filter).
        alpha_from_eddy: α read as (d₂ − d₁)/L = sin α (False: α itself).
    """

    oversample: int = 4
    eddy_spacing_m: float = 0.10
    accel_cutoff_hz: float | None = 500.0
    torque_cutoff_hz: float | None = 25.0
    alpha_from_eddy: bool = True

    def __post_init__(self):
        if (
            isinstance(self.oversample, bool)
            or not isinstance(self.oversample, int)
            or not 1 <= self.oversample <= 64
        ):
            raise InputError(f"oversample: must be an integer in [1, 64], got {self.oversample!r}")
        for name in ("eddy_spacing_m", "accel_cutoff_hz", "torque_cutoff_hz"):
            v = getattr(self, name)
            if v is None and name != "eddy_spacing_m":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InputError(
                    f"{name}: must be a number > 0{'' if name == 'eddy_spacing_m' else ' or null (no filter)'}, got {v!r}"
                )
        if not isinstance(self.alpha_from_eddy, bool):
            raise InputError(f"alpha_from_eddy: must be true or false, got {self.alpha_from_eddy!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict | None) -> SensorChain:
        """The chain a sidecar's ``sensors`` block declares.

        Keys it omits take the defaults of this class. An unknown key is an InputError
        (a typo must not pass as the default chain).
        """
        if not d:
            return cls()
        if not isinstance(d, dict):
            raise InputError(f"sensors: must be an object, got {d!r}")
        names = ("oversample", "eddy_spacing_m", "accel_cutoff_hz", "torque_cutoff_hz", "alpha_from_eddy")
        unknown = [k for k in d if k not in names]
        if unknown:
            raise InputError(f"sensors.{unknown[0]}: unknown key (known: {', '.join(names)})")
        return cls(**{k: d[k] for k in names if k in d})


#: a sidecar without a ``sensors`` block: point samples at t_s of the physical
#: quantities, no filter
IDEAL = SensorChain(oversample=1, accel_cutoff_hz=None, torque_cutoff_hz=None, alpha_from_eddy=False)


def fine_times(t_samples, oversample: int):
    """Times (N·m,) at which the model is evaluated for samples at t_samples (N,).

    Sample i integrates (t_i − Δ, t_i]; its m points sit at t_i − Δ·(m−1−j)/m.

    Args:
        t_samples: (N,) sample times, s (evenly spaced).
        oversample: m, the points per sample.

    Returns:
        (N·m,) the fine times, s.
    """
    t = jnp.asarray(t_samples)
    dt = (t[-1] - t[0]) / (t.shape[0] - 1)
    offs = -dt * (oversample - 1 - jnp.arange(oversample)) / oversample
    return (t[:, None] + offs[None, :]).reshape(-1)


def first_order_lowpass(x, dt, cutoff_hz):
    """Causal first-order low-pass (exact for a piecewise-constant input): y' = (x − y)/τ.

    x (M,) sampled every dt (s); τ = 1/(2π f_c); starts at rest on x[0].
    """
    a = jnp.exp(-2.0 * jnp.pi * cutoff_hz * dt)

    def step(y, xk):
        y = a * y + (1.0 - a) * xk
        return y, y

    _, y = jax.lax.scan(step, x[0], x)
    return y


def block_mean(x_fine, oversample: int):
    """Integrating ADC: mean of each consecutive block of `oversample` points (N·m,) -> (N,)."""
    return x_fine.reshape(-1, oversample).mean(axis=1)


def measure(fine: dict, dt_fine, chain: SensorChain) -> dict:
    """Noise-free sampled channels from model signals on the fine grid.

    Args:
        fine: 'alpha' (rad), 'y3_ddot' (m/s²), 'Md' (N·m), each (N·m,).
        dt_fine: the fine grid's step, s.
        chain: the sensor chain.

    Returns:
        The same keys, (N,) each.
    """
    return measure_segment(fine, dt_fine, chain)[0]


def measure_segment(fine: dict, dt_fine, chain: SensorChain, filters0=None):
    """`measure` over one stretch of the fine grid whose filters start from given outputs.

    Args:
        fine: 'alpha' (rad), 'y3_ddot' (m/s²), 'Md' (N·m), each (N·m,).
        dt_fine: the fine grid's step, s.
        chain: the sensor chain.
        filters0: the outputs of the chain's filters (the accelerometer's, then the torque
            channel's, those it has) just before the first point; None: at rest on their
            first inputs (a record's lead-in).

    Returns:
        ({channel: (N,)}, (n_filters,) the filters' outputs at the last point).
    """
    m = chain.oversample
    # (d2 − d1)/L of two displacement sensors, or α itself (ideal sensors)
    alpha = jnp.sin(fine["alpha"]) if chain.alpha_from_eddy else fine["alpha"]
    out, ends, k = {"alpha": block_mean(alpha, m)}, [], 0
    for name, fc in (("y3_ddot", chain.accel_cutoff_hz), ("Md", chain.torque_cutoff_hz)):
        x = fine[name]
        if fc is not None:
            # a filter started from output f is the chain's filter run over [f, x]
            x0 = x[:1] if filters0 is None else jnp.reshape(filters0[k], (1,))
            x = first_order_lowpass(jnp.concatenate([x0, x]), dt_fine, fc)[1:]
            ends.append(x[-1])
            k += 1
        out[name] = block_mean(x, m)
    return out, (jnp.stack(ends) if ends else jnp.zeros((0,)))


def alpha_noise_from_eddy(sigma_displacement_m, chain: SensorChain):
    """σ_α (rad) of α = (d₂ − d₁)/L from two independent sensors of std σ_d (m)."""
    return math.sqrt(2.0) * sigma_displacement_m / chain.eddy_spacing_m
