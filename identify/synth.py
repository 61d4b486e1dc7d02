"""Synthetic stand-ins for the rig's traces (one seeded, reproducible command).

Each stand-in is the run-up of the mechanism from the paper's §5 initial state
(nominal mechanism, shaft centred) over a window of ``window_s`` seconds, simulated
with a tolerance 1000× tighter than the fit's (so the fit's own solver error is part
of what it must tolerate), passed through the sensor chain of
:mod:`identify.sensors`, plus Gaussian noise of a stated fraction of each channel's
clean range. The truth and the noise levels are written into the sidecar.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import InputError, Params, SolverConfig, solve_cycles
from tbsjax.restitution import energy_loss

from .loss import FIT_SCENE
from .sensors import SensorChain, fine_times, measure
from .traces import CHANNELS, REQUIRED, write_trace

#: the rig's conditions (paper §6): clearance (mm) × crank speed (rpm)
RIG_CONDITIONS = tuple((c, r) for c in (0.07, 0.13) for r in (75.0, 183.0, 429.0))
#: true contact law of the stand-ins: K (N/m^1.5) and μ that makes a 1 cm/s impact
#: of the 1.05 kg slider lose 25% of its energy (tbsjax.restitution.mu_for_restitution)
TRUE_K = 2.0e9
TRUE_MU = 7.83e7
#: noise std as a fraction of each clean channel's range (M_d from motor power is noisier)
NOISE_FRACTION = {"alpha": 0.02, "y3_ddot": 0.02, "Md": 0.04}
#: generation solver: same method, 1000× tighter tolerance than identify.loss.FIT_SOLVER
#: the recorded window: the first 0.15 s of the run-up (about one crank cycle at 429 rpm,
#: where the rattling motion is still deterministic; see docs/identify.md) at 1 kHz
WINDOW_S = 0.15
SAMPLE_RATE_HZ = 1000.0
SYNTH_SOLVER = SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9, max_steps=1_000_000)


@dataclass(frozen=True)
class SynthSpec:
    """What one stand-in is made of (SI inside, rig units in names that say so)."""

    clearance_mm: float
    rpm: float
    K: float = TRUE_K
    mu: float = TRUE_MU
    window_s: float = WINDOW_S
    sample_rate_hz: float = SAMPLE_RATE_HZ
    chain: SensorChain = SensorChain()

    @property
    def n_samples(self) -> int:
        return int(round(self.window_s * self.sample_rate_hz))


def sample_times(spec: SynthSpec) -> np.ndarray:
    """(N,) sample times at the DAQ's fixed rate; sample i ends its integration
    interval at t_i = (i + 1)/f_s, so the first one covers (0, 1/f_s]."""
    return np.arange(1, spec.n_samples + 1) / spec.sample_rate_hz


def clean_channels(spec: SynthSpec, *, solver: SolverConfig = SYNTH_SOLVER):
    """Noise-free sampled channels (dict name -> (N,)) and θ1 (N,) of one stand-in."""
    p = Params.from_rig(clearance_mm=spec.clearance_mm, rpm=spec.rpm, K=spec.K, mu=spec.mu)
    t = sample_times(spec)
    t_fine = fine_times(t, spec.chain.oversample)
    sol = _solve(p, t_fine, solver)
    if not bool(sol.ok):
        raise tbsjax.SimulationError(
            f"synth: solve failed at {spec.clearance_mm} mm, {spec.rpm} rpm "
            f"({tbsjax.solve.status_name(sol.status)} after {int(sol.steps)} steps)")
    clean = measure(sol.observables, t_fine[1] - t_fine[0], spec.chain)
    theta1 = float(p.theta10) + float(p.omega) * t
    return {k: np.asarray(v) for k, v in clean.items()}, theta1


_SOLVE = {}


def _solve(p, t_fine, solver):
    key = (solver, t_fine.shape)
    if key not in _SOLVE:
        _SOLVE[key] = jax.jit(lambda pp, ts: solve_cycles(pp, 1.0, scene=FIT_SCENE, solver=solver,
                                                          samples=2, t_save=ts))
    return _SOLVE[key](p, jnp.asarray(t_fine))


def noise_levels(clean: dict, fractions: dict = NOISE_FRACTION) -> dict:
    """Noise std (SI) of each channel: a fraction of its clean range."""
    return {c: float(fractions[c] * np.ptp(clean[c])) for c in CHANNELS}


def make_trace_files(out_dir, *, seed: int = 0, conditions=RIG_CONDITIONS, K=TRUE_K, mu=TRUE_MU,
                     window_s: float = WINDOW_S, sample_rate_hz: float = SAMPLE_RATE_HZ,
                     chain: SensorChain = SensorChain(), prefix: str = "rig",
                     command: str | None = None, progress=print) -> list[Path]:
    """Write one stand-in per (clearance_mm, rpm) condition into out_dir.

    File names: {prefix}_{clearance µm}um_{rpm}rpm.csv (+ .json). Seeds: trace k uses
    numpy's default_rng([seed, k]), so each file is reproducible on its own."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed: must be an integer >= 0, got {seed!r}")
    if not 0 < window_s <= 20:
        raise InputError(f"window_s: must be in (0, 20] s, got {window_s!r}")
    if not 10 <= sample_rate_hz <= 1e6:
        raise InputError(f"sample_rate_hz: must be in [10, 1e6] Hz, got {sample_rate_hz!r}")
    if window_s * sample_rate_hz < 8:
        raise InputError(f"window_s: {window_s:g} s at {sample_rate_hz:g} Hz gives fewer than 8 samples")
    out = Path(out_dir)
    written = []
    for k, (clearance_mm, rpm) in enumerate(conditions):
        spec = SynthSpec(float(clearance_mm), float(rpm), float(K), float(mu), float(window_s),
                         float(sample_rate_hz), chain)
        clean, theta1 = clean_channels(spec)
        std = noise_levels(clean)
        noisy = _add_noise(clean, std, np.random.default_rng([seed, k]))
        p = Params.from_rig(clearance_mm=spec.clearance_mm, rpm=spec.rpm, K=spec.K, mu=spec.mu)
        loss = float(energy_loss(p))
        sidecar = {
            "start": "paper §5 initial state (nominal mechanism, shaft centred) at t = 0",
            "theta10_rad": 0.0,
            "window_s": spec.window_s,
            "sensors": chain.to_dict(),
            "noise_std": {REQUIRED[c]: std[c] for c in CHANNELS},
            "noise_fraction_of_range": {REQUIRED[c]: NOISE_FRACTION[c] for c in CHANNELS},
            "truth": {"K": spec.K, "mu": spec.mu, "n": 1.0, "energy_loss_1cm_s": loss},
            "generator": {"command": command or f"identify synth --out {out_dir} --seed {seed}",
                          "seed": seed, "index": k, "solver": {
                              "name": SYNTH_SOLVER.name, "rtol": SYNTH_SOLVER.rtol,
                              "atol": SYNTH_SOLVER.atol}},
        }
        name = f"{prefix}_{int(round(spec.clearance_mm * 1000)):03d}um_{int(round(spec.rpm))}rpm.csv"
        paths = write_trace(out / name, t=sample_times(spec), theta1=theta1, channels=noisy,
                            clearance_mm=spec.clearance_mm, rpm=spec.rpm, sidecar=sidecar)
        progress(f"wrote {paths[0]} ({spec.n_samples} samples, noise "
                 + ", ".join(f"{c} {std[c]:.3g}" for c in CHANNELS) + ")")
        written.append(paths[0])
    return written


def _add_noise(clean, std, rng):
    return {c: clean[c] + std[c] * rng.standard_normal(clean[c].shape) for c in CHANNELS}
