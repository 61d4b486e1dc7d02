"""The static scene: which effects exist, which outputs are wanted, how to solve.

A ``Scene`` and a ``SolverConfig`` are frozen, hashable Python data fixed
per compile. Python ``if`` statements on their fields run at trace time, so an effect
that is switched off never enters the compiled graph (MuJoCo MJX's disable-flag
pattern). Everything numeric that a user might vary (K, μ, r0, ω, …) lives in
``tbsjax.Params`` instead and is traced.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from .errors import InputError

OBSERVABLES = (
    "theta1", "alpha", "beta", "y3", "y3_ddot", "Md", "Md0", "Fy",
    "Fa_1", "Fa_2", "Fa_3", "phi_1", "phi_2", "phi_3",
    "lam_1", "lam_2", "lam_3", "F1y",
)
#: observables that exist only when the joint has clearance
CONTACT_OBSERVABLES = ("Fy", "Fa_1", "Fa_2", "Fa_3", "phi_1", "phi_2", "phi_3",
                       "lam_1", "lam_2", "lam_3")
#: SI unit suffix of each observable in trace files (MODEL.md: ``name_unit``)
UNITS = {
    "theta1": "rad", "alpha": "rad", "beta": "rad", "y3": "m", "y3_ddot": "m_s2",
    "Md": "Nm", "Md0": "Nm", "Fy": "N", "Fa_1": "N", "Fa_2": "N", "Fa_3": "N",
    "phi_1": "rad", "phi_2": "rad", "phi_3": "rad", "lam_1": "bool", "lam_2": "bool",
    "lam_3": "bool", "F1y": "N",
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
                raise InputError("groove_friction: must be 'off' when joint = 'ideal' (the sleeve does not move)")
            if self.drive != "constant_speed":
                raise InputError("drive: joint = 'ideal' is solved in closed form and needs drive = 'constant_speed'")
            if self.energy_audit:
                raise InputError("energy_audit: needs joint = 'clearance' (the ideal joint "
                                 "integrates nothing; its energy balance is exact)")
            if self.outputs == OBSERVABLES:  # "everything": everything this scene has
                object.__setattr__(self, "outputs", tuple(o for o in OBSERVABLES
                                                          if o not in CONTACT_OBSERVABLES))
            bad = [o for o in self.outputs if o in CONTACT_OBSERVABLES]
            if bad:
                raise InputError(f"outputs: {', '.join(bad)} need joint = 'clearance'")
        if not self.groove_rotation and self.groove_friction != "off":
            raise InputError("groove_friction: needs groove_rotation = true (a fixed sleeve has no bearing moment)")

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

    def replace(self, **changes) -> "Scene":
        names = {f.name for f in fields(self)}
        for k in changes:
            if k not in names:
                raise InputError(f"unknown scene key {k!r}; allowed: {', '.join(sorted(names))}")
        return replace(self, **changes)


SOLVERS_IMPLICIT = ("Kvaerno3", "Kvaerno4", "Kvaerno5")
SOLVERS_EXPLICIT = ("Tsit5", "Dopri5", "Dopri8", "Bosh3", "Heun")
#: stage solvers of the implicit (Kvaerno) solvers
NEWTONS = ("fused", "newton", "chord", "verychord")


@dataclass(frozen=True)
class SolverConfig:
    """Static solver settings (changing them recompiles).

    Attributes:
        name: any diffrax solver class name (``'Kvaerno5'`` default; ``'Kvaerno3'``,
            ``'Kvaerno4'``, ``'Tsit5'``, ``'Dopri5'``, ``'Dopri8'``, …).
        rtol: relative tolerance of the PID step-size controller.
        atol: absolute tolerance, relative to each state's characteristic scale (angles:
            r0/l-based, rates: ω-based), so one number means the same for α (µrad) and the
            crank-link angle.
        pcoeff: proportional coefficient of the PID controller (diffrax's defaults 0, 1, 0
            are an I controller; non-smooth contact onset prefers a damped PI).
        icoeff: integral coefficient of the PID controller.
        dcoeff: derivative coefficient of the PID controller.
        max_steps: step budget of one solve (static: a changed budget recompiles).
        newton: stage solver of the Kvaerno solvers: ``'fused'`` (default: the same
            Kvaerno tableau stepped by [`FusedKvaerno`][tbsjax.esdirk.FusedKvaerno], a simplified
            Newton iteration with a re-used Jacobian; other implicit diffrax solvers,
            which it does not cover, then use ``'newton'``), or diffrax's own Kvaerno with
            an optimistix root finder: ``'newton'`` (optimistix Newton), ``'chord'``
            (Jacobian once per step) or ``'verychord'`` (diffrax's default). Costs:
            docs/accuracy.md.
        root_tol_factor: (1/s) for ``'newton'``/``'chord'``: the root finder's tolerance
            on the stage derivatives is the controller's on the states times this (see
            ``tbsjax.solve.make_solver``).
        kappa: for ``'fused'``: a stage is accepted when its estimated iteration error is
            ≤ kappa in the controller's error norm (Hairer & Wanner: 0.01–0.1).
        max_iters: for ``'fused'``: Newton iterations per stage before the Jacobian is
            recomputed (and, failing again, the step is rejected).
        dt0: initial step (s); the paper used 1e-5 s.
    """

    name: str = "Kvaerno5"
    rtol: float = 1e-6
    atol: float = 1e-6
    pcoeff: float = 0.3
    icoeff: float = 0.4
    dcoeff: float = 0.0
    max_steps: int = 200_000
    newton: str = "fused"
    dt0: float = 1e-5
    root_tol_factor: float = 100.0
    kappa: float = 0.05
    max_iters: int = 6

    def __post_init__(self):
        import diffrax

        solver = getattr(diffrax, str(self.name), None)
        if not isinstance(solver, type) or not issubclass(solver, diffrax.AbstractSolver):
            raise InputError(f"solver: unknown diffrax solver {self.name!r}; e.g. "
                             f"{', '.join(SOLVERS_IMPLICIT + SOLVERS_EXPLICIT)}")
        # The PID controller needs an error estimate, and the vector field is one ODETerm:
        # fixed-step (Euler), SDE and split (KenCarp, SemiImplicitEuler) solvers would only
        # fail later, inside the compile.
        if (not issubclass(solver, diffrax.AbstractAdaptiveSolver)
                or getattr(solver, "term_structure", None) is not diffrax.AbstractTerm):
            raise InputError(f"solver: {self.name!r} is not an adaptive ODE solver; use one of "
                             f"{', '.join(SOLVERS_IMPLICIT + SOLVERS_EXPLICIT)}")
        for name, lo, hi in (("rtol", 1e-14, 1.0), ("atol", 1e-16, 1.0)):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not (lo <= v <= hi):
                raise InputError(f"{name}: must be a number in [{lo:g}, {hi:g}], got {v!r}")
        if not isinstance(self.max_steps, int) or self.max_steps < 10:
            raise InputError(f"max_steps: must be an integer >= 10, got {self.max_steps!r}")
        if self.newton not in NEWTONS:
            raise InputError(f"newton: must be one of {', '.join(map(repr, NEWTONS))}, got {self.newton!r}")
        if isinstance(self.kappa, bool) or not isinstance(self.kappa, (int, float)) \
                or not (1e-6 <= self.kappa <= 1.0):
            raise InputError(f"kappa: must be a number in [1e-06, 1], got {self.kappa!r}")
        if isinstance(self.max_iters, bool) or not isinstance(self.max_iters, int) \
                or not (1 <= self.max_iters <= 50):
            raise InputError(f"max_iters: must be an integer in [1, 50], got {self.max_iters!r}")
        if not (isinstance(self.root_tol_factor, (int, float)) and self.root_tol_factor > 0):
            raise InputError(f"root_tol_factor: must be > 0 1/s, got {self.root_tol_factor!r}")
        if not (isinstance(self.dt0, (int, float)) and 0 < self.dt0 < 1.0):
            raise InputError(f"dt0: must be in (0, 1) s, got {self.dt0!r}")
        for name in ("pcoeff", "icoeff", "dcoeff"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 <= v <= 2):
                raise InputError(f"{name}: must be a number in [0, 2], got {v!r}")
        if self.icoeff == 0 and self.pcoeff == 0:
            raise InputError("icoeff: must be > 0 when pcoeff = 0 (the step size would never adapt)")

    @property
    def implicit(self) -> bool:
        import diffrax

        return issubclass(getattr(diffrax, self.name), diffrax.AbstractImplicitSolver)

    def replace(self, **changes) -> "SolverConfig":
        return replace(self, **changes)
