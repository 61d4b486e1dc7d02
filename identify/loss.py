"""Weighted residuals of a trace against the model, in well-conditioned coordinates.

Fit coordinates z = (z_K, z_D) (dimensionless, O(1)):

    z_K = ln(K / K_REF),   z_D = ln(μ / μ_REF) − 0.8 z_K

Dissipation per impact depends on μ/K^0.8 (Hertz scaling: with δ_max ~ (m v²/K)^{2/5}
the damping-to-elastic force ratio of the paper law is ~ μ v^{3/5} / (K^{4/5} m^{1/5})),
so z_D is the restitution coordinate: the start lattice and the first steps move along
"same restitution, stiffer" and "more damping". (At the shipped optimum the traces see
more than restitution and corr(z_K, z_D) = −0.91; see docs/identify.md.)

The model of one trace is the run-up from the paper's §5 initial state (shaft centred,
nominal mechanism) at t = 0 over the trace's window, passed through the sensor chain
(:mod:`identify.sensors`). Residuals are (measured − model)/σ per channel: α, ÿ3, M_d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import Params, Scene, SolverConfig, solve_cycles

from .sensors import SensorChain, fine_times, measure
from .traces import CHANNELS, MeasuredTrace

K_REF = 1.0e9  # N/m^1.5
MU_REF = 1.0e7  # N·s/m² (n = 1)
DISSIPATION_EXPONENT = 0.8
#: box on z (a solve outside it is not attempted): K in [1e6, 1e13], μ/K^0.8 wide
Z_LOWER = np.array([math.log(1e6 / K_REF), math.log(1e-3 / MU_REF) - 0.8 * math.log(1e13 / K_REF)])
Z_UPPER = np.array([math.log(1e13 / K_REF), math.log(1e12 / MU_REF) - 0.8 * math.log(1e6 / K_REF)])

#: observables the fit needs from the solver (nothing else is computed)
FIT_SCENE = Scene(outputs=("alpha", "y3_ddot", "Md"))
#: explicit Tsit5: ~8× cheaper per cycle than Kvaerno5 here, forward-mode friendly,
#: and its error at rtol = atol = 1e-6 is < 0.1% of each signal's range, far below
#: the sensor noise (docs/identify.md, "solver").
FIT_SOLVER = SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=200_000)


def to_physical(z):
    """z (2,) -> (K N/m^1.5, μ N·s/m^(1+n))."""
    K = K_REF * jnp.exp(z[0])
    mu = MU_REF * jnp.exp(z[1] + DISSIPATION_EXPONENT * z[0])
    return K, mu


def from_physical(K, mu):
    zK = math.log(K / K_REF)
    return np.array([zK, math.log(mu / MU_REF) - DISSIPATION_EXPONENT * zK])


#: d(ln K, ln μ)/dz — the fixed linear map used to carry covariances to K and μ
LOG_JACOBIAN = np.array([[1.0, 0.0], [DISSIPATION_EXPONENT, 1.0]])


@dataclass(frozen=True)
class ModelConfig:
    """Static part of a fit (hashable; a change recompiles)."""

    scene: Scene = FIT_SCENE
    solver: SolverConfig = FIT_SOLVER
    chain: SensorChain = SensorChain()


class TraceData:
    """The arrays of one record that the compiled residual function takes (traced).

    A channel the record lacks, and a sample that is NaN (a masked sample: a dropout,
    or a spike rejected by identify.faults), has weight 0: it is not fitted."""

    def __init__(self, trace: MeasuredTrace, base: Params, noise_std: dict, chain: SensorChain):
        self.trace = trace
        self.base = base.replace(
            r0=trace.clearance_mm * tbsjax.MM, omega=trace.rpm * tbsjax.RPM, theta10=trace.theta10
        )
        self.t_fine = jnp.asarray(fine_times(trace.t, chain.oversample))
        n = trace.n
        raw = np.stack(
            [
                np.asarray(trace.channels[c], float) if c in trace.channels else np.full(n, np.nan)
                for c in CHANNELS
            ]
        )  # (3, N)
        self.mask = np.isfinite(raw)
        self.measured = jnp.asarray(np.where(self.mask, raw, 0.0))
        self.sigma = jnp.asarray([noise_std.get(c, 1.0) for c in CHANNELS])  # (3,)

    def masked_counts(self) -> dict:
        """{channel: samples not fitted} for the channels the record has."""
        return {c: int((~self.mask[i]).sum()) for i, c in enumerate(CHANNELS) if c in self.trace.channels}

    def args(self, window_s: float | None = None):
        """Arguments of the compiled residuals for the samples with t ≤ window_s (all if
        None). Later samples get weight 0 and their model times are clamped to the
        window's end, so the solve stops there (same shapes: no recompile)."""
        n = self.measured.shape[1]
        used = n if window_s is None else int(np.searchsorted(self.trace.t, window_s, "right"))
        used = max(used, 2)
        weight = self.mask.astype(float)
        weight[:, used:] = 0.0
        m = self.t_fine.shape[0] // n
        t_fine = np.asarray(self.t_fine).copy()
        t_fine[used * m :] = t_fine[used * m - 1]
        return (self.base, jnp.asarray(t_fine), self.measured, self.sigma, jnp.asarray(weight))


def predict(z, base: Params, t_fine, cfg: ModelConfig):
    """Model channels (3, N) through the sensor chain, and the solver's ok flag."""
    K, mu = to_physical(z)
    p = base.replace(K=K, mu=mu)
    sol = solve_cycles(
        p, 1.0, scene=cfg.scene, solver=cfg.solver, samples=2, t_save=t_fine, adjoint="forward"
    )
    dt_fine = t_fine[1] - t_fine[0]
    meas = measure(sol.observables, dt_fine, cfg.chain)
    return jnp.stack([meas[c] for c in CHANNELS]), sol.ok


def weighted_residuals(z, base, t_fine, measured, sigma, weight, cfg: ModelConfig):
    """weight·(measured − model)/σ, flattened (3N,) channel-major; NaN if the solve failed.

    measured (3, N), sigma (3,), weight (3, N) of 0/1 (the fitted window, present
    channels, unmasked samples)."""
    model, ok = predict(z, base, t_fine, cfg)
    r = weight * (measured - model) / sigma[:, None]
    return jnp.where(ok, r, jnp.nan).reshape(-1)


class CompiledModel:
    """Jitted residuals and forward-mode Jacobian for one ModelConfig.

    One compile per (config, number of samples); changing K, μ, clearance, speed or
    data never recompiles."""

    def __init__(self, cfg: ModelConfig = ModelConfig()):
        self.cfg = cfg

        def res(z, *args):
            return weighted_residuals(z, *args, cfg)

        self._res = jax.jit(res)
        # jacfwd of a ForwardMode solve: two tangents, the Gauss–Newton Jacobian directly
        self._res_jac = jax.jit(lambda z, *a: _with_primal(res, z, *a))

    def residuals(self, z, data: TraceData, window_s=None) -> np.ndarray:
        return np.asarray(self._res(jnp.asarray(z), *data.args(window_s)))

    def residuals_and_jacobian(self, z, data: TraceData, window_s=None):
        r, J = self._res_jac(jnp.asarray(z), *data.args(window_s))
        return np.asarray(r), np.asarray(J)


_COMPILED: dict = {}


def compiled_model(cfg: ModelConfig) -> CompiledModel:
    """The process's CompiledModel for cfg (one per sensor chain / config)."""
    if cfg not in _COMPILED:
        _COMPILED[cfg] = CompiledModel(cfg)
    return _COMPILED[cfg]


def _with_primal(f, z, *args):
    """(f(z), ∂f/∂z) in one forward-mode pass (jacfwd with the primal as aux)."""

    def both(zz):
        r = f(zz, *args)
        return r, r

    J, r = jax.jacfwd(both, has_aux=True)(z)
    return r, J
