"""Bad input gets a one-line error naming the field and what is allowed.

Three doors: the Python API (an :class:`tbsjax.InputError`, a ``ValueError``), the
``tbsjax`` command line (exit status 2, one ``error:`` line, no traceback, the output
directory unchanged) and the trace reader of ``identify`` (:class:`TraceError`, naming
file, row and column). Every check runs before anything is compiled, so this module
costs no JAX compile: the one post-solve failure uses a stand-in trace (the real-solve
version is in tests/test_stress.py).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

import tbsjax
from tbsjax import InputError, Params, Scene, SolverConfig, simulate
from tbsjax.cli import main as tbsjax_main

NAN, INF = float("nan"), float("inf")


def _one_line_error(exc: BaseException, *needles: str):
    msg = str(exc)
    assert isinstance(exc, ValueError), f"{type(exc).__name__} is not a ValueError"
    assert msg and "\n" not in msg, f"not one line: {msg!r}"
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"


# --- Python API ----------------------------------------------------------------------------
# (label, call, text the message must contain: the field, then the allowed range)
API_CASES = [
    ("K = 0", lambda: Params.from_rig(K=0.0), ("K:", "> 0")),
    ("K < 0", lambda: Params.paper(K=-1e9), ("K:", "> 0")),
    ("K < 0 via replace, at simulate", lambda: simulate(Params.paper().replace(K=-1.0)), ("K:", "> 0")),
    ("K NaN", lambda: Params.from_rig(K=NAN), ("K:", "finite")),
    ("K inf", lambda: Params.from_rig(K=INF), ("K:", "finite")),
    ("K a string", lambda: Params(K="stiff"), ("K:", "number")),
    ("mu < 0", lambda: Params.from_rig(mu=-1.0), ("mu:", ">= 0")),
    ("mu inf", lambda: Params.from_rig(mu=INF), ("mu:", "finite")),
    ("r0 < 0 (SI)", lambda: Params.from_rig(r0=-1e-5), ("r0:", "[0, 0.1] m")),
    ("clearance_mm < 0", lambda: Params.paper(clearance_mm=-0.07), ("clearance_mm:", "[0, 100] mm")),
    ("clearance_mm NaN", lambda: Params.paper(clearance_mm=NAN), ("clearance_mm:", "finite")),
    ("rpm = 0", lambda: Params.paper(rpm=0.0), ("rpm:", "(0, 100000]")),
    ("rpm < 0", lambda: Params.paper(rpm=-75.0), ("rpm:", "(0, 100000]")),
    ("rpm inf", lambda: Params.paper(rpm=INF), ("rpm:", "finite")),
    ("n out of range", lambda: Params.from_rig(n=5.0), ("n:", "[0, 3]")),
    ("mass 0", lambda: Params.from_rig(m3=0.0), ("m3:", "> 0 kg")),
    ("unknown parameter", lambda: Params.from_rig(stiffness=1e9), ("'stiffness'", "allowed:")),
    ("rpm and omega both", lambda: Params.from_rig(rpm=60.0, omega=6.0), ("omega:", "rpm or omega")),
    (
        "clearance_mm and r0 both",
        lambda: Params.paper(clearance_mm=0.07, r0=1e-4),
        ("r0:", "clearance_mm or r0"),
    ),
    ("cycles = 0", lambda: simulate(cycles=0), ("cycles:", ">= 1")),
    ("cycles < 0", lambda: simulate(cycles=-3), ("cycles:", ">= 1")),
    ("cycles not integer", lambda: simulate(cycles=2.5), ("cycles:", "integer")),
    ("samples = 1", lambda: simulate(samples=1), ("samples:", ">= 2")),
    ("params a dict", lambda: simulate({"K": 1e9}), ("params:", "tbsjax.Params")),
    ("scene a string", lambda: simulate(scene="ideal"), ("scene:", "tbsjax.Scene")),
    ("solver a string", lambda: simulate(solver="Tsit5"), ("solver:", "tbsjax.SolverConfig")),
    ("unknown solver", lambda: SolverConfig(name="RK45"), ("solver:", "Kvaerno5")),
    ("fixed-step solver", lambda: SolverConfig(name="Euler"), ("solver:", "adaptive", "Tsit5")),
    ("SDE solver", lambda: SolverConfig(name="SPaRK"), ("solver:", "adaptive")),
    ("rtol = 0", lambda: SolverConfig(rtol=0.0), ("rtol:", "[1e-14, 1]")),
    ("atol NaN", lambda: SolverConfig(atol=NAN), ("atol:", "[1e-16, 1]")),
    ("max_steps < 10", lambda: SolverConfig(max_steps=5), ("max_steps:", ">= 10")),
    ("dt0 inf", lambda: SolverConfig(dt0=INF), ("dt0:", "(0, 1) s")),
    ("pcoeff NaN", lambda: SolverConfig(pcoeff=NAN), ("pcoeff:", "[0, 2]")),
    ("newton unknown", lambda: SolverConfig(newton="broyden"), ("newton:", "'newton'")),
    ("kappa too large", lambda: SolverConfig(kappa=2.0), ("kappa:", "[1e-06, 1]")),
    ("max_iters 0", lambda: SolverConfig(max_iters=0), ("max_iters:", "[1, 50]")),
    ("unknown damping law", lambda: Scene(damping="viscous"), ("damping:", "'hunt_crossley'")),
    ("unknown friction", lambda: Scene(groove_friction="dry"), ("groove_friction:", "'coulomb'")),
    ("unknown joint", lambda: Scene(joint="rigid"), ("joint:", "'ideal'")),
    ("unknown drive", lambda: Scene(drive="servo"), ("drive:", "'motor'")),
    ("unknown observable", lambda: Scene(outputs=("alpha", "gamma")), ("outputs:", "'gamma'", "allowed:")),
    ("no observable", lambda: Scene(outputs=()), ("outputs:", "at least one")),
    ("gravity not a bool", lambda: Scene(gravity="yes"), ("gravity:", "true or false")),
    (
        "ideal joint + friction",
        lambda: Scene(joint="ideal", groove_friction="viscous"),
        ("groove_friction:", "'off'"),
    ),
    ("ideal joint + motor", lambda: Scene(joint="ideal", drive="motor"), ("drive:", "constant_speed")),
    (
        "ideal joint + contact output",
        lambda: Scene(joint="ideal", outputs=("Fy",)),
        ("outputs:", "clearance"),
    ),
    (
        "fixed sleeve + friction",
        lambda: Scene(groove_rotation=False, groove_friction="coulomb"),
        ("groove_friction:", "groove_rotation = true"),
    ),
    ("unknown scene key", lambda: Scene().replace(dampin="none"), ("'dampin'", "allowed:")),
]


@pytest.mark.parametrize("label,call,needles", API_CASES, ids=[c[0] for c in API_CASES])
def test_python_api_bad_input(label, call, needles):
    with pytest.raises(InputError) as info:
        call()
    _one_line_error(info.value, *needles)


def test_good_input_is_accepted():
    """The corpus is not vacuous: the nearest good values pass the same validators."""
    p = Params.paper(K=1e9, mu=0.0, clearance_mm=0.0, rpm=60.0)
    assert float(p.r0) == 0.0 and math.isclose(float(p.rpm), 60.0)
    assert float(Params.paper(r0=1e-4).r0) == 1e-4  # r0 alone is honoured (was silently 0.07 mm)
    SolverConfig(name="Tsit5", pcoeff=0.0, icoeff=1.0, dt0=1e-5)
    SolverConfig(name="Kvaerno5")
    Scene(joint="ideal", outputs=("Md",))
    tbsjax.solve.check_run_args(1, 2)


# --- the tbsjax command line ---------------------------------------------------------------


def _cli(argv, capsys):
    """Run `tbsjax ARGV` in-process; (exit status, stderr)."""
    try:
        rc = tbsjax_main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    return rc, capsys.readouterr().err


def _listing(d):
    return sorted(os.path.relpath(os.path.join(r, f), d) for r, ds, fs in os.walk(d) for f in fs + ds)


# (label, extra argv, text the error line must contain)
CLI_CASES = [
    ("K = 0", ["--K", "0"], ("K:", "> 0")),
    ("K < 0", ["--K=-1e9"], ("K:", "> 0")),
    ("K NaN", ["--K", "nan"], ("--K", "finite")),
    ("K not a number", ["--K", "stiff"], ("--K", "not a number")),
    ("mu < 0", ["--mu=-2"], ("mu:", ">= 0")),
    ("mu inf", ["--mu", "inf"], ("--mu", "finite")),
    ("clearance < 0", ["--clearance-mm=-0.07"], ("clearance_mm:", "[0, 100] mm")),
    ("rpm = 0", ["--rpm", "0"], ("rpm:", "(0, 100000]")),
    ("rpm < 0", ["--rpm=-75"], ("rpm:", "(0, 100000]")),
    ("cycles = 0", ["--cycles", "0"], ("cycles:", ">= 1")),
    ("cycles < 0", ["--cycles=-1"], ("cycles:", ">= 1")),
    ("cycles not integer", ["--cycles", "1.5"], ("--cycles", "int")),
    ("samples = 1", ["--samples", "1"], ("samples:", ">= 2")),
    ("unknown solver", ["--solver", "RK45"], ("solver:", "Kvaerno5")),
    ("fixed-step solver", ["--solver", "Euler"], ("solver:", "adaptive")),
    ("rtol = 0", ["--rtol", "0"], ("rtol:", "[1e-14, 1]")),
    ("max steps < 10", ["--max-steps", "5"], ("max_steps:", ">= 10")),
    ("damping exponent", ["--damping-exponent", "7"], ("n:", "[0, 3]")),
    ("unknown damping law", ["--damping", "viscous"], ("--damping", "'hunt_crossley'")),
    ("unknown observable", ["--outputs", "alpha,gamma"], ("outputs:", "'gamma'")),
    (
        "contradictory scene",
        ["--joint", "ideal", "--groove-friction", "viscous"],
        ("groove_friction:", "'off'"),
    ),
    ("flag the scene ignores", ["--damping", "hunt_crossley", "--mu", "1e7"], ("--mu", "not used")),
    ("missing scene file", ["--scene", "no_such_scene.toml"], ("--scene", "no such file")),
    ("output not .csv", ["--out", "{d}/run.txt"], ("--out", ".csv")),
    ("output is a directory", ["--out", "{d}/adir.csv"], ("--out", "is a directory")),
    ("sidecar name is a directory", ["--out", "{d}/taken.csv"], ("--out", "taken.json", "is a directory")),
    ("output parent is a file", ["--out", "{d}/afile.txt/run.csv"], ("--out", "is not a directory")),
]


@pytest.fixture
def outdir(tmp_path):
    (tmp_path / "adir.csv").mkdir()
    (tmp_path / "taken.json").mkdir()
    (tmp_path / "afile.txt").write_text("not a folder\n")
    return tmp_path


@pytest.mark.parametrize("label,argv,needles", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input(label, argv, needles, outdir, capsys, monkeypatch):
    # Any compile would mean validation came too late: make the solve itself a failure.
    monkeypatch.setattr(
        tbsjax.solve._simulate,
        "_compiled_solver",
        lambda *a, **k: pytest.fail("validation must precede the solve"),
    )
    before = _listing(outdir)
    argv = [a.replace("{d}", str(outdir)) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(outdir / "run.csv")]
    rc, err = _cli(["simulate", *argv], capsys)
    assert rc == 2
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(lines) == 1, err  # argparse also prints its usage lines above it
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"
    assert _listing(outdir) == before


def _stand_in_trace():
    """A Trace with the shape simulate() returns, without solving anything."""
    from tbsjax.solve import SolveStats, Trace

    n = 8
    t = np.linspace(0.0, 0.8, n, endpoint=False)
    scene = Scene()
    obs = {k: np.sin(t + i) for i, k in enumerate(scene.outputs)}
    stats = SolveStats("Kvaerno5", 1e-6, 1e-6, 100, 3, 0.0, 0.01, "successful")
    return Trace(t, obs, 1e-4, 0.1, stats, Params.paper(), scene, 1)


def test_cli_failure_after_the_solve_leaves_no_file(tmp_path, capsys, monkeypatch):
    """The disk fills while the PNG is written (after CSV and JSON temporaries exist):
    exit 2 with one line, and neither outputs nor temporaries remain."""
    monkeypatch.setattr(tbsjax.solve._simulate, "simulate", lambda *a, **k: _stand_in_trace())
    from tbsjax.io import _plots as plots

    def full_disk(trace, path, **kw):
        open(path, "wb").write(b"\x89PNG partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "plot_trace", full_disk)
    (tmp_path / "keep.txt").write_text("unrelated\n")
    before = _listing(tmp_path)
    rc, err = _cli(["simulate", "--out", str(tmp_path / "run.csv")], capsys)
    assert rc == 2 and "Traceback" not in err
    assert err.strip().splitlines() == [
        f"tbsjax: error: --out: cannot write '{tmp_path / 'run.csv'}': No space left on device"
    ]
    assert _listing(tmp_path) == before


def test_cli_stand_in_trace_is_written(tmp_path, capsys, monkeypatch):
    """Control for the test above: the same stand-in, a healthy disk, three files."""
    monkeypatch.setattr(tbsjax.solve._simulate, "simulate", lambda *a, **k: _stand_in_trace())
    rc, err = _cli(["simulate", "--no-plot", "--out", str(tmp_path / "run.csv")], capsys)
    assert rc == 0, err
    assert _listing(tmp_path) == ["run.csv", "run.json"]
    side = json.loads((tmp_path / "run.json").read_text())
    assert side["rpm"] == pytest.approx(75.0) and side["samples"] == 8


# --- trace files (identify.records.read_trace) ---------------------------------------------


@pytest.fixture(scope="module")
def traces():
    """tbsjax.identify.records (a broken import fails these tests, it does not skip them)."""
    import tbsjax.identify.records as traces

    return traces


HEADER = ["t_s", "theta1_rad", "alpha_rad", "y3_ddot_m_s2", "Md_Nm"]
N_ROWS = 20
RPM = 75.0


def _good_rows():
    t = np.arange(N_ROWS) * 1e-3
    th = RPM * tbsjax.RPM * t
    return [
        [f"{a:.9g}" for a in row] for row in zip(t, th, 1e-4 * np.sin(th), 0.5 * np.cos(th), 0.1 + 0.01 * th)
    ]


def _write(dir_, header=HEADER, rows=None, sidecar=None, text=None, name="rig.csv"):
    path = dir_ / name
    if text is None:
        rows = _good_rows() if rows is None else rows
        text = "\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n"
    path.write_text(text)
    # a run-up (sidecar `start`): 20 ms is shorter than a cycle, which only a run-up may be
    side = {"clearance_mm": 0.07, "rpm": RPM, "start": "known"} if sidecar is None else sidecar
    if side != "absent":
        path.with_suffix(".json").write_text(side if isinstance(side, str) else json.dumps(side))
    return path


def _with(rows, i, j, value):
    rows = [list(r) for r in rows]
    rows[i][j] = value
    return rows


def _rows_time(fn):
    rows = _good_rows()
    t = [float(r[0]) for r in rows]
    fn(t)
    return [[f"{x:.9g}"] + r[1:] for x, r in zip(t, rows)]


def _swap(t):
    t[5], t[6] = t[6], t[5]


def _dup(t):
    t[7] = t[6]


def _uneven(t):
    t[10] += 3e-4


# (label, keyword arguments of _write, texts the message must contain)
CSV_CASES = [
    ("empty file", dict(text=""), ("rig.csv", "empty")),
    ("header only", dict(text=",".join(HEADER) + "\n"), ("rig.csv", "data rows")),
    (
        "missing column",
        dict(header=HEADER[:1] + HEADER[2:], rows=[r[:1] + r[2:] for r in _good_rows()]),
        ("rig.csv", "row 1", "'theta1_rad'"),
    ),
    (
        "no measured channel",
        dict(header=HEADER[:2], rows=[r[:2] for r in _good_rows()]),
        ("rig.csv", "row 1", "no measured channel", "alpha_rad"),
    ),
    (
        "wrong unit in header",
        dict(header=["t_s", "theta1_rad", "alpha_deg", "y3_ddot_m_s2", "Md_Nm"]),
        ("rig.csv", "row 1", "'alpha_deg'", "'alpha_rad'"),
    ),
    (
        "duplicated column",
        dict(header=HEADER + ["Md_Nm"], rows=[r + [r[-1]] for r in _good_rows()]),
        ("rig.csv", "row 1", "duplicated"),
    ),
    ("NaN time", dict(rows=_with(_good_rows(), 3, 0, "nan")), ("rig.csv", "row 5", "'t_s'", "finite")),
    (
        "empty crank angle",
        dict(rows=_with(_good_rows(), 3, 1, "")),
        ("rig.csv", "row 5", "'theta1_rad'", "number"),
    ),
    (
        "channel all NaN",
        dict(rows=[r[:3] + ["nan"] + r[4:] for r in _good_rows()]),
        ("rig.csv", "rows 2-21", "'y3_ddot_m_s2'", "NaN"),
    ),
    ("inf cell", dict(rows=_with(_good_rows(), 4, 4, "inf")), ("rig.csv", "row 6", "'Md_Nm'", "finite")),
    ("text cell", dict(rows=_with(_good_rows(), 2, 3, "n/a")), ("rig.csv", "row 4", "'y3_ddot_m_s2'")),
    (
        "short row",
        dict(rows=_good_rows()[:5] + [_good_rows()[5][:3]] + _good_rows()[6:]),
        ("rig.csv", "row 7", "cells"),
    ),
    ("time not increasing", dict(rows=_rows_time(_swap)), ("rig.csv", "'t_s'", "increasing")),
    ("duplicated time", dict(rows=_rows_time(_dup)), ("rig.csv", "row 9", "'t_s'", "duplicated")),
    ("uneven sampling", dict(rows=_rows_time(_uneven)), ("rig.csv", "'t_s'", "sampling")),
    ("sidecar missing", dict(sidecar="absent"), ("rig.json", "clearance_mm")),
    ("sidecar not JSON", dict(sidecar="{clearance_mm: 0.07"), ("rig.json", "JSON")),
    ("sidecar without rpm", dict(sidecar={"clearance_mm": 0.07, "start": "known"}), ("rig.json", "'rpm'")),
    (
        "sidecar clearance a string",
        dict(sidecar={"clearance_mm": "0.07", "rpm": RPM, "start": "known"}),
        ("rig.json", "'clearance_mm'", "number"),
    ),
    (
        "sidecar rpm != CSV's crank speed",
        dict(sidecar={"clearance_mm": 0.07, "rpm": 429.0, "start": "known"}),
        ("rig.json", "'rpm'", "'theta1_rad'"),
    ),
    (
        "sidecar samples != CSV rows",
        dict(sidecar={"clearance_mm": 0.07, "rpm": RPM, "start": "known", "samples": 21}),
        ("rig.json", "'samples'", "20"),
    ),
    (
        "sidecar sample rate != CSV's",
        dict(sidecar={"clearance_mm": 0.07, "rpm": RPM, "start": "known", "sample_rate_hz": 500.0}),
        ("rig.json", "'sample_rate_hz'", "'t_s'"),
    ),
    (
        "quasi-steady record shorter than a cycle",
        dict(sidecar={"clearance_mm": 0.07, "rpm": RPM}),
        ("rig.csv", "row 21", "'t_s'", "too short", "0.025 crank cycles"),
    ),
]


def test_good_trace_is_read(traces, tmp_path):
    """Control: the unmutated file of the corpus reads, with its numbers intact."""
    tr = traces.read_trace(_write(tmp_path))
    assert tr.n == N_ROWS and tr.rpm == RPM and tr.clearance_mm == 0.07
    assert tr.t[1] == pytest.approx(1e-3)


@pytest.mark.parametrize("label,kw,needles", CSV_CASES, ids=[c[0] for c in CSV_CASES])
def test_trace_bad_input(traces, label, kw, needles, tmp_path):
    path = _write(tmp_path, **kw)
    with pytest.raises(traces.TraceError) as info:
        traces.read_trace(path)
    assert isinstance(info.value, InputError)
    _one_line_error(info.value, *needles)


def _identify_main():
    import tbsjax.identify.cli as cli

    return cli.main


@pytest.mark.parametrize(
    "label,kw,needles", CSV_CASES[:4] + CSV_CASES[-3:], ids=[c[0] for c in CSV_CASES[:4] + CSV_CASES[-3:]]
)
def test_identify_fit_bad_trace(label, kw, needles, tmp_path, capsys):
    """`identify fit BAD.csv --json out.json`: exit 2, one error line, no result file."""
    main = _identify_main()
    path = _write(tmp_path, **kw)
    before = _listing(tmp_path)
    try:
        rc = main(["fit", str(path), "--json", str(tmp_path / "result.json")])
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0]
    assert _listing(tmp_path) == before
