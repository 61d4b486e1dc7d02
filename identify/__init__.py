"""identify: fit the TBS joint's contact stiffness K and damping μ to measured α, ÿ3 and
M_d records, with Fisher (Gauss–Newton) 95% intervals and identifiability flags
(docs/identify.md). Built on tbsjax's public API only. Installed as ``tbsjax.identify``.

    from tbsjax.identify import analyse, fit, read_trace
    records = [read_trace(p) for p in paths]   # CSV + JSON sidecar, validated
    result = fit(records)                      # run-up or quasi-steady, by the records
    unc = analyse(result.z, result.jacobian, result.residuals)
    # per-record clearances free beside K and μ, and K's profile likelihood
    result = fit(records, free=parse_free("K,mu,r0"))
    prof = profile(result.problem, result.z, result.jacobian, result.residuals, "K")

Modules, one job each: records (read, validate, write), prepare (noise, screening,
masks: the one preparation path), sensors (the one signal chain), faults (spikes,
encoder slips), coords (z ↔ K, μ), free (per-record parameters beside K and μ), problem (the
record-model protocol), runup, steady
and statistics (the three record models), start (physics start, lattice), optimize
(optimistix LM, optax L-BFGS), fitting (the entry point :func:`fit` and its result)
with fit_runup and fit_steady (the two strategies), uncertainty (covariance,
identifiability), profile_likelihood (the profile of one parameter), report, synth (stand-ins), cli.
"""

from .fitting import FitResult as FitResult
from .fitting import fit as fit
from .free import FreeSet as FreeSet
from .free import parse_free as parse_free
from .problem import Problem as Problem
from .problem import RecordModel as RecordModel
from .profile_likelihood import Profile as Profile
from .profile_likelihood import profile as profile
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
    "FreeSet",
    "MeasuredTrace",
    "Problem",
    "Profile",
    "RecordModel",
    "SensorChain",
    "TraceError",
    "Uncertainty",
    "analyse",
    "fit",
    "parse_free",
    "physics_start",
    "profile",
    "read_trace",
    "write_trace",
]
