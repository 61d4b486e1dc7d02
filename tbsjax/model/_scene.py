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
#: observables that exist only when the joint has clearance
CONTACT_OBSERVABLES = ("Fy", "Fa_1", "Fa_2", "Fa_3", "phi_1", "phi_2", "phi_3", "lam_1", "lam_2", "lam_3")
#: SI unit suffix of each observable in trace files (MODEL.md: ``name_unit``)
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

JOINTS = ("clearance", "ideal")
DAMPINGS = ("none", "paper", "hunt_crossley", "lankarani_nikravesh")
FRICTIONS = ("off", "viscous", "coulomb")
DRIVES = ("constant_speed", "motor")


def _choice(name, value, allowed):
    if value not in allowed:
        raise InputError(f"{name}: must be one of {', '.join(map(repr, allowed))}, got {value!r}")


@dataclass(frozen=True)
class Scene:
    """Static description of the physics to simulate (changing it recompiles).

    Attributes:
        joint: ``'clearance'`` (the TBS model, MODEL.md) or ``'ideal'`` (the nominal 1-DOF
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
        outputs: observables to compute (names of MODEL.md); others are not computed. The
            default, all of them, means all that the scene has (an ideal joint has no
            contact observables); naming one it lacks is an error.
        energy_audit: integrate the drive's work and the contact dissipation alongside the
            motion (two extra quadrature states) for energy-balance checks.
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
        whose one degree of freedom is prescribed and solved in closed form."""
        if self.joint == "ideal":
            return ()
        idx = [1, 2]
        if self.drive == "motor":
            idx = [0] + idx
        if self.groove_rotation:
            idx.append(3)
        return tuple(idx)

    def replace(self, **changes) -> Scene:
        names = {f.name for f in fields(self)}
        for k in changes:
            if k not in names:
                raise InputError(f"unknown scene key {k!r}; allowed: {', '.join(sorted(names))}")
        return replace(self, **changes)
