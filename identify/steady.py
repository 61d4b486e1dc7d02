"""The model of a quasi-steady record and its fit (issue 12, parts 2, 3 and 5).

A quasi-steady record starts at an unknown state of the settled motion. Its model is
the **periodic orbit** of the mechanism at the record's clearance and speed, with
t = 0 at the crank angle of the record's first sample, sampled at the record's crank
angles over all its cycles (a period-1 orbit: one revolution is solved, every sample
is a phase of it), passed through the record's sensor chain (a filter's state is
periodic too: the chain is run over one preceding revolution first) and compared
channel by channel: r = (measured − model)/σ.

Derivatives (no ``jax.jacfwd`` of an adaptive solve): the flow is integrated together
with its forward sensitivities (CVODES' simultaneous corrector: the variational
equations Ṡ = ∂f/∂y S + ∂f/∂z ride along in the same Tsit5 steps; only y enters the
step-size control), so one augmented solve over a revolution gives the stroboscopic
map P(y; z), its monodromy Φ = ∂P/∂y (Newton, Floquet multipliers) and ∂P/∂z. At the
fixed point y* = P(y*), dy*/dz = (I − Φ)⁻¹ ∂P/∂z (implicit function theorem), and the
sampled orbit's derivative is that of one more solve from y* with the two tangent
columns dy*/dz. Each orbit is warm-started from the previous optimizer iterate's
orbit, moved to first order by dy*/dz Δz.

Records that do not repeat (rattling) are recognised from the record itself (its
cycle-to-cycle spread against its noise) and from the model (Floquet multipliers on
or outside the unit circle, Newton failing): such a record is fitted by statistics of
its cycles (:mod:`identify.steady_stats`), never pointwise.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import InputError, Params, Scene, SolverConfig
from tbsjax._compat import traced_without_callbacks
from tbsjax.equations import n_states, state_scale, vector_field
from tbsjax.observe import observe

from . import loss as L
from .sensors import SensorChain
from .traces import CHANNELS, MeasuredTrace

#: saved phases are padded to a multiple of this, so records of similar length share
#: one compiled solve
SAVE_BUCKET = 2048
NEWTON_TOL = 1e-8  # ‖P(y) − y‖∞ in units of the state scales (equations.state_scale)
MAX_NEWTON = 10
SETTLE_CYCLES = 5


@dataclass(frozen=True)
class SteadyConfig:
    """Static part of a quasi-steady fit (hashable)."""

    scene: Scene = L.FIT_SCENE
    solver: SolverConfig = L.FIT_SOLVER


def _params(base: Params, z):
    K, mu = L.to_physical(z)
    return base.replace(K=K, mu=mu)


def _controller(p, cfg: SteadyConfig, n_extra: int = 0):
    """PID controller on the primal rows only: the sensitivity rows (n_extra) ride along
    in the same steps (CVODES' simultaneous corrector with errconS = false)."""
    solver = cfg.solver
    atol = solver.atol * state_scale(cfg.scene, p)
    n = atol.shape[0]
    if n_extra:
        atol = jnp.concatenate([atol, jnp.ones(n_extra)])

        def norm(err):
            e = err[:n]
            return jnp.sqrt(jnp.mean(e * e))
    else:
        norm = diffrax.rms_norm
    return diffrax.PIDController(rtol=solver.rtol, atol=atol, pcoeff=solver.pcoeff,
                                 icoeff=solver.icoeff, dcoeff=solver.dcoeff, norm=norm)


def _augmented_field(scene: Scene, n: int, m: int):
    """dY/dt of Y = [y, vec(S)]: S (n, m) the sensitivities along m tangents whose
    parameter directions are the rows of E (m, 2): Ṡ = ∂f/∂y S + ∂f/∂z Eᵀ."""

    def field_(t, Y, args):
        base, z, E = args
        y = Y[:n]
        S = Y[n:].reshape(n, m)

        def f(yy, zz):
            return vector_field(t, yy, (_params(base, zz), scene))

        fy, lin = jax.linearize(f, y, z)
        dS = jax.vmap(lin, in_axes=(1, 0), out_axes=1)(S, E)
        return jnp.concatenate([fy, dS.reshape(-1)])

    return field_


def _solve(base, z, y0, ts, cfg: SteadyConfig, S0=None, E=None, max_steps=None):
    """One solve from t = 0 saving at ts (sorted; the last is the end): states (N, n),
    sensitivities (N, n, m) (None without S0), ok. Forward sensitivities when S0 (n, m)
    and E (m, 2) are given."""
    n = y0.shape[0]
    p = _params(base, z)
    max_steps = cfg.solver.max_steps if max_steps is None else max_steps
    if S0 is None:
        term, Y0, args, extra = diffrax.ODETerm(vector_field), y0, (p, cfg.scene), 0
    else:
        m = S0.shape[1]
        term = diffrax.ODETerm(_augmented_field(cfg.scene, n, m))
        Y0, args, extra = jnp.concatenate([y0, S0.reshape(-1)]), (base, z, E), n * m
    sol = diffrax.diffeqsolve(
        term, getattr(diffrax, cfg.solver.name)(), t0=0.0, t1=ts[-1], dt0=cfg.solver.dt0,
        y0=Y0, args=args, saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=_controller(p, cfg, extra), max_steps=max_steps, throw=False,
        adjoint=diffrax.ForwardMode())
    ok = sol.result._value == 0
    ys = sol.ys[:, :n]
    Ss = None if S0 is None else sol.ys[:, n:].reshape(-1, n, S0.shape[1])
    return ys, Ss, ok


def _tableau(name: str):
    """Butcher tableau of an explicit Runge–Kutta solver of diffrax (public class attribute)."""
    cls = getattr(diffrax, name, None)
    tab = getattr(cls, "tableau", None)
    if tab is None or not issubclass(cls, diffrax.AbstractERK):
        raise InputError(f"solver.name: the quasi-steady model needs an explicit Runge-Kutta "
                         f"solver (Tsit5, Dopri5, ...), got {name!r}")
    return tab


def _observe_many(base, z, ts, ys, cfg):
    p = _params(base, z)
    obs = jax.vmap(lambda t, y: observe(t, y, p, cfg.scene))(ts, ys)
    return jnp.stack([obs[c] for c in CHANNELS])  # (3, N)


class SteadyModel:
    """Compiled pieces of the quasi-steady model for one SteadyConfig (shared by all
    records; changing K, μ, clearance, speed, phase or data never recompiles)."""

    def __init__(self, cfg: SteadyConfig = SteadyConfig()):
        self.cfg = cfg
        n = n_states(cfg.scene)
        self.n = n
        E_map = jnp.concatenate([jnp.zeros((n, 2)), jnp.eye(2)])  # (n + 2, 2)
        S_map = jnp.concatenate([jnp.eye(n), jnp.zeros((n, 2))], axis=1)  # (n, n + 2)

        def period(base):
            return (2.0 * jnp.pi / base.omega)[None]

        @jax.jit
        @traced_without_callbacks
        def advance(base, z, y0, cycles):
            """y after `cycles` revolutions from y0, ok."""
            ys, _, ok = _solve(base, z, y0, cycles * period(base), cfg)
            return ys[-1], ok

        @jax.jit
        @traced_without_callbacks
        def period_map(base, z, y0):
            """P(y0), Φ = ∂P/∂y0 (n, n), ∂P/∂z (n, 2), ok: one augmented revolution."""
            ys, Ss, ok = _solve(base, z, y0, period(base), cfg, S_map, E_map)
            return ys[-1], Ss[-1][:, :n], Ss[-1][:, n:], ok

        @jax.jit
        @traced_without_callbacks
        def sample(base, z, y0, save_ts):
            """Observables (3, N) at save_ts (sorted, < T) on the revolution from y0, y(T), ok."""
            ts = jnp.concatenate([save_ts, period(base)])
            ys, _, ok = _solve(base, z, y0, ts, cfg)
            return _observe_many(base, z, save_ts, ys[:-1], cfg), ys[-1], ok

        @jax.jit
        @traced_without_callbacks
        def sample_tangent(base, z, y0, dy0, save_ts):
            """As sample, with derivatives along the tangents (dy0[:, k], e_k), k = 0, 1:
            observables (3, N), their derivatives (3, N, 2), y(T), dy(T) (n, 2), ok."""
            ts = jnp.concatenate([save_ts, period(base)])
            ys, Ss, ok = _solve(base, z, y0, ts, cfg, dy0, jnp.eye(2))

            def obs_of(yy, zz):
                return _observe_many(base, zz, save_ts, yy, cfg)

            obs = obs_of(ys[:-1], z)
            dobs = jax.vmap(lambda dy, e: jax.jvp(obs_of, (ys[:-1], z), (dy, e))[1],
                            in_axes=(2, 0), out_axes=-1)(Ss[:-1], jnp.eye(2))
            return obs, dobs, ys[-1], Ss[-1], ok

        self.advance = advance
        self.period_map = period_map
        self.sample = sample
        self.sample_tangent = sample_tangent
