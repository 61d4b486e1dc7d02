"""Synthetic stand-ins for the rig's traces (one seeded, reproducible command).

Each stand-in is the run-up of the mechanism from the paper's §5 initial state
(nominal mechanism, shaft centred) over a window of ``window_s`` seconds, simulated
with a tolerance 1000× tighter than the fit's (so the fit's own solver error is part
of what it must tolerate), passed through the sensor chain of
`identify.records`, plus Gaussian noise of a stated fraction of each channel's
clean range. The truth and the noise levels are written into the sidecar.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import InputError, Params, SolverConfig, solve_cycles
from tbsjax.model import energy_loss

from ..models import FIT_SCENE
from ..records import CHANNELS, REQUIRED, SensorChain, fine_times, measure, write_trace

__all__ = [
    "NOISE_FRACTION",
    "QS_CONDITIONS",
    "QS_RECORD_CYCLES",
    "QS_SOLVER",
    "RIG_CONDITIONS",
    "SAMPLE_RATE_HZ",
    "SYNTH_SOLVER",
    "TRUE_K",
    "TRUE_MU",
    "WINDOW_S",
    "SynthSpec",
    "clean_channels",
    "make_quasi_steady_files",
    "make_trace_files",
    "noise_levels",
    "quasi_steady_record",
    "sample_times",
    "settle",
]

#: the rig's conditions (paper §6): clearance (mm) × crank speed (rpm)
RIG_CONDITIONS = tuple((c, r) for c in (0.07, 0.13) for r in (75.0, 183.0, 429.0))
#: true contact law of the stand-ins: K (N/m^1.5) and μ that makes a 1 cm/s impact
#: of the 1.05 kg slider lose 25% of its energy (tbsjax.model.mu_for_restitution)
TRUE_K = 2.0e9
TRUE_MU = 7.83e7
#: noise std as a fraction of each clean channel's range (M_d from motor power is noisier)
NOISE_FRACTION = {"alpha": 0.02, "y3_ddot": 0.02, "Md": 0.04}
#: generation solver: same method, 1000× tighter tolerance than identify.models.FIT_SOLVER
#: the recorded window: the first 0.15 s of the run-up (about one crank cycle at 429 rpm,
#: where the rattling motion is still deterministic; see docs/identify.md) at 1 kHz
WINDOW_S = 0.15
SAMPLE_RATE_HZ = 1000.0
SYNTH_SOLVER = SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9, max_steps=1_000_000)


@dataclass(frozen=True)
class SynthSpec:
    """What one stand-in is made of (SI inside, rig units in names that say so).

    Attributes:
        clearance_mm: the TBS joint's radial clearance, mm.
        rpm: the crank speed, rpm.
        K: the contact stiffness, N/m^1.5.
        mu: the contact damping, N·s/m^(1+n).
        window_s: the recorded window of a run-up, s (from t = 0).
        sample_rate_hz: the DAQ's sample rate, Hz.
        chain: the sensor chain the channels pass through.
    """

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
    """(N,) sample times at the DAQ's fixed rate.

    Sample i ends its integration interval at t_i = (i + 1)/f_s, so the first one covers
    (0, 1/f_s].

    Args:
        spec: the stand-in (its window and sample rate).

    Returns:
        np.ndarray: (N,) times, s, N = round(window_s · sample_rate_hz).
    """
    return np.arange(1, spec.n_samples + 1) / spec.sample_rate_hz


def clean_channels(spec: SynthSpec, *, solver: SolverConfig = SYNTH_SOLVER):
    """Noise-free sampled channels (dict name -> (N,)) and θ1 (N,) of one stand-in.

    Args:
        spec: the stand-in (condition, truth, window, rate and chain).
        solver: the generation solver of the run-up from the paper's §5 start.

    Returns:
        tuple: ({channel: (N,) SI values through spec.chain}, θ1 (N,) rad).

    Raises:
        SimulationError: the solve failed.
    """
    p = Params.from_rig(clearance_mm=spec.clearance_mm, rpm=spec.rpm, K=spec.K, mu=spec.mu)
    t = sample_times(spec)
    t_fine = fine_times(t, spec.chain.oversample)
    sol = _solve(p, t_fine, solver, what="run-up")
    clean = measure(sol.observables, t_fine[1] - t_fine[0], spec.chain)
    theta1 = float(p.theta10) + float(p.omega) * t
    return {k: np.asarray(v) for k, v in clean.items()}, theta1


_SOLVE = {}


def _solve(p, t_save, solver, *, what, y0=None, adjoint="recursive"):
    """The stand-in's solve saving at t_save from y0; SimulationError if it fails.

    Compiled once per solver, grid and start kind; y0 None is the paper's centred start.
    """
    key = (solver, np.shape(t_save), y0 is None, adjoint)
    if key not in _SOLVE:
        _SOLVE[key] = jax.jit(
            lambda pp, ts, yy: solve_cycles(
                pp, 1.0, scene=FIT_SCENE, solver=solver, samples=2, t_save=ts, y0=yy, adjoint=adjoint
            )
        )
    sol = _SOLVE[key](p, jnp.asarray(t_save), None if y0 is None else jnp.asarray(y0))
    if not bool(sol.ok):
        raise tbsjax.SimulationError(
            f"synth: {what} solve failed at {float(p.r0) / tbsjax.MM:g} mm, "
            f"{float(p.omega) / tbsjax.RPM:g} rpm ({tbsjax.solve.status_name(sol.status)} after "
            f"{int(sol.steps)} steps)"
        )
    return sol


def noise_levels(clean: dict, fractions: dict = NOISE_FRACTION) -> dict:
    """Noise std (SI) of each channel: a fraction of its clean range.

    Args:
        clean: {channel: (N,)} the noise-free channels, SI.
        fractions: {channel: fraction of its range (max − min)}.

    Returns:
        dict: {channel: noise std in the channel's SI unit}.
    """
    return {c: float(fractions[c] * np.ptp(clean[c])) for c in CHANNELS}


def make_trace_files(
    out_dir,
    *,
    seed: int = 0,
    conditions=RIG_CONDITIONS,
    K=TRUE_K,
    mu=TRUE_MU,
    window_s: float = WINDOW_S,
    sample_rate_hz: float = SAMPLE_RATE_HZ,
    chain: SensorChain = SensorChain(),
    prefix: str = "rig",
    command: str | None = None,
    progress=print,
    overwrite: bool = True,
) -> list[Path]:
    """Write one stand-in per (clearance_mm, rpm) condition into out_dir.

    File names: {prefix}_{clearance µm}um_{rpm}rpm.csv (+ .json). Seeds: trace k uses
    numpy's default_rng([seed, k]), so each file is reproducible on its own.

    Args:
        out_dir: the folder written into.
        seed: an integer ≥ 0, the noise's seed.
        conditions: (clearance_mm, rpm) pairs, one record each.
        K: the true contact stiffness, N/m^1.5.
        mu: the true contact damping, N·s/m^(1+n).
        window_s: the recorded window from t = 0, s, in (0, 20].
        sample_rate_hz: the DAQ's sample rate, Hz, in [10, 1e6].
        chain: the sensor chain the channels pass through.
        prefix: the files' name prefix.
        command: the command the sidecar says made the file (None: an ``identify synth``
            line).
        progress: called with one line per file written.
        overwrite: replace files of the same names; False: refuse before any solve if
            one exists.

    Returns:
        list[Path]: the CSV files written (each beside its JSON sidecar).

    Raises:
        InputError: a bad seed, window or sample rate (fewer than 8 samples), or (with
            overwrite False) a file that would be replaced.
    """
    _check_seed(seed)
    if not 0 < window_s <= 20:
        raise InputError(f"window_s: must be in (0, 20] s, got {window_s!r}")
    if not 10 <= sample_rate_hz <= 1e6:
        raise InputError(f"sample_rate_hz: must be in [10, 1e6] Hz, got {sample_rate_hz!r}")
    if window_s * sample_rate_hz < 8:
        raise InputError(f"window_s: {window_s:g} s at {sample_rate_hz:g} Hz gives fewer than 8 samples")
    out = Path(out_dir)
    conditions = [(float(c), float(r)) for c, r in conditions]
    names = [f"{prefix}_{int(round(c * 1000)):03d}um_{int(round(r))}rpm.csv" for c, r in conditions]
    _refuse_existing(out, names, overwrite)
    written = []
    for k, ((clearance_mm, rpm), name) in enumerate(zip(conditions, names)):
        spec = SynthSpec(
            float(clearance_mm),
            float(rpm),
            float(K),
            float(mu),
            float(window_s),
            float(sample_rate_hz),
            chain,
        )
        clean, theta1 = clean_channels(spec)
        std = noise_levels(clean)
        noisy = _add_noise(clean, std, np.random.default_rng([seed, k]))
        sidecar = {
            "start": "paper §5 initial state (nominal mechanism, shaft centred) at t = 0",
            "theta10_rad": 0.0,
            "window_s": spec.window_s,
            **_stated(chain, std, spec.clearance_mm, spec.rpm, spec.K, spec.mu),
            "generator": {
                "command": command or f"identify synth --out {out_dir} --seed {seed}",
                "seed": seed,
                "index": k,
                "solver": {"name": SYNTH_SOLVER.name, "rtol": SYNTH_SOLVER.rtol, "atol": SYNTH_SOLVER.atol},
            },
        }
        cond = (spec.clearance_mm, spec.rpm)
        path = _write(out / name, sample_times(spec), theta1, noisy, cond, sidecar)
        progress(
            f"wrote {path} ({spec.n_samples} samples, noise "
            + ", ".join(f"{c} {std[c]:.3g}" for c in CHANNELS)
            + ")"
        )
        written.append(path)
    return written


def _refuse_existing(out: Path, names: list[str], overwrite: bool) -> None:
    """Unless overwrite: refuse, before any solve, to replace a record or sidecar of these names."""
    if overwrite:
        return
    there = [out / f for n in names for f in (n, n[: -len(".csv")] + ".json") if (out / f).exists()]
    if there:
        n = len(there) - 1
        more = f" (and {n} more file{'s' if n > 1 else ''})" if n else ""
        raise InputError(f"out_dir: {there[0]} exists{more}: writing would replace it")


def _add_noise(clean, std, rng):
    return {c: clean[c] + std[c] * rng.standard_normal(clean[c].shape) for c in CHANNELS}


def _stated(chain, std, clearance_mm, rpm, K, mu) -> dict:
    """The sidecar keys every stand-in states: its chain, noise and truth."""
    p = Params.from_rig(clearance_mm=clearance_mm, rpm=rpm, K=K, mu=mu)
    return {
        "sensors": chain.to_dict(),
        "noise_std": {REQUIRED[c]: std[c] for c in CHANNELS},
        "noise_fraction_of_range": {REQUIRED[c]: NOISE_FRACTION[c] for c in CHANNELS},
        "truth": {"K": float(K), "mu": float(mu), "n": 1.0, "energy_loss_1cm_s": float(energy_loss(p))},
    }


def _write(path, t, theta1, channels, condition, sidecar, **kw) -> Path:
    clearance_mm, rpm = condition
    kw.update(t=t, theta1=theta1, channels=channels, clearance_mm=clearance_mm, rpm=rpm, sidecar=sidecar)
    return write_trace(path, **kw)[0]


def _check_seed(seed):
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed: must be an integer >= 0, got {seed!r}")


# --- quasi-steady records (what a rig records: settled motion, unknown state) --------------

#: conditions of the quasi-steady stand-ins: clearance (mm) × crank speed (rpm)
QS_CONDITIONS = tuple((c, r) for c in (0.07, 0.13) for r in (75.0, 183.0, 300.0, 429.0))
#: crank cycles recorded per speed (2–4: more where the motion rattles)
QS_RECORD_CYCLES = {75.0: 2.0, 183.0: 3.0, 300.0: 3.0, 429.0: 4.0}
#: generator of the quasi-steady records: the fused Kvaerno5 at 1e-9, a different method
#: (implicit ESDIRK) and a 1000× tighter tolerance than the fit's Tsit5 at 1e-6
QS_SOLVER = SolverConfig(name="Kvaerno5", rtol=1e-9, atol=1e-9, max_steps=4_000_000)
#: settled when one more cycle changes every channel by less than this fraction of its
#: noise std (a margin of 100 below the noise), checked on cycle-periodic sample grids
QS_SETTLE_MARGIN = 0.01
#: cycles simulated per settling chunk, and the most a record may settle for; a record that
#: does not settle by then (the rattling 429 rpm motion) is recorded after QS_MAX_CYCLES
QS_CHUNK_CYCLES = 4
QS_MAX_CYCLES = 48
#: the sensor chain's filters run from this long before the first sample (16 torque-filter
#: time constants: the start-up transient is below 1e-7 of the signal)
QS_LEAD_S = 0.1
#: encoder resolution of the θ1 column (counts per revolution; rounded to the nearest count)
QS_ENCODER_COUNTS = 4096


def settle(p, sample_rate_hz, *, solver=QS_SOLVER, progress=None):
    """Simulate whole crank cycles from the paper's §5 start until the motion has settled.

    Each cycle is observed on the same phase grid (j/f_s after its start, j < f_s·T), so
    cycle k and k − 1 are compared sample by sample: the change Δ_k = max over channels
    of max |x_k − x_{k−1}| / σ (σ = the noise std the record will get). Settled at the
    first cycle k with Δ_k < QS_SETTLE_MARGIN, checked after each QS_CHUNK_CYCLES. Returns
    (state at the end of the settled cycle (n_states,), cycles simulated, settled: bool,
    [Δ_k per cycle]); a motion that has not settled after QS_MAX_CYCLES (rattling)
    returns the state after those.

    A settling loop of its own, beside tbsjax.periodic.settle (a fixed number of
    revolutions, traced) and the steady sweep's pool (many members in lockstep, judged on
    the state): a stand-in is settled when its *observables* stop changing at the scale
    of the noise it will get, which neither of those can judge, and it runs on the
    generator's own solver, not the fit's.
    """
    noise_fractions, margin, chunk, max_cycles = (
        NOISE_FRACTION,
        QS_SETTLE_MARGIN,
        QS_CHUNK_CYCLES,
        QS_MAX_CYCLES,
    )
    T = float(p.period)
    grid = np.arange(int(T * sample_rate_hz)) / sample_rate_hz  # one cycle's phase grid
    t_save = (np.arange(chunk)[:, None] * T + np.concatenate([grid, [T]])[None, :]).reshape(-1)
    y = np.asarray(tbsjax.solve.initial_y(p, FIT_SCENE))
    changes, prev, std, done = [], None, None, 0
    while done < max_cycles:
        # θ1(t) = θ10 + ωt: a solve restarted at a cycle end from its state is the same motion
        sol = _solve(p, t_save, solver, what="quasi-steady", y0=y, adjoint="forward")
        obs = np.stack([np.asarray(sol.observables[c]) for c in CHANNELS]).reshape(3, chunk, -1)
        y = np.asarray(sol.y)[-1]
        cycles = obs[:, :, :-1]  # (3, chunk, n_grid): the grid without each cycle's end
        if std is None:
            std = np.array([noise_fractions[c] * np.ptp(cycles[i, -1]) for i, c in enumerate(CHANNELS)])
        for k in range(chunk):
            cur = cycles[:, k]
            if prev is not None:
                changes.append(float(np.max(np.max(np.abs(cur - prev), axis=1) / std)))
            prev = cur
        done += chunk
        if progress:
            progress(
                f"  settling {float(p.r0) / tbsjax.MM:g} mm {float(p.omega) / tbsjax.RPM:g} rpm: "
                f"{done} cycles, last change {changes[-1]:.2e} of the noise"
            )
        if changes and changes[-1] < margin:
            return y, done, True, changes
        std = np.array([noise_fractions[c] * np.ptp(cycles[i, -1]) for i, c in enumerate(CHANNELS)])
    return y, done, False, changes


def quasi_steady_record(spec: SynthSpec, *, seed=0, index=0, cycles=None, progress=None, keep_states=False):
    """One quasi-steady stand-in of spec's condition, truth, rate and chain.

    Its window_s is not used.

    Settled by `settle`; then a record of `cycles` crank cycles (default
    QS_RECORD_CYCLES) starting at a random crank phase, on a rig clock with a random
    origin, the θ1 column an encoder's unwrapped angle (a random whole number of earlier
    revolutions, QS_ENCODER_COUNTS counts per revolution), passed through spec.chain
    (filters running since QS_LEAD_S before the first sample), plus white noise of
    NOISE_FRACTION of each clean channel's range. All randomness from
    numpy.random.default_rng([seed, index]).

    Args:
        spec: the stand-in (condition, truth, sample rate, chain).
        seed: the first entry of the random generator's seed.
        index: the second entry (the record's condition index).
        cycles: crank cycles recorded (None: QS_RECORD_CYCLES for the speed, else 3).
        progress: called with a line per settling chunk (None: silent).
        keep_states: also return the true state at each sample's time (info["states"],
            (N, n_states)): what a study of a fit's node states compares with.

    Returns:
        tuple: (rig times (N,) s, θ1 (N,) rad, {channel: (N,)} noisy channels, {channel:
        noise std}, info dict of the settling and recording).
    """
    clearance_mm, rpm, K, mu = spec.clearance_mm, spec.rpm, spec.K, spec.mu
    sample_rate_hz, chain = spec.sample_rate_hz, spec.chain
    rng = np.random.default_rng([seed, index])
    p = Params.from_rig(clearance_mm=clearance_mm, rpm=rpm, K=K, mu=mu)
    T, omega = float(p.period), float(p.omega)
    cycles = QS_RECORD_CYCLES.get(float(rpm), 3.0) if cycles is None else float(cycles)
    y, settle_cycles, settled, changes = settle(p, sample_rate_hz, progress=progress)
    phase = float(rng.uniform(0.0, 1.0))  # crank cycles after the settled cycle's end
    n = int(round(cycles * T * sample_rate_hz))
    dt = 1.0 / sample_rate_hz
    t_first = QS_LEAD_S + phase * T  # model time of the first sample's end (t = 0: settled)
    # fine grid from QS_LEAD_S before the record (filters' lead-in) to its last sample
    n_lead = int(round(QS_LEAD_S * sample_rate_hz))
    t_samples_model = t_first + dt * np.arange(-n_lead, n)
    t_fine = np.asarray(fine_times(t_samples_model, chain.oversample))
    sol = _solve(p, t_fine, QS_SOLVER, what="quasi-steady", y0=y, adjoint="forward")
    clean = measure(sol.observables, t_fine[1] - t_fine[0], chain)
    clean = {c: np.asarray(v)[n_lead:] for c, v in clean.items()}
    std = noise_levels(clean)
    noisy = _add_noise(clean, std, rng)
    t_rig0 = float(np.round(rng.uniform(100.0, 5000.0), 3))  # rig clock at the first sample
    revs = int(rng.integers(50, 5000))  # revolutions the encoder counted before
    theta_true = float(p.theta10) + omega * (settle_cycles * T + t_first + dt * np.arange(n))
    theta_true = np.mod(theta_true[0], 2 * np.pi) + (theta_true - theta_true[0]) + 2 * np.pi * revs
    q = 2 * np.pi / QS_ENCODER_COUNTS
    theta1 = np.round(theta_true / q) * q
    info = {
        "settle_cycles": settle_cycles,
        "settled": settled,
        "settle_change_last": changes[-1] if changes else None,
        "settle_changes": [float(f"{c:.3g}") for c in changes],
        "record_cycles": cycles,
        "phase_cycles": phase,
        "t_rig0_s": t_rig0,
        "encoder_counts_per_rev": QS_ENCODER_COUNTS,
        "steps": int(sol.steps),
    }
    if keep_states:  # the last of each sample's m fine points is the sample's time itself
        m = chain.oversample
        info["states"] = np.asarray(sol.y).reshape(n_lead + n, m, -1)[n_lead:, -1]
    return t_rig0 + dt * np.arange(n), theta1, noisy, std, info


def make_quasi_steady_files(
    out_dir,
    *,
    seed=0,
    conditions=QS_CONDITIONS,
    K=TRUE_K,
    mu=TRUE_MU,
    sample_rate_hz=SAMPLE_RATE_HZ,
    chain: SensorChain = SensorChain(),
    prefix="qs",
    command=None,
    progress=print,
    stated_clearance_offset_mm: float = 0.0,
    overwrite: bool = True,
) -> list[Path]:
    """Write one quasi-steady stand-in per (clearance_mm, rpm) into out_dir.

    Files {prefix}_{clearance µm:03d}um_{rpm:03d}rpm.csv + .json. A record draws from
    default_rng([seed, k]), k = its condition's index in QS_CONDITIONS (others: 8, 9, …
    in order), so each record regenerates alone with the same bytes:
    ``identify synth --quasi-steady --out DIR --clearance-mm 0.13 --rpm 300``.

    Args:
        out_dir: the folder written into.
        seed: an integer ≥ 0, the first entry of each record's random seed.
        conditions: (clearance_mm, rpm) pairs, one record each.
        K: the true contact stiffness, N/m^1.5.
        mu: the true contact damping, N·s/m^(1+n).
        sample_rate_hz: the DAQ's sample rate, Hz.
        chain: the sensor chain the channels pass through.
        prefix: the files' name prefix.
        command: the command the sidecar says made the file (None: an ``identify synth``
            line).
        progress: called with one line per settling chunk and per file written.
        stated_clearance_offset_mm: the sidecar states the true clearance plus this, mm,
            in (−0.05, 0.05) (a ball set whose clearance is not what its drawing says;
            the name and ``clearance_mm`` are the stated one, ``truth.clearance_mm`` the
            simulated one).
        overwrite: replace files of the same names; False: refuse before any solve if
            one exists.

    Returns:
        list[Path]: the CSV files written (each beside its JSON sidecar).

    Raises:
        InputError: a bad seed or clearance offset, or (with overwrite False) a file that
            would be replaced.
    """
    _check_seed(seed)
    if not (math.isfinite(stated_clearance_offset_mm) and abs(stated_clearance_offset_mm) < 0.05):
        raise InputError(
            f"stated_clearance_offset_mm: must be in (-0.05, 0.05) mm, got {stated_clearance_offset_mm!r}"
        )
    out = Path(out_dir)
    conditions = [(float(c), float(r)) for c, r in conditions]
    # the name is the stated clearance's
    stated_mm = [round(c + float(stated_clearance_offset_mm), 9) for c, _ in conditions]
    names = [
        f"{prefix}_{int(round(c * 1000)):03d}um_{int(round(r)):03d}rpm.csv"
        for c, (_, r) in zip(stated_mm, conditions)
    ]
    _refuse_existing(out, names, overwrite)
    written = []
    extra = itertools.count(len(QS_CONDITIONS))
    for (clearance_mm, rpm), said, name in zip(conditions, stated_mm, names):
        cond = (clearance_mm, rpm)
        k = QS_CONDITIONS.index(cond) if cond in QS_CONDITIONS else next(extra)
        spec = SynthSpec(*cond, float(K), float(mu), sample_rate_hz=float(sample_rate_hz), chain=chain)
        t, theta1, noisy, std, info = quasi_steady_record(spec, seed=seed, index=k, progress=progress)
        stated = _stated(chain, std, clearance_mm, rpm, K, mu)
        if stated_clearance_offset_mm:
            stated["truth"]["clearance_mm"] = float(clearance_mm)
        sidecar = {
            **stated,
            "generator": {
                "command": command or f"identify synth --quasi-steady --out {out_dir} --seed {seed}",
                "seed": seed,
                "index": k,
                "solver": {
                    "name": QS_SOLVER.name,
                    "newton": QS_SOLVER.newton,
                    "rtol": QS_SOLVER.rtol,
                    "atol": QS_SOLVER.atol,
                },
                "start": "paper §5 state at t = 0, then settled (not known to the fit)",
                "settle_criterion": f"one more cycle changes every channel by < {QS_SETTLE_MARGIN:g} "
                f"of its noise std (or {QS_MAX_CYCLES} cycles)",
                **info,
            },
        }
        if stated_clearance_offset_mm:
            sidecar["generator"]["stated_clearance_offset_mm"] = float(stated_clearance_offset_mm)
        path = _write(out / name, t, theta1, noisy, (said, rpm), sidecar, digits_time=12)
        progress(
            f"wrote {path} ({len(t)} samples, {info['record_cycles']:g} cycles after "
            f"{info['settle_cycles']} settling cycles{'' if info['settled'] else ' (not settled to the margin: recorded after the most cycles)'})"
        )
        written.append(path)
    return written
