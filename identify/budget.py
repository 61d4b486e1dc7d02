"""What an interval must also hold, and where the information came from.

* **The solver's own error.** An estimate is a function of the solver that made the
  model: at the optimum the residuals are evaluated once more with the tolerance 10×
  tighter, and the Gauss–Newton step those residuals call for,

      δz = −(PᵀP)⁻¹ Pᵀ (r_tight − r_fit),

  (P the Jacobian with every nuisance state profiled out, the same reduction as the
  covariance) is the estimate's shift with the solver: with a global error ∝ the
  tolerance, the fit's own error is δz / (1 − 0.1). Where it is not small against the
  statistical sd (> SHIFT_NOTICE sd in ln K or ln μ) the interval is widened by it in
  quadrature (cov += εεᵀ) and the report says so; ``solver_error_rel`` (in ln K, ln μ,
  i.e. relative) is reported always.
* **Where each parameter's information comes from**: each record's share of the Fisher
  information of ln K and ln μ (the diagonal of its own profiled information over the
  total's; these add to 1 because records share only K and μ).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import loss as L

#: the check solve's tolerance relative to the fit's
TIGHTER = 0.1
#: a solver shift above this many statistical sd (in ln K or ln μ) widens the interval and
#: is said in the table (below it the quadrature sum changes the sd by < 2 %)
SHIFT_NOTICE = 0.2


def tighter(solver, factor: float = TIGHTER):
    """The same solver at `factor` × its tolerances (and room for the extra steps)."""
    return dataclasses.replace(
        solver,
        rtol=solver.rtol * factor,
        atol=solver.atol * factor,
        max_steps=int(solver.max_steps / factor**0.25) + 1,
    )


@dataclass
class SolverError:
    """The estimate's shift when the model is solved 10× more tightly.

    shift_z (2,) in the fit coordinates; shift_log (2,) in (ln K, ln μ) (= relative);
    rtol_fit, rtol_check: the two tolerances."""

    shift_z: np.ndarray
    rtol_fit: float
    rtol_check: float

    @property
    def error_log(self) -> np.ndarray:
        """The fit's own solver error in (ln K, ln μ): the shift over (1 − factor)."""
        return L.LOG_JACOBIAN @ self.shift_z / (1.0 - self.rtol_check / self.rtol_fit)

    @property
    def cov_z(self) -> np.ndarray:
        e = self.shift_z / (1.0 - self.rtol_check / self.rtol_fit)
        return np.outer(e, e)


def solver_shift(P_z: np.ndarray, dr_reduced: np.ndarray) -> np.ndarray:
    """δz = −(PᵀP)⁻¹Pᵀ Δr: the Gauss–Newton shift of z (2,) for a change Δr of the reduced
    residuals (nuisance states eliminated, identify.shooting.eliminate)."""
    return -np.linalg.lstsq(P_z, dr_reduced, rcond=None)[0]


def widen(unc, err: SolverError | None):
    """Fold the solver error into an identify.uncertainty.Uncertainty in place: each
    parameter gets ``solver_error_rel`` and, where the error exceeds SHIFT_NOTICE of its
    sd, an interval widened in quadrature with the reason."""
    from .uncertainty import Z95

    for i, est in enumerate((unc.K, unc.mu)):
        if err is None:
            est.solver_error_rel = None
            continue
        e = float(abs(err.error_log[i]))
        est.solver_error_rel = e
        est.widened = False
        sd = est.sd_log
        if math.isfinite(sd) and e > SHIFT_NOTICE * sd:
            total = math.hypot(sd, e)
            est.ci95 = (est.estimate * math.exp(-Z95 * total), est.estimate * math.exp(Z95 * total))
            est.sd_log = total
            est.widened = True
            note = (
                f"interval widened by the solver's error: the estimate moves {e:.2g} (relative) when "
                f"the model is solved at rtol {err.rtol_check:g} instead of {err.rtol_fit:g}, "
                f"{e / sd:.2g}× its statistical sd {sd:.2g}"
            )
            est.notes = [*getattr(est, "notes", []), note]
    unc.cov_log = unc.cov_log + (L.LOG_JACOBIAN @ err.cov_z @ L.LOG_JACOBIAN.T if err is not None else 0.0)
    return unc


def information_shares(per_record: list[np.ndarray], labels: list[str]) -> list[dict]:
    """[{"record", "K", "mu"}]: each record's share of the Fisher information of ln K and
    ln μ (per_record: its information on z (2, 2), nuisance states profiled out)."""
    Ainv = np.linalg.inv(L.LOG_JACOBIAN)
    logs = [Ainv.T @ F @ Ainv for F in per_record]
    total = sum(logs)
    out = []
    for lab, F in zip(labels, logs):
        out.append(
            {
                "record": lab,
                "K": float(F[0, 0] / total[0, 0]) if total[0, 0] > 0 else float("nan"),
                "mu": float(F[1, 1] / total[1, 1]) if total[1, 1] > 0 else float("nan"),
            }
        )
    return out
