"""Fitting: where a fit starts, the minimisers, the two strategies and the one entry point.

Where a fit starts (the physics start, the lattice), the minimisers (optimistix
Levenberg–Marquardt, optax L-BFGS), the two strategies (run-up records by growing
windows, quasi-steady records by a start scan, LM and a polish at the tighter
tolerance) and the one entry point
[`fit`][identify.fit], and the timer of its stages (`Timings`, `stage`: where the
seconds go, with JAX's compilations). Uses records and models.
"""

from ._fit import FitResult as FitResult
from ._fit import fit as fit
from ._optimize import OPTIMIZERS as OPTIMIZERS
from ._optimize import cost as cost
from ._optimize import levenberg_marquardt as levenberg_marquardt
from ._progress import TextProgress as TextProgress
from ._progress import end_stage as end_stage
from ._progress import text_progress as text_progress
from ._quasi_steady import POLISH_DECREMENT as POLISH_DECREMENT
from ._quasi_steady import polish as polish
from ._quasi_steady import quasi_steady_problem as quasi_steady_problem
from ._runup import runup_problem as runup_problem
from ._start import physics_start as physics_start
from ._timings import Timings as Timings
from ._timings import stage as stage

__all__ = [
    "FitResult",
    "fit",
    "OPTIMIZERS",
    "cost",
    "levenberg_marquardt",
    "physics_start",
    "POLISH_DECREMENT",
    "polish",
    "quasi_steady_problem",
    "runup_problem",
    "TextProgress",
    "end_stage",
    "text_progress",
    "Timings",
    "stage",
]
