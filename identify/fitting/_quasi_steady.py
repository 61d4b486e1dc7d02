"""The fit of one (K, μ) to quasi-steady records: the method per record, the start scan, LM.

LM is Levenberg–Marquardt.

Each record gets the periodic model (`identify.models`) if it repeats (its
cycle-to-cycle spread against its noise, `identify.models.cycle_spread`), else
the statistics of its cycles (`identify.models`); the reason is kept. The fit
starts from a residual-only scan down z_K (Hertz's K is an upper bound), the orbits of
each scan point warm-started from its neighbour's, then runs LM with every orbit
warm-started from the previous iterate's; the Jacobian at the optimum is recomputed with
the orbit tangents converged.
"""

from __future__ import annotations

import math

import numpy as np

import tbsjax

from .. import coords as C
from ..models import (
    MAX_CHI2_REDUCED,
    REPEAT_SPREAD_MAX,
    TIGHTER,
    FreeSet,
    PeriodicRecordModel,
    Problem,
    StatisticsRecordModel,
    SteadyConfig,
    SteadyRecord,
    cycle_spread,
    cycle_statistics,
    map_records,
)
from ..records import CHANNELS, FaultReport, MeasuredTrace, prepare, screen_records
from ..records import reject_outliers as mask_outliers
from ._optimize import cost, gauss_newton_decrement, levenberg_marquardt
from ._progress import end_stage
from ._timings import stage

__all__ = [
    "MAX_PERIOD",
    "POLISH_DECREMENT",
    "R0_SCAN_STEP_UM",
    "SCAN_ZK",
    "fit_quasi_steady",
    "polish",
    "quasi_steady_problem",
    "repeat_period",
    "scan_records",
    "start_scan",
]

#: the start scan: offsets in z_K (factors e in K) from the start, walked in this order so
#: each orbit continues from its neighbour's. None in z_D: at the scan's best z_K
#: (0.26 off in z_K) the loss along z_D varied by 2e-5 relative (K's misfit dominates),
#: and its "best" z_D sent LM to μ = 3.9 × the truth, 131 above the optimum that LM from
#: the physics z_D reaches (docs/identify.md)
SCAN_ZK = (0.0, -1.0, -2.0, -3.0, -4.0, -5.0, -6.0)
#: the scan also stops one point past the minimum when that point's loss is this many
#: times the minimum's (or not finite): the walk is past the basin (on the README's
#: records the point after the minimum is 49× it, the next 350×)
SCAN_STEEP = 10.0
#: the scan's minimum is refined by one more point between its neighbours, at most this
#: far (z_K) from the best point (`refined_minimum`)
REFINE_MAX_STEP = 0.75
#: the fit is polished at TIGHTER × its tolerance when the Gauss–Newton decrease the
#: tighter model predicts at the fit's optimum exceeds this (½χ²: one sd along its
#: direction; on the README's records it predicts 0.004)
POLISH_DECREMENT = 0.5
#: a free r0 is profiled at each scan point by a parabola through points this far apart (µm)
R0_SCAN_STEP_UM = 2.0
#: the scan uses periodic records at or below this speed when there are any: at 429 rpm
#: the orbit at a K far from the truth may be unstable, and NaN there would make every
#: scan point infinite
SCAN_MAX_RPM = 350.0
#: the longest orbit period (revolutions) quasi_steady_problem tries by default. 1: the
#: period-N model (max_period > 1; its orbit found by multiple shooting) is not chosen
#: automatically yet. On the stand-in that repeats after two revolutions
#: (data/qs_130um_429rpm) the record follows its period-2 orbit at the truth (χ²/n 1.08;
#: the orbit is unstable, |m| 1.65 per two revolutions), but a fit started at K 2.2e9,
#: μ 7e7 (truth 2e9, 7.83e7) stops in a local minimum at χ²/n 4.16 (flagged), and from
#: the start scan's K 3.1e10 no orbit is found (benchmarks/periodic.py shooting, docs/identify.md)
MAX_PERIOD = 1


def repeat_period(trace: MeasuredTrace, std: dict, max_period: int = MAX_PERIOD) -> tuple[int, dict, dict]:
    """The smallest lag N ≤ max_period (revolutions) after which the record repeats.

    It repeats when its spread at that lag is ≤ REPEAT_SPREAD_MAX; a lag is tried where
    the record spans N + 1 revolutions (one revolution of overlap at least).

    Returns:
        (N, or 0 when it repeats at no lag tried; the spread at one revolution; the
        worst channel's spread at each lag tried).
    """
    T = 2.0 * math.pi / (trace.rpm * tbsjax.RPM)
    span = float(trace.t[-1] - trace.t[0])
    first = cycle_spread(trace, std)
    worst = {}
    for N in range(1, max_period + 1):
        if N > 1 and span < 0.99 * (N + 1) * T:
            break
        spread = first if N == 1 else cycle_spread(trace, std, lag=N)
        if not spread:
            break
        worst[N] = max(spread.values())
        if worst[N] <= REPEAT_SPREAD_MAX:
            return N, first, worst
    return 0, first, worst


def quasi_steady_problem(
    traces,
    *,
    cfg=SteadyConfig(),
    base=None,
    noise_std=None,
    force_method=None,
    max_period=MAX_PERIOD,
    free: FreeSet | None = None,
) -> Problem:
    """The quasi-steady models of records, each chosen by whether the record repeats.

    Args:
        traces: quasi-steady records (identify.records.MeasuredTrace).
        cfg: the static configuration (SteadyConfig) of the periodic and statistics models.
        base: Params of the mechanism (default Params()).
        noise_std: {channel: σ} overriding the sidecars'.
        force_method: "statistics" for every record (None: chosen per record).
        max_period: the longest orbit period tried (revolutions; see MAX_PERIOD).
        free: per-record parameters each periodic record fits beside K and μ
            (identify.models; None: none). A record fitted by statistics takes none (said
            in its reason).

    Returns:
        Problem of PeriodicRecordModels and StatisticsRecordModels.
    """
    models = []
    for tr in traces:
        prepared = prepare(tr, noise_std)
        rec = SteadyRecord(prepared, base=base)
        std = dict(zip(CHANNELS, prepared.sigma))
        N, spread, worst = repeat_period(tr, std, max_period)
        lags = ", ".join(f"{v:.3g}× after {k}" for k, v in worst.items())
        if force_method == "statistics" or (force_method is None and N == 0 and worst):
            why = (
                f"the record does not repeat: its cycle-to-cycle spread is {lags} revolution(s), "
                f"in units of what its noise explains (> {REPEAT_SPREAD_MAX:g}); fitted by the "
                f"statistics of its {cycle_statistics(tr.t, tr.channels, rec.period_s).shape[0]} cycles"
                if force_method is None
                else "statistics requested"
            )
            if free is not None and free.local:
                why += f"; its {', '.join(free.local)} not fitted (cycle statistics cannot tell them)"
            models.append(StatisticsRecordModel(rec, cfg, why, spread))
        elif N > 1:
            why = (
                f"the record repeats every {N} revolutions (cycle-to-cycle spread {lags} "
                f"revolution(s), in units of its noise; ≤ {REPEAT_SPREAD_MAX:g} first at {N}): "
                f"fitted by the period-{N} orbit"
            )
            rec = SteadyRecord(prepared, base=base, period=N)
            models.append(PeriodicRecordModel(rec, cfg, why, spread, free))
        else:
            why = (
                f"the record repeats (cycle-to-cycle spread {worst[1]:.3g}× its noise, ≤ {REPEAT_SPREAD_MAX:g})"
                if worst
                else "one cycle only: its repetition cannot be checked"
            )
            models.append(PeriodicRecordModel(rec, cfg, why, spread, free))
    return Problem(models)


def fit_quasi_steady(
    traces: list[MeasuredTrace],
    *,
    starts: list[tuple[float, float]],
    optimizer: str = "lm",
    max_iter: int = 30,
    progress=None,
    noise_std: dict | None = None,
    screen: bool = True,
    cfg: SteadyConfig = SteadyConfig(),
    force_method: str | None = None,
    problem: Problem | None = None,
    scan_start: bool = True,
    reject_outliers: bool = True,
    max_rejection_passes: int = 2,
    free: FreeSet | None = None,
) -> dict:
    """The quasi-steady strategy (called by [`identify.fit`][identify.fit], which validates).

    Start scan, then LM from the start's best scan point; then the held-out
    samples are judged and outliers rejected (identify.records.reject_outliers) and, if
    that changed the fitted samples, LM again from the optimum (at most
    max_rejection_passes times).

    Args:
        traces: quasi-steady records.
        starts: [(K, μ)]: one start (identify.fit refuses more).
        optimizer: "lm" (the only one this strategy runs).
        max_iter: LM iterations.
        progress: a progress callback or None.
        noise_std: {channel: σ} overriding the sidecars'.
        screen: screen each record for rig faults first.
        cfg: the static configuration of the models.
        force_method: "statistics" for every record (None: chosen per record).
        problem: a problem built already (its orbit states are reused; no screening).
        scan_start: scan z_K from the start first.
        reject_outliers: judge held-out samples and reject outliers after the fit.
        max_rejection_passes: rejection passes at most.
        free: per-record parameters fitted beside K and μ (identify.models.parse_free;
            None: K and μ only). The scan is in (z_K, z_D) with them at their stated
            values; LM frees them.

    Returns:
        The fields of the FitResult this strategy decides.
    """
    reports = [FaultReport() for _ in traces]
    if screen and problem is None:
        with stage("screen the records for rig faults"):
            traces, reports = screen_records(traces, noise_std)
    if problem is None:
        with stage("build the problem (cycle spreads, models)"):
            problem = quasi_steady_problem(
                traces, cfg=cfg, noise_std=noise_std, force_method=force_method, free=free
            )
    z0 = C.from_physical(*starts[0])
    history: list[dict] = []
    scan = []
    if scan_start:
        with stage("start scan"):
            z0, scan = start_scan(problem, z0, progress=progress)
        if not np.all(np.isfinite(problem.residuals(z0))):
            # a record's model fails at the scan's best point (at 429 rpm the orbit may not
            # exist 25 % off in K): fit the scanned records first, then all from there
            sub = problem.subset(scan_records(problem))
            scanned = problem.extend(z0)[2:]
            z0 = np.concatenate([_fit_scanned(sub, z0[:2], scan, max_iter, progress), scanned])
            end_stage(progress)
            _statistics_where_no_orbit(problem, z0[:2], cfg)
    z0 = np.asarray(z0, float)
    if z0.size not in (2, problem.n_params):  # a record went to statistics: its r0 with it
        z0 = z0[:2]
    z0 = problem.extend(z0)
    with stage("Levenberg-Marquardt (first orbits included)"):
        z, r, J, c, it, conv = levenberg_marquardt(
            problem, z0, max_iter=max_iter, history=history, progress=progress, tag="quasi-steady"
        )
    end_stage(progress)
    with stage("r and J at the optimum, fresh orbits"):
        r, J = problem.evaluate(z, exact=True)
    stages = [(float("nan"), it, 0.5 * float(r @ r))]
    for _ in range(max_rejection_passes if reject_outliers else 0):
        with stage("judge held-out samples, outliers"):
            if not mask_outliers(problem, z, r, reports):
                break
        with stage("Levenberg-Marquardt after rejection"):
            z, r, J, c, more, conv = levenberg_marquardt(
                problem, z, max_iter=max_iter, history=history, progress=progress, tag="after rejection"
            )
            end_stage(progress)
            r, J = problem.evaluate(z, exact=True)
        it += more
        stages.append((float("nan"), more, 0.5 * float(r @ r)))
    conv_lm = conv
    with stage("polish at the tighter tolerance"):
        z_polished, decrement, more, conv_polish = polish(problem, z, r, max_iter, history, progress)
        if more:
            z, conv = z_polished, conv_polish
            r, J = problem.evaluate(z, exact=True)
            it += more
            stages.append((float("nan"), more, 0.5 * float(r @ r)))
        elif not conv and math.isfinite(decrement) and decrement <= POLISH_DECREMENT:
            # LM stalled on the fit tolerance's loss (its jitter, and a Jacobian whose μ
            # column has not converged, predicted a decrease no step found), but the model
            # re-solved TIGHTER × more tightly, with converged tangents, leaves at most
            # POLISH_DECREMENT to gain at z: z is that model's optimum to within it
            # (data/qsi_070um_075rpm, 3 of 20 noise seeds)
            conv = True
    used = problem.used()
    return dict(
        z=np.asarray(z),
        loss=0.5 * float(r @ r),
        iterations=it,
        history=history,
        stages=stages,
        starts=[{"K0": starts[0][0], "mu0": starts[0][1], "scan": scan}],
        jacobian=J[used],
        residuals=r[used],
        converged=conv,
        problem=problem,
        masked=[rec.masked_counts() for rec in problem.records],
        faults=[rep.to_dict() for rep in reports],
        polish={"decrement": decrement, "iterations": more, "factor": TIGHTER, "lm_converged": conv_lm},
    )


class _ExactJacobian:
    """A problem whose every evaluation converges its orbit tangents (``exact``).

    The polish steps far (from μ 2.6× to 1.3× the truth in one step on a lightly damped
    joint, K 1.5e9, μ 4e7), and the tangents the chord carries over from the previous
    orbit are then too far off: LM's trial steps from there were rejected 6 times in a
    row, 4.6 above the optimum; with converged tangents the next step reaches it (μ
    1.05×, the minimum of the tighter loss evaluated point by point).
    """

    def __init__(self, problem: Problem):
        self.problem = problem

    def evaluate(self, z, window_s=None, exact=True):
        return self.problem.evaluate(z, window_s, exact=True)

    def __getattr__(self, name):
        return getattr(self.problem, name)


def polish(problem: Problem, z, r, max_iter: int, history, progress) -> tuple[np.ndarray, float, int, bool]:
    """LM on the records re-solved TIGHTER × more tightly, from the fit's optimum, where they see a decrease.

    At the fit's tolerance the loss along a weakly seen μ jitters by several units of
    ½χ² from one point to the next, and its Jacobian there has not converged: LM stops
    on the jitter where the accurate loss still falls (a soft, heavily damped joint:
    μ 11 % short, 21 above the optimum another start reached, with the Gauss–Newton
    decrease the tighter solve predicts 11.7). One exact evaluation of the tighter
    model at z says whether there is more than POLISH_DECREMENT to gain; only then LM
    runs on it. Its orbits and that evaluation are kept by `Problem.tightened` for the
    error budget's re-solve at the same factor (identify.analysis), which reads it.

    Args:
        problem: the fitted quasi-steady problem.
        z: (P,) LM's optimum at the fit's tolerance.
        r: (R,) the residuals there, every row (Problem.evaluate's).
        max_iter: LM iterations at most.
        history: the iterations' list (None: none kept).
        progress: a progress callback or None.

    Returns:
        (z, the decrement the tighter model predicted at the fit's z (NaN: not checked:
        no record has a tighter model, the fit is poor, χ²_red > MAX_CHI2_REDUCED, or the
        tighter model failed), LM iterations of the polish (0:
        none run), whether the polish converged).
    """
    tight = problem.tightened(TIGHTER)
    if tight is None:  # no record has a tighter model (cycle statistics): nothing checked
        return z, math.nan, 0, True
    u = problem.used()
    if not float(r[u] @ r[u]) <= MAX_CHI2_REDUCED * u.sum():
        # the model does not reproduce the traces here (a wrong clearance, another orbit):
        # its intervals are withheld whatever the polish does, and LM at the tighter
        # tolerance only wanders (on a record 6 µm off its stated clearance it doubled
        # the fit's time)
        return z, math.nan, 0, True
    try:
        r, J = tight.evaluate(z, exact=True)
    except tbsjax.SimulationError:
        return z, math.nan, 0, True
    decrement = gauss_newton_decrement(r[u], J[u]) if np.all(np.isfinite(r[u])) else math.nan
    if not (math.isfinite(decrement) and decrement > POLISH_DECREMENT):
        return z, decrement, 0, True
    try:
        z_new, _, _, _, more, conv = levenberg_marquardt(
            _ExactJacobian(tight), z, max_iter=max_iter, history=history, progress=progress, tag="polish"
        )
    except tbsjax.SimulationError:
        return z, decrement, 0, True
    end_stage(progress)
    if tight.exact_parts(z_new) is None:  # LM's last trial was elsewhere: the budget reads z
        tight.evaluate(z_new, exact=True)
    return np.asarray(z_new, float), decrement, max(more, 1), conv


def _fit_scanned(sub: Problem, z_best, scan, max_iter: int, progress) -> np.ndarray:
    """LM on the scanned records from the scan's best point, or from the next best ones.

    The scan ranks settled motions; the orbit the fit needs may not exist at its best
    point (from a start 10× too stiff and 10× too weakly damped the best point, K 7.4e9,
    μ 7.8e6, has no stable orbit), so the points are tried in the order of their cost.
    The scan walks K at the start's μ: where no point has an orbit (that start: μ 10×
    too low leaves none at any K visited) the error says to start nearer.

    Raises:
        SimulationError: the model fails at every point the scan visited.
    """
    others = [np.array(p[:2]) for p in sorted(scan, key=lambda p: p[2]) if math.isfinite(p[2])]
    for z in [np.asarray(z_best, float), *others]:
        try:
            return levenberg_marquardt(
                sub, z, max_iter=max_iter, loss_tol=0.5, progress=progress, tag="scanned records"
            )[0][:2]
        except tbsjax.SimulationError:
            continue
    raise tbsjax.SimulationError(
        "fit: the model has no stable orbit at any point of the start scan; give a start nearer "
        "the records' K and mu (--start K,MU)"
    )


def refined_minimum(pts) -> float | None:
    """The z_K between the scan's best point and its neighbours where the loss is least.

    The vertex of the parabola in ln(cost) through the best point and its two
    neighbours in z_K (the loss rises by 10–350× one step, 1 in z_K, from its minimum,
    so a parabola in the cost itself puts the vertex at the lower neighbour's side of
    any asymmetry; in ln(cost) it is the Gaussian-shaped dip the steps show), kept
    within REFINE_MAX_STEP of the best point.

    Args:
        pts: [(z_K, z_D, cost)] of the scan's points (one z_D).

    Returns:
        The vertex's z_K, or None where the best point is an end of the scan, a
        neighbour's cost is not finite, or the three points are not convex.
    """
    done = sorted(pts, key=lambda p: p[0])
    finite = [k for k, p in enumerate(done) if np.isfinite(p[2])]
    if not finite:
        return None
    i = min(finite, key=lambda k: done[k][2])
    if i == 0 or i == len(done) - 1:
        return None
    (x0, _, c0), (x1, _, c1), (x2, _, c2) = done[i - 1 : i + 2]
    if not (np.isfinite(c0) and np.isfinite(c2)):
        return None
    y0, y1, y2 = (math.log(max(c, 1e-300)) for c in (c0, c1, c2))
    # Newton's divided differences through the three points: a is the parabola's
    # curvature, b its slope at x1
    a = ((y2 - y1) / (x2 - x1) - (y1 - y0) / (x1 - x0)) / (x2 - x0)
    if not a > 0:
        return None
    b = (y2 - y1) / (x2 - x1) - a * (x2 - x1)  # slope of the parabola at x1
    dx = float(np.clip(-b / (2.0 * a), -REFINE_MAX_STEP, REFINE_MAX_STEP))
    return x1 + dx if abs(dx) > 1e-3 else None


def _statistics_where_no_orbit(problem: Problem, z, cfg: SteadyConfig) -> None:
    """Refit by statistics a periodic record whose model has no stable orbit at z."""
    for k, part in enumerate(problem.models):
        if part.method == "periodic" and not np.all(np.isfinite(part.residuals(z))):
            K, mu = (float(v) for v in C.to_physical(z))
            why = part.reason + (
                f"; but the model has no stable period-{part.N} orbit at the other records' "
                f"optimum (K = {K:.3g}, μ = {mu:.3g}: Newton failed or |multiplier| ≥ 1), "
                f"so it is fitted by the statistics of its cycles"
            )
            problem.models[k] = StatisticsRecordModel(part.steady, cfg, why, part.spread)


def scan_records(problem: Problem) -> list[int]:
    """The records the start scan uses: the periodic ones at or below SCAN_MAX_RPM if any, else all."""
    low = [
        k
        for k, m in enumerate(problem.models)
        if m.method == "periodic" and m.record.trace.rpm <= SCAN_MAX_RPM
    ]
    return low or list(range(len(problem.models)))


def start_scan(problem: Problem, z0, *, progress=None):
    """Residual-only costs along z_K from the start, walking down to two points past the minimum.

    Physics' Hertz K is an upper bound (pins and bearings add compliance). Every orbit is
    continued from the previous point's (warm start), so the scan costs a few revolutions
    per point and record. A record whose r0 is free has it
    profiled at each point: K and r0 trade against each other (on data/qsr0_070um_075rpm,
    whose sidecar is 6 µm short, the best r0 is the truth at the true K and the sidecar's
    at a K 4.7× too low, where a scan with r0 fixed ends), and the loss is a parabola in
    r0 over ±10 µm, so a parabola through three settled points (R0_SCAN_STEP_UM apart)
    and a check at its vertex finds it.

    Args:
        problem: the quasi-steady problem (its periodic models keep the best point's
            settled states as their warm start).
        z0: (2,) the start.
        progress: a progress callback or None.

    Returns:
        (best point: (2,) z, or the problem's θ when a record's r0 is free, with those
        r0 at their profiled values; [(z_K, z_D, cost)] of the points visited).
    """
    z0 = np.asarray(z0, float)
    pts = []
    best: tuple = (math.inf, z0, {})
    saved: dict = {}
    use = scan_records(problem)
    periodic = {k for k in use if problem.models[k].method == "periodic"}
    # records with r0 free: the index of r0 in their model's z
    with_r0 = {
        k: 2 + problem.models[k].local.index("r0") for k in periodic if "r0" in problem.models[k].local
    }
    u_now = dict.fromkeys(with_r0, 0.0)

    def record_cost(k, z):
        """(cost, r0 coordinate) of record k at z = (z_K, z_D), r0 profiled if free."""
        m = problem.models[k]
        if k not in periodic:
            return cost(m.residuals(z)), None
        if k not in with_r0:
            return cost(m.scan_residuals(z)), None
        j = with_r0[k]
        lo, hi = (b[j - 2] for b in m.local_bounds())

        def at(u):
            zz = np.zeros(2 + len(m.local))
            zz[:2], zz[j] = z, u
            return cost(m.scan_residuals(zz))

        u0 = float(np.clip(u_now[k], lo + R0_SCAN_STEP_UM, hi - R0_SCAN_STEP_UM))
        us = [u0 - R0_SCAN_STEP_UM, u0, u0 + R0_SCAN_STEP_UM]
        cs = [at(u) for u in us]
        curv = cs[0] + cs[2] - 2.0 * cs[1]
        if not (np.all(np.isfinite(cs)) and curv > 0):
            i = int(np.nanargmin(np.where(np.isfinite(cs), cs, np.nan))) if np.any(np.isfinite(cs)) else 1
            return cs[i], us[i]
        u = float(np.clip(u0 - 0.5 * R0_SCAN_STEP_UM * (cs[2] - cs[0]) / curv, lo, hi))
        c = at(u)
        if not c <= min(cs):
            i = int(np.argmin(cs))
            return cs[i], us[i]
        return c, u

    def visit(z):
        nonlocal best
        parts = map_records(lambda k: record_cost(k, z), use, problem.threads)
        c = float(sum(p[0] for p in parts))
        found = {k: p[1] for k, p in zip(use, parts) if p[1] is not None}
        u_now.update(found)
        pts.append((float(z[0]), float(z[1]), c))
        if progress:
            K, mu = (float(v) for v in C.to_physical(z))
            progress("start scan", len(pts), len(SCAN_ZK), c, K, mu)
        if c < best[0]:
            best = (c, np.asarray(z, float), dict(found))
            saved.clear()
            saved.update({k: problem.models[k].scan_y for k in periodic})

    rising = 0
    for d in SCAN_ZK:  # downhill from the start; stop two points past the minimum
        before = best[0]
        visit(np.clip(z0 + np.array([d, 0.0]), C.Z_LOWER, C.Z_UPPER))
        rising = rising + 1 if best[0] >= before else 0
        if rising >= 2 or (rising >= 1 and not pts[-1][2] < SCAN_STEEP * best[0]):
            break
    vertex = refined_minimum(pts)
    if vertex is not None:  # between the best point's neighbours: one more point there
        visit(np.clip(np.array([vertex, z0[1]]), C.Z_LOWER, C.Z_UPPER))
    for k, y in saved.items():  # the fit's first orbits start from the best point's states
        problem.models[k].scan_y = y
        problem.models[k].state = None
    end_stage(progress)
    if not with_r0:
        return best[1], pts
    theta = problem.extend(best[1])
    cols = problem.columns()
    for k, u in best[2].items():
        theta[cols[k][with_r0[k]]] = u
    return theta, pts
