"""The `identify` command line: error paths (fast) and the README's command (stress)."""

import json
import shutil
from pathlib import Path

import pytest

from tbsjax.identify.cli import main

DATA = Path(__file__).resolve().parents[1] / "data"


def test_bad_trace_exits_2_with_one_line_and_no_outputs(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,theta1_rad,alpha_deg,y3_ddot_m_s2,Md_Nm\n" + "0,0,0,0,0\n" * 10)
    (tmp_path / "bad.json").write_text('{"clearance_mm": 0.07, "rpm": 75}')
    out_json = tmp_path / "result.json"
    rc = main(["fit", str(bad), "--json", str(out_json), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("identify: error: ")
    assert "bad.csv" in err[0] and "alpha_deg" in err[0] and "alpha_rad" in err[0]
    assert not out_json.exists()


@pytest.mark.parametrize("argv, pattern", [
    (["fit", "nothing_matches_*.csv"], "no file matches"),
    (["fit", "x.csv", "--json", "out.txt"], "--json: must be a .json path"),
    (["fit", "x.csv", "--max-iter", "0"], "--max-iter: must be in"),
])
def test_argument_errors(tmp_path, monkeypatch, capsys, argv, pattern):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert pattern in capsys.readouterr().err


@pytest.mark.parametrize("argv, optimizer, label", [
    ([], "lbfgs", "L-BFGS (optax) iterations"),
    (["--optimizer", "lbfgs"], "lbfgs", "L-BFGS (optax) iterations"),
    (["--optimizer", "lm"], "lm", "LM iterations"),
])
def test_optimizer_flag_reaches_fit_and_report(tmp_path, monkeypatch, capsys, argv, optimizer, label):
    # the fit itself is replaced by a stub (no solve): this checks the flag's plumbing from
    # the command line to fit() and back into the JSON and the table
    import numpy as np

    from tbsjax.identify import fitting as F

    seen = {}

    def stub(traces, **kw):
        seen.update(kw)
        rng = np.random.default_rng(0)
        J, r = rng.standard_normal((40, 2)), rng.standard_normal(40)
        return F.FitResult(z=np.zeros(2), K=1e9, mu=1e7, loss=0.5 * r @ r, n_residuals=40,
                           iterations=3, seconds=0.1, jacobian=J, residuals=r,
                           optimizer=kw["optimizer"])

    monkeypatch.setattr(F, "fit_traces", stub)
    out = tmp_path / "result.json"
    assert main(["fit", str(DATA / "rig_070um_75rpm.csv"), "--json", str(out), "--quiet"] + argv) == 0
    assert seen["optimizer"] == optimizer
    assert json.loads(out.read_text())["optimizer"] == optimizer
    assert label in capsys.readouterr().out


def test_unknown_optimizer_flag_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:  # argparse: usage + one error line, status 2
        main(["fit", str(DATA / "rig_070um_75rpm.csv"), "--optimizer", "adam"])
    assert exc.value.code == 2
    assert "--optimizer: invalid choice: 'adam'" in capsys.readouterr().err


def test_shipped_data_are_small_and_readable():
    from tbsjax.identify.traces import read_trace

    files = sorted(DATA.glob("rig_*.csv"))
    assert len(files) == 6
    conds = set()
    for f in files:
        assert f.stat().st_size < 20_000
        tr = read_trace(f)
        conds.add((tr.clearance_mm, tr.rpm))
        assert tr.truth == {"K": 2.0e9, "mu": 7.83e7}
        assert 0.1 < tr.sidecar["truth"]["energy_loss_1cm_s"] < 0.4  # damping that matters
    assert conds == {(c, r) for c in (0.07, 0.13) for r in (75.0, 183.0, 429.0)}


@pytest.mark.stress
@pytest.mark.parametrize("optimizer", ["lbfgs", "lm"])
def test_readme_command_recovers_truth(tmp_path, capsys, optimizer):
    """`identify fit data/rig_*.csv --json result.json --plot fit.png` (~1 min each),
    with the default optimizer (optax L-BFGS) and with --optimizer lm."""
    for f in DATA.glob("rig_*"):
        shutil.copy(f, tmp_path / f.name)
    out, png = tmp_path / "result.json", tmp_path / "fit.png"
    extra = [] if optimizer == "lbfgs" else ["--optimizer", optimizer]
    rc = main(["fit", str(tmp_path / "rig_*.csv"), "--json", str(out), "--plot", str(png),
               "--quiet"] + extra)
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["optimizer"] == optimizer
    assert res["K"]["estimate"] == pytest.approx(2.0e9, rel=0.05)
    assert res["mu"]["estimate"] == pytest.approx(7.83e7, rel=0.10)
    assert res["K"]["identifiable"] and res["mu"]["identifiable"]
    assert res["iterations"] > 0 and res["seconds"] < 120
    assert png.stat().st_size > 10_000
    table = capsys.readouterr().out
    assert "95% interval" in table and "truth" in table
