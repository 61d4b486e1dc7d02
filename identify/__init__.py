"""identify: fit the TBS joint's contact stiffness K and damping μ to measured α, ÿ3 and
M_d traces, with Fisher (Gauss–Newton) 95% intervals and identifiability flags
(docs/identify.md). Built on tbsjax's public API only.

    from identify import fit, read_trace, analyse
    traces = [read_trace(p) for p in paths]          # CSV + JSON sidecar, validated
    result = fit.fit(traces)                          # start lattice + optax L-BFGS, windows grown
    unc = analyse(result.z, result.jacobian, result.residuals)

(`identify.fit` is the module; the function is `identify.fit.fit`.)
"""

from . import fit  # noqa: F401
from .fit import FitResult, physics_start  # noqa: F401
from .traces import MeasuredTrace, TraceError, read_trace, write_trace  # noqa: F401
from .uncertainty import Uncertainty, analyse  # noqa: F401

__all__ = ["FitResult", "MeasuredTrace", "TraceError", "Uncertainty", "analyse", "fit",
           "physics_start", "read_trace", "write_trace"]
