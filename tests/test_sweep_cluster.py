"""Sweeps on a Dask cluster: chunks as tasks on 2 worker processes give
the single-process sweep's results bit for bit; a worker killed by its pid mid-sweep
has its chunk rescheduled and the sweep still equals it; an interrupted cluster sweep
resumed with --resume solves only the missing chunks and writes the same CSV.

Loopback only (127.0.0.1), no dashboard. The reference is the in-process sweep of the
same members (the same executable, compiled by each worker from the shared cache).
Compile budget: the executable of tests/test_sweep.py (Tsit5 1e-6, max_steps 5000,
1 cycle, 36 samples, chunks of 4, 2 slots), once per worker process."""

import json
import os
import signal
import threading
import time

import pytest
from conftest import STEADY_GRID, STEADY_KW, SWEEP_KW, SWEEP_SOLVER, SWEEP_SOLVER_FLAGS, assert_same_sweep

import tbsjax
from tbsjax.sweeps._store import ChunkStore

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.cluster

SOLVER = SWEEP_SOLVER
#: 24 members, 6 chunks of 4 (60 rpm runs out of budget: NaN figures travel too)
GRID = {"clearance_mm": "0.07,0.1,0.13,0.16,0.2,0.25", "rpm": [60, 429, 900, 1500]}
KW = SWEEP_KW


@pytest.fixture(scope="module")
def base(damped_params):
    return damped_params


@pytest.fixture(scope="module")
def reference(base):
    return tbsjax.sweep(base, grid=GRID, **KW)


@pytest.fixture(scope="module")
def cluster():
    import logging

    c = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        scheduler_port=0,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    client = distributed.Client(c)
    client.wait_for_workers(2, timeout=120)
    yield c, client
    client.close()
    c.close()


assert_same = assert_same_sweep


def _compiled_count():
    from tbsjax.sweeps import _chunk as sweep_chunk

    return len(sweep_chunk._COMPILED)


def test_two_workers_equal_the_single_process_sweep(cluster, base, reference):
    c, client = cluster
    res = tbsjax.sweep(base, grid=GRID, scheduler=c.scheduler_address, **KW)
    assert res.timing["engine"] == "dask" and res.timing["workers"] == 2
    assert_same(res, reference)
    # both workers ran chunks, each compiled the chunk executable once
    assert sorted(client.run(_compiled_count).values()) == [1, 1]


def test_worker_killed_mid_sweep_is_rescheduled(cluster, base, reference, tmp_path):
    """SIGKILL a worker process while it holds a chunk, after the first chunk landed."""
    c, client = cluster
    store, killed = tmp_path / "k.store", {}
    t = threading.Thread(target=_kill_a_busy_worker, args=(client, store, killed), daemon=True)
    t.start()
    res = tbsjax.sweep(base, grid=GRID, scheduler=c.scheduler_address, store=store, **KW)
    t.join(timeout=10)
    assert killed, "no worker was busy with a chunk to kill"
    assert any(str(k).startswith("tbsjax-chunk-") for k in killed["keys"])
    with pytest.raises(ProcessLookupError):
        os.kill(killed["pid"], 0)  # that process is gone
    assert_same(res, reference)
    assert len(list(store.glob("chunk-*.npz"))) == res.timing["chunks"] == 6


@pytest.mark.stress
def test_interrupted_cluster_sweep_resumes_only_the_rest(base, reference, tmp_path, monkeypatch, capsys):
    """--workers 2 (a LocalCluster of the sweep's own): Ctrl-C after 3 of 6 chunks reached
    the store, then --resume; the chunks already stored are not rewritten."""
    from tbsjax.cli import main

    argv = [
        "sweep",
        "--clearance-mm",
        GRID["clearance_mm"],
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
        "--workers",
        "2",
    ]
    full, cut = tmp_path / "full.csv", tmp_path / "cut.csv"
    single = argv[:-2]  # without --workers 2
    assert main(single + ["--out", str(full)]) == 0  # the single-process reference files
    put, n = ChunkStore.put, {"puts": 0}

    def interrupting_put(store, ch, res):
        put(store, ch, res)
        n["puts"] += 1
        if n["puts"] == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(ChunkStore, "put", interrupting_put)
    assert main(argv + ["--out", str(cut)]) == 130
    monkeypatch.setattr(ChunkStore, "put", put)
    files = sorted((tmp_path / "cut.store").glob("chunk-*.npz"))
    assert len(files) == 3
    stamp = {p.name: (os.stat(p).st_ino, os.stat(p).st_mtime_ns) for p in files}
    # resume through the API to look into the store before the CLI would remove it
    res = tbsjax.sweep(base, grid=GRID, store=tmp_path / "cut.store", resume=True, workers=2, **KW)
    assert (res.timing["chunks_resumed"], res.timing["chunks_run"]) == (3, 3)
    assert {p.name: (os.stat(p).st_ino, os.stat(p).st_mtime_ns) for p in files} == stamp
    assert_same(res, reference)
    # and the CLI's --resume assembles the same bytes as the uninterrupted run
    assert main(argv + ["--out", str(cut), "--resume"]) == 0
    assert "6 chunk(s) from the store" in capsys.readouterr().out
    assert cut.read_bytes() == full.read_bytes()
    a, b = (json.loads(p.with_suffix(".json").read_text()) for p in (full, cut))
    a.pop("timing"), b.pop("timing")
    assert a == b


@pytest.fixture(scope="module")
def steady_reference(base):
    return tbsjax.sweep(base, grid=STEADY_GRID, **STEADY_KW)


def test_steady_sweep_on_two_workers_equals_the_single_process_sweep(cluster, base, steady_reference):
    """steady='periodic' chunks as Dask tasks: every figure and steady column bit for bit."""
    c, _ = cluster
    res = tbsjax.sweep(base, grid=STEADY_GRID, scheduler=c.scheduler_address, **STEADY_KW)
    assert res.timing["engine"] == "dask" and res.timing["chunks"] == 2
    assert_same(res, steady_reference)


def _kill_a_busy_worker(client, store, killed):
    """SIGKILL the worker holding a chunk, once the first chunk is in the store."""
    pids = client.run(os.getpid)  # {worker address: pid}
    deadline = time.time() + 300
    while time.time() < deadline and not killed:
        if list(store.glob("chunk-*.npz")):
            for addr, keys in client.processing().items():
                if keys and addr in pids:
                    killed["pid"], killed["keys"] = pids[addr], list(keys)
                    os.kill(pids[addr], signal.SIGKILL)
                    return
        time.sleep(0.02)


@pytest.mark.stress
def test_steady_worker_killed_mid_sweep_is_rescheduled(cluster, base, steady_reference, tmp_path):
    """A steady chunk's worker SIGKILLed while it settles its members: the chunk is solved
    again on the other worker from its inputs, so the sweep equals the reference."""
    c, client = cluster
    store, killed = tmp_path / "k.store", {}
    t = threading.Thread(target=_kill_a_busy_worker, args=(client, store, killed), daemon=True)
    t.start()
    res = tbsjax.sweep(base, grid=STEADY_GRID, scheduler=c.scheduler_address, store=store, **STEADY_KW)
    t.join(timeout=10)
    assert killed and any(str(k).startswith("tbsjax-chunk-") for k in killed["keys"])
    with pytest.raises(ProcessLookupError):
        os.kill(killed["pid"], 0)
    assert_same(res, steady_reference)
    client.wait_for_workers(2, timeout=120)  # the nanny's new process, for the next test


@pytest.mark.stress
def test_cli_steady_with_two_workers_writes_the_single_process_bytes(tmp_path):
    """`tbsjax sweep --steady periodic --workers 2` (a LocalCluster of its own) against the
    same command in one process: the same CSV bytes and sidecar but for the timing."""
    from test_sweep_store import STEADY_ARGV

    from tbsjax.cli import main

    one, two = tmp_path / "one.csv", tmp_path / "two.csv"
    assert main(STEADY_ARGV + ["--out", str(one)]) == 0
    assert main(STEADY_ARGV + ["--workers", "2", "--out", str(two)]) == 0
    assert two.read_bytes() == one.read_bytes()
    a, b = (json.loads(p.with_suffix(".json").read_text()) for p in (one, two))
    ta, tb = a.pop("timing"), b.pop("timing")
    assert a == b and ta["paths"] == tb["paths"] and tb["engine"] == "dask" and tb["workers"] == 2


def test_engine_arguments_are_checked(base):
    import jax

    for kwargs, msg in [
        (dict(workers=0), "^workers: must be an integer in"),
        (dict(workers=True), "^workers: must be an integer in"),
        (dict(workers=2, scheduler="tcp://127.0.0.1:8786"), "^workers: give either"),
        (dict(workers=2, devices=jax.devices()), "^devices: with Dask"),
    ]:
        with pytest.raises(tbsjax.InputError, match=msg):
            tbsjax.sweep(base, grid={"rpm": [300, 310]}, **kwargs)
