"""Analysis of a fit: covariance, identifiability, the error budget, profiles and design.

Gauss–Newton covariance and identifiability, the error budget every reported interval
goes through ([`assess`][identify.assess]: the solver's own error, the statistics rule,
information shares per record), profile likelihood, and experiment design. Uses
records, models and fitting.
"""

from ._assess import assess as assess
from ._assess import profile_fit as profile_fit
from ._design import Condition as Condition
from ._design import design as design
from ._design import greedy as greedy
from ._profile import Profile as Profile
from ._profile import profile as profile
from ._uncertainty import Uncertainty as Uncertainty
from ._uncertainty import analyse as analyse

__all__ = [
    "Condition",
    "Profile",
    "Uncertainty",
    "analyse",
    "assess",
    "design",
    "greedy",
    "profile",
    "profile_fit",
]
