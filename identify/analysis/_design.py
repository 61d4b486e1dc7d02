"""Experiment design: which record (clearance, speed, length) tells K and μ best.

For each candidate condition the Fisher information of the fitted parameters is computed
from the orbit's forward sensitivities at a parameter guess: a quasi-steady record of
that condition is made virtual (its samples on the rig's 1 kHz clock over `cycles`
revolutions, the stand-ins' sensor chain), the periodic model's Jacobian at the guess
(the same code a fit runs: identify.models, the orbit's tangents and the implicit
function theorem) is weighted by the noise a record of that condition would have (by
default the stand-ins' 2 % / 2 % / 4 % of each channel's range, data/README.md), and
F = JᵀJ. A per-record parameter that is free (``r0``) is profiled out of each record's
information (the Schur complement, identify.analysis.profiled_jacobian): each record
brings its own. The predicted 95 % interval of ln θ is ±1.96 sqrt((F⁻¹)_θθ): relative
half-widths ``ci95_rel``.

A set's information is the sum of its records'. Greedy selection picks the k conditions
that maximise log det F (D-optimal) or minimise tr F⁻¹ in (ln K, ln μ) (A-optimal),
added to the records a user has (``--have``). A condition without a stable period-1
orbit at the guess (the motion rattles, or repeats after several revolutions) is
marked and excluded: its fit would use cycle statistics, whose intervals are not shown
to hold (identify.analysis).

Conditions run on threads (identify.models.map_records), not vmapped: each orbit is
found by host-side settling and chord iterations whose counts differ per condition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import tbsjax
from tbsjax import InputError

from .. import coords as C
from ..models import FreeSet, PeriodicRecordModel, SteadyRecord, map_records
from ..records import CHANNELS, REQUIRED, MeasuredTrace, SensorChain, prepare
from ._uncertainty import Z95, profiled_jacobian

__all__ = ["NOISE_FRACTION", "Condition", "Design", "condition_information", "design", "greedy"]

#: noise per channel as a fraction of its clean range (the stand-ins', data/README.md)
NOISE_FRACTION = {"alpha": 0.02, "y3_ddot": 0.02, "Md": 0.04}


@dataclass(frozen=True)
class Condition:
    """One candidate record.

    Attributes:
        clearance_mm: the ball set's clearance, mm.
        rpm: the crank speed, rpm.
        cycles: revolutions recorded.
        sample_rate_hz: the DAQ's rate.
    """

    clearance_mm: float
    rpm: float
    cycles: float = 3.0
    sample_rate_hz: float = 1000.0

    def __post_init__(self):
        for name, lo, hi in (
            ("clearance_mm", 0.005, 1.0),
            ("rpm", 10.0, 2000.0),
            ("cycles", 1.0, 50.0),
            ("sample_rate_hz", 100.0, 1e5),
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise InputError(f"{name}: must be in [{lo:g}, {hi:g}], got {v!r}")

    def label(self) -> str:
        return f"{self.clearance_mm:g} mm, {self.rpm:g} rpm, {self.cycles:g} cycles"


def virtual_trace(cond: Condition, chain: SensorChain = SensorChain()) -> MeasuredTrace:
    """A record of `cond` with every sample present and unit noise.

    Its values are 0 (the Jacobian does not depend on them) and its noise is rescaled by
    `condition_information`.
    """
    omega = cond.rpm * tbsjax.RPM
    n = int(round(cond.cycles * 2.0 * math.pi / omega * cond.sample_rate_hz)) + 1
    t = np.arange(n) / cond.sample_rate_hz
    sidecar = {
        "clearance_mm": cond.clearance_mm,
        "rpm": cond.rpm,
        "sensors": chain.to_dict(),
        "noise_std": {REQUIRED[c]: 1.0 for c in CHANNELS},
    }
    return MeasuredTrace(
        path=Path(f"design_{cond.clearance_mm * 1000:.0f}um_{cond.rpm:.0f}rpm.csv"),
        t=t,
        theta1=omega * t,
        channels={c: np.zeros(n) for c in CHANNELS},
        clearance_mm=cond.clearance_mm,
        rpm=cond.rpm,
        sidecar=sidecar,
    )


def _information(J: np.ndarray, free: FreeSet | None) -> np.ndarray:
    """(2, 2) information of (ln K, ln μ) from a record's J in its model z.

    The per-record parameters are profiled out.
    """
    A_inv = np.linalg.inv(C.LOG_JACOBIAN)
    J_log = J[:, :2] @ A_inv  # columns ∂r/∂ln K, ∂r/∂ln μ
    P = profiled_jacobian(J_log, J[:, 2:]) if J.shape[1] > 2 else J_log
    return P.T @ P


def condition_information(
    cond: Condition, K: float, mu: float, *, free: FreeSet | None = None, noise_fraction=None
) -> dict:
    """The information of (ln K, ln μ) a record of `cond` would carry at (K, μ).

    Returns:
        {"condition", "F" (2, 2) or None, "noise_std" {channel: σ}, "reason" (why
        excluded; empty when not)}.
    """
    fractions = dict(NOISE_FRACTION if noise_fraction is None else noise_fraction)
    model = PeriodicRecordModel(SteadyRecord(prepare(virtual_trace(cond))), free=free)
    z = C.from_physical(K, mu)
    r, J = model.residuals_and_jacobian(z, exact=True)
    if not np.all(np.isfinite(r)):
        return {
            "condition": cond,
            "F": None,
            "noise_std": {},
            "reason": "no stable period-1 orbit at the guess (the motion rattles or repeats "
            "after several revolutions): a fit would use cycle statistics",
        }
    n = r.size // 3
    clean = -r.reshape(3, n)  # measured 0, σ 1: r = −model
    sigma = np.array([fractions[c] * float(np.ptp(clean[i])) for i, c in enumerate(CHANNELS)])
    w = np.repeat(1.0 / np.maximum(sigma, 1e-300), n)
    F = _information(J * w[:, None], free)
    return {"condition": cond, "F": F, "noise_std": dict(zip(CHANNELS, sigma.tolist())), "reason": ""}


def record_information(
    trace: MeasuredTrace, K: float, mu: float, *, free: FreeSet | None = None
) -> np.ndarray:
    """The information of (ln K, ln μ) of a record one has, at (K, μ), with its own noise."""
    model = PeriodicRecordModel(SteadyRecord(prepare(trace)), free=free)
    r, J = model.residuals_and_jacobian(C.from_physical(K, mu), exact=True)
    if not np.all(np.isfinite(r)):
        raise InputError(f"have: {trace.path}: the model has no stable orbit at the guess")
    return _information(J[model.used()], free)


def ci95_rel(F: np.ndarray) -> dict:
    """{"K", "mu"}: predicted relative half-widths of the 95 % intervals (inf: singular).

    The half-width is in ln θ (1.96 sd of ln θ); `ci95_factors` gives the interval's ends.
    """
    try:
        cov = np.linalg.inv(F)
    except np.linalg.LinAlgError:
        return {"K": math.inf, "mu": math.inf}
    d = np.diag(cov)
    return {k: (Z95 * math.sqrt(v) if v > 0 else math.inf) for k, v in zip(("K", "mu"), d)}


def ci95_factors(half_widths: dict) -> dict:
    """{"K", "mu"}: the predicted 95 % intervals as [lo, hi] factors of the guess (None: open).

    From `ci95_rel`'s half-widths in ln θ, through the one ln → SI step
    (identify.coords.log_interval): a singular or overflowing prediction saturates to
    [0, None] instead of raising.
    """
    out = {}
    for k, h in half_widths.items():
        lo, hi, _ = C.log_interval(1.0, h)
        out[k] = [lo, hi if math.isfinite(hi) else None]
    return out


def _criterion(F: np.ndarray, kind: str) -> float:
    """The quantity greedy selection minimises: −log det F (D) or tr F⁻¹ (A)."""
    sign, logdet = np.linalg.slogdet(F)
    if sign <= 0:
        return math.inf
    if kind == "D":
        return -logdet
    return float(np.trace(np.linalg.inv(F)))


def greedy(infos: list, k: int, kind: str = "D", have: np.ndarray | None = None) -> list[int]:
    """Indices of k conditions chosen one by one, each improving the criterion the most.

    Each is the one that most improves the criterion of the set with those chosen before
    it (and `have`).

    Args:
        infos: per candidate condition, its (2, 2) information of (ln K, ln μ), or None
            for a condition whose model failed (never chosen).
        k: how many to choose (fewer when fewer are usable).
        kind: the criterion: "D" (minimise −ln det F) or "A" (minimise trace F⁻¹).
        have: (2, 2) the information the records already in hand carry (None: none).

    Returns:
        list[int]: indices into `infos`, in the order chosen.

    Raises:
        InputError: a criterion other than D or A.
    """
    if kind not in ("D", "A"):
        raise InputError(f"criterion: must be D or A, got {kind!r}")
    base = np.zeros((2, 2)) if have is None else np.asarray(have, float)
    chosen: list[int] = []
    usable = [i for i, F in enumerate(infos) if F is not None]
    for _ in range(min(k, len(usable))):
        best, best_c = None, math.inf
        for i in usable:
            if i in chosen:
                continue
            c = _criterion(base + sum((infos[j] for j in chosen), np.zeros((2, 2))) + infos[i], kind)
            if c < best_c:
                best, best_c = i, c
        if best is None:
            break
        chosen.append(best)
    return chosen


@dataclass
class Design:
    """The outcome of `design`.

    Attributes:
        guess: (K, μ) the information is computed at.
        conditions: per condition {"clearance_mm", "rpm", "cycles", "ci95_rel", "ci95_factors",
            "noise_std", "excluded"}.
        best: {"D": [...], "A": [...]}: the chosen conditions' indices and the set's
            predicted ci95_rel.
        have: the records one has and their predicted ci95_rel (None: none given).
    """

    guess: tuple[float, float]
    conditions: list = field(default_factory=list)
    best: dict = field(default_factory=dict)
    have: dict | None = None
    infos: list = field(default_factory=list, repr=False)

    def to_dict(self) -> dict:
        return {
            "guess": {"K": self.guess[0], "mu": self.guess[1]},
            "conditions": self.conditions,
            "best": self.best,
            **({"have": self.have} if self.have is not None else {}),
            "units": {"ci95_rel": "relative half-width of the predicted 95% interval"},
        }


def design(
    conditions: list[Condition],
    K: float,
    mu: float,
    *,
    k: int = 3,
    free: FreeSet | None = None,
    have: list[MeasuredTrace] | None = None,
    noise_fraction=None,
    threads: int | None = None,
) -> Design:
    """Predicted intervals of every condition and the best k (D- and A-optimal).

    Args:
        conditions: the candidates.
        K: the guess of K (N/m^1.5).
        mu: the guess of μ (N·s/m²).
        k: conditions to choose.
        free: per-record parameters each record would fit (profiled out of its
            information).
        have: records one has (their information is added before choosing).
        noise_fraction: {channel: σ / range} (default NOISE_FRACTION).
        threads: conditions at once (identify.models.map_records).

    Returns:
        Design: every condition's predicted intervals and the best k by each criterion.

    Raises:
        InputError: a bad K or μ, no candidate, or k outside [1, len(conditions)].
    """
    tbsjax.Params.from_rig(K=K, mu=mu)  # validates (InputError names the field)
    if not conditions:
        raise InputError("conditions: need at least one candidate")
    if not 1 <= k <= len(conditions):
        raise InputError(f"k: must be in [1, {len(conditions)}], got {k}")
    rows = map_records(
        lambda c: condition_information(c, K, mu, free=free, noise_fraction=noise_fraction),
        conditions,
        threads,
    )
    out = Design((K, mu))
    out.infos = [row["F"] for row in rows]
    F_have = None
    if have:
        F_have = sum((record_information(tr, K, mu, free=free) for tr in have), np.zeros((2, 2)))
        out.have = {"records": [str(tr.path) for tr in have], "ci95_rel": ci95_rel(F_have)}
    for row in rows:
        c: Condition = row["condition"]
        entry = {
            "clearance_mm": c.clearance_mm,
            "rpm": c.rpm,
            "cycles": c.cycles,
            "ci95_rel": ci95_rel(row["F"]) if row["F"] is not None else None,
            "noise_std": row["noise_std"],
        }
        if entry["ci95_rel"] is not None:
            entry["ci95_factors"] = ci95_factors(entry["ci95_rel"])
        if F_have is not None and row["F"] is not None:
            entry["ci95_rel_with_have"] = ci95_rel(F_have + row["F"])
        if row["reason"]:
            entry["excluded"] = row["reason"]
        out.conditions.append(entry)
    for kind in ("D", "A"):
        idx = greedy(out.infos, k, kind, F_have)
        F = sum((out.infos[i] for i in idx), np.zeros((2, 2))) + (0 if F_have is None else F_have)
        out.best[kind] = {
            "indices": idx,
            "conditions": [out.conditions[i]["clearance_mm"] for i in idx],
            "rpm": [out.conditions[i]["rpm"] for i in idx],
            "ci95_rel": ci95_rel(F) if idx else None,
        }
    return out
