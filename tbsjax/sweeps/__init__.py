"""Parameter sweeps: grids, compiled chunks, the store, steady sweeps, results, progress and the Dask engine.

The entry point is [`sweep`][tbsjax.sweep] (also `tbsjax.sweep`); the other names are its parts
that the command line and studies use (grid parsing, CSV columns, the store's paths).
"""

from ._chunk import DIFFERENTIABLE as DIFFERENTIABLE
from ._chunk import SCHEDULES as SCHEDULES
from ._chunk import SWEEP_OUTPUTS as SWEEP_OUTPUTS
from ._chunk import member_solve as member_solve
from ._grid import ORDERS as ORDERS
from ._grid import RIG_UNITS as RIG_UNITS
from ._grid import check_name as check_name
from ._grid import expand_grid as expand_grid
from ._grid import member_fields as member_fields
from ._grid import parse_values as parse_values
from ._members import member_figures as member_figures
from ._plan import DEFAULT_SLOTS as DEFAULT_SLOTS
from ._result import COLUMNS as COLUMNS
from ._result import SweepResult as SweepResult
from ._result import gradient_column as gradient_column
from ._result import swept_column as swept_column
from ._result import write_columns as write_columns
from ._steady import STEADY as STEADY
from ._store import default_store_path as default_store_path
from ._store import remove_store as remove_store
from ._sweep import sweep as sweep

__all__ = [
    "COLUMNS",
    "DEFAULT_SLOTS",
    "DIFFERENTIABLE",
    "ORDERS",
    "RIG_UNITS",
    "SCHEDULES",
    "STEADY",
    "SWEEP_OUTPUTS",
    "SweepResult",
    "check_name",
    "default_store_path",
    "expand_grid",
    "gradient_column",
    "member_fields",
    "member_figures",
    "member_solve",
    "parse_values",
    "remove_store",
    "sweep",
    "swept_column",
    "write_columns",
]
