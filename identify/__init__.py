"""identify: fit the TBS joint's contact stiffness K and damping μ to measured α, ÿ3 and
M_d records, with Fisher (Gauss–Newton) 95% intervals and identifiability flags
(docs/identify.md). Built on tbsjax's public API only. Installed as ``tbsjax.identify``.

    from tbsjax.identify import analyse, fit, read_trace
    records = [read_trace(p) for p in paths]   # CSV + JSON sidecar, validated
    result = fit(records)                      # run-up or quasi-steady, by the records
    unc = analyse(result.z, result.jacobian, result.residuals)

Modules, one job each: records (read, validate, write), prepare (noise, screening,
masks: the one preparation path), sensors (the one signal chain), faults (spikes,
encoder slips), coords (z ↔ K, μ), problem (the record-model protocol), runup, steady
and statistics (the three record models), start (physics start, lattice), optimize
(optimistix LM, optax L-BFGS), fitting (the entry point :func:`fit` and its result)
with fit_runup and fit_steady (the two strategies), uncertainty (covariance,
identifiability), report, synth (stand-ins), cli.
"""

from .fitting import FitResult as FitResult
from .fitting import fit as fit
from .problem import Problem as Problem
from .problem import RecordModel as RecordModel
from .records import MeasuredTrace as MeasuredTrace
from .records import TraceError as TraceError
from .records import read_trace as read_trace
from .records import write_trace as write_trace
from .sensors import SensorChain as SensorChain
from .start import physics_start as physics_start
from .uncertainty import Uncertainty as Uncertainty
from .uncertainty import analyse as analyse

__all__ = [
    "FitResult",
    "MeasuredTrace",
    "Problem",
    "RecordModel",
    "SensorChain",
    "TraceError",
    "Uncertainty",
    "analyse",
    "fit",
    "physics_start",
    "read_trace",
    "write_trace",
]
