"""Where each parameter's information comes from, and the rule for cycle statistics.

Each record's share of the Fisher information of ln K and ln μ is the diagonal of its
own block JᵢᵀJᵢ over the total's; records share only K and μ (a periodic orbit's state
is fixed by the orbit condition, already inside J), so the shares add to 1. A parameter
drawing more than STATISTICS_SHARE_MAX of it from records fitted by cycle statistics
gets no interval (identify.analysis.assess; the reason in the module docstring there).
"""

from __future__ import annotations

import math

import numpy as np

from .. import coords as C
from ..models import Problem
from ._uncertainty import Uncertainty

__all__ = ["STATISTICS_SHARE_MAX", "flag_statistics", "information_shares"]

#: a parameter drawing more than this share of its information from records fitted by
#: cycle statistics is not identifiable
STATISTICS_SHARE_MAX = 0.01


def information_shares(problem: Problem, J: np.ndarray) -> list[dict]:
    """Each record's share of the Fisher information of ln K and ln μ.

    Args:
        problem: the fitted problem (its models in the order of J's rows).
        J: (n_used, 2) the Jacobian at the optimum, weighted rows only.

    Returns:
        [{"record", "method", "K", "mu"}]: shares in [0, 1] summing to 1 over records
        (NaN when the total is 0).
    """
    J_log = J @ np.linalg.inv(C.LOG_JACOBIAN)  # columns ∂r/∂ln K, ∂r/∂ln μ
    total = np.sum(J_log**2, axis=0)
    out, k = [], 0
    for m in problem.models:
        n = int(m.used().sum())
        own = np.sum(J_log[k : k + n] ** 2, axis=0)
        k += n
        share = [float(own[i] / total[i]) if total[i] > 0 else math.nan for i in range(2)]
        out.append({"record": m.record.label, "method": m.method, "K": share[0], "mu": share[1]})
    return out


def flag_statistics(unc: Uncertainty, shares: list[dict]) -> Uncertainty:
    """Flag not identifiable (in place) each parameter informed mostly by cycle statistics.

    Mostly: more than STATISTICS_SHARE_MAX of its information comes from records fitted
    by cycle statistics.
    """
    for name, est in (("K", unc.K), ("mu", unc.mu)):
        s = sum(d[name] for d in shares if d["method"] == "statistics" and math.isfinite(d[name]))
        if s > STATISTICS_SHARE_MAX:
            who = ", ".join(d["record"] for d in shares if d["method"] == "statistics")
            why = (
                f"{s:.0%} of its information comes from the cycle statistics of {who}, whose "
                f"interval is not shown to hold (the model's own cycle-to-cycle spread is not "
                f"in it: on stand-ins of known truth its 95% interval excluded the truth); "
                f"fit records that repeat, or run-ups, for an interval that holds"
            )
            est.identifiable = False
            est.reason = f"{est.reason}; {why}" if est.reason else why
            # neither its ellipse nor a profile over the statistics model is an interval
            # that holds (both excluded the truth on stand-ins): none is printed
            est.withheld = (
                f"{s:.0%} of its information comes from cycle statistics ({who}), whose intervals "
                f"are not shown to hold; record it where the joint repeats (a lower speed or a "
                f"larger clearance) or as a run-up from a known start"
            )
    return unc
