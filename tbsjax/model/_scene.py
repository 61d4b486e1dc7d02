"""The static scene: which effects exist, which outputs are wanted, how to solve.

A ``Scene`` and a ``SolverConfig`` are frozen, hashable Python data fixed
per compile. Python ``if`` statements on their fields run at trace time, so an effect
that is switched off never enters the compiled graph (MuJoCo MJX's disable-flag
pattern). Everything numeric that a user might vary (K, μ, r0, ω, …) lives in
``tbsjax.Params`` instead and is traced.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

from .._errors import InputError

OBSERVABLES = (
    "theta1",
    "alpha",
    "beta",
    "y3",
    "y3_ddot",
    "Md",
    "Md0",
    "Fy",
    "Fa_1",
    "Fa_2",
    "Fa_3",
    "phi_1",
    "phi_2",
    "phi_3",
    "lam_1",
    "lam_2",
    "lam_3",
    "F1y",
)
"""Every observable a solve can compute, in their canonical order (docs/conventions.md's names, SI):
``theta1`` crank angle (rad, unwrapped), ``alpha`` = θ3 and ``beta`` = θ4 (rad), ``y3``
(m) and ``y3_ddot`` (m/s², from the equations of motion) of C3, ``Md`` the input torque
and ``Md0`` the nominal mechanism's at the same crank angle (N·m), ``Fy`` the groove's
y-force on the shaft (N), ``Fa_i`` the contact force of roller group i (N), ``phi_i`` its
direction from +z toward +y (rad), ``lam_i`` its contact state (0/1), ``F1y`` the crank's
y-force on the link at O2 (N)."""
CONTACT_OBSERVABLES = ("Fy", "Fa_1", "Fa_2", "Fa_3", "phi_1", "phi_2", "phi_3", "lam_1", "lam_2", "lam_3")
"""The observables that exist only when the joint has clearance (``Scene(joint="clearance")``)."""
UNITS = {
    "theta1": "rad",
    "alpha": "rad",
    "beta": "rad",
    "y3": "m",
    "y3_ddot": "m_s2",
    "Md": "Nm",
    "Md0": "Nm",
    "Fy": "N",
    "Fa_1": "N",
    "Fa_2": "N",
    "Fa_3": "N",
    "phi_1": "rad",
    "phi_2": "rad",
    "phi_3": "rad",
    "lam_1": "bool",
    "lam_2": "bool",
    "lam_3": "bool",
    "F1y": "N",
}
"""Observable -> the SI unit suffix of its trace-file column (docs/conventions.md: ``name_unit``,
e.g. ``y3_ddot_m_s2``)."""

JOINTS = ("clearance", "ideal")
"""The allowed ``Scene.joint`` values."""
DAMPINGS = ("none", "paper", "hunt_crossley", "lankarani_nikravesh")
"""The allowed ``Scene.damping`` laws (docs/effects.md)."""
FRICTIONS = ("off", "viscous", "coulomb")
"""The allowed ``Scene.groove_friction`` models."""
DRIVES = ("constant_speed", "motor")
"""The allowed ``Scene.drive`` models."""


def _choice(name, value, allowed):
    if value not in allowed:
        raise InputError(f"{name}: must be one of {', '.join(map(repr, allowed))}, got {value!r}")


@dataclass(frozen=True)
class Scene:
    """Static description of the physics to simulate: frozen, hashable, fixed per compile.

    Python branches on these fields at trace time, so an effect that is off never enters
    the compiled graph; changing a field compiles a new solve. Construction validates
    every field.

    Attributes:
        joint: ``'clearance'`` (the TBS model, docs/conventions.md) or ``'ideal'`` (the nominal 1-DOF
            mechanism in closed form; no ODE is solved).
        gravity: include gravity (g along −y).
        groove_rotation: the sleeve may rotate about x (θ4 = β is a state); off: a fixed
            sleeve.
        damping: contact damping law: ``'none'``, ``'paper'`` (μ·δ^n·δ̇),
            ``'hunt_crossley'`` or ``'lankarani_nikravesh'`` (K·χ·δ^1.5·δ̇, the same force;
            the names differ in how χ is chosen from a restitution, see docs/effects.md).
        groove_friction: bearing moment M_f on the sleeve: ``'off'``, ``'viscous'``,
            ``'coulomb'`` (smoothed).
        drive: ``'constant_speed'`` (paper assumption 3) or ``'motor'`` (a DC-motor line
            through a flywheel; the crank speed is then a state).
        outputs: observables to compute (names of docs/conventions.md); others are not computed. The
            default, all of them, means all that the scene has (an ideal joint has no
            contact observables); naming one it lacks is an error.
        energy_audit: integrate the drive's work and the contact dissipation alongside the
            motion (two extra quadrature states) for energy-balance checks.

    Raises:
        InputError: an unknown choice, or a combination the model does not have (e.g.
            contact observables of an ideal joint).
    """

    joint: str = "clearance"
    gravity: bool = True
    groove_rotation: bool = True
    damping: str = "paper"
    groove_friction: str = "off"
    drive: str = "constant_speed"
    outputs: tuple[str, ...] = OBSERVABLES
    energy_audit: bool = False

    def __post_init__(self):
        _choice("joint", self.joint, JOINTS)
        _choice("damping", self.damping, DAMPINGS)
        _choice("groove_friction", self.groove_friction, FRICTIONS)
        _choice("drive", self.drive, DRIVES)
        for name in ("gravity", "groove_rotation", "energy_audit"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"{name}: must be true or false, got {getattr(self, name)!r}")
        outs = self.outputs
        if isinstance(outs, str):
            outs = (outs,)
        outs = tuple(outs)
        for o in outs:
            if o not in OBSERVABLES:
                raise InputError(f"outputs: unknown observable {o!r}; allowed: {', '.join(OBSERVABLES)}")
        if not outs:
            raise InputError("outputs: must name at least one observable")
        object.__setattr__(self, "outputs", tuple(o for o in OBSERVABLES if o in outs))
        if self.joint == "ideal":
            if self.groove_friction != "off":
                raise InputError(
                    "groove_friction: must be 'off' when joint = 'ideal' (the sleeve does not move)"
                )
            if self.drive != "constant_speed":
                raise InputError(
                    "drive: joint = 'ideal' is solved in closed form and needs drive = 'constant_speed'"
                )
            if self.energy_audit:
                raise InputError(
                    "energy_audit: needs joint = 'clearance' (the ideal joint "
                    "integrates nothing; its energy balance is exact)"
                )
            if self.outputs == OBSERVABLES:  # "everything": everything this scene has
                object.__setattr__(
                    self, "outputs", tuple(o for o in OBSERVABLES if o not in CONTACT_OBSERVABLES)
                )
            bad = [o for o in self.outputs if o in CONTACT_OBSERVABLES]
            if bad:
                raise InputError(f"outputs: {', '.join(bad)} need joint = 'clearance'")
        if not self.groove_rotation and self.groove_friction != "off":
            raise InputError(
                "groove_friction: needs groove_rotation = true (a fixed sleeve has no bearing moment)"
            )

    @property
    def free_coordinates(self) -> tuple[int, ...]:
        """Indices into q = [θ1, θ2, θ3, θ4] that are integrated as states.

        θ2, θ3 always (with clearance the link and the shaft tilt are free), θ1 only
        with the motor drive, θ4 only with a rotating groove; none for the ideal joint,
        whose one degree of freedom is prescribed and solved in closed form.

        Returns:
            tuple[int, ...]: the indices, ascending.
        """
        if self.joint == "ideal":
            return ()
        idx = [1, 2]
        if self.drive == "motor":
            idx = [0] + idx
        if self.groove_rotation:
            idx.append(3)
        return tuple(idx)

    def replace(self, **changes) -> Scene:
        """A copy with some fields changed (validated like a new Scene).

        Args:
            **changes: fields by name.

        Returns:
            Scene: the copy.

        Raises:
            InputError: an unknown field or an invalid combination.
        """
        names = {f.name for f in fields(self)}
        for k in changes:
            if k not in names:
                raise InputError(f"unknown scene key {k!r}; allowed: {', '.join(sorted(names))}")
        return replace(self, **changes)
