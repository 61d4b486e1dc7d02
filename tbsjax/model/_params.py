"""Physical parameters of the crank–slider with a TBS clearance joint.

A ``Params`` is a pytree of float64 scalars (SI units), so every value can be
differentiated and vmapped; changing a value never recompiles. Table B1 of the
paper gives masses, lengths and inertias; MODEL.md gives the tripod geometry
defaults (l3, R_d, b, ζg, ζo) that the paper leaves out.

Rig units (mm, rpm) appear only in constructor arguments that say so:
``Params.paper(clearance_mm=0.07, rpm=75)``.
"""

from __future__ import annotations

import math
from dataclasses import fields

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._config import require_x64
from .._errors import InputError

#: a parameter value: a float64 scalar array once validated, a Python float as a default
Scalar = jax.Array | float

RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
MM = 1e-3  # m per mm

# (lower, upper, lower_inclusive) bounds used by validate(); None = unbounded.
_BOUNDS: dict[str, tuple[float | None, float | None, bool]] = {
    "m1": (0.0, None, False),
    "m2": (0.0, None, False),
    "m3": (0.0, None, False),
    "m4": (0.0, None, True),
    "l1": (0.0, None, False),
    "l2": (0.0, None, False),
    "l3": (0.0, None, False),
    "rho1": (0.0, None, True),
    "rho2": (0.0, None, True),
    "rho3": (0.0, None, True),
    "J1": (0.0, None, True),
    "J2": (0.0, None, True),
    "J3": (0.0, None, False),
    "J4": (0.0, None, False),
    "R_d": (0.0, None, False),
    "b": (0.0, None, False),
    "zeta_g": (-math.pi, math.pi, True),
    "zeta_o": (-math.pi, math.pi, True),
    "g": (0.0, None, True),
    "K": (0.0, None, False),
    "mu": (0.0, None, True),
    "n": (0.0, 3.0, True),
    "chi": (0.0, None, True),
    "r0": (0.0, 0.1, True),
    "omega": (0.0, None, False),
    "theta10": (-4 * math.pi, 4 * math.pi, True),
    "friction_viscous": (0.0, None, True),
    "friction_coulomb": (0.0, None, True),
    "friction_smoothing": (0.0, None, False),
    "motor_slope": (0.0, None, False),
    "flywheel_inertia": (0.0, None, False),
}

_UNITS = {
    "m1": "kg",
    "m2": "kg",
    "m3": "kg",
    "m4": "kg",
    "l1": "m",
    "l2": "m",
    "l3": "m",
    "rho1": "m",
    "rho2": "m",
    "rho3": "m",
    "J1": "kg·m²",
    "J2": "kg·m²",
    "J3": "kg·m²",
    "J4": "kg·m²",
    "R_d": "m",
    "b": "m",
    "zeta_g": "rad",
    "zeta_o": "rad",
    "g": "m/s²",
    "K": "N/m^1.5",
    "mu": "N·s/m^(1+n)",
    "n": "-",
    "chi": "s/m",
    "r0": "m",
    "omega": "rad/s",
    "theta10": "rad",
    "friction_viscous": "N·m·s",
    "friction_coulomb": "N·m",
    "friction_smoothing": "rad/s",
    "motor_slope": "N·m·s",
    "flywheel_inertia": "kg·m²",
}


class Params(eqx.Module):
    """All physical parameters, SI units, float64 scalars (a pytree).

    Masses m_i (kg), lengths l_i and mass-centre distances rho_i (m), inertias J_i
    about each body's mass centre (kg·m², the groove's about its axis), tripod geometry
    (l3 O3→tripod plane, R_d pin circle radius, b half-width of a roller's bearing line,
    zeta_g, zeta_o), contact law (K stiffness N/m^1.5, mu damping, n damping exponent,
    chi Hunt–Crossley/Lankarani–Nikravesh damping factor s/m), clearance r0 (m), crank
    speed omega (rad/s), initial crank angle theta10 (rad), gravity g (m/s²), groove
    bearing friction and DC-motor drive parameters (used only by scenes that ask).
    """

    m1: Scalar = 0.2
    m2: Scalar = 0.2
    m3: Scalar = 1.05
    m4: Scalar = 5.02
    l1: Scalar = 0.03
    l2: Scalar = 0.15
    l3: Scalar = 0.20
    rho1: Scalar = 0.017
    rho2: Scalar = 0.046
    rho3: Scalar = 0.105
    J1: Scalar = 1.43e-4
    J2: Scalar = 6.6e-4
    J3: Scalar = 5.07e-3
    J4: Scalar = 6.69e-3
    R_d: Scalar = 0.025
    b: Scalar = 0.015
    zeta_g: Scalar = 0.0
    zeta_o: Scalar = 0.0
    g: Scalar = 9.81
    K: Scalar = 1.0e9
    mu: Scalar = 2.0
    n: Scalar = 1.0
    chi: Scalar = 0.0
    r0: Scalar = 0.07e-3
    omega: Scalar = 75 * RPM
    theta10: Scalar = 0.0
    friction_viscous: Scalar = 0.0
    friction_coulomb: Scalar = 0.0
    friction_smoothing: Scalar = 0.05
    motor_slope: Scalar = 5.0
    flywheel_inertia: Scalar = 0.05

    def __post_init__(self):
        require_x64()  # float32 would silently drop nanometre deflections
        # Store every field as a float64 array so pytrees of Params have one structure.
        for f in fields(self):
            v = getattr(self, f.name)
            if not hasattr(v, "dtype") or getattr(v, "dtype", None) != jnp.float64:
                try:
                    object.__setattr__(self, f.name, jnp.asarray(v, dtype=jnp.float64))
                except (TypeError, ValueError) as exc:  # e.g. a string
                    raise InputError(f"{f.name}: must be a number, got {v!r}") from exc

    # --- constructors in the rig's units -------------------------------------------------
    @classmethod
    def paper(cls, *, clearance_mm: float | None = None, rpm: float | None = None, **overrides) -> Params:
        """The paper's values (Table B1, K = 1e9 N/m^1.5, μ = 2, n = 1) at a given
        clearance (mm, default 0.07) and crank speed (rpm, default 75); other fields by
        SI keyword (r0= or omega= instead of the rig units, not both)."""
        if clearance_mm is None and "r0" not in overrides:
            clearance_mm = 0.07
        if rpm is None and "omega" not in overrides:
            rpm = 75.0
        p = cls.from_rig(clearance_mm=clearance_mm, rpm=rpm, **overrides)
        return p

    @classmethod
    def from_rig(
        cls,
        *,
        clearance_mm: float | None = None,
        rpm: float | None = None,
        validate: bool = True,
        **si_fields,
    ) -> Params:
        """Build parameters from rig units: clearance in mm, crank speed in rpm; every
        other field by its SI name (K=..., mu=...). Values are validated."""
        names = {f.name for f in fields(cls)}
        for k in si_fields:
            if k not in names:
                raise InputError(f"unknown parameter {k!r}; allowed: {', '.join(sorted(names))}")
        # the same quantity twice (rig unit and SI) would silently let one win
        for rig, si in (("clearance_mm", "r0"), ("rpm", "omega")):
            if locals()[rig] is not None and si in si_fields:
                raise InputError(f"{si}: give either {rig} or {si}, not both")
        if clearance_mm is not None:
            _check_number("clearance_mm", clearance_mm, 0.0, 100.0, True, "mm")
            si_fields["r0"] = float(clearance_mm) * MM
        if rpm is not None:
            _check_number("rpm", rpm, 0.0, 1.0e5, False, "rpm")
            si_fields["omega"] = float(rpm) * RPM
        p = cls(**si_fields)
        if validate:
            p.validate()
        return p

    def replace(self, **changes) -> Params:
        """A copy with some SI fields changed (values may be traced)."""
        names = {f.name for f in fields(self)}
        for k in changes:
            if k not in names:
                raise InputError(f"unknown parameter {k!r}; allowed: {', '.join(sorted(names))}")
        return eqx.tree_at(
            lambda p: [getattr(p, k) for k in changes],
            self,
            [jnp.asarray(v, jnp.float64) for v in changes.values()],
        )

    # --- rig-unit views --------------------------------------------------------------------
    @property
    def rpm(self):
        return self.omega / RPM

    @property
    def clearance_mm(self):
        return self.r0 / MM

    @property
    def period(self):
        """One crank revolution (s)."""
        return 2.0 * jnp.pi / self.omega

    def validate(self) -> Params:
        """Raise InputError naming the first field outside its allowed range.

        Only concrete (non-traced) scalar values are checked; batched fields are
        checked element-wise."""
        for f in fields(self):
            v = getattr(self, f.name)
            try:
                arr = np.asarray(v, dtype=float)
            except Exception:  # traced inside jit: nothing to check
                continue
            lo, hi, inclusive = _BOUNDS[f.name]
            for x in arr.ravel():
                _check_number(f.name, float(x), lo, hi, inclusive, _UNITS[f.name])
        return self

    def to_dict(self) -> dict[str, float]:
        """Plain-float SI view (for sidecars); batched fields become lists."""
        out = {}
        for f in fields(self):
            a = np.asarray(getattr(self, f.name))
            out[f.name] = float(a) if a.ndim == 0 else a.tolist()
        return out


def _check_number(name, x, lo, hi, lo_inclusive, unit):
    rng = _range_text(lo, hi, lo_inclusive, unit)
    try:
        xf = float(x)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number {rng}, got {x!r}") from None
    if not math.isfinite(xf):
        raise InputError(f"{name}: must be finite {rng}, got {xf}")
    if lo is not None and (xf < lo or (xf == lo and not lo_inclusive)):
        raise InputError(f"{name}: must be {rng}, got {xf:g}")
    if hi is not None and xf > hi:
        raise InputError(f"{name}: must be {rng}, got {xf:g}")


def _range_text(lo, hi, lo_inclusive, unit):
    if lo is None and hi is None:
        return f"(any finite value, {unit})"
    op = ">=" if lo_inclusive else ">"
    if hi is None:
        return f"{op} {lo:g} {unit}"
    return f"in {'[' if lo_inclusive else '('}{lo:g}, {hi:g}] {unit}"
