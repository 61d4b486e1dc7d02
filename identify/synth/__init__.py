"""Synthetic stand-ins for the rig's records, written in the record format.

Made by a solver of their own (fused Kvaerno5 at 1e-9, not the fit's).
"""

from ._generate import NOISE_FRACTION as NOISE_FRACTION
from ._generate import QS_CONDITIONS as QS_CONDITIONS
from ._generate import QS_RECORD_CYCLES as QS_RECORD_CYCLES
from ._generate import QS_SOLVER as QS_SOLVER
from ._generate import RIG_CONDITIONS as RIG_CONDITIONS
from ._generate import SAMPLE_RATE_HZ as SAMPLE_RATE_HZ
from ._generate import SYNTH_SOLVER as SYNTH_SOLVER
from ._generate import TRUE_K as TRUE_K
from ._generate import TRUE_MU as TRUE_MU
from ._generate import WINDOW_S as WINDOW_S
from ._generate import SynthSpec as SynthSpec
from ._generate import clean_channels as clean_channels
from ._generate import make_quasi_steady_files as make_quasi_steady_files
from ._generate import make_trace_files as make_trace_files
from ._generate import noise_levels as noise_levels
from ._generate import quasi_steady_record as quasi_steady_record
from ._generate import sample_times as sample_times

__all__ = [
    "NOISE_FRACTION",
    "QS_CONDITIONS",
    "QS_RECORD_CYCLES",
    "QS_SOLVER",
    "RIG_CONDITIONS",
    "SAMPLE_RATE_HZ",
    "SYNTH_SOLVER",
    "TRUE_K",
    "TRUE_MU",
    "WINDOW_S",
    "SynthSpec",
    "clean_channels",
    "make_quasi_steady_files",
    "make_trace_files",
    "noise_levels",
    "quasi_steady_record",
    "sample_times",
]
