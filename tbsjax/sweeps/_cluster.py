"""Sweep chunks as tasks on a Dask cluster (``pip install "tbsjax[cluster]"``).

``sweep(..., workers=N)`` starts a ``distributed.LocalCluster`` of N worker processes
on the calling machine (one thread each: JAX runs one chunk at a time per process);
``sweep(..., scheduler="tcp://host:8786")`` joins an existing cluster (started with
``dask scheduler`` / ``dask worker``, or on SLURM with dask-jobqueue; docs/sweeps.md).

Each chunk is one task: its SI field arrays go to a worker, which configures tbsjax
(64-bit mode and the persistent compilation cache on the client's path, so workers on
a shared filesystem compile once between them), compiles the chunk executable once per
process and runs the chunk on its own devices (a 1-D mesh over the first
``devices_per_worker`` of them: JAX's sharding inside a worker, Dask between workers).
Results come back per chunk and go to the store as they land. A worker that dies
mid-chunk (killed, out of memory, node lost) has its task rescheduled on another
worker by Dask's scheduler (up to ``distributed.scheduler.allowed-failures`` times):
the chunk is solved again from its inputs, so the result is the same.
"""

from __future__ import annotations

import logging
import uuid
import warnings

from .._errors import InputError

_CONFIGURED: dict = {}


def _configure(cache_dir):
    """tbsjax.configure() once per worker process."""
    if _CONFIGURED.get("cache_dir", object()) != cache_dir:
        from .._config import configure

        configure(cache_dir=cache_dir, persistent_cache=cache_dir is not None)
        _CONFIGURED["cache_dir"] = cache_dir


def _worker_info(cache_dir):
    import os

    import jax

    _configure(cache_dir)
    return {"devices": len(jax.devices()), "pid": os.getpid()}


def _chunk_task(spec, n_dev, fields_chunk, valid, cache_dir):
    """One chunk on this worker's first n_dev devices (runs in the worker process)."""
    import jax

    from ._chunk import make_mesh, run_chunk

    _configure(cache_dir)
    mesh = make_mesh(jax.devices()[:n_dev])
    return run_chunk(spec, mesh, fields_chunk, valid)


class DaskEngine:
    """A Dask client (and, with `workers`, the LocalCluster it owns) for one sweep."""

    def __init__(self, *, workers: int | None = None, scheduler: str | None = None, timeout_s: float = 20.0):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise InputError(
                "workers: Dask is not installed; pip install 'tbsjax[cluster]' (dask[distributed])"
            ) from None
        import jax

        self.cache_dir = jax.config.jax_compilation_cache_dir  # type: ignore[attr-defined]  # set at runtime
        self.cluster: LocalCluster | None = None
        self._closed = False
        if workers is not None:
            # loopback only, no dashboard, one thread per worker. The scheduler's small
            # HTTP server (health, metrics) still binds 127.0.0.1, on 8787 or, when that is
            # taken (another cluster), on a free port with a UserWarning we silence.
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="Port .* is already in use")
                self.cluster = LocalCluster(
                    n_workers=int(workers),
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    scheduler_port=0,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            self.client = Client(self.cluster)
            self.client.wait_for_workers(int(workers), timeout=timeout_s)
        else:
            try:
                self.client = Client(str(scheduler), timeout=timeout_s)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"scheduler: cannot reach {scheduler}: {exc}") from None
            try:
                self.client.wait_for_workers(1, timeout=timeout_s)
            except (OSError, TimeoutError) as exc:
                self.close()
                raise InputError(f"scheduler: no worker joined {scheduler} within {timeout_s:.0f} s") from exc
        info = self.client.run(_worker_info, self.cache_dir)
        self.worker_pids = {addr: v["pid"] for addr, v in info.items()}
        self.n_workers = len(info)
        # every worker shards its chunk over the same number of devices (the smallest)
        self.devices_per_worker = min(v["devices"] for v in info.values())

    def run(self, plan, todo, on_result) -> None:
        """Submit every chunk of `todo` and hand each result to on_result(chunk, result).

        Costliest first, as planned; each result as it lands; unfinished tasks are cancelled
        when this returns or raises (Ctrl-C: the store keeps what finished).
        """
        from distributed import as_completed

        token = uuid.uuid4().hex[:8]
        futures = {}
        for c in todo:
            f = self.client.submit(
                _chunk_task,
                plan.spec,
                plan.n_dev,
                plan.chunk_fields(c),
                plan.valid[c],
                self.cache_dir,
                key=f"tbsjax-chunk-{token}-{c}",
                pure=False,
            )
            futures[f] = c
        try:
            for f in as_completed(futures):
                on_result(futures[f], f.result())
        finally:
            self.client.cancel(list(futures))

    def close(self) -> None:
        """Close the client, then the cluster this engine started; a second call does nothing."""
        if self._closed:
            return
        self._closed = True
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None
