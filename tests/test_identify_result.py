"""One result: `fit` returns a Fit whose report and to_dict are what `identify fit` prints and writes.

One fit of the README's three records is shared by the file (module fixture); the
command line is run in-process on the same records, its call of `fit` answered with that
fit, and its table and JSON compared with the Fit's, the seconds masked.
"""

from __future__ import annotations

import copy
import inspect
import json
import re
from pathlib import Path

import numpy as np
import pytest

from tbsjax.identify import analysis, fitting
from tbsjax.identify.analysis import _result
from tbsjax.identify.models import MAX_CHI2_REDUCED

DATA = Path(__file__).resolve().parents[1] / "data"
README_RECORDS = ("qs_070um_075rpm.csv", "qs_070um_183rpm.csv", "qs_070um_300rpm.csv")
#: where a printed line holds a wall time ("12 LM iterations in 31.4 s")
SECONDS = re.compile(r"\bin \d+(?:\.\d+)? s\b")


@pytest.fixture(scope="module")
def assessments():
    """Every analysis the Fits of this file make (the calls of the one `assess` they use)."""
    calls = []
    once = _result.assess_once

    def counted(result, **kw):
        calls.append(result)
        return once(result, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_result, "assess_once", counted)
        yield calls


@pytest.fixture(scope="module")
def result(assessments):
    from tbsjax.identify import fit, read_trace

    result = fit([read_trace(DATA / name) for name in README_RECORDS])
    print(result.report())  # the three lines a user writes
    return result


def _masked(value):
    """JSON with the wall times (every "seconds") left out."""
    if isinstance(value, dict):
        return {k: _masked(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [_masked(v) for v in value]
    return value


def test_report_and_to_dict_are_what_the_command_line_prints_and_writes(
    result, tmp_path, capsys, monkeypatch
):
    """`identify fit` on the README's records prints result.report() and writes result.to_dict().

    The command runs in-process on the file's fit: its call of `fit` is answered with the
    fixture's result after checking that it passed the records and nothing but the
    library's defaults (a flag whose default differs from the library's would make the
    command's fit another fit than the one a user gets in Python).
    """
    from tbsjax.identify import analysis, read_trace
    from tbsjax.identify.cli import main

    calls = []
    defaults = {k: v.default for k, v in inspect.signature(analysis.fit).parameters.items() if k != "traces"}

    def answered(traces, **kw):
        calls.append((traces, kw))
        return result

    monkeypatch.setattr(analysis, "fit", answered)
    out = tmp_path / "fit.json"
    paths = [str(DATA / name) for name in README_RECORDS]
    assert main(["fit", *paths, "--json", str(out), "--quiet"]) == 0
    ((traces, kw),) = calls
    assert [tr.path.name for tr in traces] == list(README_RECORDS)
    for tr, name in zip(traces, README_RECORDS):
        mine = read_trace(DATA / name)
        assert np.array_equal(tr.t, mine.t) and tr.channels.keys() == mine.channels.keys()
        for c in mine.channels:
            assert np.array_equal(tr.channels[c], mine.channels[c], equal_nan=True), c
    assert {k: v for k, v in kw.items() if v != defaults[k]} == {}
    printed = [line for line in capsys.readouterr().out.splitlines() if not line.startswith("wrote ")]
    report = result.report().splitlines()
    assert [SECONDS.sub("in # s", line) for line in printed] == [
        SECONDS.sub("in # s", line) for line in report
    ]
    assert any(SECONDS.search(line) for line in report)  # the mask had a time to hide
    assert str(result) == result.report()
    written = _masked(json.loads(out.read_text()))
    mine = _masked(json.loads(json.dumps(result.to_dict())))  # as the command line writes it
    assert set(written) == set(mine) and "K" in mine
    for key in mine:
        assert written[key] == mine[key], key


def _row(report: str, label: str) -> list[str]:
    """The cells of the table's row that starts with label (columns are 2+ spaces apart)."""
    line = next(line for line in report.splitlines() if line.startswith(label))
    return re.split(r"\s{2,}", line.strip())


def test_the_report_says_what_to_dict_holds(result):
    from tbsjax.identify.analysis._report import _digits

    out, report = result.to_dict(), result.report()
    for name, unit in (("K", "N/m^1.5"), ("mu", "N·s/m²")):
        d = out[name]
        est = result.parameters[name]
        assert est.estimate == getattr(result, name) == d["estimate"]
        assert est.to_dict(d.get("truth")) == d
        label, estimate, interval, truth, identifiable = _row(report, f"{name} ({unit})")
        ends = [v for v in (d["ci95"] or d["ci95_local"]) if v is not None]
        g = _digits(d["estimate"], ends) if len(ends) == 2 else 4
        assert estimate == f"{d['estimate']:.{g}g}"
        if d["ci95"] is None:
            assert interval == "withheld (see below)"
            assert f"{name}: no interval reported: {d['withheld']}" in report
        else:
            for end in d["ci95"]:
                assert end is None or f"{end:.{g}g}" in interval
        assert truth == (f"{d['truth']:.{g}g}" if "truth" in d else "-")
        assert identifiable == ("yes" if d["identifiable"] else "NO")
        if d.get("reason"):
            assert f"{name} not identifiable: {d['reason']}" in report
        assert (d.get("solver_error_rel") is None) == (est.solver_error_rel is None)
    for share in out["information_shares"]:
        line = f"information share {share['record']} ({share['method']}): K {share['K']:.1%}, mu {share['mu']:.1%}"
        assert line in report
    assert result.information_shares == out["information_shares"]
    assert result.methods == out["methods"] and len(result.methods) == len(README_RECORDS)
    for m in result.methods:
        assert f"{m['record']}: {m['method']} ({m['reason']})" in report


def test_status_and_message(result):
    out = result.to_dict()
    assert result.status in analysis.STATUSES and (out["status"], out["message"]) == (
        result.status,
        result.message,
    )
    assert "\n" not in result.message and result.message.startswith(f"{result.status}: ")
    trusted = out["converged"] and out["K"]["identifiable"] and out["mu"]["identifiable"]
    assert (result.status == "converged") == (trusted and out["chi2_reduced"] <= MAX_CHI2_REDUCED)


def test_assess_after_the_report_is_the_same_analysis(result, assessments):
    from tbsjax.identify import assess

    report = result.report()
    unc = assess(result)
    assert unc is result.uncertainty is assess(result)
    assert result.report() == report
    assert len(assessments) == 1  # one analysis for the whole file
    assert assess(result, budget=False) is not unc  # other options: another analysis


def test_a_fit_changed_since_its_analysis_is_assessed_again(result, monkeypatch):
    result.uncertainty  # noqa: B018 (made, or kept from another test)
    other = copy.copy(result)  # the analysis kept with it
    assert other.uncertainty is result.uncertainty
    other.converged = not result.converged
    monkeypatch.setattr(_result, "assess_once", lambda r, **kw: "assessed again")
    assert other.uncertainty == "assessed again"


def test_repr_is_short(result):
    text = repr(result)
    assert len(text) < 2000 and "jacobian" not in text and f"K={result.K:.6g}" in text
    assert len(fitting.FitResult.__repr__(result)) < 20_000  # the dataclass's, without the arrays


def _args(func) -> str:
    """A docstring's Args: section."""
    doc = inspect.getdoc(func) or ""
    return doc[doc.index("Args:") : doc.index("Returns:")]


@pytest.mark.parametrize(
    "face, low", [(analysis.fit, fitting.fit), (analysis.assess, analysis._assess.assess)]
)
def test_the_top_level_entry_points_keep_the_signature_and_arguments_of_what_they_wrap(face, low):
    a, b = inspect.signature(face).parameters, inspect.signature(low).parameters
    assert [(p.name, p.kind, p.default) for p in a.values()] == [
        (p.name, p.kind, p.default) for p in b.values()
    ]
    if face is analysis.fit:
        assert _args(face) == _args(low)
        assert all(p.kind is not inspect.Parameter.VAR_KEYWORD for p in a.values())


def test_the_top_level_profile_walks_a_fit():
    from tbsjax import identify

    assert identify.profile is analysis.profile_fit
    assert list(inspect.signature(identify.profile).parameters)[:2] == ["result", "name"]
