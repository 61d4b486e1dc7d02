"""Profile likelihood of one fitted parameter (Kreutz et al., BMC Syst. Biol. 6 (2012) 120).

The profile of ψ (ln K, ln μ, or a per-record parameter) is the loss minimised over all
other parameters with ψ held fixed: PL(ψ) = min ½χ²(θ | ψ). Its 95 % interval is where
PL − PL(ψ̂) ≤ ½ · 3.84 · s² (s² = max(1, χ²_red), the scale the Gauss–Newton interval
uses too). Where the model is linear in θ near the optimum the two intervals agree; a
profile that is asymmetric or flat on one side shows what the ellipse cannot.

Each point is a Levenberg–Marquardt fit of the other parameters (identify.fitting)
with the orbits warm-started from the neighbouring point's; the walk goes outward from
the optimum in steps of the Gauss–Newton sd until the profile rises past the threshold
on each side. The adaptive solve makes the loss jitter by ~1 in ½χ² between nearby
points (docs/identify.md), which is of the order of the 95 % threshold (1.92): the
interval's ends are where the walk first crosses the threshold (linear between the
points; a crossing onto a point above twice the threshold is bisected first), and the
jitter (the rms about a parabola of the points within twice the threshold) is reported
beside it; a profile whose jitter is a quarter of the threshold or more is said to be
at the solve's resolution. `identify.analysis.assess` walks it for a parameter flagged
not identifiable on the records re-solved at 0.1 × the fit's rtol.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import numpy as np

from tbsjax import InputError, SimulationError

from .. import coords as C
from ..fitting import end_stage, levenberg_marquardt
from ._uncertainty import Z95, covariance

__all__ = ["CHECK_BELOW", "JITTER_FLOOR", "PROFILE_STEPS", "Profile", "loss_at_ends", "profile"]

#: the walk's points on each side, in Gauss–Newton sd of ψ: past 2.8 sd the quadratic
#: profile is at 3.9 > the threshold 1.92 · 2
PROFILE_STEPS = (1.0, 2.0, 3.0)
#: bisections of a crossing whose outer point is more than twice the threshold, and the
#: bracket (in Gauss–Newton sd) below which no more are made
BISECTIONS = 4
BISECT_MIN_SD = 0.05
#: a profile whose jitter about its parabola is this share of the 95 % threshold or more is
#: at the solve's resolution (`Profile.at_jitter_floor`)
JITTER_FLOOR = 0.25
#: the walk's last point stops this share of the distance short of the box's end
BOX_MARGIN = 1e-3
#: a side whose parabola's interval end differs from the ellipse's by more than this
#: (relative to the ellipse's half-width) is reported as disagreeing
DISAGREE = 0.2


def _transform(P: int) -> np.ndarray:
    """θ' = A θ with θ' = (ln K, ln μ, the per-record parameters)."""
    A = np.eye(P)
    A[:2, :2] = C.LOG_JACOBIAN
    return A


class _Held:
    """The problem in θ' with coordinate `index` held at a value: LM sees the others."""

    def __init__(self, problem, theta_hat, index, value):
        self.problem = problem
        P = theta_hat.size
        self.A = _transform(P)
        self.A_inv = np.linalg.inv(self.A)
        self.index = index
        self.tp = self.A @ theta_hat
        self.tp[index] = value
        self.keep = np.arange(P) != index
        lo, hi = problem.bounds()
        # the box in θ': ln K, ln μ unbounded here (the problem's box is checked in θ by
        # the model itself: a point outside it fails and LM shrinks its step)
        lo_p, hi_p = lo.copy(), hi.copy()
        lo_p[:2], hi_p[:2] = -np.inf, np.inf
        self.lower, self.upper = lo_p[self.keep], hi_p[self.keep]
        self.box = (lo, hi)
        self.evaluations = problem.evaluations

    def theta(self, rest) -> np.ndarray:
        tp = self.tp.copy()
        tp[self.keep] = rest
        return self.A_inv @ tp

    def bounds(self):
        return self.lower, self.upper

    def evaluate(self, rest, window_s=None, exact=False):
        th = self.theta(np.asarray(rest, float))
        lo, hi = self.box
        if np.any(th < lo) or np.any(th > hi):
            n = self.problem.used().size
            return np.full(n, np.nan), np.full((n, self.keep.sum()), np.nan)
        r, J = self.problem.evaluate(th, window_s, exact)
        return r, (J @ self.A_inv)[:, self.keep]

    def used(self):
        return self.problem.used()


@dataclass
class Profile:
    """A parameter's profile.

    Attributes:
        name: "K", "mu" or "name@record".
        values: ψ at the points (SI: K, μ in their units, r0 in m, ...).
        delta_loss: PL(ψ) − ½χ²(θ̂) at them (½χ² units, optimum included at 0).
        threshold: ½ · 3.84 · s².
        ci95_profile: where the profile crosses the threshold (SI; ±inf: open there).
        ci95_gauss_newton: the ellipse's (SI).
        jitter: rms about a parabola of the points within twice the threshold (½χ²;
            NaN with three or fewer).
        evaluations: residual-and-Jacobian evaluations the profile cost.
        agrees: both ends within DISAGREE of the ellipse's half-width.
        words: where and how much they disagree (empty when they agree).
        rtol_factor: the solver tolerance it was walked at, over the fit's.
    """

    name: str
    values: list = field(default_factory=list)
    delta_loss: list = field(default_factory=list)
    threshold: float = math.nan
    ci95_profile: tuple = (math.nan, math.nan)
    ci95_gauss_newton: tuple = (math.nan, math.nan)
    jitter: float = math.nan
    evaluations: int = 0
    agrees: bool = True
    words: str = ""
    rtol_factor: float = 1.0

    @property
    def at_jitter_floor(self) -> bool:
        """Whether the loss jitters by JITTER_FLOOR of the threshold or more about its parabola.

        Such a profile is at the adaptive solve's resolution: its crossings are the
        jitter's, and it may not narrow an interval (identify.analysis.assess keeps the
        union with the ellipse).
        """
        return bool(self.jitter >= JITTER_FLOOR * self.threshold)

    def to_dict(self) -> dict:
        return {
            "parameter": self.name,
            "values": [float(v) for v in self.values],
            "delta_loss": [float(v) for v in self.delta_loss],
            "threshold": self.threshold,
            "ci95_profile": list(self.ci95_profile),
            "ci95_gauss_newton": list(self.ci95_gauss_newton),
            "jitter": self.jitter,
            "evaluations": self.evaluations,
            "agrees": self.agrees,
            "words": self.words,
            "rtol_factor": self.rtol_factor,
        }


def _to_si(name: str, psi: float, problem, theta_hat, index) -> float:
    """ψ (θ' coordinate) as the reported SI value (0 or +inf past the floats)."""
    if index < 2:
        ref = C.K_REF if index == 0 else C.MU_REF
        lo, hi, _ = C.log_interval(ref, abs(psi))
        return hi if psi >= 0 else lo
    th = theta_hat.copy()
    th[index] = psi
    return problem.local_values(th)[name]


def _psi_box(problem, theta_hat, index) -> tuple[float, float]:
    """The range of ψ (θ' coordinate `index`) inside the problem's box, the others at θ̂.

    ln K's is z_K's box; ln μ = z_D + 0.8 z_K (over μ_REF) moves with z_K, so its range is
    z_D's box shifted by 0.8 ẑ_K; a per-record parameter's is its own box.
    """
    lo, hi = problem.bounds()
    if index == 1:
        shift = C.DISSIPATION_EXPONENT * float(theta_hat[0])
        return float(lo[1]) + shift, float(hi[1]) + shift
    return float(lo[index]), float(hi[index])


def _units(sd: float, psi_hat: float, box: tuple[float, float]) -> dict:
    """The walk's step in ψ on each side: the Gauss–Newton sd, or less near the box.

    Less where the ladder's last point would leave the box (an ellipse that overflows or
    spans the box): the walk then ends at the box's end, and a side still below the
    threshold there is open.
    """
    out = {}
    for side, room in ((1.0, box[1] - psi_hat), (-1.0, psi_hat - box[0])):
        # a hair inside: the other parameters' response moves the held point's θ too
        room = max(room, 0.0) * (1.0 - BOX_MARGIN)
        cap = room / PROFILE_STEPS[-1] if math.isfinite(room) else math.inf
        out[side] = sd if (math.isfinite(sd) and 0.0 < sd <= cap) else (cap if math.isfinite(cap) else 1.0)
    return out


def profile(problem, theta_hat, J, r, name: str, *, max_iter: int = 10, progress=None) -> Profile:
    """The profile of `name` at the optimum θ̂ of `problem`.

    Args:
        problem: the fitted identify.models.Problem (its orbit states are the warm start).
        theta_hat: (P,) the optimum.
        J: (R, P) the Jacobian there (weighted rows only).
        r: (R,) the residuals there (weighted rows only).
        name: "K", "mu" or a per-record name ("r0@<record stem>").
        max_iter: LM iterations per point.
        progress: a progress callback or None.

    Returns:
        Profile: the profile's points and its 95% interval beside the Gauss–Newton one.

    Raises:
        InputError: a name the fit does not have.
    """
    names = list(problem.names())
    if name not in names:
        raise InputError(f"profile: {name!r} is not fitted here; fitted: {', '.join(names)}")
    theta_hat = np.asarray(theta_hat, float)
    P = theta_hat.size
    index = names.index(name)
    A = _transform(P)
    cov, chi2_red, scale, _ = covariance(J, r)
    cov_p = A @ cov @ A.T
    var = float(cov_p[index, index])
    sd = math.sqrt(var) if var >= 0.0 else math.nan  # NaN stays NaN: no sd to step by
    psi_hat = float((A @ theta_hat)[index])
    loss_hat = 0.5 * float(r @ r)
    out = Profile(name, threshold=0.5 * 3.841458820694124 * scale)
    est = _to_si(name, psi_hat, problem, theta_hat, index)
    if index < 2:
        g_lo, g_hi, _ = C.log_interval(est, Z95 * sd)
        out.ci95_gauss_newton = (g_lo, g_hi)
    else:
        out.ci95_gauss_newton = tuple(
            sorted(_to_si(name, psi_hat + s * Z95 * sd, problem, theta_hat, index) for s in (-1, 1))
        )
    unit = _units(sd, psi_hat, _psi_box(problem, theta_hat, index))
    start = problem.evaluations["jacobian"]
    pts = [(0.0, 0.0)]  # (ψ − ψ̂, Δ loss)
    others = np.arange(P) != index
    # the other parameters' Gauss–Newton response to ψ, per unit of ψ: each point starts
    # from its neighbour's optimum moved by it
    finite = math.isfinite(var) and var > 0 and np.all(np.isfinite(cov_p[others, index]))
    response = cov_p[others, index] / var if finite else np.zeros(P - 1)
    rests = {0.0: (A @ theta_hat)[others]}

    def point(x: float, near: float) -> float:
        """Δ loss at ψ̂ + x, LM from the optimum at `near` moved by the response."""
        held = _Held(problem, theta_hat, index, psi_hat + x)
        # the response, shortened where it would leave the box (a strongly correlated
        # parameter's response to a wide step: the start must be a point the model solves)
        lo_box, hi_box = held.box
        t = 1.0
        for _ in range(30):
            guess = rests[near] + t * response * (x - near)
            th = held.theta(guess)
            if np.all(th >= lo_box) and np.all(th <= hi_box):
                break
            t *= 0.5
        else:
            guess = rests[near]
        rest, _, _, c, _, _ = levenberg_marquardt(
            held, guess, max_iter=max_iter, loss_tol=0.05, tag=f"profile {name}", progress=progress
        )
        rests[x] = rest
        return c - loss_hat

    for side in (1.0, -1.0):
        at = 0.0
        for step in PROFILE_STEPS:
            x = side * step * unit[side]
            try:
                d = point(x, at)
            except SimulationError as exc:  # the model fails at this ψ: the walk ends on this side
                if progress:
                    sys.stderr.write(f"\nprofile {name}: stopped at {x:+g} in ψ ({exc})\n")
                break
            at = x
            pts.append((at, d))
            if d > 2.0 * out.threshold:
                break
        # a crossing between a point below the threshold and one far above it is refined by
        # bisection: linear interpolation across a steep rise (a weakly seen μ: 0 → 614 over
        # one sd) would put the end next to the estimate
        for _ in range(BISECTIONS):
            mine = sorted((p for p in pts if p[0] * side >= 0), key=lambda p: abs(p[0]))
            k = next((i for i, p in enumerate(mine) if p[1] >= out.threshold), None)
            if k is None or k == 0 or mine[k][1] <= 2.0 * out.threshold:
                break
            (x0, _), (x1, _) = mine[k - 1], mine[k]
            if abs(x1 - x0) < BISECT_MIN_SD * unit[side]:
                break
            mid = 0.5 * (x0 + x1)
            try:
                pts.append((mid, point(mid, x0)))
            except SimulationError:
                break
    end_stage(progress)
    out.evaluations = problem.evaluations["jacobian"] - start
    pts.sort()
    x = np.array([p[0] for p in pts])
    y = np.array([p[1] for p in pts])
    out.values = [_to_si(name, psi_hat + v, problem, theta_hat, index) for v in x]
    out.delta_loss = y.tolist()
    # each side's end: where the profile first crosses the threshold, linear between the
    # neighbouring points (Kreutz et al.); no crossing within the walk: open on that side
    ends = []
    for side in (-1.0, 1.0):
        m = (x * side) >= 0
        order = np.argsort(np.abs(x[m]))
        xs, ys = x[m][order], y[m][order]
        end = side * math.inf
        for k in range(1, xs.size):
            if ys[k] >= out.threshold:
                span = ys[k] - ys[k - 1]
                frac = (out.threshold - ys[k - 1]) / span if span > 0 else 1.0
                end = xs[k - 1] + frac * (xs[k] - xs[k - 1])
                break
        ends.append(end)
    # the loss's own jitter: the rms about a parabola through the optimum of the points
    # within twice the threshold (beyond, a profile may rise as a cliff: 0 → 614 over one
    # sd on a weakly seen μ, which is its shape, not jitter); in units of the step, so the
    # fit is conditioned alike whatever ψ's scale
    near = y <= 2.0 * out.threshold
    u = max(unit.values())
    X = np.stack([(x[near] / u) ** 2, x[near] / u], axis=1)
    coef, *_ = np.linalg.lstsq(X, y[near], rcond=None)
    out.jitter = float(np.sqrt(np.mean(np.square(y[near] - X @ coef)))) if near.sum() > 3 else math.nan
    lo, hi = (
        _to_si(name, psi_hat + e, problem, theta_hat, index) if math.isfinite(e) else e * math.inf
        for e in ends
    )
    out.ci95_profile = (lo, hi)
    words = []
    for label, e, side in (("lower", ends[0], -1.0), ("upper", ends[1], 1.0)):
        if not math.isfinite(e):
            reach = f"{PROFILE_STEPS[-1]:g} sd" if unit[side] == sd else "the search box's end"
            words.append(
                f"the profile stays below the threshold on the {label} side within "
                f"{reach} (the interval is open there)"
            )
        elif not (math.isfinite(sd) and sd > 0):
            words.append(f"{label} end where the Gauss–Newton ellipse has no finite width")
        elif abs(abs(e) / sd - Z95) > DISAGREE * Z95:
            words.append(f"{label} end at {abs(e) / sd:.3g} sd of the Gauss–Newton ellipse (1.96 there)")
    if out.at_jitter_floor:
        words.append(
            f"the loss jitters by {out.jitter:.2g} in ½χ² about a parabola (≥ {JITTER_FLOOR:g} of the "
            f"threshold {out.threshold:.3g}): the profile is at the adaptive solve's resolution "
            f"and does not sharpen the Gauss–Newton interval"
        )
    out.agrees = not words
    out.words = "; ".join(words)
    return out


#: the loss at an end of an interval below this fraction of the threshold says the
#: profile's end lies beyond it by more than DISAGREE of the half-width (on a quadratic
#: profile the end is at 1.96 sd · √(threshold / Δ))
CHECK_BELOW = 1.0 / (1.0 + DISAGREE) ** 2


def loss_at_ends(problem, theta_hat, J, r, name: str, ends, records=None) -> tuple[list[float], float]:
    """Δ½χ² at an interval's two ends of K or μ, the other parameters at their Gauss–Newton response.

    Not re-minimised over the others, so an upper bound of the profile there: where it is
    below the threshold the profile is too, and the profile's interval reaches beyond
    that end. Two residual evaluations of each record in `records`; the others' change
    is their Gauss–Newton model's, rᵀJΔθ + ½‖JΔθ‖² (exact to the records' own
    nonlinearity, a fraction of their small share of the information).

    Args:
        problem: the problem to evaluate (identify.models.Problem).
        theta_hat: (P,) the optimum.
        J: (R, P) the Jacobian there (weighted rows only): the response and the scale.
        r: (R,) the residuals there (weighted rows only; its loss is the reference).
        name: "K" or "mu".
        ends: (lo, hi) the interval's ends (SI, finite, around the estimate).
        records: indices of the problem's records to solve at the ends (None: all).

    Returns:
        ([Δ_lo, Δ_hi], threshold): NaN where the point is outside the box or the model
        fails there; threshold ½ · 3.84 · s².
    """
    if name not in ("K", "mu"):
        raise InputError(f"interval check: {name!r} is not K or mu")
    theta_hat = np.asarray(theta_hat, float)
    P = theta_hat.size
    index = 0 if name == "K" else 1
    A = _transform(P)
    cov, _, scale, _ = covariance(J, r)
    cov_p = A @ cov @ A.T
    others = np.arange(P) != index
    response = cov_p[others, index] / cov_p[index, index]
    tp_hat = A @ theta_hat
    ref = C.K_REF if index == 0 else C.MU_REF
    lo_box, hi_box = problem.bounds()
    models = problem.models
    solved = set(range(len(models)) if records is None else records)
    starts = np.cumsum([0] + [int(m.used().sum()) for m in models])
    out = []
    for end in ends:
        tp = tp_hat.copy()
        tp[index] = math.log(end / ref)
        tp[others] += response * (tp[index] - tp_hat[index])
        th = np.linalg.solve(A, tp)
        if np.any(th < lo_box) or np.any(th > hi_box):
            out.append(math.nan)
            continue
        delta = 0.0
        for k, m in enumerate(models):
            rk, Jk = r[starts[k] : starts[k + 1]], J[starts[k] : starts[k + 1]]
            if k in solved:
                res = np.asarray(m.residuals(problem.model_z(k, th)))[m.used()]
                delta += 0.5 * float(res @ res - rk @ rk)
            else:
                step = Jk @ (th - theta_hat)
                delta += float(rk @ step) + 0.5 * float(step @ step)
        out.append(delta if math.isfinite(delta) else math.nan)
    return out, 0.5 * 3.841458820694124 * scale
