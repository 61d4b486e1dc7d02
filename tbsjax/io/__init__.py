"""Files: trace CSV + JSON sidecars, atomic outputs, scene files, figures."""

from ._plots import plot_clearance_traces as plot_clearance_traces
from ._plots import plot_eta_map as plot_eta_map
from ._plots import plot_merit_vs_speed as plot_merit_vs_speed
from ._plots import plot_trace as plot_trace
from ._plots import save_figure as save_figure
from ._plots import subplots as subplots
from ._scene_file import SceneFile as SceneFile
from ._scene_file import load_scene as load_scene
from ._scene_file import parameters_used as parameters_used
from ._scene_file import parse_scene as parse_scene
from ._scene_file import why_unused as why_unused
from ._traces import atomic_outputs as atomic_outputs
from ._traces import check_writable as check_writable
from ._traces import column_name as column_name
from ._traces import trace_columns as trace_columns
from ._traces import trace_sidecar as trace_sidecar
from ._traces import write_csv as write_csv
from ._traces import write_record as write_record
from ._traces import write_trace as write_trace

__all__ = [
    "SceneFile",
    "atomic_outputs",
    "check_writable",
    "column_name",
    "load_scene",
    "parameters_used",
    "parse_scene",
    "plot_clearance_traces",
    "plot_eta_map",
    "plot_merit_vs_speed",
    "plot_trace",
    "save_figure",
    "subplots",
    "trace_columns",
    "trace_sidecar",
    "why_unused",
    "write_csv",
    "write_record",
    "write_trace",
]
