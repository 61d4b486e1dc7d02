"""Sweep grids: the *plan* phase of [`tbsjax.sweep`][tbsjax.sweep].

Parse the value specs, expand the Cartesian product, validate the members, and order
them into chunks.

Pure numpy: nothing here compiles or runs a solve.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import fields

import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model._params import MM, RPM, Params

RIG_UNITS = {"clearance_mm": ("r0", MM), "rpm": ("omega", RPM)}
"""The rig-unit grid keys: name -> (the Params field it sets, SI value per rig unit)."""
ORDERS = ("cost", "given")
"""The allowed ``sweep(order=...)`` values: by expected cost, or in grid order."""


def _param_names():
    return {f.name for f in fields(Params)}


def check_name(name: str) -> str:
    """Check a grid key: a Params field (SI) or a rig unit (clearance_mm, rpm).

    Args:
        name: the key.

    Returns:
        str: the name, unchanged.

    Raises:
        InputError: an unknown name (the message lists the allowed ones).
    """
    if name in RIG_UNITS or name in _param_names():
        return name
    allowed = ", ".join(sorted(RIG_UNITS) + sorted(_param_names()))
    raise InputError(f"unknown sweep parameter {name!r}; allowed: {allowed}")


def parse_values(name: str, spec) -> np.ndarray:
    """The values of one swept parameter.

    Args:
        name: the parameter's name (for the error message).
        spec: a number; a sequence of numbers; or text: ``"start:stop:count"`` (count
            evenly spaced values, both ends included), ``"start:stop:count:log"``
            (geometric spacing, start and stop > 0) or a comma-separated list
            ``"60,75,183"``.

    Returns:
        numpy.ndarray: (count,) float64 values, in the parameter's own units.

    Raises:
        InputError: naming the parameter, for malformed or non-finite values.
    """
    if isinstance(spec, str):
        text = spec.strip()
        if not text:
            raise InputError(f"{name}: empty value list")
        if ":" in text:
            parts = [s.strip() for s in text.split(":")]
            log = len(parts) == 4 and parts[3].lower() == "log"
            if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
                raise InputError(
                    f"{name}: a range must be start:stop:count or start:stop:count:log, got {spec!r}"
                )
            start, stop = (_number(name, s, spec) for s in parts[:2])
            try:
                count = int(parts[2])
            except ValueError:
                raise InputError(
                    f"{name}: count in start:stop:count must be an integer >= 1, got {parts[2]!r}"
                ) from None
            if count < 1 or count > 1_000_000:
                raise InputError(f"{name}: count in start:stop:count must be in [1, 1000000], got {count}")
            if count == 1 and start != stop:
                raise InputError(f"{name}: count 1 needs start == stop, got {spec!r}")
            if log:
                if start <= 0 or stop <= 0:
                    raise InputError(f"{name}: a log range needs start, stop > 0, got {spec!r}")
                return np.geomspace(start, stop, count)
            return np.linspace(start, stop, count)
        values = [_number(name, s.strip(), spec) for s in text.split(",") if s.strip()]
        if not values:
            raise InputError(f"{name}: empty value list")
        return np.asarray(values, dtype=np.float64)
    arr = np.atleast_1d(np.asarray(spec, dtype=object))
    if arr.ndim != 1 or arr.size == 0:
        raise InputError(f"{name}: must be a number or a non-empty 1-D list of numbers, got {spec!r}")
    return np.asarray([_number(name, v, spec) for v in arr], dtype=np.float64)


def _number(name, text, spec):
    if isinstance(text, bool):
        raise InputError(f"{name}: not a number: {text!r}")
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{name}: not a number: {text!r} in {spec!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{name}: values must be finite, got {text!r}")
    return x


def expand_grid(grid: dict) -> tuple[list[str], np.ndarray, tuple[int, ...]]:
    """The Cartesian product of a grid.

    The first key varies slowest (C order), so ``values.reshape(shape + (k,))`` puts the
    members on the grid.

    Args:
        grid: {name: spec}; names as [`check_name`][tbsjax.sweeps.check_name] allows, specs as
            [`parse_values`][tbsjax.sweeps.parse_values] reads.

    Returns:
        tuple: the names (list of k str), the values (M, k) float64 in the names' units,
        and the grid shape (k ints).

    Raises:
        InputError: an empty grid, an unknown name, one quantity named twice (r0 and
            clearance_mm), or a bad spec.
    """
    if not grid:
        raise InputError("grid: name at least one parameter to sweep, e.g. {'rpm': '60,1500'}")
    names = [check_name(str(k)) for k in grid]
    si = [RIG_UNITS[n][0] if n in RIG_UNITS else n for n in names]
    dup = {s for s in si if si.count(s) > 1}
    if dup:
        raise InputError(f"grid: {', '.join(sorted(dup))} given twice (clearance_mm is r0, rpm is omega)")
    axes = [parse_values(n, grid[k]) for n, k in zip(names, grid)]
    shape = tuple(len(a) for a in axes)
    values = np.array(list(itertools.product(*axes)), dtype=np.float64).reshape(-1, len(names))
    return names, values, shape


def member_fields(base: Params, names, values) -> dict[str, np.ndarray]:
    """Every member's parameters as SI field arrays.

    Args:
        base: the [`Params`][tbsjax.Params] every member starts from.
        names: the k swept names ([`expand_grid`][tbsjax.sweeps.expand_grid]).
        values: (M, k) their values in the names' units.

    Returns:
        dict[str, numpy.ndarray]: every Params field -> (M,) SI values, the base's
        where not swept.
    """
    m = values.shape[0]
    out = {f.name: np.full(m, float(getattr(base, f.name))) for f in fields(Params)}
    for j, n in enumerate(names):
        fld, scale = RIG_UNITS.get(n, (n, 1.0))
        out[fld] = values[:, j] * scale
    return out


def check_members(names, values, fields_si):
    """Validate every member (InputError names the field and the first bad value)."""
    for j, n in enumerate(names):  # rig units first, so the message uses the user's name
        if n == "clearance_mm":
            Params.from_rig(clearance_mm=float(values[:, j].min()), validate=False)
            Params.from_rig(clearance_mm=float(values[:, j].max()), validate=False)
        if n == "rpm":
            Params.from_rig(rpm=float(values[:, j].min()), validate=False)
            Params.from_rig(rpm=float(values[:, j].max()), validate=False)
    # Params.validate checks batched fields element-wise against the same bounds.
    Params(**{k: jnp.asarray(v) for k, v in fields_si.items()}).validate()


def expected_cost(fields_si: dict[str, np.ndarray], cycles: float) -> np.ndarray:
    """A monotone proxy of each member's step count, used only to order members.

    Steps grow with the simulated time (cycles × period) and with contact stiffness,
    and fall with the clearance (more free flight, fewer impacts per cycle). Measured
    with Tsit5 at 1e-6 (docs/sweeps.md), 1 cycle: 60 rpm ≈ 8.6k steps, 183 rpm ≈ 3.3k,
    1500 rpm ≈ 1.1k; 1.5 mm needs ~0.4–0.7× the steps of 0.06 mm. The exponents only
    need to rank members, not predict steps.
    """
    t_end = cycles * 2 * np.pi / fields_si["omega"]
    # steps ≈ a + b·t_end (fixed cost of each impact-laden cycle + time-proportional part)
    per_time = 0.05 + t_end
    stiffness = (fields_si["K"] / 1e9) ** 0.25
    clearance = (np.maximum(fields_si["r0"], 1e-6) / 1e-4) ** -0.2
    return per_time * stiffness * clearance


def execution_plan(cost: np.ndarray | None, m: int, chunk: int, n_dev: int, return_valid: bool = False):
    """Member index for every slot of every chunk: (n_chunks, chunk) int array.

    Members sorted by descending cost (or kept in grid order when cost is None) are cut
    into chunks; inside a chunk, slot d·(chunk/n_dev) + k of device d holds the member
    of rank k·n_dev + d (round-robin), so each device's block has the same mix. The last
    chunk is padded with its own last member (a valid, equally cheap duplicate); with
    return_valid, also the (n_chunks, chunk) bool mask that is False on the padding.
    """
    order = np.arange(m) if cost is None else np.argsort(-cost, kind="stable")
    n_chunks = -(-m // chunk)
    padded = np.concatenate([order, np.full(n_chunks * chunk - m, order[-1])])
    plan = padded.reshape(n_chunks, chunk)
    per_dev = chunk // n_dev
    # rank r = k·n_dev + d → slot d·per_dev + k
    ranks = np.arange(chunk).reshape(per_dev, n_dev).T.reshape(-1)
    if not return_valid:
        return plan[:, ranks]
    valid = (np.arange(n_chunks * chunk) < m).reshape(n_chunks, chunk)
    return plan[:, ranks], valid[:, ranks]
