"""Periodic steady states, the one orbit and sensitivity engine of tbsjax.

The flow with forward sensitivities integrated with the primal, the stroboscopic map
and its monodromy, settling, Newton and chord fixed points, period-N orbits by multiple
shooting, Floquet multipliers and the orbit's derivative. Sweeps and
[`tbsjax.identify`][identify] call these; statuses are codes of
[`tbsjax.solve.STATUS_NAMES`][tbsjax.solve.STATUS_NAMES].
"""

from ._flow import DEFAULT_SOLVER as DEFAULT_SOLVER
from ._flow import check_scene as check_scene
from ._flow import flow as flow
from ._flow import flow_with_sensitivities as flow_with_sensitivities
from ._flow import flow_with_tangents as flow_with_tangents
from ._flow import monodromy as monodromy
from ._flow import revolution_map as revolution_map
from ._flow import settle as settle
from ._orbit import METHODS as METHODS
from ._orbit import PeriodicOrbit as PeriodicOrbit
from ._orbit import default_tol as default_tol
from ._orbit import floquet_multipliers as floquet_multipliers
from ._orbit import orbit_sensitivities as orbit_sensitivities
from ._orbit import periodic_orbit as periodic_orbit
from ._orbit import periodic_orbit_fixed as periodic_orbit_fixed
from ._shooting import ShootingOrbit as ShootingOrbit
from ._shooting import shooting_orbit as shooting_orbit
from ._shooting import shooting_orbit_fixed as shooting_orbit_fixed

__all__ = [
    "DEFAULT_SOLVER",
    "METHODS",
    "PeriodicOrbit",
    "ShootingOrbit",
    "check_scene",
    "default_tol",
    "floquet_multipliers",
    "flow",
    "flow_with_sensitivities",
    "flow_with_tangents",
    "monodromy",
    "orbit_sensitivities",
    "periodic_orbit",
    "periodic_orbit_fixed",
    "revolution_map",
    "settle",
    "shooting_orbit",
    "shooting_orbit_fixed",
]
