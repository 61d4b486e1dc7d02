"""A quasi-steady record prepared for its orbit models (the periodic and the statistics model).

The static configuration, the record's crank phases (the save times
of one solve over N revolutions), its sensor chain over them, and the orbit state a
model carries from one evaluation to the next.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import InputError, Params, Scene, SolverConfig

from ..records import CHANNELS, PreparedRecord, SensorChain, measure
from ._runup import FIT_SCENE

__all__ = ["STEADY_SOLVER", "OrbitState", "SteadyConfig", "SteadyRecord", "bind"]

#: saved phases are padded to a multiple of this, so records of similar length share
#: one compiled solve
SAVE_BUCKET = 8192

#: Tsit5 at 1e-7, tighter than the run-up fit's 1e-6: at 75 rpm the settled slider's
#: lateral acceleration ÿ3 spans only ~4e-4 m/s² (noise 7e-6), and at 1e-6 the solver's
#: error alone raised that channel's χ²/n at the truth to 1.29 on data/qs_070um_075rpm
#: (1.03 at 1e-9) and biased μ by +42 % with an interval that missed the truth
#: (docs/identify.md). The global error scales ~ tol, its χ² excess ~ tol².
STEADY_SOLVER = SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7, max_steps=400_000)


@dataclass(frozen=True)
class SteadyConfig:
    """Static part of a quasi-steady model (hashable).

    Attributes:
        scene: what the solve models.
        solver: an explicit solver (the tangents ride in its steps).
    """

    scene: Scene = FIT_SCENE
    solver: SolverConfig = STEADY_SOLVER


@functools.partial(jax.jit, static_argnames=("chain", "n_warm"))
def _chain(x_phase, inverse, dt_fine, *, chain: SensorChain, n_warm: int):
    """The sensor chain over the record's extended fine grid.

    x_phase (3, P) signals at the sorted phases, inverse (M,) the phase of each fine
    point → channels (3, N) after dropping the n_warm warm-up samples.
    """
    x = x_phase[:, inverse]
    out = measure({c: x[i] for i, c in enumerate(CHANNELS)}, dt_fine, chain)
    return jnp.stack([out[c] for c in CHANNELS])[:, n_warm:]


@functools.partial(jax.jit, static_argnames=("chain", "n_warm"))
def _chain_with_tangents(x_phase, dx_phase, inverse, dt_fine, *, chain: SensorChain, n_warm: int):
    """`_chain` and its derivative along dx_phase (3, P, k): (3, N), (3, N, k)."""
    run = functools.partial(_chain, inverse=inverse, dt_fine=dt_fine, chain=chain, n_warm=n_warm)
    dy = jax.vmap(lambda d: jax.jvp(run, (x_phase,), (d,))[1], in_axes=-1, out_axes=-1)(dx_phase)
    return run(x_phase), dy


class SteadyRecord:
    """One quasi-steady record prepared for its periodic model (host side).

    The model's t = 0 is the record's first sample (crank angle θ1 from the encoder,
    wrapped); every point at which the sensor chain needs the model (the record's fine
    ADC grid and, when the chain filters, one revolution before it to warm the filters'
    periodic state, in whole samples) is a phase in [0, T) of the orbit; the distinct
    phases, sorted and padded to SAVE_BUCKET, are the save times of one solve over one
    revolution. For a motion that repeats every N revolutions (``period`` = N) the
    phases are taken modulo N revolutions and one solve spans N.

    Args:
        record: the prepared record.
        base: Params of the mechanism (clearance, speed and θ10 come from the record).
        period: N, the revolutions after which the record repeats.

    Raises:
        InputError: the record spans less than one crank cycle.
    """

    def __init__(self, record: PreparedRecord, base: Params | None = None, period: int = 1):
        self.prepared = record
        self.period = int(period)
        trace = record.trace
        self.trace = trace
        self.chain = trace.chain
        ch = self.chain
        omega = trace.rpm * tbsjax.RPM
        T = 2.0 * math.pi / omega
        self.period_s = T
        if trace.t[-1] - trace.t[0] < T * (1.0 - 1e-9):
            raise InputError(
                f"{trace.path}: the record spans {trace.t[-1] - trace.t[0]:.4g} s, "
                f"less than one crank cycle ({T:.4g} s at {trace.rpm:g} rpm)"
            )
        # crank angle at the first sample, from the encoder (robust to its own noise)
        theta_first = float(np.median(trace.theta1 - omega * (trace.t - trace.t[0])))
        self.theta_first = theta_first
        self.base = (base or Params()).replace(
            r0=trace.clearance_mm * tbsjax.MM, omega=omega, theta10=math.remainder(theta_first, 2.0 * math.pi)
        )
        dt, m = trace.dt, ch.oversample
        self.dt_fine = dt / m
        # record time of each fine point, relative to the first sample
        offs = -dt * (m - 1 - np.arange(m)) / m
        fine = ((trace.t - trace.t[0])[:, None] + offs[None, :]).reshape(-1)
        filters = ch.accel_cutoff_hz is not None or ch.torque_cutoff_hz is not None
        self.n_warm = int(math.ceil(math.ceil(T / self.dt_fine) / m)) if filters else 0  # samples
        warm = fine[0] - self.dt_fine * np.arange(m * self.n_warm, 0, -1)
        T_orbit = self.period * T
        phase = np.mod(np.concatenate([warm, fine]), T_orbit)
        phase = np.where(phase >= T_orbit * (1 - 1e-12), 0.0, phase)
        key = np.round(phase / T_orbit * 2**40)  # distinct phases to 1e-12 of the period
        uniq, inverse = np.unique(key, return_inverse=True)
        ts = uniq / 2**40 * T_orbit
        n_pad = int(math.ceil(len(ts) / SAVE_BUCKET) * SAVE_BUCKET)
        self.n_phases = len(ts)
        self.save_ts = jnp.asarray(np.concatenate([ts, np.full(n_pad - len(ts), ts[-1])]))
        self.inverse = jnp.asarray(inverse.reshape(-1))

    def chain_apply(self, obs_phase, dobs_phase=None):
        """Model channels (3, N) and their derivatives (3, N, k) through the sensor chain.

        From the orbit's observables at the padded sorted phases.

        Args:
            obs_phase: (3, P) the orbit's α, ÿ3 and M_d (SI) at ``save_ts``.
            dobs_phase: (3, P, k) their derivatives along k directions, or None.

        Returns:
            tuple: channels (3, N) at the record's samples, and their derivatives
            (3, N, k) or None (numpy).
        """
        kw = dict(chain=self.chain, n_warm=self.n_warm)
        if dobs_phase is None:
            return np.asarray(_chain(obs_phase, self.inverse, self.dt_fine, **kw)), None
        x, d = _chain_with_tangents(obs_phase, dobs_phase, self.inverse, self.dt_fine, **kw)
        return np.asarray(x), np.asarray(d)


@dataclass
class OrbitState:
    """The orbit of one record at the last evaluated z (the warm start of the next).

    Attributes:
        z: (2,) where it was found.
        y0: (n,) the orbit's state at t = 0.
        dy0_dz: (n, 2) its derivative (implicit function theorem).
        monodromy: (n, n) Φ at the last Newton.
        multipliers: (n,) the Floquet multipliers found by that Newton.
        iterations: revolutions solved to find it (this z).
    """

    z: np.ndarray
    y0: np.ndarray
    dy0_dz: np.ndarray | None = None
    monodromy: np.ndarray | None = None
    multipliers: np.ndarray | None = None
    iterations: int = 0

    def copy(self) -> OrbitState:
        return OrbitState(
            **{k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}
        )


def bind(model, record: SteadyRecord, cfg: SteadyConfig, reason: str, spread) -> None:
    """Set the fields every quasi-steady record model has.

    Its record (phases and prepared arrays), configuration, the reason for its method and
    its cycle spread.
    """
    model.steady, model.record, model.cfg = record, record.prepared, cfg
    model.reason, model.spread = reason, dict(spread or {})
