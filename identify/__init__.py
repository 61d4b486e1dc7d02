"""identify: fit the TBS joint's contact stiffness K and damping μ to measured α, ÿ3 and
M_d records, with Fisher (Gauss–Newton) 95% intervals and identifiability flags
(docs/identify.md). Built on tbsjax's public API only. Installed as ``tbsjax.identify``.

    from tbsjax.identify import fit_traces, read_trace, analyse
    traces = [read_trace(p) for p in paths]          # CSV + JSON sidecar, validated
    result = fit_traces(traces)                       # start lattice + optimizer, windows grown
    unc = analyse(result.z, result.jacobian, result.residuals)

Modules, one job each: traces (records: read, validate, write), sensors (the signal
chain), faults (spike rejection, encoder checks), loss (model residuals), start (physics
start, lattice), optimize (optimistix LM, optax L-BFGS), fitting (Problem, the fit loop),
uncertainty (covariance, identifiability), report, synth (stand-ins), cli.
"""

from .fitting import FitResult, Problem, fit_traces  # noqa: F401
from .start import physics_start  # noqa: F401
from .traces import MeasuredTrace, TraceError, read_trace, write_trace  # noqa: F401
from .uncertainty import Uncertainty, analyse  # noqa: F401

__all__ = [
    "FitResult",
    "MeasuredTrace",
    "Problem",
    "TraceError",
    "Uncertainty",
    "analyse",
    "fit_traces",
    "physics_start",
    "read_trace",
    "write_trace",
]
