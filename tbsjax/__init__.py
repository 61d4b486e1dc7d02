"""tbsjax: a differentiable JAX simulator of a crank–slider mechanism whose
tripod-ball sliding (TBS) joint has clearance (see docs/model.md)."""

import os

# Equinox implements runtime checks (eqx.error_if) with host callbacks, and JAX refuses
# to put executables with host callbacks into its persistent compilation cache. tbsjax
# checks every solve's status explicitly (solve_cycles returns it, simulate raises), so
# we let such checks produce NaN instead; that makes repeated runs reuse compiled code
# across processes (measured: compile 22.5 s -> 5.2 s for a second process). Must be set
# before equinox is first imported; a user's own setting wins.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

# Reuse compiled code across processes (repeated CLI runs, test sessions).
if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):
    _cache = os.environ.get("TBSJAX_CACHE_DIR",
                            os.path.join(os.path.expanduser("~"), ".cache", "tbsjax", "jax"))
    jax.config.update("jax_compilation_cache_dir", _cache)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)

from .errors import InputError, SimulationError  # noqa: E402
from .params import MM, RPM, Params  # noqa: E402
from .scene import OBSERVABLES, UNITS, Scene, SolverConfig  # noqa: E402
from .solve import RawSolution, Trace, simulate, solve_cycles  # noqa: E402
from . import nominal  # noqa: E402
from .sweeps import SweepResult, sweep  # noqa: E402

__all__ = ["InputError", "MM", "OBSERVABLES", "Params", "RPM", "RawSolution", "Scene",
           "SimulationError", "SolverConfig", "Trace", "UNITS", "nominal", "simulate",
           "solve_cycles", "SweepResult", "sweep"]
__version__ = "0.1.0"
