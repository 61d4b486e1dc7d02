"""A parameter flagged not identifiable is reported with its profile likelihood's interval
(identify.analysis.profile_flagged), not with the Gauss–Newton ellipse.

Independent references: the record's truth (data/qsi_070um_075rpm: made by
identify.synth's generator, the fused Kvaerno5 at 1e-9, not by the fit's model), and the
profile's own points, read back against the interval the report states.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tbsjax.identify import fit, read_trace
from tbsjax.identify.analysis import assess
from tbsjax.identify.cli import result_dict, table

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.mark.stress
def test_a_flagged_mu_is_reported_with_its_profile_interval_which_holds_the_truth():
    """On the 75 rpm ideal-sensor record alone μ is barely seen (sd of ln μ 0.84 from the
    converged sensitivities) and flagged. Its reported interval is where its profile on the
    records re-solved at 0.1 × the fit's rtol crosses the 95 % threshold (open, "μ < …",
    where it does not within the walk); the truth is inside it; the JSON writes an open end
    as null and keeps the ellipse beside it; K, identifiable, keeps its ellipse."""
    tr = read_trace(DATA / "qsi_070um_075rpm.csv")
    K_true, mu_true = tr.truth["K"], tr.truth["mu"]
    res = fit([tr])
    unc = assess(res)
    mu = unc.mu
    assert not mu.identifiable and not mu.withheld
    assert mu.profile is not None and unc.K.profile is None  # K is identifiable: its ellipse
    prof = mu.profile
    assert prof["rtol_factor"] == pytest.approx(0.1)
    lo, hi = mu.ci95
    assert lo <= mu_true <= hi
    assert unc.K.ci95[0] <= K_true <= unc.K.ci95[1]
    # each closed end is where the profile's points cross the threshold (linear between
    # the two points around it), on the side of the estimate it belongs to
    v, d = np.log(np.asarray(prof["values"])), np.asarray(prof["delta_loss"])
    ellipse = [math.inf if e is None else e for e in prof["ci95_ellipse"]]
    union = bool(prof.get("union_with_ellipse"))  # a profile at the jitter floor only widens
    if union:
        assert lo <= ellipse[0] and hi >= ellipse[1] and "jitters by" in prof["words"]
    for end, side in ((lo, -1.0), (hi, 1.0)):
        if union and end == pytest.approx(ellipse[0 if side < 0 else 1], rel=1e-12):
            continue  # the ellipse's end, beyond the profile's
        if not math.isfinite(end):
            assert np.all(d[side * (v - math.log(mu.estimate)) >= 0] < prof["threshold"])
            continue
        x = math.log(end)
        k = int(np.searchsorted(v, x))
        assert 0 < k < v.size
        y = np.interp(x, v[k - 1 : k + 1], d[k - 1 : k + 1])
        assert y == pytest.approx(prof["threshold"], rel=1e-6)
    out = json.loads(json.dumps(result_dict(res, unc, [tr])))
    assert out["mu"]["interval_from"] == "profile"
    assert out["mu"]["ci95"] == [None if not math.isfinite(e) else pytest.approx(e) for e in (lo, hi)]
    assert out["mu"]["covers_truth"] is True
    text = table(out)
    assert (
        "mu: interval the union of its profile likelihood's"
        if union
        else "mu: interval from its profile likelihood"
    ) in text
    if not math.isfinite(lo):
        assert f"< {hi:.4g}"[:5] in text
