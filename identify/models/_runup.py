"""The model of a run-up record: the motion from the paper's §5 initial state at t = 0.

The initial state is the shaft centred in the nominal mechanism; the motion runs over
the record's window, through the record's sensor chain (`identify.records`).

The flow and its Jacobian in z come from [`tbsjax.periodic.flow`][tbsjax.periodic.flow] under
``jax.jacfwd``: its forward sensitivities ride in the primal's steps (two tangents, the
Gauss–Newton Jacobian directly). Residuals are weight·(measured − model)/σ per channel
(α, ÿ3, M_d), weight 0/1 for the fitted window, present channels and unmasked samples.
Everything traced (K, μ, clearance, speed, data, window) enters one compiled function
per (configuration, number of samples): nothing recompiles between iterations, starts,
windows or records of the same length and chain.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import Params, Scene, SolverConfig
from tbsjax.model import observe
from tbsjax.periodic import flow
from tbsjax.solve import initial_y

from ..coords import params_at
from ..records import CHANNELS, PreparedRecord, SensorChain, fine_times, measure
from ._protocol import RecordModel

__all__ = [
    "FIT_SCENE",
    "FIT_SOLVER",
    "CompiledRunup",
    "ModelConfig",
    "RunupRecordModel",
    "compiled_runup",
]

#: observables the fit needs from the solver (nothing else is computed)
FIT_SCENE = Scene(outputs=("alpha", "y3_ddot", "Md"))
#: explicit Tsit5: ~8× cheaper per cycle than Kvaerno5 here, forward-mode friendly, and
#: its error at rtol = atol = 1e-6 is < 0.1% of each signal's range, far below the
#: sensor noise (docs/identify.md, "solver").
FIT_SOLVER = SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=200_000)


@dataclass(frozen=True)
class ModelConfig:
    """Static part of a run-up model (hashable; a change recompiles).

    Attributes:
        scene: what the solve models (constant crank speed, clearance joint).
        solver: an explicit solver (the Jacobian uses the forward sensitivities).
        chain: the sensor chain of the records fitted with it.
    """

    scene: Scene = FIT_SCENE
    solver: SolverConfig = FIT_SOLVER
    chain: SensorChain = SensorChain()


def predict(z, base: Params, t_fine, cfg: ModelConfig):
    """Model channels through the sensor chain.

    Args:
        z: (2,) fit coordinates.
        base: the record's Params (clearance, speed, θ10).
        t_fine: (N·m,) the sensor chain's fine grid (`identify.records.fine_times`).
        cfg: the static configuration.

    Returns:
        (channels (3, N), status () int32, 0 = successful).
    """
    p = params_at(base, z)
    ys, status = flow(p, initial_y(p, cfg.scene), t_fine, scene=cfg.scene, solver=cfg.solver)
    obs = jax.vmap(lambda t, y: observe(t, y, p, cfg.scene))(t_fine, ys)
    meas = measure(obs, t_fine[1] - t_fine[0], cfg.chain)
    return jnp.stack([meas[c] for c in CHANNELS]), status


def weighted_residuals(z, base, t_fine, measured, sigma, weight, cfg: ModelConfig):
    """weight·(measured − model)/σ, flattened (3N,) channel-major; NaN if the solve failed.

    measured (3, N), sigma (3,), weight (3, N) of 0/1.
    """
    model, status = predict(z, base, t_fine, cfg)
    r = weight * (measured - model) / sigma[:, None]
    return jnp.where(status == 0, r, jnp.nan).reshape(-1)


class CompiledRunup:
    """Jitted residuals and their forward-mode Jacobian for one ModelConfig.

    One compile per (config, number of samples); changing K, μ, clearance, speed or
    data never recompiles.

    Args:
        cfg: the static configuration (scene, explicit solver, sensor chain).
    """

    def __init__(self, cfg: ModelConfig = ModelConfig()):
        self.cfg = cfg

        def res(z, *args):
            return weighted_residuals(z, *args, cfg)

        def res_and_jac(z, *args):
            both = lambda zz: (res(zz, *args),) * 2  # noqa: E731
            J, r = jax.jacfwd(both, has_aux=True)(z)
            return r, J

        self._res = jax.jit(res)
        self._res_jac = jax.jit(res_and_jac)

    def residuals(self, z, args) -> np.ndarray:
        """The weighted residuals at z.

        Args:
            z: (2,) fit coordinates.
            args: (base Params, t_fine, measured (3, N), sigma (3,), weight (3, N)), as
                ``RunupRecordModel.args`` makes them.

        Returns:
            np.ndarray: (3N,) weight·(measured − model)/σ, channel-major; NaN if the
            solve failed.
        """
        return np.asarray(self._res(jnp.asarray(z), *args))

    def residuals_and_jacobian(self, z, args):
        """The weighted residuals at z and their forward-mode Jacobian.

        Args:
            z: (2,) fit coordinates.
            args: (base Params, t_fine, measured (3, N), sigma (3,), weight (3, N)), as
                ``RunupRecordModel.args`` makes them.

        Returns:
            tuple: r (3N,) and J (3N, 2) = ∂r/∂z (numpy).
        """
        r, J = self._res_jac(jnp.asarray(z), *args)
        return np.asarray(r), np.asarray(J)


_COMPILED: dict = {}


def compiled_runup(cfg: ModelConfig) -> CompiledRunup:
    """The process's CompiledRunup for cfg (one per sensor chain / config).

    Args:
        cfg: the static configuration.

    Returns:
        CompiledRunup: made on the first call for cfg, the same object afterwards.
    """
    if cfg not in _COMPILED:
        _COMPILED[cfg] = CompiledRunup(cfg)
    return _COMPILED[cfg]


class RunupRecordModel(RecordModel):
    """The run-up model of one record (windows: only the samples with t ≤ window_s).

    Args:
        record: the prepared record (the sidecar's ``start``: the paper's §5 state).
        base: Params of the mechanism (clearance, speed and θ10 come from the record).
        model: the compiled model to use (default: the one of the record's own chain).
    """

    method = "runup"
    reason = "a run-up from the known start its sidecar states"

    def tightened(self, factor: float) -> RunupRecordModel:
        """See [`RecordModel.tightened`][identify.RecordModel.tightened].

        Args:
            factor: the tolerance factor (< 1: tighter).

        Returns:
            RunupRecordModel: the same record on the tighter solver (`tighter`).
        """
        cfg = self.model.cfg
        tight = compiled_runup(dataclasses.replace(cfg, solver=tighter(cfg.solver, factor)))
        return RunupRecordModel(self.record, base=self.base, model=tight)

    @property
    def solver_rtol(self) -> float:
        """See [`RecordModel.solver_rtol`][identify.RecordModel.solver_rtol]."""
        return float(self.model.cfg.solver.rtol)

    def __init__(
        self, record: PreparedRecord, base: Params | None = None, model: CompiledRunup | None = None
    ):
        tr = record.trace
        self.record = record
        self.model = model or compiled_runup(ModelConfig(chain=tr.chain))
        self.base = (base or Params()).replace(
            r0=tr.clearance_mm * tbsjax.MM, omega=tr.rpm * tbsjax.RPM, theta10=tr.theta10
        )
        self.t_fine = np.asarray(fine_times(tr.t, self.model.cfg.chain.oversample))
        self._measured = jnp.asarray(record.measured)
        self._sigma = jnp.asarray(record.sigma)

    def args(self, window_s: float | None = None):
        """Arguments of the compiled residuals for the samples with t ≤ window_s.

        Later samples get weight 0 and their model times are clamped to the window's
        end, so the solve stops there (same shapes: no recompile).

        Args:
            window_s: the window's end, s (None: every sample; at least two are used).

        Returns:
            tuple: (base Params, t_fine (N·m,), measured (3, N), sigma (3,), weight (3, N)).
        """
        rec = self.record
        n = rec.mask.shape[1]
        used = n if window_s is None else int(np.searchsorted(rec.trace.t, window_s, "right"))
        used = max(used, 2)
        weight = rec.mask.astype(float)
        weight[:, used:] = 0.0
        m = self.t_fine.shape[0] // n
        t_fine = self.t_fine.copy()
        t_fine[used * m :] = t_fine[used * m - 1]
        return (self.base, jnp.asarray(t_fine), self._measured, self._sigma, jnp.asarray(weight))

    def residuals(self, z, window_s=None):
        return self.model.residuals(z, self.args(window_s))

    def residuals_and_jacobian(self, z, window_s=None, exact=False):
        return self.model.residuals_and_jacobian(z, self.args(window_s))

    def used(self):
        return np.asarray(self.record.mask, bool).reshape(-1)

    def prediction(self, z):
        rec = self.record
        r = self.residuals(z).reshape(rec.mask.shape)
        return np.where(rec.mask, rec.measured - rec.sigma[:, None] * r, np.nan)


def tighter(solver: SolverConfig, factor: float) -> SolverConfig:
    """The same SolverConfig at `factor` × its tolerances, with room for the extra steps.

    Args:
        solver: the fit's solver.
        factor: the tolerance factor.

    Returns:
        SolverConfig: rtol and atol × factor, max_steps × factor^(-1/4) (+1).
    """
    return dataclasses.replace(
        solver,
        rtol=solver.rtol * factor,
        atol=solver.atol * factor,
        max_steps=int(solver.max_steps / factor**0.25) + 1,
    )
