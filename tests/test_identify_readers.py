"""Records in the rig's own formats (identify.records' readers): each written here by its
format's own library (npTDMS, asammdf, scipy.io, h5py; no binary fixtures), read back and
compared with the shipped CSV they were made from; the readers' errors; `identify inspect`.

No ODE solves here. The must-show fit (`identify fit a.tdms b.mat c.mf4` against the CSVs,
docs/identify.md) is not run by the suite; this file writes its inputs:

    python tests/test_identify_readers.py OUTDIR   # OUTDIR/a.tdms, b.mat, c.mf4 (+ .json)
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1] / "data"
STEMS = ("qs_070um_075rpm", "qs_070um_183rpm", "qs_070um_300rpm")
G0 = 9.80665  # standard gravity, m/s^2
MDF_CLOCK_S = 12.5  # the logger clock's first sample


def _columns(stem):
    """The shipped CSV's columns (full precision) and its sidecar."""
    header = (DATA / f"{stem}.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(DATA / f"{stem}.csv", delimiter=",", skiprows=1)
    side = json.loads((DATA / f"{stem}.json").read_text())
    return {h: data[:, j] for j, h in enumerate(header)}, side


def _sidecar(path, side, channels, **extra):
    path.with_suffix(".json").write_text(json.dumps({**side, **extra, "channels": channels}, indent=1))


def write_tdms(stem, path):
    """A LabVIEW-style TDMS: waveform channels (wf_increment, no time channel), degrees,
    mrad, g."""
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    col, side = _columns(stem)
    t = col["t_s"]
    wf = {"wf_increment": (t[-1] - t[0]) / (len(t) - 1), "wf_start_offset": t[0], "wf_samples": len(t)}
    chans = [
        ("Crank angle", np.rad2deg(col["theta1_rad"]), "deg"),
        ("Rod angle", col["alpha_rad"] * 1e3, "mrad"),
        ("Slider accel", col["y3_ddot_m_s2"] / G0, "g"),
        ("Drive torque", col["Md_Nm"], "N*m"),
    ]
    with TdmsWriter(str(path)) as w:
        w.write_segment(
            [RootObject({"name": stem}), GroupObject("Rig", {})]
            + [ChannelObject("Rig", n, x, properties={**wf, "unit_string": u}) for n, x, u in chans]
        )
    _sidecar(
        path,
        side,
        {
            "theta1": {"name": "Crank angle", "unit": "deg"},
            "alpha": {"name": "Rod angle", "unit": "mrad"},
            "y3_ddot": {"name": "Slider accel", "unit": "standard_gravity"},
            "Md": {"name": "Drive torque", "unit": "N*m"},
        },
        group="Rig",
    )


def write_mat(stem, path):
    """A MATLAB v5 .mat (scipy.io.savemat): (1, N) row vectors, time in ms."""
    import scipy.io

    col, side = _columns(stem)
    scipy.io.savemat(
        str(path),
        {
            "time_ms": (col["t_s"] * 1e3)[None, :],
            "crank": col["theta1_rad"][None, :],
            "rod_mrad": (col["alpha_rad"] * 1e3)[None, :],
            "accel": col["y3_ddot_m_s2"][:, None],
            "torque": col["Md_Nm"][None, :],
        },
        format="5",
    )
    _sidecar(
        path,
        side,
        {
            "t": {"name": "time_ms", "unit": "ms"},
            "theta1": {"name": "crank", "unit": "rad"},
            "alpha": {"name": "rod_mrad", "unit": "mrad"},
            "y3_ddot": {"name": "accel", "unit": "m/s^2"},
            "Md": {"name": "torque", "unit": "N*m"},
        },
    )


def write_mf4(stem, path):
    """An ASAM MDF 4.10 (asammdf): one channel group, its master the logger's clock from
    12.5 s; the units are the file's own (the sidecar gives names only)."""
    from asammdf import MDF, Signal

    col, side = _columns(stem)
    t = col["t_s"] - col["t_s"][0] + MDF_CLOCK_S
    sigs = [
        Signal(np.rad2deg(col["theta1_rad"]), t, name="CrankAngle", unit="deg"),
        Signal(col["alpha_rad"] * 1e3, t, name="RodAngle", unit="mrad"),
        Signal(col["y3_ddot_m_s2"], t, name="SliderAccel", unit="m/s^2"),
        Signal(col["Md_Nm"], t, name="DriveTorque", unit="N*m"),
    ]
    mdf = MDF(version="4.10")
    mdf.append(sigs, comment=stem)
    mdf.save(str(path), overwrite=True)
    mdf.close()
    _sidecar(
        path,
        side,
        {"theta1": "CrankAngle", "alpha": "RodAngle", "y3_ddot": "SliderAccel", "Md": "DriveTorque"},
    )


def _h5(stem, path, *, matlab):
    """HDF5 through h5py: datasets in a group; MATLAB v7.3 style with its 512-byte header
    and (N, 1) datasets (MATLAB's column-major (1, N))."""
    import h5py

    col, side = _columns(stem)
    shape = (lambda x: x[:, None]) if matlab else (lambda x: x)
    with h5py.File(path, "w", userblock_size=512 if matlab else 0) as f:
        g = f.create_group("run1/signals")
        for name, x, unit in (
            ("time", col["t_s"] * 1e3, "ms"),
            ("crank", col["theta1_rad"], "rad"),
            ("rod", col["alpha_rad"], "rad"),
            ("accel", col["y3_ddot_m_s2"] / G0, "standard_gravity"),
            ("torque", col["Md_Nm"] * 1e3, "mN*m"),
        ):
            ds = g.create_dataset(name, data=shape(x))
            if not matlab:
                ds.attrs["units"] = unit
    if matlab:
        with open(path, "r+b") as fh:
            fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, written by h5py for a test".ljust(116))
    units = {} if not matlab else {"t": "ms", "theta1": "rad", "alpha": "rad"}
    chans = {"t": "time", "theta1": "crank", "alpha": "rod", "y3_ddot": "accel", "Md": "torque"}
    block = {o: {"name": n, **({"unit": units[o]} if o in units else {})} for o, n in chans.items()}
    if matlab:
        block["y3_ddot"]["unit"] = "standard_gravity"
        block["Md"]["unit"] = "mN*m"
    _sidecar(path, side, block, group="run1/signals")


def write_mat73(stem, path):
    """A MATLAB v7.3 .mat (HDF5 with MATLAB's header), its struct a group."""
    _h5(stem, path, matlab=True)


def write_hdf5(stem, path):
    """An HDF5 file, datasets under run1/signals with ``units`` attributes."""
    _h5(stem, path, matlab=False)


def write_table(stem, path):
    """A CSV (or TSV) with a rig's headers (``Time [ms]``): units from the headers."""
    col, side = _columns(stem)
    sep = "\t" if path.suffix == ".tsv" else ","
    head = [
        "Time [ms]",
        "Crank angle [deg]",
        "Rod angle [mrad]",
        "Slider accel (m/s^2)",
        "Drive torque [N*m]",
        "Note",
    ]
    xs = [
        col["t_s"] * 1e3,
        np.rad2deg(col["theta1_rad"]),
        col["alpha_rad"] * 1e3,
        col["y3_ddot_m_s2"],
        col["Md_Nm"],
    ]
    rows = [sep.join([*(repr(float(x[k])) for x in xs), "ok"]) for k in range(len(xs[0]))]
    path.write_text(sep.join(head) + "\n" + "\n".join(rows) + "\n")
    _sidecar(
        path,
        side,
        {
            "t": "Time [ms]",
            "theta1": "Crank angle [deg]",
            "alpha": "Rod angle [mrad]",
            "y3_ddot": "Slider accel (m/s^2)",
            "Md": "Drive torque [N*m]",
        },
    )


WRITERS = {
    ".tdms": write_tdms,
    ".mat": write_mat,
    ".mf4": write_mf4,
    ".h5": write_hdf5,
    "v7.3.mat": write_mat73,
    ".csv": write_table,
    ".tsv": write_table,
}
FORMAT = {
    ".tdms": "TDMS",
    ".mat": "MATLAB v5",
    ".mf4": "MDF 4.10",
    ".h5": "HDF5",
    "v7.3.mat": "MATLAB v7.3",
    ".csv": "CSV",
    ".tsv": "TSV",
}


def _write(kind, stem, folder):
    """Write `stem` in format `kind` into `folder`; returns the file."""
    suffix = ".mat" if kind == "v7.3.mat" else kind
    path = Path(folder) / f"{stem}_{kind.replace('.', '')}{suffix}"
    WRITERS[kind](stem, path)
    return path


@pytest.fixture(scope="module")
def csv_traces():
    from tbsjax.identify.records import read_trace

    return {s: read_trace(DATA / f"{s}.csv") for s in STEMS}


@pytest.mark.parametrize("kind", list(WRITERS))
def test_each_format_reads_as_the_csv_it_was_written_from(tmp_path, csv_traces, kind):
    from tbsjax.identify.records import read_trace

    for stem in STEMS:
        ref = csv_traces[stem]
        tr = read_trace(_write(kind, stem, tmp_path))
        assert tr.source["format"] == FORMAT[kind]
        t, t_ref = tr.t, ref.t
        if kind == ".mf4":  # the logger's clock: kept, as the CSV's t_s keeps the rig's
            assert tr.t[0] == MDF_CLOCK_S
            t, t_ref = t - t[0], t_ref - t_ref[0]
        np.testing.assert_allclose(t, t_ref, rtol=1e-12, atol=1e-12 * abs(t_ref).max())
        np.testing.assert_allclose(tr.theta1, ref.theta1, rtol=1e-12, atol=0)
        assert set(tr.channels) == set(ref.channels) == {"alpha", "y3_ddot", "Md"}
        for c in ref.channels:
            np.testing.assert_allclose(tr.channels[c], ref.channels[c], rtol=1e-12, atol=0)
        assert (tr.clearance_mm, tr.rpm, tr.kind) == (ref.clearance_mm, ref.rpm, ref.kind)
        assert tr.noise_std == ref.noise_std and tr.truth == ref.truth
        assert tr.chain == ref.chain
        assert tr.encoder_slips == ref.encoder_slips and tr.gaps == ref.gaps
        assert tr.encoder_counts == ref.encoder_counts
        assert {k: v for k, v in tr.sidecar.items() if k not in ("channels", "group")} == ref.sidecar


def test_the_sources_name_channels_units_and_time(tmp_path):
    from tbsjax.identify.records import read_trace

    tr = read_trace(_write(".tdms", STEMS[0], tmp_path))
    ch = tr.source["channels"]
    assert ch["theta1"]["unit"] == "deg" and ch["theta1"]["factor"] == pytest.approx(np.pi / 180, rel=1e-15)
    assert ch["y3_ddot"]["unit"] == "standard_gravity" and ch["y3_ddot"]["file_unit"] == "g"
    assert ch["y3_ddot"]["factor"] == G0
    assert "wf_increment" in tr.source["time"]
    mdf = read_trace(_write(".mf4", STEMS[0], tmp_path))
    assert mdf.source["channels"]["alpha"]["unit"] == "mrad"  # the file's own unit
    assert "master channel" in mdf.source["time"]
    ours = read_trace(DATA / f"{STEMS[0]}.csv")
    assert ours.source["format"] == "CSV" and ours.source["channels"]["alpha"]["name"] == "alpha_rad"


# --- a logger's CSV in its own dialect ---------------------------------------------------

#: the metadata lines a logger writes above its header (one with a comma and a name in it)
PREAMBLE = ["Logger: DAQ-9000 (firmware 2.1)", "Comment: TBS rig, theta1_rad from the encoder, 1 kHz", ""]
GERMAN_PREAMBLE = ["Messung;Prüfstand TBS", "Datum;01.03.2026;10:00", "Abtastrate;1000,0;Hz", "Bediener;rig"]
UNITS = ["s", "rad", "rad", "m/s^2", "N*m"]


def write_dialect(stem, path, dialect):
    """The shipped CSV rewritten cell for cell (the same digits) as a logger writes it:
    "preamble" (metadata lines above the header), "german" (a German locale's: metadata,
    ';' between fields, decimal commas), "tab_units" (tab-separated, a units line under the
    header); the sidecar copied."""
    lines = (DATA / f"{stem}.csv").read_text().splitlines()
    rows = [ln.split(",") for ln in lines]
    if dialect == "preamble":
        out = PREAMBLE + lines
    elif dialect == "german":
        out = (
            GERMAN_PREAMBLE
            + [";".join(rows[0])]
            + [";".join(c.replace(".", ",") for c in r) for r in rows[1:]]
        )
    elif dialect == "tab_units":
        out = ["\t".join(rows[0]), "\t".join(UNITS)] + ["\t".join(r) for r in rows[1:]]
    else:
        raise ValueError(dialect)
    path.write_text("\r\n".join(out) + "\r\n", encoding="utf-8")
    path.with_suffix(".json").write_text((DATA / f"{stem}.json").read_text())
    return path


DIALECTS = {
    "preamble": "','-separated, decimal '.', header on line 4 (3 lines above it skipped)",
    "german": "';'-separated, decimal ',', header on line 5 (4 lines above it skipped)",
    "tab_units": "tab-separated, decimal '.', header on line 1, a units line under it",
}


def _same_record(tr, ref):
    np.testing.assert_allclose(tr.t, ref.t, rtol=1e-12, atol=0)
    np.testing.assert_allclose(tr.theta1, ref.theta1, rtol=1e-12, atol=0)
    assert set(tr.channels) == set(ref.channels) == {"alpha", "y3_ddot", "Md"}
    for c in ref.channels:
        np.testing.assert_allclose(tr.channels[c], ref.channels[c], rtol=1e-12, atol=0)
    assert (tr.clearance_mm, tr.rpm, tr.kind, tr.noise_std, tr.chain) == (
        ref.clearance_mm,
        ref.rpm,
        ref.kind,
        ref.noise_std,
        ref.chain,
    )
    assert tr.encoder_slips == ref.encoder_slips and tr.gaps == ref.gaps


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_a_loggers_csv_reads_as_ours_and_inspect_names_its_dialect(tmp_path, csv_traces, capsys, dialect):
    from tbsjax.identify.cli import main
    from tbsjax.identify.records import read_trace

    for stem in STEMS:
        path = write_dialect(stem, tmp_path / f"{stem}_{dialect}.csv", dialect)
        tr = read_trace(path)
        _same_record(tr, csv_traces[stem])
        assert tr.source["format"] == "CSV" and tr.source["dialect"]["words"] == DIALECTS[dialect]
        assert tr.source["dialect"]["stated"] == []
    assert main(["inspect", str(path), "--json", str(tmp_path / "i.json")]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == f"{path}  (CSV: {DIALECTS[dialect]}; time: column 't_s')"
    described = json.loads((tmp_path / "i.json").read_text())["records"][0]["dialect"]
    assert described["delimiter"] == {"preamble": ",", "german": ";", "tab_units": "\t"}[dialect]
    assert described["decimal"] == ("," if dialect == "german" else ".")


def test_a_loggers_csv_with_its_own_names_and_a_units_line(tmp_path, csv_traces):
    """A rig's CSV (a channels block names its columns) in a German locale, with a units
    line: the units come from that line (α in mrad here), the numbers from decimal commas."""
    from tbsjax.identify.records import read_trace

    stem = STEMS[0]
    col, side = _columns(stem)
    names = ["Zeit", "Kurbelwinkel", "Stangenwinkel", "Beschleunigung", "Moment"]
    values = [col["t_s"], col["theta1_rad"], 1e3 * col["alpha_rad"], col["y3_ddot_m_s2"], col["Md_Nm"]]
    lines = GERMAN_PREAMBLE + [";".join(names), ";".join(["s", "rad", "mrad", "m/s^2", "N*m"])]
    lines += [";".join(repr(float(v[k])).replace(".", ",") for v in values) for k in range(len(col["t_s"]))]
    path = tmp_path / "logger.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    channels = {o: {"name": n} for o, n in zip(("t", "theta1", "alpha", "y3_ddot", "Md"), names)}
    _sidecar(path, side, channels)
    tr = read_trace(path)
    _same_record(tr, csv_traces[stem])
    assert (
        tr.source["channels"]["alpha"]["unit"] == "mrad" and tr.source["channels"]["alpha"]["factor"] == 1e-3
    )
    assert tr.source["dialect"]["words"] == (
        "';'-separated, decimal ',', header on line 5 (4 lines above it skipped), a units line under it"
    )


def test_the_sidecar_states_the_dialect_and_a_bad_block_is_one_line(tmp_path, csv_traces, capsys):
    from tbsjax.identify.records import read_trace

    stem = STEMS[1]
    path = write_dialect(stem, tmp_path / "german.csv", "german")
    side = json.loads(path.with_suffix(".json").read_text())
    block = {"delimiter": ";", "decimal": ",", "header_row": 5, "units_row": False}
    path.with_suffix(".json").write_text(json.dumps({**side, "csv": block}))
    tr = read_trace(path)
    _same_record(tr, csv_traces[stem])
    assert tr.source["dialect"]["stated"] == list(block)
    assert tr.source["dialect"]["words"].endswith("(sidecar csv: delimiter, decimal, header_row, units_row)")
    # a bad cell is named by its file line (the header is line 5)
    lines = path.read_text().splitlines()
    lines[5 + 9] = ";".join(lines[5 + 9].split(";")[:4] + ["abc"])
    path.write_text("\n".join(lines) + "\n")
    _refused(tmp_path, capsys, path, "german.csv", "row 15", "'Md_Nm'", "not a number: 'abc'")
    for bad, needle in (
        ({"delimiter": ";;"}, "key 'csv.delimiter': must be one character"),
        ({"sep": ";"}, "key 'csv.sep': unknown (known: delimiter, decimal, header_row, units_row)"),
        ({"header_row": 0}, "key 'csv.header_row': must be the file line"),
        ({"decimal": ","}, "key 'csv.decimal': ',' is also the delimiter"),
        (
            {"header_row": 99999},
            "line 99999, the header by its sidecar's csv.header_row, is past the file's end",
        ),
    ):
        csv_block = {**bad, "delimiter": ","} if bad == {"decimal": ","} else bad
        path.with_suffix(".json").write_text(json.dumps({**side, "csv": csv_block}))
        _refused(tmp_path, capsys, path, needle)


def test_the_fit_table_names_a_record_only_where_it_was_not_our_csv(tmp_path, csv_traces):
    """Our CSV as tbsjax writes it gets no source line in `identify fit`'s table (the
    README's table has none); a logger's CSV gets one with its dialect, a rig's file too."""
    from tbsjax.identify.analysis import table
    from tbsjax.identify.records import read_trace

    ours = csv_traces[STEMS[0]]
    german = read_trace(write_dialect(STEMS[0], tmp_path / "german.csv", "german"))
    tdms = read_trace(_write(".tdms", STEMS[0], tmp_path))
    est = {"estimate": 2e9, "ci95": [1.9e9, 2.1e9], "identifiable": True}
    out = {"K": est, "mu": est, "correlation_lnK_lnmu": 0.0, "loss": 1.0, "chi2_reduced": 1.0}
    out |= {"n_residuals": 10, "iterations": 1, "seconds": 1.0}
    out["traces"] = [
        {"file": str(t.path), "format": t.source["format"], "source": t.source} for t in (ours, german, tdms)
    ]
    lines = [ln for ln in table(out).splitlines() if ln.startswith("record ")]
    assert [ln.split(" (")[0] for ln in lines] == [f"record {german.path}", f"record {tdms.path}"]
    assert lines[0].startswith(f"record {german.path} (CSV: {DIALECTS['german']}): t 't_s' [s], ")
    assert lines[1].startswith(f"record {tdms.path} (TDMS): ")


# --- errors: one line, and the command line exits 2 writing nothing --------------------


def _refused(tmp_path, capsys, path, *patterns):
    """read_trace's message has every pattern; `identify fit` and `identify inspect` exit 2
    with that one line and write nothing."""
    from tbsjax.identify.cli import main
    from tbsjax.identify.records import TraceError, read_trace

    with pytest.raises(TraceError) as exc:
        read_trace(path)
    msg = str(exc.value)
    assert "\n" not in msg
    for p in patterns:
        assert p in msg, (p, msg)
    before = sorted(tmp_path.iterdir())
    for argv in (["fit", str(path), "--json", str(tmp_path / "r.json"), "--quiet"], ["inspect", str(path)]):
        assert main([*argv, "--plot", str(tmp_path / "p.png")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"identify: error: {msg}"]
    assert sorted(tmp_path.iterdir()) == before
    return msg


def _edit_sidecar(path, fn):
    js = path.with_suffix(".json")
    side = json.loads(js.read_text())
    fn(side)
    js.write_text(json.dumps(side))


def test_g_for_an_acceleration_is_the_gram_and_refused(tmp_path, capsys):
    path = _write(".tdms", STEMS[2], tmp_path)
    _edit_sidecar(path, lambda s: s["channels"]["y3_ddot"].update(unit="g"))
    msg = _refused(
        tmp_path, capsys, path, "channels.y3_ddot.unit", "'g' is the gram", "standard_gravity", "g_0"
    )
    assert path.name.replace(".tdms", ".json") in msg


def test_the_files_own_unit_g_is_refused_too(tmp_path, capsys):
    path = _write(".tdms", STEMS[2], tmp_path)
    _edit_sidecar(path, lambda s: s["channels"]["y3_ddot"].pop("unit"))  # the file says "g"
    _refused(tmp_path, capsys, path, "'Rig/Slider accel' (its unit in the file)", "gram", "standard_gravity")


@pytest.mark.parametrize(
    "obs, unit, patterns",
    [
        ("theta1", "ticks", ("unknown unit 'ticks' for theta1", "an angle")),
        ("alpha", "m", ("unit 'm' is [length], but alpha is an angle",)),
        ("Md", "N", ("unit 'N' is [mass] * [length] / [time] ** 2, but Md is a torque",)),
        ("Md", "Nm", ("to pint 'Nm' is not the newton metre: write 'N*m'",)),
        ("alpha", "percent", ("unit 'percent' is dimensionless, but alpha is an angle",)),
    ],
)
def test_unknown_or_wrong_dimension_unit(tmp_path, capsys, obs, unit, patterns):
    path = _write(".tdms", STEMS[2], tmp_path)
    _edit_sidecar(path, lambda s: s["channels"][obs].update(unit=unit))
    _refused(tmp_path, capsys, path, f"channels.{obs}.unit", *patterns)


def test_missing_channel_lists_the_names_the_file_has(tmp_path, capsys):
    path = _write(".tdms", STEMS[2], tmp_path)
    _edit_sidecar(path, lambda s: s["channels"]["alpha"].update(name="Rod angel"))
    _refused(
        tmp_path,
        capsys,
        path,
        "no channel 'Rod angel' in group 'Rig' (alpha); the file has: 'Rig/Crank angle', 'Rig/Rod angle'",
    )
    mat = _write(".mat", STEMS[2], tmp_path)
    _edit_sidecar(mat, lambda s: s["channels"]["Md"].update(name="Torque"))
    _refused(tmp_path, capsys, mat, "no channel 'Torque' (Md); the file has: 'time_ms', 'crank', 'rod_mrad'")
    h5 = _write(".h5", STEMS[2], tmp_path)
    _edit_sidecar(h5, lambda s: s.update(group="run1"))
    _refused(tmp_path, capsys, h5, "no channel 'time' in group 'run1' (t)", "'run1/signals/time'")


def _tdms(path, channels):
    """A TDMS of (name, values, properties) channels in group Rig, and its sidecar."""
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    with TdmsWriter(str(path)) as w:
        w.write_segment(
            [RootObject({}), GroupObject("Rig", {})]
            + [ChannelObject("Rig", n, x, properties=p) for n, x, p in channels]
        )
    side = {"clearance_mm": 0.07, "rpm": 75.0, "channels": {"theta1": {"name": "A", "unit": "rad"}}}
    side["channels"]["alpha"] = {"name": "B", "unit": "rad"}
    path.with_suffix(".json").write_text(json.dumps(side))
    return path


def test_channels_of_different_lengths_or_clocks(tmp_path, capsys):
    n = 1000
    th = 75 * 2 * np.pi / 60 * np.arange(n) * 1e-3
    wf = {"wf_increment": 1e-3, "wf_start_offset": 0.0}
    path = _tdms(tmp_path / "len.tdms", [("A", th, wf), ("B", np.zeros(n - 3), wf)])
    _refused(
        tmp_path,
        capsys,
        path,
        "channels of different lengths: 'Rig/A' (theta1) 1000 samples, 'Rig/B' (alpha) 997 samples",
    )
    path = _tdms(tmp_path / "clock.tdms", [("A", th, wf), ("B", np.zeros(n), {**wf, "wf_increment": 2e-3})])
    _refused(
        tmp_path,
        capsys,
        path,
        "channels on different clocks: 'Rig/A' (theta1) 1000 samples from 0 s every 0.001 s",
    )
    path = _tdms(tmp_path / "notime.tdms", [("A", th, {}), ("B", np.zeros(n), {})])
    _refused(tmp_path, capsys, path, "no time: map 't' in the channels block of notime.json")


def test_a_missing_library_names_the_extra(tmp_path, capsys, monkeypatch):
    paths = {k: _write(k, STEMS[2], tmp_path) for k in (".tdms", ".mf4", ".h5", ".mat")}
    for kind, module in ((".tdms", "nptdms"), (".mf4", "asammdf"), (".h5", "h5py"), (".mat", "scipy.io")):
        with monkeypatch.context() as m:
            m.setitem(sys.modules, module, None)  # import raises ImportError
            _refused(
                tmp_path, capsys, paths[kind], f"needs {module.split('.')[0]}", 'pip install "tbsjax[rig]"'
            )
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "pint", None)
        _refused(tmp_path, capsys, paths[".tdms"], "needs pint", 'pip install "tbsjax[rig]"')


def test_sidecar_channel_block_errors(tmp_path, capsys):
    path = _write(".tdms", STEMS[2], tmp_path)
    _edit_sidecar(path, lambda s: s["channels"].update(beta={"name": "x"}))
    _refused(
        tmp_path,
        capsys,
        path,
        "key 'channels.beta': not an observable (one of t, theta1, alpha, y3_ddot, Md)",
    )
    _edit_sidecar(path, lambda s: (s["channels"].pop("beta"), s["channels"].pop("theta1")))
    _refused(tmp_path, capsys, path, "key 'channels': needs 'theta1'")


def test_nan_is_a_masked_sample_and_inf_an_error(tmp_path, capsys):
    from tbsjax.identify.records import read_trace

    col, side = _columns(STEMS[2])
    n = len(col["t_s"])
    alpha = col["alpha_rad"].copy()
    alpha[100] = np.nan
    wf = {"wf_increment": 1e-3, "wf_start_offset": col["t_s"][0]}
    path = _tdms(tmp_path / "nan.tdms", [("A", col["theta1_rad"], wf), ("B", alpha, wf)])
    _edit_sidecar(path, lambda s: s.update(clearance_mm=0.07, rpm=side["rpm"]))
    tr = read_trace(path)
    assert (
        tr.n == n and np.isnan(tr.channels["alpha"][100]) and np.isfinite(tr.channels["alpha"]).sum() == n - 1
    )
    alpha[100] = np.inf
    path = _tdms(tmp_path / "inf.tdms", [("A", col["theta1_rad"], wf), ("B", alpha, wf)])
    _edit_sidecar(path, lambda s: s.update(rpm=side["rpm"]))
    _refused(tmp_path, capsys, path, "sample 100, channel 'Rig/B' (alpha): must be finite, got inf")


def test_shared_checks_name_the_channel_and_sample(tmp_path, capsys):
    # the checks every reader shares, in the rig file's words
    path = _write(".mat", STEMS[2], tmp_path)
    _edit_sidecar(path, lambda s: s.update(rpm=150.0))
    _refused(tmp_path, capsys, path, "samples 0-399, channel 'crank' (theta1): crank speed 300 rpm")


# --- identify inspect -------------------------------------------------------------------


def test_inspect_table_json_and_plot(tmp_path, capsys):
    from tbsjax.identify.cli import main

    csv = DATA / f"{STEMS[0]}.csv"
    tdms = _write(".tdms", STEMS[0], tmp_path)
    mf4 = _write(".mf4", STEMS[0], tmp_path)
    out, png = tmp_path / "inspect.json", tmp_path / "raw.png"
    assert main(["inspect", str(csv), str(tdms), str(mf4), "--json", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "'Rig/Crank angle'" in text and "deg" in text and "standard_gravity" in text
    assert "1600 samples at 1000 Hz" in text and "75 rpm in the sidecar" in text
    assert png.stat().st_size > 10_000
    records = json.loads(out.read_text())["records"]
    assert [r["format"] for r in records] == ["CSV", "TDMS", "MDF 4.10"]
    for r in records:
        assert r["samples"] == 1600
        assert r["sample_rate_hz"] == pytest.approx(1000.0, rel=1e-9)
        assert r["duration_s"] == pytest.approx(1.599, rel=1e-9)
        assert r["revolutions"] == pytest.approx(1.599 * 75 / 60, rel=2e-3)
        assert r["rpm_sidecar"] == 75.0 and abs(r["rpm_difference"]) < 1e-3
        assert r["faults"]["encoder_slips"] == 0 and r["faults"]["missing_rows"] == 0
        assert set(r["noise_std"]) == {"alpha", "y3_ddot", "Md"}
        for c, v in r["noise_std"].items():
            assert v["estimated"] == pytest.approx(records[0]["noise_std"][c]["estimated"], rel=1e-9)
            assert v["sidecar"] == records[0]["noise_std"][c]["sidecar"]
    assert records[2]["t_first_s"] == MDF_CLOCK_S and records[0]["t_first_s"] == pytest.approx(1924.932)
    assert {c["observable"]: c["unit"] for c in records[1]["channels"]} == {
        "t": "s",
        "theta1": "deg",
        "alpha": "mrad",
        "y3_ddot": "standard_gravity",
        "Md": "N*m",
    }


def test_report_names_the_source_file_and_channels(tmp_path):
    from tbsjax.identify.analysis import source_line
    from tbsjax.identify.records import read_trace

    tr = read_trace(_write(".tdms", STEMS[0], tmp_path))
    line = source_line(tr)
    assert line.startswith(f"record {tr.path} (TDMS): ")
    assert "theta1 'Crank angle' [deg]" in line and "y3_ddot 'Slider accel' [standard_gravity]" in line


if __name__ == "__main__":  # the must-show's inputs: a.tdms, b.mat, c.mf4
    out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    out.mkdir(parents=True, exist_ok=True)
    for (kind, name), stem in zip(((".tdms", "a"), (".mat", "b"), (".mf4", "c")), STEMS):
        path = out / f"{name}{kind}"
        WRITERS[kind](stem, path)
        print(f"wrote {path} and {path.with_suffix('.json')} from data/{stem}.csv")
