"""Record models: the model of one prepared record in the fit coordinates z (docs/identify.md).

All follow one protocol ([`RecordModel`][identify.RecordModel], stacked in a
[`Problem`][identify.Problem]): the run-up from a known start, the periodic orbit of a
quasi-steady record, and the statistics of its cycles where it does not repeat; and
which parameters a fit frees beside K and μ. Uses records and tbsjax's public faces.
"""

from ._free import LOCAL as LOCAL
from ._free import FreeSet as FreeSet
from ._free import local_name as local_name
from ._free import parse_free as parse_free
from ._periodic import PeriodicRecordModel as PeriodicRecordModel
from ._protocol import MAX_CHI2_REDUCED as MAX_CHI2_REDUCED
from ._protocol import TIGHTER as TIGHTER
from ._protocol import Problem as Problem
from ._protocol import RecordModel as RecordModel
from ._protocol import map_records as map_records
from ._runup import FIT_SCENE as FIT_SCENE
from ._runup import FIT_SOLVER as FIT_SOLVER
from ._runup import CompiledRunup as CompiledRunup
from ._runup import ModelConfig as ModelConfig
from ._runup import RunupRecordModel as RunupRecordModel
from ._runup import compiled_runup as compiled_runup
from ._statistics import REPEAT_SPREAD_MAX as REPEAT_SPREAD_MAX
from ._statistics import StatisticsRecordModel as StatisticsRecordModel
from ._statistics import cycle_spread as cycle_spread
from ._statistics import cycle_statistics as cycle_statistics
from ._steady_record import STEADY_SOLVER as STEADY_SOLVER
from ._steady_record import SteadyConfig as SteadyConfig
from ._steady_record import SteadyRecord as SteadyRecord

__all__ = [
    "CompiledRunup",
    "FIT_SCENE",
    "FIT_SOLVER",
    "FreeSet",
    "LOCAL",
    "MAX_CHI2_REDUCED",
    "ModelConfig",
    "PeriodicRecordModel",
    "Problem",
    "REPEAT_SPREAD_MAX",
    "RecordModel",
    "RunupRecordModel",
    "STEADY_SOLVER",
    "StatisticsRecordModel",
    "TIGHTER",
    "SteadyConfig",
    "SteadyRecord",
    "compiled_runup",
    "cycle_spread",
    "cycle_statistics",
    "local_name",
    "map_records",
    "parse_free",
]
