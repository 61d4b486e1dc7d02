"""The sweep's append-only store: nothing finished is lost when a run dies.

A store is a folder (the CLI's: ``<out stem>.store`` beside the CSV) holding

* ``manifest.json``: the hashes of what the results depend on — the grid (every
  member's SI fields), the chunk layout (order, chunk size, devices, plan), the scene,
  the solver and run settings (cycles, samples, schedule, slots, gradients), and the
  code (tbsjax, jax, jaxlib, diffrax, equinox, numpy versions) — plus the chunk count;
* ``chunk-000012.npz``: one file per finished chunk, its figures in the chunk's slot
  order, written under a temporary name, flushed to disk and renamed, so a file
  either is complete or is not there. Each ends with the SHA-256 of its payload, so
  a file cut short (a full disk, a copy interrupted, a filesystem without atomic
  rename) is detected on reading and its chunk computed again.

A store made for another grid, chunk layout, scene, solver or code version is refused
(one line naming which). Resuming recomputes exactly the chunks without a valid file;
the assembled result is bit for bit that of an uninterrupted run, because every chunk
is solved by the same executable on the same members either way.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from .._errors import InputError

MANIFEST = "manifest.json"
FORMAT = 1
_MAGIC = b"TBSJAX-CHUNK-SHA256"
_CHUNK_RE = re.compile(r"^chunk-(\d{6})\.npz$")
#: what a store's results depend on, in the order a mismatch is reported
PARTS = ("grid", "chunking", "scene", "solver", "code")


def digest(*items) -> str:
    """SHA-256 of numpy arrays (dtype, shape, bytes) and JSON-able values, in order."""
    h = hashlib.sha256()
    for x in items:
        if isinstance(x, np.ndarray):
            x = np.ascontiguousarray(x)
            h.update(f"array:{x.dtype.str}:{x.shape}:".encode())
            h.update(x.tobytes())
        else:
            h.update(json.dumps(x, sort_keys=True, default=str).encode())
        h.update(b"\x00")
    return h.hexdigest()


def default_store_path(out) -> Path:
    """The store folder the CLI puts beside a sweep's CSV.

    Args:
        out: the CSV's path.

    Returns:
        Path: the same stem with ``.store``: ``results/s.csv`` -> ``results/s.store``.
    """
    out = Path(out)
    return out.with_name(out.stem + ".store")


def refuse_unfinished(path, resume: bool) -> None:
    """Without resume, refuse a store that holds finished chunks.

    Checked before any engine starts; ChunkStore checks the same, and the hashes, once
    the plan is known.
    """
    path = Path(path)
    if resume or not (path / MANIFEST).exists():
        return
    n = sum(1 for p in path.iterdir() if _CHUNK_RE.match(p.name))
    if n:
        raise InputError(
            f"store: {path} holds {n} finished chunks of an earlier sweep; "
            "add --resume (resume=True) to finish it, or delete it"
        )


class ChunkStore:
    """One sweep's finished chunks on disk (see the module docstring).

    parts    {part: hash} for every name of PARTS (what the results depend on)
    chunks   the sweep's number of chunks
    resume   False: refuse a store that already holds finished chunks (they would be
             lost); True: keep the chunks of a store made for the same sweep
    """

    def __init__(self, path, parts: dict, chunks: int, *, resume: bool = False):
        self.path = Path(path)
        self.parts = {k: parts[k] for k in PARTS}
        self.key = digest(self.parts)
        self.chunks = int(chunks)
        self.corrupt: list[int] = []  # chunks whose file was unreadable (recomputed)
        if self.path.exists() and not self.path.is_dir():
            raise InputError(f"store: {self.path} exists and is not a folder")
        manifest = self.path / MANIFEST
        if manifest.exists():
            old = self._read_manifest(manifest)
            finished = self._chunk_files()
            if not resume and finished:
                raise InputError(
                    f"store: {self.path} holds {len(finished)} of {old.get('chunks', '?')} finished "
                    "chunks of an earlier sweep; add --resume (resume=True) to finish it, or delete it"
                )
            if resume:
                for part in PARTS:
                    if old.get("parts", {}).get(part) != self.parts[part]:
                        raise InputError(
                            f"--resume: {self.path} was made for another {part}; "
                            "delete it or write to another --out"
                        )
            if not resume:
                self._clear()
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._write_atomic(
                manifest,
                (
                    json.dumps(
                        {"format": FORMAT, "key": self.key, "chunks": self.chunks, "parts": self.parts},
                        indent=2,
                    )
                    + "\n"
                ).encode(),
            )
        except OSError as exc:
            raise InputError(f"store: cannot write {self.path}: {exc.strerror or exc}") from None

    # --- reading --------------------------------------------------------------------------

    def _read_manifest(self, manifest: Path) -> dict:
        try:
            old = json.loads(manifest.read_text())
        except (OSError, ValueError):
            old = {}
        if not isinstance(old, dict) or old.get("format") != FORMAT:
            # a manifest cut short or from another format: its chunks cannot be trusted
            return {"parts": {}}
        return old

    def _chunk_files(self) -> dict[int, Path]:
        out = {}
        for p in self.path.iterdir():
            m = _CHUNK_RE.match(p.name)
            if m:
                out[int(m.group(1))] = p
        return out

    def chunk_path(self, c: int) -> Path:
        return self.path / f"chunk-{c:06d}.npz"

    def load(self) -> dict[int, dict]:
        """{chunk: result} of every valid chunk file.

        An unreadable one (cut short, wrong checksum, another sweep's key) is deleted and
        listed in `corrupt`.
        """
        done = {}
        for c, p in sorted(self._chunk_files().items()):
            res = self._read_chunk(p, c) if c < self.chunks else None
            if res is None:
                self.corrupt.append(c)
                with contextlib.suppress(OSError):
                    p.unlink()
            else:
                done[c] = res
        return done

    def _read_chunk(self, path: Path, c: int):
        try:
            blob = path.read_bytes()
        except OSError:
            return None
        n = len(_MAGIC) + 32
        if len(blob) < n or blob[-n:-32] != _MAGIC:
            return None
        payload, sha = blob[:-n], blob[-32:]
        if hashlib.sha256(payload).digest() != sha:
            return None
        try:
            with np.load(io.BytesIO(payload), allow_pickle=False) as z:
                flat = {k: z[k] for k in z.files}
        except (ValueError, OSError, EOFError):
            return None
        if str(flat.pop("_key", "")) != self.key or int(flat.pop("_chunk", -1)) != c:
            return None
        return unflatten(flat)

    # --- writing --------------------------------------------------------------------------

    def put(self, c: int, result: dict) -> None:
        """Write chunk c's result (a dict of numpy arrays, nested dicts allowed)."""
        buf = io.BytesIO()
        flat = flatten(result)
        flat["_key"] = np.asarray(self.key)
        flat["_chunk"] = np.asarray(c, np.int64)
        np.savez(buf, **flat)  # type: ignore[arg-type]  # numpy's stub reads **kwds as allow_pickle
        payload = buf.getvalue()
        self._write_atomic(self.chunk_path(c), payload + _MAGIC + hashlib.sha256(payload).digest())

    def _write_atomic(self, target: Path, data: bytes) -> None:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, target)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise

    def _clear(self) -> None:
        _clear_files(self.path)

    def remove(self) -> None:
        """Delete the store (after its results are safely in the final files)."""
        remove_store(self.path)


def remove_store(path) -> None:
    """Delete a store: its chunks, manifest and temporary leftovers, then the folder.

    Files the store did not make are left, and then so is the folder.

    Args:
        path: the store folder (nothing happens when it does not exist).
    """
    path = Path(path)
    if path.is_dir():
        _clear_files(path)
        with contextlib.suppress(OSError):
            path.rmdir()  # only if nothing else was put there


def _clear_files(path: Path) -> None:
    """Delete a store's own files (chunks, manifest, temporary leftovers), nothing else."""
    for p in path.iterdir():
        if _CHUNK_RE.match(p.name) or p.name == MANIFEST or p.name.endswith(".tmp"):
            with contextlib.suppress(OSError):
                p.unlink()


def flatten(tree: dict, prefix: str = "") -> dict[str, np.ndarray]:
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}/"))
            if not v:
                out[f"{prefix}{k}/"] = np.zeros(0)  # keep an empty dict (no kept traces)
        else:
            out[prefix + k] = np.asarray(v)
    return out


def unflatten(flat: dict[str, np.ndarray]) -> dict:
    out: dict = {}
    for key, v in flat.items():
        *path, leaf = key.split("/")
        d = out
        for p in path:
            d = d.setdefault(p, {})
        if leaf:
            d[leaf] = v
    return out
