"""identify: fit the TBS joint's contact stiffness K and damping μ to measured records.

The records are of α, ÿ3 and M_d; the fit gives 95% intervals that carry the solver's
own error and identifiability flags (docs/identify.md). Built on tbsjax's public faces
only. Installed as ``tbsjax.identify``.

    from tbsjax.identify import assess, fit, read_trace
    records = [read_trace(p) for p in paths]   # CSV + JSON sidecar, validated
    result = fit(records)                      # run-up or quasi-steady, by the records
    unc = assess(result)                       # the analysis the command line reports
    # per-record clearances free beside K and μ, and K's profile likelihood
    result = fit(records, free=parse_free("K,mu,r0"))
    prof = profile(result.problem, result.z, result.jacobian, result.residuals, "K")

Subpackages by job, each importing only those before it (docs/architecture.md):
``records`` (read, validate, faults, the sensor chain, a record prepared for a fit) <
``models`` (the record-model protocol; run-up, periodic and statistics models; free
parameters) < ``fitting`` (starts, optimizers, the one [`fit`][identify.fit]) < ``analysis``
(covariance, the error budget of [`assess`][identify.assess], profiles, design) < ``synth`` (stand-ins)
< ``cli`` (the command line and the report). ``coords`` (z ↔ K, μ) is the base they share.
"""

from .analysis import Profile as Profile
from .analysis import Uncertainty as Uncertainty
from .analysis import assess as assess
from .analysis import profile as profile
from .fitting import FitResult as FitResult
from .fitting import fit as fit
from .fitting import physics_start as physics_start
from .models import FreeSet as FreeSet
from .models import Problem as Problem
from .models import RecordModel as RecordModel
from .models import parse_free as parse_free
from .records import MeasuredTrace as MeasuredTrace
from .records import SensorChain as SensorChain
from .records import TraceError as TraceError
from .records import read_trace as read_trace
from .records import write_trace as write_trace

__all__ = [
    "FitResult",
    "FreeSet",
    "MeasuredTrace",
    "Problem",
    "Profile",
    "RecordModel",
    "SensorChain",
    "TraceError",
    "Uncertainty",
    "assess",
    "fit",
    "parse_free",
    "physics_start",
    "profile",
    "read_trace",
    "write_trace",
]
