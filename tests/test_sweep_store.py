"""Nothing lost: the sweep's append-only store, --resume, refused stores,
half-written chunk files, unwritable outputs, and progress output.

The reference is an uninterrupted run of the same command; an interrupted run (a
KeyboardInterrupt raised right after the k-th chunk reaches the store, as Ctrl-C would)
resumed with --resume must give the same files byte for byte apart from the sidecar's
timing, and must solve only the chunks the store lacked (counted by wrapping the
chunk runner). Compile budget: the executable of tests/test_sweep.py (Tsit5 1e-6,
max_steps 5000, 1 cycle, 36 samples, chunks of 4, 2 slots)."""

import io
import json

import pytest
from conftest import SWEEP_KW, SWEEP_SOLVER, SWEEP_SOLVER_FLAGS, assert_same_sweep

import tbsjax
import tbsjax.sweeps._run as sweeps_mod  # the engine that calls run_chunk
from tbsjax.cli import main
from tbsjax.sweeps import default_store_path
from tbsjax.sweeps._store import ChunkStore

SOLVER = SWEEP_SOLVER
#: 12 members, 3 chunks of 4; 60 rpm runs out of budget (NaN figures must survive the store)
GRID = {"clearance_mm": "0.07,0.1,0.13", "rpm": [60, 429, 900, 1500]}
KW = SWEEP_KW
ARGV = [
    "sweep",
    "--clearance-mm",
    "0.07,0.1,0.13",
    "--rpm",
    "60,429,900,1500",
    "--mu",
    "3.5e7",
    *SWEEP_SOLVER_FLAGS,
    "--cycles",
    "1",
    "--samples",
    "36",
    "--chunk-size",
    "4",
    "--slots",
    "2",
    "--quiet",
]


@pytest.fixture(scope="module")
def base(damped_params):
    return damped_params


@pytest.fixture(scope="module")
def reference(base):
    return tbsjax.sweep(base, grid=GRID, **KW)


class Interrupt:
    """Raise KeyboardInterrupt right after the `after`-th chunk is in the store; count
    every chunk the sweep solves."""

    def __init__(self, monkeypatch, after=None):
        self.after, self.puts, self.solved = after, 0, []
        put, run_chunk = ChunkStore.put, sweeps_mod.run_chunk

        def counting_put(store, c, res):
            put(store, c, res)
            self.puts += 1
            if self.after is not None and self.puts >= self.after:
                raise KeyboardInterrupt

        def counting_run(spec, mesh, fields, valid):
            self.solved.append(len(self.solved))
            return run_chunk(spec, mesh, fields, valid)

        monkeypatch.setattr(ChunkStore, "put", counting_put)
        monkeypatch.setattr(sweeps_mod, "run_chunk", counting_run)


assert_same = assert_same_sweep


def test_resume_after_interrupt_is_byte_identical(tmp_path, monkeypatch, capsys, reference):
    full, cut = tmp_path / "full.csv", tmp_path / "cut.csv"
    assert main(ARGV + ["--out", str(full)]) == 0
    assert not default_store_path(full).exists()  # removed once the outputs are written
    hook = Interrupt(monkeypatch, after=1)
    assert main(ARGV + ["--out", str(cut)]) == 130  # "interrupted"
    assert not cut.exists() and not cut.with_suffix(".json").exists()  # no partial outputs
    store = default_store_path(cut)
    assert sorted(p.name for p in store.glob("chunk-*.npz")) == ["chunk-000000.npz"]
    hook.after, hook.solved = None, []
    capsys.readouterr()
    assert main(ARGV + ["--out", str(cut), "--resume"]) == 0
    assert len(hook.solved) == 2  # only the two missing chunks of three
    assert "1 chunk(s) from the store" in capsys.readouterr().out
    assert cut.read_bytes() == full.read_bytes()
    a, b = (json.loads(p.with_suffix(".json").read_text()) for p in (full, cut))
    ta, tb = a.pop("timing"), b.pop("timing")
    assert a == b
    assert (ta["chunks_run"], ta["chunks_resumed"]) == (3, 0)
    assert (tb["chunks_run"], tb["chunks_resumed"]) == (2, 1)
    assert not store.exists()
    # the CSV holds what the API computes (failed members' NaN included)
    rows = full.read_text().splitlines()
    assert len(rows) == 1 + len(reference)
    assert rows[1].split(",")[2] == "nan" and not reference.ok[0]


def test_half_written_chunk_is_recomputed(tmp_path, monkeypatch, base, reference):
    store = tmp_path / "s.store"
    hook = Interrupt(monkeypatch, after=2)
    with pytest.raises(KeyboardInterrupt):
        tbsjax.sweep(base, grid=GRID, store=store, **KW)
    files = sorted(store.glob("chunk-*.npz"))
    assert len(files) == 2
    blob = files[1].read_bytes()
    files[1].write_bytes(blob[: len(blob) // 2])  # cut short, as by a crash mid-write
    hook.after, hook.solved = None, []
    res = tbsjax.sweep(base, grid=GRID, store=store, resume=True, **KW)
    assert res.timing["corrupt_chunks"] == [1]
    assert len(hook.solved) == 2  # the cut chunk and the one never written
    assert (res.timing["chunks_resumed"], res.timing["chunks_run"]) == (1, 2)
    assert_same(res, reference)
    # one flipped byte inside a complete-looking file is caught by its checksum too
    blob = files[0].read_bytes()
    files[0].write_bytes(blob[:100] + bytes([blob[100] ^ 1]) + blob[101:])
    hook.solved = []
    res = tbsjax.sweep(base, grid=GRID, store=store, resume=True, **KW)
    assert res.timing["corrupt_chunks"] == [0] and len(hook.solved) == 1
    assert_same(res, reference)


@pytest.mark.parametrize(
    "change, part",
    [
        (["--rpm", "60,429,900,1400"], "grid"),
        (["--mu", "2"], "grid"),  # a fixed field is part of every member
        (["--rtol", "1e-7"], "solver"),
        (["--cycles", "2"], "solver"),
        (["--chunk-size", "2"], "chunking"),
    ],
)
def test_store_of_another_sweep_is_refused(tmp_path, monkeypatch, capsys, change, part):
    out = tmp_path / "s.csv"
    hook = Interrupt(monkeypatch, after=1)
    assert main(ARGV + ["--out", str(out)]) == 130
    hook.after, hook.solved = None, []
    argv = list(ARGV)
    for flag, value in zip(change[::2], change[1::2]):
        argv[argv.index(flag) + 1] = value
    capsys.readouterr()
    assert main(argv + ["--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"was made for another {part}" in err, err
    assert hook.solved == [] and not out.exists()
    # without --resume a store with finished chunks is not silently overwritten
    assert main(ARGV + ["--out", str(out)]) == 2
    assert "add --resume" in capsys.readouterr().err
    assert len(list(default_store_path(out).glob("chunk-*.npz"))) == 1


def test_store_of_another_scene_is_refused(tmp_path, monkeypatch, base):
    store = tmp_path / "s.store"
    hook = Interrupt(monkeypatch, after=1)
    with pytest.raises(KeyboardInterrupt):
        tbsjax.sweep(base, grid=GRID, store=store, **KW)
    hook.after = None
    with pytest.raises(tbsjax.InputError, match="was made for another scene"):
        tbsjax.sweep(base, grid=GRID, store=store, resume=True, scene=tbsjax.Scene(gravity=False), **KW)


def test_unwritable_output_is_refused_before_any_member_runs(tmp_path, monkeypatch, capsys):
    hook = Interrupt(monkeypatch)
    (tmp_path / "notadir.csv").write_text("a file\n")
    (tmp_path / "adir.csv").mkdir()
    for out, msg in [
        (tmp_path / "notadir.csv" / "s.csv", "is not a directory"),
        (tmp_path / "adir.csv", "is a directory; give a file path"),
    ]:
        assert main(ARGV + ["--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("tbsjax: error: --out: ") and msg in err and err.count("\n") == 1
    assert hook.solved == []


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_is_a_bar_on_a_terminal_and_lines_otherwise(base, reference):
    lines = io.StringIO()
    tbsjax.sweep(base, grid=GRID, progress=lines, **KW)
    text = lines.getvalue().splitlines()
    assert len(text) == 3 and text[-1].startswith("sweep: chunk 3/3 (12/12 members)")
    assert "members/s" in text[0] and "ETA" in text[0]
    bar = Tty()
    tbsjax.sweep(base, grid=GRID, progress=bar, **KW)
    out = bar.getvalue()
    assert "\r" in out and "12/12" in out and "member/s" in out  # tqdm redraws in place


#: the steady sweep of conftest's STEADY_GRID / STEADY_KW on the command line
STEADY_ARGV = [
    "sweep",
    "--clearance-mm",
    "0.07,0.13",
    "--rpm",
    "60,240,270,300",
    "--mu",
    "3.5e7",
    *SWEEP_SOLVER_FLAGS,
    "--samples",
    "36",
    "--chunk-size",
    "4",
    "--slots",
    "2",
    "--steady",
    "periodic",
    "--settle-tol",
    "1e-3",
    "--settle-cycles",
    "16",
    "--last",
    "2",
    "--max-period",
    "2",
    "--quiet",
]


def test_steady_sweep_interrupted_by_sigint_resumes_byte_identical(tmp_path, monkeypatch, capsys):
    """A steady sweep's chunks go to the store like any sweep's: a real SIGINT sent to
    this process right after the first of 2 chunks is stored ends the CLI with 130 and no
    outputs; --resume solves only the second chunk and writes the uninterrupted run's
    bytes (CSV with every steady column, and the sidecar but for its timing)."""
    import signal

    full, cut = tmp_path / "full.csv", tmp_path / "cut.csv"
    assert main(STEADY_ARGV + ["--out", str(full)]) == 0
    hook = Interrupt(monkeypatch)
    put = ChunkStore.put

    def sigint_put(store, c, res):
        put(store, c, res)
        # to this thread (os.kill may hand it to one of XLA's threads, and the main
        # thread then sees it only once it is back in Python, a chunk later)
        signal.raise_signal(signal.SIGINT)  # Python's handler raises KeyboardInterrupt

    monkeypatch.setattr(ChunkStore, "put", sigint_put)
    # Python's own handler, whatever an earlier test in this process left installed (a
    # Dask cluster's, or SIG_IGN): the CLI must see SIGINT as a user's Ctrl-C
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        assert main(STEADY_ARGV + ["--out", str(cut)]) == 130
    finally:
        signal.signal(signal.SIGINT, previous)
    assert not cut.exists() and not cut.with_suffix(".json").exists()
    store = default_store_path(cut)
    assert sorted(p.name for p in store.glob("chunk-*.npz")) == ["chunk-000000.npz"]
    monkeypatch.setattr(ChunkStore, "put", put)
    hook.solved = []
    capsys.readouterr()
    assert main(STEADY_ARGV + ["--out", str(cut), "--resume"]) == 0
    assert len(hook.solved) == 1 and "1 chunk(s) from the store" in capsys.readouterr().out
    assert cut.read_bytes() == full.read_bytes()
    a, b = (json.loads(p.with_suffix(".json").read_text()) for p in (full, cut))
    ta, tb = a.pop("timing"), b.pop("timing")
    assert a == b and ta["paths"] == tb["paths"]
    assert (tb["chunks_run"], tb["chunks_resumed"]) == (1, 1)
    assert "steady,period_rev,steady_source,steady_path" in full.read_text().splitlines()[0]
    # a store made for another settling tolerance is refused
    hook.after = 1
    assert main(STEADY_ARGV + ["--out", str(cut)]) == 130
    argv = list(STEADY_ARGV)
    argv[argv.index("--settle-tol") + 1] = "1e-4"
    capsys.readouterr()
    assert main(argv + ["--out", str(cut), "--resume"]) == 2
    assert "was made for another solver" in capsys.readouterr().err
