"""Periodic steady states: the stroboscopic map, its fixed points, Floquet multipliers and forward sensitivities."""

from ._flow import DEFAULT_SOLVER as DEFAULT_SOLVER
from ._flow import check_scene as check_scene
from ._flow import flow as flow
from ._flow import flow_with_sensitivities as flow_with_sensitivities
from ._flow import revolution_map as revolution_map
from ._flow import settle as settle
from ._orbit import ORBIT_STATUS as ORBIT_STATUS
from ._orbit import ORBIT_STATUS_NAMES as ORBIT_STATUS_NAMES
from ._orbit import PeriodicOrbit as PeriodicOrbit
from ._orbit import default_tol as default_tol
from ._orbit import orbit_sensitivities as orbit_sensitivities
from ._orbit import periodic_orbit as periodic_orbit
from ._orbit import periodic_orbit_fixed as periodic_orbit_fixed

__all__ = [
    "DEFAULT_SOLVER",
    "ORBIT_STATUS",
    "ORBIT_STATUS_NAMES",
    "PeriodicOrbit",
    "check_scene",
    "default_tol",
    "flow",
    "flow_with_sensitivities",
    "orbit_sensitivities",
    "periodic_orbit",
    "periodic_orbit_fixed",
    "revolution_map",
    "settle",
]
