"""tbsjax: a differentiable JAX simulator of a crank–slider mechanism whose
tripod-ball sliding (TBS) joint has clearance (see docs/model.md).

Importing tbsjax changes nothing global. Call :func:`tbsjax.configure` once at the
start of a program (64-bit mode, persistent compilation cache); without 64-bit mode
tbsjax raises :class:`InputError`. The identification toolkit is
:mod:`tbsjax.identify` (``import tbsjax.identify``; command ``identify``).
"""

from .config import configure
from .errors import InputError, SimulationError
from .params import MM, RPM, Params
from .scene import OBSERVABLES, UNITS, Scene, SolverConfig
from .solve import RawSolution, Trace, simulate, solve_cycles
from . import nominal
from .periodic import (ORBIT_STATUS, PeriodicOrbit, flow, flow_with_sensitivities,
                       orbit_sensitivities, periodic_orbit, periodic_orbit_fixed, revolution_map)
from .sweeps import SweepResult, sweep

__all__ = ["InputError", "MM", "OBSERVABLES", "Params", "RPM", "RawSolution", "Scene",
           "SimulationError", "SolverConfig", "Trace", "UNITS", "configure", "nominal",
           "simulate", "solve_cycles", "SweepResult", "sweep",
           "ORBIT_STATUS", "PeriodicOrbit", "flow", "flow_with_sensitivities",
           "orbit_sensitivities", "periodic_orbit", "periodic_orbit_fixed", "revolution_map"]
__version__ = "0.1.0"
