"""tbsjax: a differentiable JAX simulator of a crank–slider mechanism whose TBS joint has clearance.

The TBS joint is a tripod-ball sliding joint (see docs/model.md).

Importing tbsjax changes nothing global. Call [`tbsjax.configure`][tbsjax.configure] once at the
start of a program (64-bit mode, persistent compilation cache); without 64-bit mode
tbsjax raises [`InputError`][tbsjax.InputError]. The identification toolkit is
[`tbsjax.identify`][identify] (``import tbsjax.identify``; command ``identify``).

The layers, each a subpackage with its public names in its ``__init__``
(docs/architecture.md): ``tbsjax.model`` (parameters, scene, equations, observables),
``tbsjax.solve`` (solver settings, the controller-and-solver factory, the fused
Kvaerno, ``simulate``), ``tbsjax.periodic`` (orbits and sensitivities),
``tbsjax.sweeps`` (sweeps), ``tbsjax.io`` (files and figures), ``tbsjax.cli``.
"""

from ._config import configure as configure
from ._errors import InputError as InputError
from ._errors import SimulationError as SimulationError
from ._stored import stored_jit as stored_jit
from .model import MM as MM
from .model import OBSERVABLES as OBSERVABLES
from .model import RPM as RPM
from .model import UNITS as UNITS
from .model import Params as Params
from .model import Scene as Scene
from .model import nominal as nominal
from .periodic import PeriodicOrbit as PeriodicOrbit
from .periodic import flow as flow
from .periodic import flow_with_sensitivities as flow_with_sensitivities
from .periodic import orbit_sensitivities as orbit_sensitivities
from .periodic import periodic_orbit as periodic_orbit
from .periodic import periodic_orbit_fixed as periodic_orbit_fixed
from .periodic import revolution_map as revolution_map
from .solve import RawSolution as RawSolution
from .solve import SolverConfig as SolverConfig
from .solve import Trace as Trace
from .solve import simulate as simulate
from .solve import solve_cycles as solve_cycles
from .sweeps import SweepResult as SweepResult
from .sweeps import sweep as sweep

__all__ = [
    "InputError",
    "MM",
    "OBSERVABLES",
    "Params",
    "PeriodicOrbit",
    "RPM",
    "RawSolution",
    "Scene",
    "SimulationError",
    "SolverConfig",
    "SweepResult",
    "Trace",
    "UNITS",
    "configure",
    "flow",
    "flow_with_sensitivities",
    "nominal",
    "orbit_sensitivities",
    "periodic_orbit",
    "periodic_orbit_fixed",
    "revolution_map",
    "simulate",
    "solve_cycles",
    "stored_jit",
    "sweep",
]
__version__ = "0.1.0"


def _checkout_subpackages() -> None:
    """From a checkout, find ``tbsjax.identify`` and ``tbsjax.studies`` in its top-level folders.

    An install maps them into tbsjax/ (pyproject's package-dir). Python started in the
    checkout's root finds this source folder first, where they are not, so the checkout's
    root joins this package's search path: ``tbsjax.identify`` is then ``<root>/identify``.
    Only where tbsjax/ has no identify/ and a pyproject.toml lies beside it: never in an
    install (whose site-packages may hold PyPI's unrelated ``identify`` beside tbsjax/).
    The root's other folders become reachable as ``tbsjax.<folder>`` too (``tbsjax.tests``);
    nothing imports them so, and a name tbsjax/ has is always found there first.
    """
    from pathlib import Path

    here = Path(__file__).resolve().parent
    root = here.parent
    if (
        not (here / "identify").exists()
        and (root / "identify" / "__init__.py").is_file()
        and (root / "pyproject.toml").is_file()
        and str(root) not in __path__
    ):
        __path__.append(str(root))


_checkout_subpackages()
