"""Analysis of a fit: covariance, identifiability, the error budget, profiles, design and the report.

Gauss–Newton covariance and identifiability, the error budget every reported interval
goes through ([`assess`][identify.assess]: the solver's own error, the statistics rule,
information shares per record), profile likelihood, experiment design, and one result:
[`fit`][identify.fit] returns a [`Fit`][identify.Fit] that carries its records and its
analysis and reads as the command line's table (`table`) and JSON (`result_dict`).
Uses records, models and fitting.
"""

from ._assess import profile_fit as profile_fit
from ._design import Condition as Condition
from ._design import design as design
from ._design import greedy as greedy
from ._profile import Profile as Profile
from ._profile import profile as profile
from ._report import OPTIMIZER_NAMES as OPTIMIZER_NAMES
from ._report import STATUSES as STATUSES
from ._report import common_truth as common_truth
from ._report import fit_status as fit_status
from ._report import result_dict as result_dict
from ._report import source_line as source_line
from ._report import source_text as source_text
from ._report import table as table
from ._result import Fit as Fit
from ._result import assess as assess
from ._result import fit as fit
from ._uncertainty import LocalEstimate as LocalEstimate
from ._uncertainty import ParameterEstimate as ParameterEstimate
from ._uncertainty import Uncertainty as Uncertainty
from ._uncertainty import analyse as analyse

__all__ = [
    "Condition",
    "Fit",
    "LocalEstimate",
    "OPTIMIZER_NAMES",
    "ParameterEstimate",
    "Profile",
    "STATUSES",
    "Uncertainty",
    "analyse",
    "assess",
    "common_truth",
    "design",
    "fit",
    "fit_status",
    "greedy",
    "profile",
    "profile_fit",
    "result_dict",
    "source_line",
    "source_text",
    "table",
]
