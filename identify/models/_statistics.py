"""Quasi-steady records that do not repeat: the repetition test, and their cycles' statistics.

The model of a record that does not repeat is that of the statistics of its cycles.

A record whose cycle-to-cycle spread exceeds what its noise explains (rattling) has no
pointwise model worth fitting; it is fitted by per-cycle statistics (δ_α, the rms of ÿ3
and of M_d), three residuals per record that constrain K and μ weakly. Their interval
is not shown to hold (the model run's own sampling spread is not in it), so a parameter
they inform is reported not identifiable (identify.analysis.flag_statistics).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax.model import observe
from tbsjax.periodic import flow
from tbsjax.solve import initial_y

from ..coords import params_at
from ..records import CHANNELS, MeasuredTrace, measure
from ._protocol import RecordModel, check_whole
from ._steady_record import SteadyConfig, SteadyRecord, bind

__all__ = [
    "REPEAT_SPREAD_MAX",
    "STAT_NAMES",
    "StatisticsRecordModel",
    "cycle_spread",
    "cycle_statistics",
]

#: a record whose cycle-to-cycle spread exceeds this many times what its noise explains
#: does not repeat (its cycles differ by more than noise): not fitted pointwise
REPEAT_SPREAD_MAX = 2.0
STAT_NAMES = ("delta_alpha", "y3_ddot_rms", "Md_rms")
STAT_CYCLES = 16  # model cycles averaged per evaluation (after STAT_SETTLE)
STAT_SETTLE = 4
STAT_FD_STEP = 0.05  # central differences in z (the averages of a chaotic motion)


def cycle_spread(trace: MeasuredTrace, noise_std: dict, lag: int = 1) -> dict:
    """How far a record is from repeating itself after `lag` revolutions.

    rms(x(t + L) − x(t)) / (√2 σ) over the samples L = lag periods apart (x(t + L) linearly
    interpolated): ≈ 1 for a periodic record (noise only), ≫ 1 when the cycles differ
    (rattling). α and M_d only when present (the filtered ÿ3 spikes are not
    interpolable at the sampling rate); ÿ3 when it is the only channel.

    Args:
        trace: the record.
        noise_std: {channel: σ}.
        lag: revolutions (1: does it repeat every revolution).

    Returns:
        {channel: spread} (empty when the record is too short to tell).
    """
    T = lag * 2.0 * math.pi / (trace.rpm * tbsjax.RPM)
    t = trace.t
    later = t + T
    use = later <= t[-1]
    chans = [c for c in ("alpha", "Md") if c in trace.channels] or list(trace.present)
    out = {}
    for c in chans:
        x = np.asarray(trace.channels[c], float)
        ok = np.isfinite(x)
        if use.sum() < 8 or ok.sum() < 8:
            continue
        shifted = np.interp(later[use], t[ok], x[ok])
        d = shifted - x[use]
        d = d[np.isfinite(d)]
        out[c] = float(np.sqrt(np.mean(d * d)) / (math.sqrt(2.0) * noise_std[c]))
    return out


def cycle_statistics(t, channels: dict, period_s: float) -> np.ndarray:
    """Per full crank cycle: δ_α = max − min of α, and the rms of ÿ3 and of M_d.

    The rms of ÿ3 and of M_d are about their cycle means (band power over the whole band).

    Args:
        t: (N,) sample times, s.
        channels: {channel: (N,)} (an absent channel gives NaN).
        period_s: the crank period, s.

    Returns:
        (cycles, 3) in STAT_NAMES order.
    """
    t = np.asarray(t) - t[0]
    k = np.floor(t / period_s).astype(int)
    rows = []
    for c in range(int(k.max()) + (1 if (t[-1] - t[0]) >= period_s * (k.max() + 1) - 1e-12 else 0)):
        sel = k == c
        if sel.sum() < 4:
            continue
        row = []
        for name in ("alpha", "y3_ddot", "Md"):
            x = channels.get(name)
            if x is None:
                row.append(np.nan)
                continue
            x = np.asarray(x)[sel]
            x = x[np.isfinite(x)]
            row.append(float(x.max() - x.min()) if name == "alpha" else float(np.std(x)))
        rows.append(row)
    return np.asarray(rows, float).reshape(-1, 3)


@functools.cache
def _stat_run(cfg: SteadyConfig):
    @jax.jit
    def run(base, z, t_fine):
        """Observables {channel: (M,)} over t_fine from the paper's centred start, status."""
        p = params_at(base, z)
        ys, status = flow(p, initial_y(p, cfg.scene), t_fine, scene=cfg.scene, solver=cfg.solver)
        obs = jax.vmap(lambda t, y: observe(t, y, p, cfg.scene))(t_fine, ys)
        return {c: obs[c] for c in CHANNELS}, status

    return run


class StatisticsRecordModel(RecordModel):
    """A record that does not repeat, fitted by the statistics of its cycles.

    Residuals (mean_record − mean_model)/sd of the record's per-cycle δ_α, ÿ3 rms and M_d
    rms; sd from the cycle-to-cycle spread (the record's own pooled with the model's,
    since 2–4 record cycles alone give a poor variance) over the record's and the
    model's cycle counts. The model is STAT_CYCLES revolutions after STAT_SETTLE from the
    nominal start at the record's speed and clearance through the record's sensor chain;
    its Jacobian is by central differences over ±STAT_FD_STEP in z (a chaotic motion has
    no useful pointwise derivative; its averages vary smoothly).

    Args:
        record: the record's phases and Params (`identify.models.SteadyRecord`).
        cfg: the static configuration.
        reason: why the record is fitted by statistics (printed with the fit).
        spread: its `cycle_spread`.
    """

    method = "statistics"

    def __init__(
        self, record: SteadyRecord, cfg: SteadyConfig = SteadyConfig(), reason: str = "", spread=None
    ):
        bind(self, record, cfg, reason, spread)
        tr = record.trace
        self.present = np.array([c in tr.channels for c in CHANNELS])
        self.rec_stats = cycle_statistics(tr.t, tr.channels, record.period_s)
        self.n_rec = self.rec_stats.shape[0]
        dt = tr.dt
        m = record.chain.oversample
        T = record.period_s
        n_per = int(round(STAT_CYCLES * T / dt))
        t_samp = STAT_SETTLE * T + dt * (1 + np.arange(n_per))
        offs = -dt * (m - 1 - np.arange(m)) / m
        self.t_model = t_samp - t_samp[0]
        self.t_fine = jnp.asarray((t_samp[:, None] + offs[None, :]).reshape(-1))
        self.dt_fine = dt / m
        self.stats = {"solves": 0}
        self._run = _stat_run(cfg)

    def model_stats(self, z):
        """(cycles, 3) statistics of the model's cycles at z, or None if the solve failed.

        Args:
            z: (2,) fit coordinates.

        Returns:
            np.ndarray | None: (cycles, 3) in STAT_NAMES order, or None.
        """
        obs, status = self._run(self.steady.base, jnp.asarray(z), self.t_fine)
        self.stats["solves"] += 1
        if int(status) != 0:
            return None
        meas = measure(obs, self.dt_fine, self.steady.chain)
        ch = {c: np.asarray(meas[c]) for c in CHANNELS}
        return cycle_statistics(self.t_model, ch, self.steady.period_s)

    def _residual_of(self, ms):
        rs = self.rec_stats
        mean_r, mean_m = np.nanmean(rs, axis=0), np.mean(ms, axis=0)
        var_m = np.var(ms, axis=0, ddof=1)
        var_r = np.var(rs, axis=0, ddof=1) if self.n_rec > 1 else var_m
        # pooled per-cycle variance (record and model cycles)
        pooled = ((self.n_rec - 1) * var_r + (ms.shape[0] - 1) * var_m) / max(self.n_rec + ms.shape[0] - 2, 1)
        sd = np.sqrt(pooled * (1.0 / self.n_rec + 1.0 / ms.shape[0]))
        sd = np.maximum(sd, 1e-12 * np.abs(mean_r) + 1e-300)
        r = (mean_r - mean_m) / sd
        return np.where(self.present, r, 0.0), sd

    def residuals(self, z, window_s=None):
        check_whole(window_s, self.method)
        ms = self.model_stats(z)
        if ms is None:
            return np.full(3, np.nan)
        return self._residual_of(ms)[0]

    def residuals_and_jacobian(self, z, window_s=None, exact: bool = False):
        check_whole(window_s, self.method)
        z = np.asarray(z, float)
        ms = self.model_stats(z)
        if ms is None:
            return np.full(3, np.nan), np.full((3, 2), np.nan)
        r, sd = self._residual_of(ms)
        cols = []
        for k in range(2):
            e = np.zeros(2)
            e[k] = STAT_FD_STEP
            hi, lo = self.model_stats(z + e), self.model_stats(z - e)
            if hi is None or lo is None:
                return r, np.full((3, 2), np.nan)
            cols.append(-(np.mean(hi, 0) - np.mean(lo, 0)) / (2 * STAT_FD_STEP) / sd)
        J = np.where(self.present[:, None], np.stack(cols, axis=1), 0.0)
        return r, J

    def used(self):
        return self.present.copy()

    def prediction(self, z):
        return None  # statistics of cycles: no pointwise model

    def info(self):
        return {**super().info(), "cycle_spread_over_noise": self.spread}
