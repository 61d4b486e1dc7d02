"""Fit coordinates z = (z_K, z_D) ↔ the contact law's (K, μ).

    z_K = ln(K / K_REF),   z_D = ln(μ / μ_REF) − 0.8 z_K

Dimensionless and O(1). Dissipation per impact depends on μ/K^0.8 (Hertz scaling: with
δ_max ~ (m v²/K)^{2/5} the damping-to-elastic force ratio of the paper law is
~ μ v^{3/5} / (K^{4/5} m^{1/5})), so z_D is the restitution coordinate: the start
lattice and the first steps move along "same restitution, stiffer" and "more damping".
z maps linearly to (ln K, ln μ) (`LOG_JACOBIAN`), which carries covariances.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from tbsjax import Params

__all__ = [
    "DISSIPATION_EXPONENT",
    "K_REF",
    "LOG_JACOBIAN",
    "MU_REF",
    "Z_LOWER",
    "Z_UPPER",
    "from_physical",
    "log_interval",
    "params_at",
    "tangent_directions",
    "to_physical",
]

K_REF = 1.0e9  # N/m^1.5
MU_REF = 1.0e7  # N·s/m² (n = 1)
DISSIPATION_EXPONENT = 0.8
#: box on z (a solve outside it is not attempted): K in [1e6, 1e13], μ/K^0.8 wide
Z_LOWER = np.array([math.log(1e6 / K_REF), math.log(1e-3 / MU_REF) - 0.8 * math.log(1e13 / K_REF)])
Z_UPPER = np.array([math.log(1e13 / K_REF), math.log(1e12 / MU_REF) - 0.8 * math.log(1e6 / K_REF)])
#: d(ln K, ln μ)/dz, the fixed linear map that carries covariances to K and μ
LOG_JACOBIAN = np.array([[1.0, 0.0], [DISSIPATION_EXPONENT, 1.0]])


def to_physical(z):
    """(K, μ) of fit coordinates.

    Args:
        z: (2,) fit coordinates (traceable).

    Returns:
        (K N/m^1.5, μ N·s/m^(1+n)).
    """
    K = K_REF * jnp.exp(z[0])
    mu = MU_REF * jnp.exp(z[1] + DISSIPATION_EXPONENT * z[0])
    return K, mu


def from_physical(K, mu) -> np.ndarray:
    """Fit coordinates of (K N/m^1.5, μ N·s/m²) (host floats).

    Returns:
        (2,) z.
    """
    zK = math.log(K / K_REF)
    return np.array([zK, math.log(mu / MU_REF) - DISSIPATION_EXPONENT * zK])


#: ln of the largest float: exp of more overflows (math.exp raises OverflowError there)
_LN_MAX = math.log(np.finfo(float).max)


def log_interval(value: float, half_width_log: float) -> tuple[float, float, bool]:
    """The interval value·exp(∓half_width_log) in SI, saturating instead of overflowing.

    The one step from a spread in ln-space to SI bounds (intervals, the widening by the
    solver's error, a profile's points and the design's predictions all take it). An end
    past the floats saturates to 0 or +inf; a half-width that is NaN or negative, or a
    value that is not a positive finite number, gives (0, +inf): nothing is known.

    Args:
        value: the estimate (positive, SI).
        half_width_log: the half-width in ln (e.g. 1.96 sd of ln θ); inf is allowed.

    Returns:
        (lo, hi, saturated): saturated is True where an end is 0 or +inf by saturation
        (the interval is then one-sided or empty of information, and must be said so).
    """
    value, h = float(value), float(half_width_log)
    if not (math.isfinite(value) and value > 0.0) or not h >= 0.0:  # NaN fails h >= 0
        return 0.0, math.inf, True
    ln_v = math.log(value)
    ln_lo, ln_hi = ln_v - h, ln_v + h
    lo = math.exp(ln_lo)  # underflows to 0.0 (no exception)
    hi = math.exp(ln_hi) if ln_hi < _LN_MAX else math.inf
    return lo, hi, (lo == 0.0 or hi == math.inf)


def params_at(base: Params, z) -> Params:
    """`base` with K and μ at the fit coordinates z (traceable)."""
    K, mu = to_physical(z)
    return base.replace(K=K, mu=mu)


def tangent_directions(z) -> dict:
    """The fit coordinates' axes as directions in Params: {"K": (2,), "mu": (2,)}.

    Column k is d(K, μ)/dz_k, for tangents along z (tbsjax.periodic.flow_with_tangents).
    """
    K, mu = to_physical(z)
    return {"K": jnp.stack([K, jnp.zeros_like(K)]), "mu": jnp.stack([DISSIPATION_EXPONENT * mu, mu])}
