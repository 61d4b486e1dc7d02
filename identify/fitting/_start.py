"""Where a fit starts: the physics start and the lattice of fit coordinates scored around it.

The physics start is Hertz's K and the μ of a target restitution (docs/identify.md,
"starts").
"""

from __future__ import annotations

import math

import numpy as np

from tbsjax import InputError, Params

from .. import coords as C

__all__ = [
    "START_RESTITUTION",
    "hertz_stiffness",
    "mu_for_start",
    "physics_start",
    "start_lattice",
]

#: start lattice: K from 1/1000 to 10× the start's (real joints are softer than Hertz's
#: rigid-support value by the compliance of pins and bearings), z_D ± 5 (restitution
#: from nearly elastic to overdamped); 9 × 9 points
LATTICE_K_DECADES = (-3.0, 1.0)
LATTICE_D_SPAN = 5.0
LATTICE_SHAPE = (9, 9)
#: restitution that sets the start value of μ (an impact at 1 cm/s loses 1 − e² = 19%)
START_RESTITUTION = 0.9
#: Hertz contact of a steel ball in a steel circular groove (assumed radii: docs/conventions.md gives
#: none): ball radius 8 mm, groove radius 1.04 × that (osculation 0.52 as in ball bearings)
BALL_RADIUS_M = 8.0e-3
GROOVE_RADIUS_M = 1.04 * BALL_RADIUS_M
YOUNG_PA = 210e9
POISSON = 0.3


def hertz_stiffness(
    ball_radius_m=BALL_RADIUS_M, groove_radius_m=GROOVE_RADIUS_M, young_pa=YOUNG_PA, poisson=POISSON
):
    """K (N/m^1.5) of F = K δ^{3/2} for a ball in a conforming cylindrical groove.

    Principal relative radii R' = (1/R_b − 1/R_g)⁻¹ across the groove and R'' = R_b along
    it; K = (4/3) E* R_e^{1/2}, R_e = √(R'R''), E* = E / (2(1 − ν²)) for two equal materials
    (the ellipticity correction, ~10% here, is ignored: this is only a start value).
    """
    if not groove_radius_m > ball_radius_m > 0:
        raise InputError("groove_radius_m: must exceed ball_radius_m > 0 for a conforming groove")
    e_star = young_pa / (2.0 * (1.0 - poisson**2))
    r_across = 1.0 / (1.0 / ball_radius_m - 1.0 / groove_radius_m)
    r_eff = math.sqrt(r_across * ball_radius_m)
    return 4.0 / 3.0 * e_star * math.sqrt(r_eff)


def mu_for_start(K, restitution=START_RESTITUTION):
    """μ giving the target restitution at stiffness K (tbsjax.model (restitution), 1.05 kg, 1 cm/s)."""
    from tbsjax.model import mu_for_restitution

    return float(mu_for_restitution(restitution, Params(K=K)))


def physics_start() -> tuple[float, float]:
    """(K, μ): Hertz's K for the ball in its groove and the μ that gives START_RESTITUTION at that K.

    Returns:
        tuple: (K in N/m^1.5, μ in N·s/m^(1+n)).
    """
    K = hertz_stiffness()
    return K, mu_for_start(K)


def start_lattice(
    z_start, *, k_decades=LATTICE_K_DECADES, d_span=LATTICE_D_SPAN, shape=LATTICE_SHAPE
) -> np.ndarray:
    """(M, 2) lattice of fit coordinates around a start.

    K from 10^k_decades[0] to 10^k_decades[1] times the start's, z_D (restitution
    coordinate) ± d_span.
    """
    a = np.linspace(k_decades[0] * math.log(10.0), k_decades[1] * math.log(10.0), shape[0])
    b = np.linspace(-d_span, d_span, shape[1])
    pts = np.stack(np.meshgrid(a, b, indexing="ij"), axis=-1).reshape(-1, 2) + np.asarray(z_start)
    return np.clip(pts, C.Z_LOWER, C.Z_UPPER)
