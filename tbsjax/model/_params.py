"""Physical parameters of the crank–slider with a TBS clearance joint.

A ``Params`` is a pytree of float64 scalars (SI units), so every value can be
differentiated and vmapped; changing a value never recompiles. Table B1 of the
paper gives masses, lengths and inertias; docs/conventions.md gives the tripod geometry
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

RPM = 2.0 * math.pi / 60.0
"""rad/s per rpm: ``omega = rpm * RPM``."""
MM = 1e-3
"""m per mm: ``r0 = clearance_mm * MM``."""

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
    """All physical parameters of the mechanism: a pytree of float64 scalars, SI units.

    Every field is traced: changing a value never recompiles a solve, and any field can
    be differentiated or vmapped (a field may hold a (B,) array under ``jax.vmap``).
    Construct with keyword SI values (``Params(K=2e9)``), or in the rig's units with
    [`paper`][tbsjax.Params.paper] / [`from_rig`][tbsjax.Params.from_rig]. The defaults are Table B1 of the paper plus
    the default tripod geometry.

    Attributes:
        m1: crank mass (kg).
        m2: connecting-link mass (kg).
        m3: slider (shaft B3) mass (kg).
        m4: groove (sleeve) mass (kg).
        l1: crank length O1O2 (m).
        l2: link length O2O3 (m).
        l3: distance from O3 to the tripod plane along the shaft (m).
        rho1: crank mass-centre distance from O1 (m).
        rho2: link mass-centre distance from O2 (m).
        rho3: slider mass-centre distance from O3 (m).
        J1: crank inertia about its mass centre (kg·m²).
        J2: link inertia about its mass centre (kg·m²).
        J3: slider inertia about its mass centre (kg·m²).
        J4: groove inertia about its axis (kg·m²).
        R_d: radius of the tripod's pin circle (m).
        b: half-width of a roller's bearing line: the stations sit at s = ±b (m).
        zeta_g: angle of the slider's mass centre off the shaft axis (rad).
        zeta_o: angle of the tripod centre off the shaft axis (rad).
        g: gravity (m/s²).
        K: contact stiffness of the Hertz law p = K δ^1.5 (N/m^1.5).
        mu: contact damping coefficient (N·s/m^(1+n)).
        n: damping exponent of δ (dimensionless, in [0, 3]).
        chi: Hunt–Crossley / Lankarani–Nikravesh damping factor (s/m); 0 uses mu.
        r0: radial clearance of the joint (m, at most 0.1).
        omega: crank speed (rad/s), the drive's set speed.
        theta10: crank angle at t = 0 (rad).
        friction_viscous: groove bearing viscous friction (N·m·s); scenes with
            ``groove_friction`` only.
        friction_coulomb: groove bearing Coulomb friction (N·m).
        friction_smoothing: speed over which the Coulomb friction is smoothed (rad/s).
        motor_slope: DC motor torque–speed slope (N·m·s); ``drive="motor"`` only.
        flywheel_inertia: inertia on the crank shaft with the motor drive (kg·m²).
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
        """The paper's values (Table B1, K = 1e9 N/m^1.5, μ = 2, n = 1) in rig units.

        Args:
            clearance_mm: radial clearance (mm); default 0.07 unless ``r0`` is given.
            rpm: crank speed (rpm); default 75 unless ``omega`` is given.
            **overrides: other fields by SI name (``K=2e9``); ``r0`` / ``omega`` instead
                of the rig units, not both.

        Returns:
            Params: validated parameters.

        Raises:
            InputError: an unknown field, a quantity given twice, or a value out of range.
        """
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
        """Parameters from rig units, every field not given at its default.

        Args:
            clearance_mm: radial clearance (mm, in [0, 100]); sets ``r0``.
            rpm: crank speed (rpm, in (0, 1e5]); sets ``omega``.
            validate: check every field's range ([`validate`][tbsjax.Params.validate]).
            **si_fields: other fields by SI name (``K=...``, ``mu=...``).

        Returns:
            Params: the parameters.

        Raises:
            InputError: an unknown field, a quantity given twice, or a value out of range.
        """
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
        """A copy with some fields changed.

        Args:
            **changes: fields by SI name; values may be traced (inside jit or grad).

        Returns:
            Params: the copy (not validated: traced values cannot be).

        Raises:
            InputError: an unknown field name.
        """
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
        """Crank speed (rpm)."""
        return self.omega / RPM

    @property
    def clearance_mm(self):
        """Radial clearance (mm)."""
        return self.r0 / MM

    @property
    def period(self):
        """One crank revolution (s)."""
        return 2.0 * jnp.pi / self.omega

    def validate(self) -> Params:
        """Check every field's range.

        Only concrete (non-traced) values are checked; batched fields element-wise.

        Returns:
            Params: self, so that construction can chain it.

        Raises:
            InputError: naming the first field outside its allowed range.
        """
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
        """The fields as plain floats (SI), e.g. for a JSON sidecar.

        Returns:
            dict: field name -> float; a batched field becomes a list.
        """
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
