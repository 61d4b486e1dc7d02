"""Solving the model: solver settings, the one controller-and-solver factory, the fused Kvaerno, `solve_cycles`/`simulate`, the sweep's re-batching pool."""

from ._config import NEWTONS as NEWTONS
from ._config import SOLVERS_EXPLICIT as SOLVERS_EXPLICIT
from ._config import SOLVERS_IMPLICIT as SOLVERS_IMPLICIT
from ._config import SolverConfig as SolverConfig
from ._factory import make_solver as make_solver
from ._factory import stepping as stepping
from ._fused_kvaerno import FusedKvaerno as FusedKvaerno
from ._pool import run_pool as run_pool
from ._simulate import BUDGET_EXHAUSTED as BUDGET_EXHAUSTED
from ._simulate import NOT_CONVERGED as NOT_CONVERGED
from ._simulate import STATUS as STATUS
from ._simulate import STATUS_NAMES as STATUS_NAMES
from ._simulate import UNSTABLE as UNSTABLE
from ._simulate import RawSolution as RawSolution
from ._simulate import SolveStats as SolveStats
from ._simulate import Trace as Trace
from ._simulate import check_run_args as check_run_args
from ._simulate import finish as finish
from ._simulate import initial_y as initial_y
from ._simulate import sample_times as sample_times
from ._simulate import simulate as simulate
from ._simulate import solve_cycles as solve_cycles
from ._simulate import status_name as status_name

__all__ = [
    "BUDGET_EXHAUSTED",
    "FusedKvaerno",
    "NEWTONS",
    "NOT_CONVERGED",
    "RawSolution",
    "SOLVERS_EXPLICIT",
    "SOLVERS_IMPLICIT",
    "STATUS",
    "STATUS_NAMES",
    "SolveStats",
    "SolverConfig",
    "Trace",
    "UNSTABLE",
    "check_run_args",
    "finish",
    "initial_y",
    "make_solver",
    "run_pool",
    "sample_times",
    "simulate",
    "solve_cycles",
    "status_name",
    "stepping",
]
