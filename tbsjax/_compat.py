"""Everything tbsjax assumes about its dependencies beyond their public API, in one place.

Each assumption has a test in ``tests/test_compat.py``, so a dependency upgrade that
breaks one fails there, loudly, instead of somewhere deep inside a solve. The versions
tested are pinned with upper bounds in ``pyproject.toml``.
"""

from __future__ import annotations

import contextlib
import functools

import equinox._errors as _eqx_errors


@contextlib.contextmanager
def equinox_checks_as_nan():
    """While tracing inside this context, equinox's runtime checks (``eqx.error_if``, used
    by diffrax and optimistix) resolve to NaN instead of a host callback that raises.

    Why: JAX does not put executables with host callbacks into its persistent
    compilation cache, and tbsjax checks every solve's status itself (``throw=False``;
    ``solve_cycles`` returns it, ``simulate`` raises). equinox reads its mode from the
    module global ``equinox._errors.EQX_ON_ERROR`` *at trace time*; setting it here,
    only while our own functions are traced, leaves a user's own solves (traced
    outside) with equinox's default (raise), unlike a process-wide ``EQX_ON_ERROR``.
    """
    old = _eqx_errors.EQX_ON_ERROR
    _eqx_errors.EQX_ON_ERROR = "nan"
    try:
        yield
    finally:
        _eqx_errors.EQX_ON_ERROR = old


def traced_without_callbacks(fn):
    """Decorator: trace `fn` under :func:`equinox_checks_as_nan`."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with equinox_checks_as_nan():
            return fn(*args, **kwargs)
    return wrapper
