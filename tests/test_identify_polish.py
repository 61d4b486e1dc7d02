"""The fit's polish at the tighter tolerance, and the tightened problem it shares with
the error budget (identify.models.Problem.tightened, identify.fitting.polish).

Independent references: the loss of the tighter model evaluated point by point along μ
(a brute-force slice, no optimizer), the records' truth (data/qsh_*: made by
identify.synth's generator, the fused Kvaerno5 at 1e-9, not by the fit's model), and
the objects the problem was built from.
"""

from pathlib import Path

import numpy as np
import pytest

from tbsjax.identify import coords as C
from tbsjax.identify import fit, read_trace
from tbsjax.identify.analysis import assess
from tbsjax.identify.fitting import POLISH_DECREMENT, quasi_steady_problem
from tbsjax.identify.models import TIGHTER

DATA = Path(__file__).resolve().parents[1] / "data"
#: a soft, heavily damped joint: K 5e8, μ 2e8 (sidecar truth), 0.07 mm at 75 and 300 rpm
SOFT = [DATA / "qsh_070um_075rpm.csv", DATA / "qsh_070um_300rpm.csv"]


def test_the_tightened_problem_is_made_once_and_keeps_a_statistics_record_as_it_is():
    """One tightened problem per factor (its orbits stay warm between the polish and the
    error budget); a record fitted by cycle statistics has no tighter model and keeps its
    own; a subset starts without the parent's."""
    traces = [read_trace(DATA / "qs_070um_300rpm.csv"), read_trace(DATA / "qs_130um_429rpm.csv")]
    problem = quasi_steady_problem(traces, force_method=None)
    assert [m.method for m in problem.models] == ["periodic", "statistics"]
    tight = problem.tightened(TIGHTER)
    assert problem.tightened(TIGHTER) is tight
    assert tight.tight_records == [True, False]
    assert tight.models[1] is problem.models[1]
    assert tight.models[0] is not problem.models[0]
    assert tight.models[0].solver_rtol == pytest.approx(TIGHTER * problem.models[0].solver_rtol)
    assert tight.evaluations is problem.evaluations  # one count of what a fit costs
    deeper = problem.tightened(TIGHTER**2)
    assert deeper is not tight
    assert deeper.models[0].solver_rtol == pytest.approx(TIGHTER**2 * problem.models[0].solver_rtol)
    sub = problem.subset([1])
    assert sub.tightened(TIGHTER) is None  # statistics only: nothing to tighten
    assert sub.tight_records == [True] and problem.tightened(TIGHTER) is tight


@pytest.mark.stress
def test_a_fit_stopped_on_the_loss_jitter_is_polished_to_the_accurate_optimum():
    """On a soft, heavily damped joint the fit tolerance's loss along μ jitters by ~±3
    in ½χ² and LM stopped there from the default start: μ 11 % short of the truth, the
    accurate loss 12 above its minimum (the code before the polish). Polished, the fit
    sits at the minimum of the accurate loss as a point-by-point slice along μ finds it,
    and its interval holds the truth; the error budget reads the polish's evaluation."""
    traces = [read_trace(p) for p in SOFT]
    K_true, mu_true = traces[0].truth["K"], traces[0].truth["mu"]
    res = fit(traces)
    assert res.polish["decrement"] > 10 * POLISH_DECREMENT and res.polish["iterations"] >= 1
    problem = res.problem
    tight = problem.tightened(TIGHTER)
    assert tight.exact_parts(res.z) is not None  # the budget's re-solve reads it
    assert tight.exact_parts(res.z + np.array([0.0, 1e-6])) is None
    # the accurate loss along μ at the fit's K, point by point
    used = problem.used()
    factors = np.array([0.88, 0.92, 0.96, 1.0, 1.04, 1.08, 1.12]) * res.mu
    losses = []
    for mu in factors:
        r = tight.residuals(problem.extend(C.from_physical(res.K, mu)))
        losses.append(0.5 * float(r[used] @ r[used]))
    a, b, _ = np.polyfit(np.log(factors / res.mu), losses, 2)
    assert a > 0
    vertex = res.mu * np.exp(-b / (2 * a))
    unc = assess(res)
    sd = unc.mu.sd_log
    # at the slice's minimum within a third of its sd (before: 11 % short, ~1.5 sd)
    assert abs(np.log(res.mu / vertex)) < sd / 3, (res.mu, vertex, sd)
    r = tight.residuals(res.z)
    assert 0.5 * float(r[used] @ r[used]) <= min(losses) + 0.5
    assert unc.mu.ci95[0] <= mu_true <= unc.mu.ci95[1] and not unc.mu.withheld
    assert unc.K.ci95[0] <= K_true <= unc.K.ci95[1]


@pytest.mark.stress
def test_a_fit_whose_lm_stalls_on_the_fit_tolerance_is_converged_where_the_accurate_model_says_so():
    """data/qsi_070um_075rpm alone (μ barely seen), its clean channels re-solved at 0.01 ×
    the fit's rtol, noise seed 14 of `benchmarks/coverage.py record`: LM at 1e-7 stalled
    there (rejections while its Jacobian, whose μ column is 12× off at that tolerance,
    predicted a decrease above the jitter floor) and every interval was withheld as "not
    an optimum", while the records re-solved at 0.1 × the tolerance leave a decrement of
    0.24 ≤ POLISH_DECREMENT. The fit is now converged, and its intervals (μ's from its
    profile, flagged) hold the truth."""
    import dataclasses

    from tbsjax.identify.records import CHANNELS

    tr = read_trace(DATA / "qsi_070um_075rpm.csv")
    K, mu = tr.truth["K"], tr.truth["mu"]
    problem = quasi_steady_problem([tr])
    clean = problem.tightened(0.01).models[0].prediction(C.from_physical(K, mu))
    sigma = problem.models[0].record.sigma
    rng = np.random.default_rng([14, 12345])
    channels = {
        c: clean[i] + sigma[i] * rng.standard_normal(clean.shape[1])
        for i, c in enumerate(CHANNELS)
        if c in tr.channels
    }
    res = fit([dataclasses.replace(tr, channels=channels)])
    assert res.converged
    if not res.polish["lm_converged"]:  # the case this test was written for
        assert res.polish["iterations"] == 0 and res.polish["decrement"] <= POLISH_DECREMENT
    unc = assess(res)
    assert not unc.K.withheld and not unc.mu.withheld
    assert unc.K.ci95[0] <= K <= unc.K.ci95[1]
    assert unc.mu.ci95[0] <= mu <= unc.mu.ci95[1]
    assert not unc.mu.identifiable and unc.mu.profile is not None
