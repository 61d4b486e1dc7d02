"""The `identify` command line: error paths (fast) and the README's command (stress)."""

import json
import shutil
from pathlib import Path

import pytest

import tbsjax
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


@pytest.mark.parametrize(
    "argv, pattern",
    [
        (["fit", "nothing_matches_*.csv"], "no file matches"),
        (["fit", "x.csv", "--json", "out.txt"], "--json: must be a .json path"),
        (["fit", "x.csv", "--max-iter", "0"], "--max-iter: must be in"),
    ],
)
def test_argument_errors(tmp_path, monkeypatch, capsys, argv, pattern):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert pattern in capsys.readouterr().err


def _fit_module():
    import importlib

    return importlib.import_module("tbsjax.identify.fitting._fit")


@pytest.mark.parametrize(
    "argv, optimizer, label",
    [
        ([], "lbfgs", "L-BFGS (optax) iterations"),
        (["--optimizer", "lbfgs"], "lbfgs", "L-BFGS (optax) iterations"),
        (["--optimizer", "lm"], "lm", "LM iterations"),
    ],
)
def test_optimizer_flag_reaches_fit_and_report(tmp_path, monkeypatch, capsys, argv, optimizer, label):
    # the run-up strategy is replaced by a stub (no solve): this checks the flag's plumbing
    # from the command line through fit() to the JSON and the table, and the default
    import numpy as np

    from tbsjax.identify.fitting import runup_problem
    from tbsjax.identify.records import read_trace

    F = _fit_module()
    seen = {}

    def stub(traces, **kw):
        seen.update(kw)
        rng = np.random.default_rng(0)
        problem = runup_problem(traces)
        n = int(problem.used().sum())
        J, r = rng.standard_normal((n, 2)), rng.standard_normal(n)
        return dict(z=np.zeros(2), loss=0.5 * r @ r, iterations=3, jacobian=J, residuals=r, problem=problem)

    _, optimizers, default = F.KINDS["runup"]
    monkeypatch.setitem(F.KINDS, "runup", (stub, optimizers, default))
    from tbsjax.identify.analysis import _assess as B

    # no solve here: the error budget's re-solve is replaced by a zero error
    monkeypatch.setattr(B, "solver_error", lambda *a, **k: B.SolverError(np.zeros(2), B.TIGHTER, 1e-6, []))
    out = tmp_path / "result.json"
    record = DATA / "rig_070um_75rpm.csv"
    assert read_trace(record).kind == "runup"
    assert main(["fit", str(record), "--json", str(out), "--quiet"] + argv) == 0
    assert seen["optimizer"] == optimizer
    assert json.loads(out.read_text())["optimizer"] == optimizer
    assert label in capsys.readouterr().out


def test_optimizer_that_does_not_apply_is_refused(capsys):
    # quasi-steady records are fitted by LM only: --optimizer lbfgs is refused, not ignored
    rc = main(["fit", str(DATA / "qs_130um_300rpm.csv"), "--optimizer", "lbfgs", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].startswith("identify: error: --optimizer: 'lbfgs' applies to run-up records only")


def test_library_option_that_does_not_apply_is_refused():
    from tbsjax.identify import fit, read_trace

    qs = [read_trace(DATA / "qs_130um_300rpm.csv")]
    with pytest.raises(tbsjax.InputError, match="^windows_s: applies to run-up records only"):
        fit(qs, windows_s=(0.02,))
    with pytest.raises(tbsjax.InputError, match="^scan_start: applies to quasi-steady records only"):
        fit([read_trace(DATA / "rig_070um_75rpm.csv")], scan_start=False)
    with pytest.raises(TypeError, match="bogus"):  # every option is a keyword of fit
        fit(qs, bogus=1)


def test_unknown_optimizer_flag_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:  # argparse: usage + one error line, status 2
        main(["fit", str(DATA / "rig_070um_75rpm.csv"), "--optimizer", "adam"])
    assert exc.value.code == 2
    assert "--optimizer: invalid choice: 'adam'" in capsys.readouterr().err


def test_shipped_data_are_small_and_readable():
    from tbsjax.identify.records import read_trace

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
    extra = [] if optimizer == "lbfgs" else ["--optimizer", optimizer, "--timings"]
    rc = main(["fit", str(tmp_path / "rig_*.csv"), "--json", str(out), "--plot", str(png), "--quiet"] + extra)
    assert rc == 0
    res = json.loads(out.read_text())
    if optimizer == "lm":  # --timings: the stages, in the JSON written after the plot
        t = res["timings"]
        names = list(t["stages"])
        assert names[0] == "read the records" and "start lattice" in names and names[-1] == "plot"
        assert any(n.startswith("lm window") for n in names)
        top = sum(t["stages"][n]["seconds"] for n in names if not n.startswith("re-solve"))
        assert 0 < top <= t["total_s"]
        assert t["evaluations"] == res["evaluations"] and t["programs_lowered"] > 0
    assert res["optimizer"] == optimizer
    # docs/identify.md: "K within 0.2% and μ within 0.05% of the truth from every start,
    # every 95% interval covering it" (measured 0.9980-1.0000 and 0.9995-1.0001)
    assert res["K"]["estimate"] == pytest.approx(2.0e9, rel=2.5e-3)
    assert res["mu"]["estimate"] == pytest.approx(7.83e7, rel=1e-3)
    for name, truth in (("K", 2.0e9), ("mu", 7.83e7)):
        lo, hi = res[name]["ci95"]
        assert lo <= truth <= hi, (name, lo, hi)
    assert res["K"]["identifiable"] and res["mu"]["identifiable"]
    assert res["iterations"] > 0  # its time is a benchmark figure (docs/identify.md), not asserted
    assert png.stat().st_size > 10_000
    table = capsys.readouterr().out
    assert "95% interval" in table and "truth" in table
    assert ("programs lowered" in table) == (optimizer == "lm")  # --timings' table


def _no_fit(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("the fit ran before the output path was checked")

    monkeypatch.setattr(_fit_module(), "fit", boom)


@pytest.mark.parametrize(
    "flag, make, needle",
    [
        ("--json", lambda d: d / "notadir.csv" / "r.json", "is not a directory"),
        ("--json", lambda d: d / "adir.json", "is a directory"),
        ("--plot", lambda d: d / "notadir.csv" / "deeper" / "fit.png", "is not a directory"),
    ],
)
def test_unwritable_output_refused_before_any_work(tmp_path, monkeypatch, capsys, flag, make, needle):
    # `identify fit rig.csv --json notadir.csv/r.json` used to fit for 36 s, then traceback
    _no_fit(monkeypatch)
    (tmp_path / "notadir.csv").write_text("x\n")
    (tmp_path / "adir.json").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    rc = main(["fit", str(DATA / "rig_070um_75rpm.csv"), flag, str(make(tmp_path)), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"identify: error: {flag}: ")
    assert needle in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_readonly_folder_refused(tmp_path, monkeypatch, capsys):
    import os

    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    _no_fit(monkeypatch)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    rc = main(["fit", str(DATA / "rig_070um_75rpm.csv"), "--json", str(ro / "r.json"), "--quiet"])
    assert rc == 2 and "is not writable" in capsys.readouterr().err


def _qs_record(tmp_path, edit=None, name="rig.csv"):
    """A 2-cycle quasi-steady record at 300 rpm, 200 Hz, ideal sensors (no sensors block)."""
    import numpy as np

    import tbsjax
    from tbsjax.identify.records import write_trace

    t = 4.0 + np.arange(80) / 200.0
    th = 1.0 + 300 * tbsjax.RPM * (t - 4.0)
    ch = {"alpha": 1e-3 * np.sin(th), "y3_ddot": np.cos(th), "Md": 0.1 + 0 * th}
    write_trace(tmp_path / name, t=t, theta1=th, channels=ch, clearance_mm=0.07, rpm=300.0, digits=10)
    if edit:
        lines = (tmp_path / name).read_text().splitlines()
        (tmp_path / name).write_text("\n".join(edit(lines)) + "\n")
        (tmp_path / name).with_suffix(".json").write_text('{"clearance_mm": 0.07, "rpm": 300}')
    return tmp_path / name


def _drop_theta(lines):
    cells = lines[31].split(",")
    cells[1] = str(float(cells[1]) - 0.5)
    return lines[:31] + [",".join(cells)] + lines[32:]


def _off_grid_gap(lines):
    """3 rows missing and the rest half a step late (a gap of whole steps is masked)."""
    dt = float(lines[2].split(",")[0]) - float(lines[1].split(",")[0])
    later = []
    for ln in lines[43:]:
        cells = ln.split(",")
        cells[0] = repr(float(cells[0]) + 0.5 * dt)
        later.append(",".join(cells))
    return lines[:40] + later


def _all_nan_md(lines):
    return [lines[0]] + [",".join(ln.split(",")[:4] + ["nan"]) for ln in lines[1:]]


@pytest.mark.parametrize(
    "edit, needles",
    [
        (lambda L: L[:31], ("rig.csv", "row 31", "'t_s'", "too short", "0.75 crank cycles")),
        (_off_grid_gap, ("rig.csv", "row 41", "'t_s'", "a gap that is not a whole number of steps")),
        (_drop_theta, ("rig.csv", "row 32", "'theta1_rad'", "decreases")),
        (_all_nan_md, ("rig.csv", "rows 2-81", "'Md_Nm'", "NaN")),
    ],
)
def test_bad_records_exit_2_one_line_no_outputs(tmp_path, monkeypatch, capsys, edit, needles):
    _no_fit(monkeypatch)
    path = _qs_record(tmp_path, edit)
    out = tmp_path / "out" / "r.json"
    before = sorted(p.name for p in tmp_path.iterdir())
    rc = main(["fit", str(path), "--json", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("identify: error: "), err
    for n in needles:
        assert n in err[0], err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_quasi_steady_stand_ins_shipped():
    """data/qs_*: 8 records, 2–4 cycles, no `start`, rig clock and encoder angle with an
    arbitrary origin, the stated truth, and a settling record in the generator block."""
    import math

    from tbsjax.identify.records import read_trace

    files = sorted(DATA.glob("qs_*.csv"))
    conds = set()
    for f in files:
        tr = read_trace(f)
        conds.add((tr.clearance_mm, tr.rpm))
        side = tr.sidecar
        assert "start" not in side and tr.truth == {"K": 2.0e9, "mu": 7.83e7}
        cycles = tr.n * tr.dt * tr.rpm / 60
        assert 2 - 1e-6 <= cycles <= 4 + 1e-6
        assert tr.t[0] > 10 and tr.theta1[0] > 100  # not the simulation's origins
        gen = side["generator"]
        assert gen["solver"]["name"] == "Kvaerno5" and gen["solver"]["rtol"] <= 1e-9
        assert gen["settle_cycles"] >= 8 and len(gen["settle_changes"]) == gen["settle_cycles"] - 1
        assert set(side) >= {
            "clearance_mm",
            "rpm",
            "sample_rate_hz",
            "noise_std",
            "sensors",
            "truth",
            "generator",
        }
        assert all(math.isfinite(v) and v > 0 for v in tr.noise_std.values())
    assert conds == {(c, r) for c in (0.07, 0.13) for r in (75.0, 183.0, 300.0, 429.0)}


def _assert_close_json(a, b, path="", *, rtol=1e-6, loose=()):
    """Two sidecars equal: same keys, strings, ints and bools; floats to rtol; the numbers
    under the keys in `loose` (step counts, and changes measured at the noise floor) to 5 %
    or 1e-3 absolute."""
    assert type(a) is type(b) or {type(a), type(b)} <= {int, float}, path
    if isinstance(a, dict):
        assert sorted(a) == sorted(b), path
        for k in a:
            _assert_close_json(a[k], b[k], f"{path}.{k}", rtol=rtol, loose=loose)
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_close_json(x, y, f"{path}[{i}]", rtol=rtol, loose=loose)
    elif any(path.endswith(f".{k}") or f".{k}[" in path for k in loose) and not isinstance(a, (bool, str)):
        assert b == pytest.approx(a, rel=0.05, abs=1e-3), path
    elif isinstance(a, float) or isinstance(b, float):
        assert b == pytest.approx(a, rel=rtol), path
    else:
        assert a == b, path


@pytest.mark.stress
def test_quasi_steady_record_regenerates(tmp_path):
    """`identify synth --quasi-steady` reproduces a shipped record (the cheapest: 0.13 mm at
    300 rpm; ~1-2 min) to a stated tolerance, not byte for byte: another CPU rounds the
    1e-9 solve differently in the 7th printed digit (seen: 0.05649253 vs 0.05649259 in
    y3_ddot, 1.5e-5 of its noise). Each column must agree to 1e-3 of its noise std: a
    different seed, noise draw, sensor chain or sample grid moves it by ~1 std, a solver
    or settling change by far more than rounding."""
    import json

    import numpy as np

    from tbsjax.identify import synth as S

    name = "qs_130um_300rpm"
    side = json.loads((DATA / f"{name}.json").read_text())
    assert S.QS_CONDITIONS[side["generator"]["index"]] == (0.13, 300.0)
    S.make_quasi_steady_files(
        tmp_path,
        seed=side["generator"]["seed"],
        conditions=[(0.13, 300.0)],
        command=side["generator"]["command"],
        progress=lambda *_: None,
    )
    new_text = (tmp_path / f"{name}.csv").read_text().splitlines()
    old_text = (DATA / f"{name}.csv").read_text().splitlines()
    assert new_text[0] == old_text[0] and len(new_text) == len(old_text)
    header = old_text[0].split(",")
    new = np.loadtxt(new_text[1:], delimiter=",")
    old = np.loadtxt(old_text[1:], delimiter=",")
    # the clock and the encoder are not solved: exact to the printed digits
    np.testing.assert_array_equal(new[:, :2], old[:, :2])
    for j, col in enumerate(header[2:], start=2):
        tol = 1e-3 * side["noise_std"][col]
        err = np.max(np.abs(new[:, j] - old[:, j]))
        assert err <= tol, f"{col}: differs by {err:.3g} > {tol:.3g} (1e-3 of its noise std)"
    _assert_close_json(
        side,
        json.loads((tmp_path / f"{name}.json").read_text()),
        rtol=1e-5,
        loose=("settle_changes", "settle_change_last", "steps"),
    )


def test_quasi_steady_record_not_fitted_as_a_run_up(monkeypatch, capsys):
    # a record without `start` goes to the quasi-steady strategy (periodic orbit or cycle
    # statistics), never to the run-up fit from t = 0 of the rig's clock
    F = _fit_module()
    called = []

    def sentinel(traces, **kw):
        called.append([t.path.name for t in traces])
        raise tbsjax.InputError("sentinel: quasi-steady fit reached")

    def boom(*a, **k):
        raise AssertionError("a quasi-steady record reached the run-up strategy")

    for kind, stub in (("quasi_steady", sentinel), ("runup", boom)):
        monkeypatch.setitem(F.KINDS, kind, (stub,) + F.KINDS[kind][1:])
    rc = main(["fit", str(DATA / "qs_130um_300rpm.csv"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "sentinel" in err and called == [["qs_130um_300rpm.csv"]]
    # a run-up among quasi-steady records is refused with both kinds named
    rc = main(["fit", str(DATA / "qs_130um_300rpm.csv"), str(DATA / "rig_070um_75rpm.csv"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "rig_070um_75rpm.csv" in err and "separately" in err


def test_table_shows_narrow_intervals_with_enough_digits():
    """A 1e-4-wide interval must not print as [2e+09, 2e+09] (it did with 4 digits)."""
    from tbsjax.identify.cli import table

    est = {"estimate": 2.000044e9, "ci95": [1.99988e9, 2.00021e9], "identifiable": True}
    wide = {"estimate": 8.238e7, "ci95": [7.22e7, 9.401e7], "identifiable": True}
    out = {
        "K": est,
        "mu": wide,
        "correlation_lnK_lnmu": 0.0,
        "loss": 1.0,
        "chi2_reduced": 1.0,
        "n_residuals": 10,
        "iterations": 1,
        "seconds": 1.0,
    }
    row_K = table(out).splitlines()[2]
    lo, hi = row_K.split("[")[1].split("]")[0].split(", ")
    assert float(lo) == pytest.approx(1.99988e9, rel=1e-6) and lo != hi
    assert "[7.22e+07, 9.401e+07]" in table(out)


@pytest.mark.parametrize("command", ["fit", "synth", "design", "inspect"])
def test_every_subcommands_help_prints_and_ends_with_an_example_that_parses(command, capsys):
    """argparse formats help texts with %: a help built from the parameters' own texts
    ("±20 %") once made `identify fit --help` raise instead of printing; a description is
    not %-formatted, so a "%%" there printed doubled (design's "2/2/4 %%"). The last line
    is an example, kept on one line, that the parser accepts."""
    import shlex

    from tbsjax.identify.cli._main import build_parser

    with pytest.raises(SystemExit) as e:
        main([command, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: identify {command}") and "--" in out
    assert "%%" not in out
    if command == "design":
        assert "(2/2/4 % of each channel's range)" in " ".join(out.split())
    last = out.rstrip().splitlines()[-1]
    assert last.startswith(f"  identify {command} "), last
    words = shlex.split(last)
    args = build_parser().parse_args(words[1:])
    assert args.command == command


def test_synth_needs_out_and_never_overwrites_without_force(tmp_path, monkeypatch, capsys):
    """`identify synth` once wrote into data/ by default, over the shipped records: --out
    is required (one line), and a file the run would replace is refused before any solve
    unless --force."""
    from tbsjax.identify import synth as S

    monkeypatch.chdir(tmp_path)
    assert main(["synth", "--quasi-steady", "--clearance-mm", "0.07", "--rpm", "75"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("identify: error: --out: required"), err
    assert not any(tmp_path.iterdir())
    # a copy of a shipped record: the run that would remake it is refused, the copy kept
    data = tmp_path / "data"
    data.mkdir()
    for suffix in (".csv", ".json"):
        shutil.copy(DATA / f"qs_070um_075rpm{suffix}", data)
    before = (data / "qs_070um_075rpm.csv").read_bytes()
    argv = ["synth", "--quasi-steady", "--clearance-mm", "0.07", "--rpm", "75,183", "--out", str(data)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0] == (
        f"identify: error: --out: {data / 'qs_070um_075rpm.csv'} exists (and 1 more file): "
        "writing would replace it (--force overwrites)"
    )
    assert (data / "qs_070um_075rpm.csv").read_bytes() == before
    assert sorted(p.name for p in data.iterdir()) == ["qs_070um_075rpm.csv", "qs_070um_075rpm.json"]
    # a run-up's sidecar alone is enough to refuse
    (tmp_path / "runups").mkdir()
    (tmp_path / "runups" / "rig_070um_183rpm.json").write_text("{}")
    assert main(["synth", "--clearance-mm", "0.07", "--rpm", "183", "--out", "runups"]) == 2
    assert "rig_070um_183rpm.json exists: writing would replace it" in capsys.readouterr().err
    # --force reaches the generator as overwrite=True (the generator stubbed: no solve)
    seen = []
    monkeypatch.setattr(S, "make_quasi_steady_files", lambda out, **kw: seen.append(kw["overwrite"]))
    assert main([*argv, "--force"]) == 0 and main(argv) == 0
    assert seen == [True, False]


def test_a_quasi_steady_fit_refuses_a_second_start(capsys):
    """The quasi-steady fit scans from one start: a second --start was dropped silently."""
    from tbsjax.identify import fit, read_trace

    qs = str(DATA / "qs_070um_075rpm.csv")
    rc = main(["fit", qs, "--start", "2e9,7.83e7", "--start", "3e9,5e7", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == [
        "identify: error: --start: quasi-steady records take one start (the start scan walks K "
        "down from it), got 2"
    ]
    with pytest.raises(tbsjax.InputError, match=r"^starts: quasi-steady records take one start"):
        fit([read_trace(qs)], starts=[(2e9, 7.83e7), (3e9, 5e7)])


def test_condition_flags_take_the_sweeps_lists_and_ranges():
    """identify synth/design read --clearance-mm and --rpm as tbsjax sweep does: a
    number, a list, a range (ends included), repeatable, concatenated in order."""
    from tbsjax.identify.cli._main import _values

    assert _values("--rpm", ["75:429:3", "500"], "75") == [75.0, 252.0, 429.0, 500.0]
    assert _values("--clearance-mm", None, "0.07,0.13") == [0.07, 0.13]
    assert _values("--rpm", ["100:1000:2:log"], "75") == pytest.approx([100.0, 1000.0])
    with pytest.raises(tbsjax.InputError, match=r"^--rpm: must be positive"):
        _values("--rpm", ["0,75"], "75")


@pytest.mark.parametrize("program", ["identify", "tbsjax"])
def test_both_programs_print_their_version(program, capsys):
    from tbsjax.cli import main as tbsjax_main

    run = main if program == "identify" else tbsjax_main
    with pytest.raises(SystemExit) as e:
        run(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"{program} {tbsjax.__version__}"


@pytest.mark.stress
def test_a_start_with_no_orbit_anywhere_on_its_scan_says_so_in_one_line(capsys):
    """From μ 10× too low (and K 10× too stiff) the start scan, which walks K at the start's
    μ, visits no point where the model has a stable orbit: one line that says so and what
    to do (it said "the model failed at the start K = 7.36e+09", a K nobody gave), exit 2."""
    files = [str(DATA / f"qs_070um_{r:03d}rpm.csv") for r in (75, 183, 300)]
    rc = main(["fit", *files, "--start", "2e10,7.83e6", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "no stable orbit at any point of the start scan" in err[0] and "--start" in err[0]
