"""Which parameters a fit frees beside the contact law's K and μ.

K and μ are shared by every record (one joint). The others are **per record**: each
record's ball set has its own clearance, and each run its own sensor zeros and gains.
Each is fitted in a coordinate of its own, 0 at the value the sidecar states, in units
chosen so one unit moves the residuals by about one noise std (an LM trust region is not
scale-free), and bounded:

=============== ====== ============== ====================================================
name            unit   one fit unit   meaning (the model's channel or Params field)
=============== ====== ============== ====================================================
r0              m      1 µm           clearance: the sidecar's ``clearance_mm`` + this
alpha_offset    rad    1 µrad         α's zero (the eddy-current pair's offset)
y3_ddot_gain    1      1e-3           ÿ3's calibration: measured = gain × true
Md_gain         1      1e-3           M_d's calibration: measured = gain × true
=============== ====== ============== ====================================================

r0 enters the orbit's solve (its derivative is a tangent of the periodic orbit, as K's and
μ's); the sensor nuisances act on the channels after the sensor chain (a constant zero
passes the chain's low-pass filters unchanged, a gain scales them), with derivatives in
closed form. Records fitted by cycle statistics take no per-record parameter (their
averages cannot separate a gain from the contact law); the fit says so per record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tbsjax import InputError

__all__ = ["LOCAL", "SHARED", "FreeSet", "LocalParam", "local_bounds", "local_name", "parse_free"]

#: always fitted, one value for all records
SHARED = ("K", "mu")


@dataclass(frozen=True)
class LocalParam:
    """A per-record parameter.

    Attributes:
        name: as ``--free`` and the JSON name it (``name@record``).
        unit: SI unit of its reported value.
        scale: SI per fit unit.
        kind: "params" (a Params field the solve sees), "offset" or "gain" (a channel).
        field: the Params field ("params") or the channel index (offset, gain).
        bound: ± fit units around the stated value (r0: from ``r0_tol_um``).
        help: one line for ``identify fit --help``.
    """

    name: str
    unit: str
    scale: float
    kind: str
    field: str | int
    bound: float
    help: str

    def value(self, stated: float, u: float) -> float:
        """The reported (SI) value at fit coordinate u: stated + u·scale (a gain: 1 + u·scale)."""
        return (1.0 if self.kind == "gain" else stated) + u * self.scale


LOCAL = {
    p.name: p
    for p in (
        LocalParam("r0", "m", 1e-6, "params", "r0", 10.0, "clearance per record (sidecar's ± --r0-tol-um)"),
        LocalParam("alpha_offset", "rad", 1e-6, "offset", 0, 1000.0, "α zero offset per record (±1 mrad)"),
        LocalParam("y3_ddot_gain", "1", 1e-3, "gain", 1, 200.0, "ÿ3 calibration gain per record (±20 %)"),
        LocalParam("Md_gain", "1", 1e-3, "gain", 2, 200.0, "M_d calibration gain per record (±20 %)"),
    )
}


@dataclass(frozen=True)
class FreeSet:
    """The per-record parameters a fit frees (hashable).

    Attributes:
        local: their names, in LOCAL's order.
        r0_tol_um: r0's bound, ± µm around each sidecar's clearance.
    """

    local: tuple[str, ...] = ()
    r0_tol_um: float = 10.0

    def bound(self, name: str) -> float:
        """The bound of one per-record parameter, ± fit units around its stated value.

        Args:
            name: a name of LOCAL.

        Returns:
            float: r0's from ``r0_tol_um`` (µm, 1 µm per fit unit), the others' LOCAL bound.
        """
        return self.r0_tol_um if name == "r0" else LOCAL[name].bound


def parse_free(text: str | None, r0_tol_um: float = 10.0) -> FreeSet:
    """The FreeSet of ``--free K,mu,r0,...``.

    Args:
        text: comma-separated parameter names (K and mu among them), or None (K and μ
            only).
        r0_tol_um: r0's bound, ± µm around each sidecar's clearance, in (0, 50].

    Returns:
        FreeSet: the per-record parameters named, in LOCAL's order.

    Raises:
        InputError: an unknown name, K or μ missing, a repeated name, or a bad r0 bound.
    """
    if not (math.isfinite(r0_tol_um) and 0.0 < r0_tol_um <= 50.0):
        raise InputError(f"r0_tol_um: must be in (0, 50] µm, got {r0_tol_um!r}")
    if text is None:
        return FreeSet((), r0_tol_um)
    names = [n.strip() for n in text.split(",") if n.strip()]
    known = list(SHARED) + list(LOCAL)
    for n in names:
        if n not in known:
            raise InputError(f"free: unknown parameter {n!r}; known: {', '.join(known)}")
    if len(set(names)) != len(names):
        raise InputError(f"free: a parameter named twice in {text!r}")
    missing = [n for n in SHARED if n not in names]
    if missing:
        raise InputError(
            f"free: {' and '.join(missing)} must be free (the fit is of the contact law); "
            f"got {text!r}, e.g. 'K,mu,r0'"
        )
    return FreeSet(tuple(n for n in LOCAL if n in names), r0_tol_um)


def local_name(name: str, record_path) -> str:
    """How a per-record parameter is named in the JSON, the table and ``--profile``.

    Args:
        name: the parameter's name (a name of LOCAL).
        record_path: the record's file path (only its stem is used).

    Returns:
        str: ``name@<record stem>`` (e.g. ``r0@qs_070um_075rpm``).
    """
    return f"{name}@{Path(record_path).stem}"


def local_bounds(free: FreeSet, names: tuple[str, ...], stated_r0_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) fit coordinates of a record's per-record parameters.

    r0 stays above a tenth of the stated clearance.
    """
    lo = np.array([-free.bound(n) for n in names], float)
    hi = np.array([free.bound(n) for n in names], float)
    for i, n in enumerate(names):
        if n == "r0":
            lo[i] = max(lo[i], -0.9 * stated_r0_m / LOCAL["r0"].scale)
    return lo, hi
