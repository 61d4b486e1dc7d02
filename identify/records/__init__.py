"""Records: the rig's files read and validated, their faults, the sensor chain.

The CSV + JSON sidecar format of docs/conventions.md and the rig's own files (TDMS,
MDF, MATLAB, HDF5, CSV with any headers, mapped by the sidecar's ``channels`` block),
the rig's faults found in them (encoder slips, spikes, gaps), the sensor chain that
turns a motion into samples, what a reader understood of a record (``describe``), and a
record prepared for a fit (noise, screening, masks). The bottom layer of identify: it
uses tbsjax's public faces only.
"""

from ._faults import FaultReport as FaultReport
from ._faults import misfit_reason as misfit_reason
from ._faults import residual_outliers as residual_outliers
from ._format import CHANNELS as CHANNELS
from ._format import REQUIRED as REQUIRED
from ._format import MeasuredTrace as MeasuredTrace
from ._format import TraceError as TraceError
from ._format import restore_encoder as restore_encoder
from ._format import write_trace as write_trace
from ._inspect import describe as describe
from ._prepare import ESTIMATED as ESTIMATED
from ._prepare import SIDECAR as SIDECAR
from ._prepare import PreparedRecord as PreparedRecord
from ._prepare import estimate_noise as estimate_noise
from ._prepare import prepare as prepare
from ._prepare import reject_outliers as reject_outliers
from ._prepare import screen as screen
from ._prepare import screen_records as screen_records
from ._read import FORMATS as FORMATS
from ._read import read_trace as read_trace
from ._sensors import IDEAL as IDEAL
from ._sensors import SensorChain as SensorChain
from ._sensors import fine_times as fine_times
from ._sensors import measure as measure
from ._sensors import measure_segment as measure_segment

__all__ = [
    "CHANNELS",
    "ESTIMATED",
    "FORMATS",
    "FaultReport",
    "IDEAL",
    "MeasuredTrace",
    "PreparedRecord",
    "REQUIRED",
    "SIDECAR",
    "SensorChain",
    "measure_segment",
    "TraceError",
    "describe",
    "estimate_noise",
    "fine_times",
    "measure",
    "misfit_reason",
    "prepare",
    "read_trace",
    "reject_outliers",
    "residual_outliers",
    "restore_encoder",
    "screen",
    "screen_records",
    "write_trace",
]
