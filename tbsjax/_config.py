"""Process configuration: ``configure``, called by the entry points.

Importing ``tbsjax`` changes nothing global (no environment variables, no
``jax.config`` updates, no matplotlib backend). A program that uses tbsjax calls
``configure`` once, before it builds any arrays; the two command-line programs, the
test suite's ``conftest.py`` and the benchmarks do. The library itself only checks
what it needs (``require_x64``) and raises ``tbsjax.InputError`` otherwise.
"""

from __future__ import annotations

import os

import jax

from ._errors import InputError

#: compiled code is reused across processes from here unless told otherwise
DEFAULT_CACHE_DIR = os.path.join(os.path.expanduser("~"), ".cache", "tbsjax", "jax")


def configure(
    *, x64: bool = True, cache_dir: str | None = None, persistent_cache: bool = True
) -> dict[str, bool | str]:
    """Configure JAX for tbsjax in this process and return what was set.

    Args:
        x64: turn on JAX's 64-bit mode (``jax_enable_x64``). tbsjax computes in float64
            throughout (contact deflections of nanometres against lengths of
            decimetres); it refuses to run without it.
        cache_dir: folder of JAX's persistent compilation cache. Default: the
            environment's ``TBSJAX_CACHE_DIR``, else ``JAX_COMPILATION_CACHE_DIR`` if
            JAX already has one, else ``~/.cache/tbsjax/jax``. Compiling a solve takes
            seconds; the cache lets a second process skip it.
        persistent_cache: False leaves JAX's cache settings untouched.

    Returns:
        dict: the settings applied (``{"jax_enable_x64": True, ...}``).
    """
    applied: dict[str, bool | str] = {}
    if x64:
        jax.config.update("jax_enable_x64", True)
        applied["jax_enable_x64"] = True
    if persistent_cache:
        path = (
            cache_dir
            or os.environ.get("TBSJAX_CACHE_DIR")
            or jax.config.jax_compilation_cache_dir  # type: ignore[attr-defined]  # options are set at runtime
            or DEFAULT_CACHE_DIR
        )
        jax.config.update("jax_compilation_cache_dir", str(path))
        # every executable, the small ones too: a fit lowers ~65 programs, ~55 of them
        # compile in under 0.5 s each, and together they cost 2.6 s of XLA compilation
        # per process that the cache answers in milliseconds each (README fit, warm)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
        applied["jax_compilation_cache_dir"] = str(path)
    return applied


def require_x64() -> None:
    """Raise InputError unless JAX's 64-bit mode is on.

    float32 would silently give wrong contact forces: a 1e-7 m deflection is below
    float32's resolution of r0.
    """
    if not jax.config.jax_enable_x64:  # type: ignore[attr-defined]  # jax.config declares no options
        raise InputError(
            "jax_enable_x64: tbsjax needs JAX's 64-bit mode (it computes in "
            "float64); call tbsjax.configure() or "
            "jax.config.update('jax_enable_x64', True) first"
        )
