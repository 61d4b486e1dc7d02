"""identify: fit the TBS joint's contact stiffness K and damping μ to measured records.

The records are of α, ÿ3 and M_d; the fit gives 95% intervals that carry the solver's
own error and identifiability flags (docs/identify.md). Built on tbsjax's public faces
only. Installed as ``tbsjax.identify``.

    from tbsjax.identify import fit, read_trace
    result = fit([read_trace(p) for p in paths])   # CSV + JSON sidecar; run-up or quasi-steady
    print(result.report())                         # the table `identify fit PATHS...` prints

``result.parameters["K"]`` holds K's estimate, interval and identifiability,
``result.status`` and ``result.message`` say whether to trust them, ``result.to_dict()``
is ``identify fit --json``'s; per-record clearances free beside K and μ with
``fit(records, free=parse_free("K,mu,r0"))``, K's profile likelihood with
``profile(result, "K")``.

Subpackages by job, each importing only those before it (docs/architecture.md):
``records`` (read, validate, faults, the sensor chain, a record prepared for a fit) <
``models`` (the record-model protocol; run-up, periodic and statistics models; free
parameters) < ``fitting`` (starts, optimizers, the fit's FitResult) < ``analysis``
(covariance, the error budget of [`assess`][identify.assess], profiles, design, and the
[`Fit`][identify.Fit] that [`fit`][identify.fit] returns, with its report) < ``synth``
(stand-ins) < ``cli`` (the command line and its plots). ``coords`` (z ↔ K, μ) is the
base they share.
"""

from .analysis import Fit as Fit
from .analysis import ParameterEstimate as ParameterEstimate
from .analysis import Profile as Profile
from .analysis import Uncertainty as Uncertainty
from .analysis import assess as assess
from .analysis import fit as fit
from .analysis import profile_fit as profile
from .fitting import FitResult as FitResult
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
    "Fit",
    "FitResult",
    "FreeSet",
    "MeasuredTrace",
    "ParameterEstimate",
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
