"""Jitted functions whose lowered programs are kept on disk: tracing paid once per machine.

JAX's persistent compilation cache answers XLA's compilation across processes, but every
process still traces each function and lowers it to StableHLO before it can ask the
cache: on the README's fit that is 7.4 s of tracing and 2.2 s of lowering in a 29 s
process, 3.6 s of it the tangent sample alone. [`stored_jit`][tbsjax.stored_jit] keeps
the lowered program (``jax.export``, serialised) beside the compilation cache, keyed on
everything that could change it, so a later process deserialises it (milliseconds) and
compiles it from the cache.

What the key holds: the function's name and its static configuration (``repr``), the
arguments' tree structure, shapes and dtypes, the versions of jax, jaxlib, diffrax,
equinox, lineax and optimistix, the backend, and a hash of the source files of tbsjax and
tbsjax.identify (a changed solver can never be answered by an old program). A function whose output is neither a tuple of arrays nor the
dataclass it names, or whose export fails for another reason, is plain ``jax.jit`` for
the rest of the process.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib.metadata
import importlib.util
import os
import threading
from pathlib import Path

import jax
import jax.numpy as jnp

__all__ = ["stored_jit"]

#: the folder of the stored programs, under the persistent compilation cache's
SUBDIR = "tbsjax-exported"
#: set to 0 for plain jit everywhere (the measurement side by side, or a store to bypass)
OFF_VARIABLE = "TBSJAX_STORED_PROGRAMS"

#: the packages whose code a stored program holds: a version change is a new key
PACKAGES = ("jax", "jaxlib", "diffrax", "equinox", "lineax", "optimistix")

_SOURCE_HASH: str | None = None
_LOCK = threading.RLock()  # re-entrant: a stored function traced inside another's export


def _source_hash() -> str:
    """A hash of every .py file of tbsjax's packages (tbsjax.identify's too, wherever it lives)."""
    global _SOURCE_HASH
    if _SOURCE_HASH is None:
        roots = [Path(__file__).resolve().parent]
        spec = importlib.util.find_spec("tbsjax.identify")  # located, not imported
        if spec is not None and spec.submodule_search_locations:
            roots += [Path(p) for p in spec.submodule_search_locations]
        h = hashlib.sha256()
        for root in roots:
            for path in sorted(root.rglob("*.py")):
                h.update(str(path.relative_to(root)).encode())
                h.update(path.read_bytes())
        _SOURCE_HASH = h.hexdigest()
    return _SOURCE_HASH


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return ""


def _store_dir(store: Path | None = None) -> Path | None:
    """The folder of the stored programs (None: none kept, every stored_jit is plain jit)."""
    if os.environ.get(OFF_VARIABLE, "") == "0" or importlib.util.find_spec("flatbuffers") is None:
        return None  # jax.export serialises with flatbuffers (a dependency; checked, not assumed)
    if store is not None:
        return Path(store)
    cache = jax.config.jax_compilation_cache_dir  # type: ignore[attr-defined]  # options are set at runtime
    return Path(cache) / SUBDIR if cache else None


class _Stored:
    """The callable [`stored_jit`][tbsjax.stored_jit] returns."""

    def __init__(self, fn, name: str, static, store, output):
        self._jit = jax.jit(fn)
        self._store = store
        # an output class: its fields travel as a tuple and are built back into it
        self._output = output
        self._fields = tuple(f.name for f in dataclasses.fields(output)) if output is not None else ()
        self._name = name
        self._static = repr(static)
        self._calls: dict = {}
        self._plain = False
        self.stats = {"loaded": 0, "exported": 0, "plain": 0}

    def __call__(self, *args, **kwargs):
        if self._plain:
            return self._jit(*args, **kwargs)
        leaves, treedef = jax.tree_util.tree_flatten((args, kwargs))
        # every call passes here: the in-process key is the treedef itself (hashable), its
        # string (slow for a Params of ~30 fields) is built only for the file's key
        leaves = [x if isinstance(x, jax.Array) else jnp.asarray(x) for x in leaves]
        sig = (treedef, tuple((x.shape, x.dtype) for x in leaves))
        call = self._calls.get(sig)
        if call is None:
            with _LOCK:  # records are evaluated on threads: one export per signature
                call = self._calls.get(sig)
                if call is None:
                    call = self._calls[sig] = self._program(treedef, leaves, sig)
        if call is None:
            return self._jit(*args, **kwargs)
        out = call(leaves)
        return self._output(**dict(zip(self._fields, out))) if self._output is not None else out

    def _program(self, treedef, leaves, sig):
        """The compiled call of the stored program for this signature (None: plain jit)."""
        store = _store_dir(self._store)
        if store is None:
            self._plain = True
            return None
        key = "\n".join(
            (
                self._name,
                self._static,
                str(sig[0]),
                repr(tuple((shape, str(dtype)) for shape, dtype in sig[1])),
                repr(self._fields),
                *(f"{k} {_version(k)}" for k in PACKAGES),
                jax.default_backend(),
                str(jax.config.jax_enable_x64),  # type: ignore[attr-defined]  # options are set at runtime
                _source_hash(),
            )
        )
        path = store / f"{self._name}-{hashlib.sha256(key.encode()).hexdigest()[:32]}.bin"
        exported = None
        if path.is_file():
            try:
                exported = jax.export.deserialize(bytearray(path.read_bytes()))
                self.stats["loaded"] += 1
            except Exception:  # a torn or foreign file: export anew
                exported = None
        if exported is None:
            fn, fields = self._jit, self._fields

            def flat(lv):
                args, kwargs = jax.tree_util.tree_unflatten(treedef, lv)
                out = fn(*args, **kwargs)
                out = tuple(getattr(out, f) for f in fields) if fields else out
                if not (isinstance(out, tuple) and all(isinstance(o, jax.Array) for o in out)):
                    raise TypeError("stored_jit: the output must be a tuple of arrays")
                return out

            try:
                exported = jax.export.export(jax.jit(flat))(leaves)
                blob = exported.serialize()
            except Exception:  # not exportable (its output, a primitive, flatbuffers missing)
                self._plain = True
                self.stats["plain"] += 1
                return None
            self.stats["exported"] += 1
            tmp = path.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
            try:
                store.mkdir(parents=True, exist_ok=True)
                tmp.write_bytes(blob)
                os.replace(tmp, path)  # whole or not at all: a reader never sees half a file
            except OSError:  # a read-only or full cache folder: this process runs it all the same
                with contextlib.suppress(OSError):
                    tmp.unlink()
        return jax.jit(exported.call)


def stored_jit(fn, *, name: str, static=(), store: str | Path | None = None, output=None):
    """``jax.jit(fn)``, its lowered programs kept on disk for the next process.

    The first call with a new argument signature exports the function (``jax.export``:
    it is traced and lowered once) and writes the serialised program to a folder under
    JAX's persistent compilation cache ([`configure`][tbsjax.configure] sets it); a
    later process with the same signature reads it back instead of tracing, and its
    compilation is answered by the persistent cache. Without a cache folder, with the
    environment variable ``TBSJAX_STORED_PROGRAMS=0``, or for a function whose output is
    not a tuple of arrays, it is plain ``jax.jit``.

    The call's numbers are those of ``jax.jit(fn)`` (the same program). Arguments are
    pytrees of arrays (Python scalars become arrays); a function of static arguments
    takes them in ``static`` and closes over them.

    Args:
        fn: the function (pure; returns a tuple of arrays, or an ``output``).
        name: a name unique among stored functions (a file-name prefix).
        static: what ``fn`` closes over that changes its program (its ``repr`` is part
            of the key): the scene, the solver, a period.
        store: the folder of the stored programs (None: ``tbsjax-exported`` under the
            persistent compilation cache's folder).
        output: the dataclass (an ``equinox.Module`` of arrays: a
            [`PeriodicOrbit`][tbsjax.PeriodicOrbit]) ``fn`` returns, built back from
            its fields; None: ``fn`` returns a tuple of arrays.

    Returns:
        A callable with ``fn``'s signature.
    """
    return _Stored(fn, name, static, store, output)
