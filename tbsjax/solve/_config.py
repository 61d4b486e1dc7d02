"""Static solver settings: which diffrax solver, its tolerances and controller coefficients.

Hashable; a change recompiles.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .._errors import InputError

SOLVERS_IMPLICIT = ("Kvaerno3", "Kvaerno4", "Kvaerno5")
"""The implicit diffrax solvers tbsjax names in its help and tests (any adaptive diffrax
ODE solver is accepted)."""
SOLVERS_EXPLICIT = ("Tsit5", "Dopri5", "Dopri8", "Bosh3", "Heun")
"""The explicit diffrax solvers tbsjax names in its help and tests."""
NEWTONS = ("fused", "newton", "chord", "verychord")
"""The allowed ``SolverConfig.newton`` stage solvers of the implicit (Kvaerno) solvers."""


@dataclass(frozen=True)
class SolverConfig:
    """Static solver settings: frozen, hashable, fixed per compile (a change recompiles).

    Construction validates every field.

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
            Kvaerno tableau stepped by [`FusedKvaerno`][tbsjax.solve.FusedKvaerno], a simplified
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

    Raises:
        InputError: an unknown or non-adaptive solver, or a setting out of its range.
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
            raise InputError(
                f"solver: unknown diffrax solver {self.name!r}; e.g. "
                f"{', '.join(SOLVERS_IMPLICIT + SOLVERS_EXPLICIT)}"
            )
        # The PID controller needs an error estimate, and the vector field is one ODETerm:
        # fixed-step (Euler), SDE and split (KenCarp, SemiImplicitEuler) solvers would only
        # fail later, inside the compile.
        if (
            not issubclass(solver, diffrax.AbstractAdaptiveSolver)
            or getattr(solver, "term_structure", None) is not diffrax.AbstractTerm
        ):
            raise InputError(
                f"solver: {self.name!r} is not an adaptive ODE solver; use one of "
                f"{', '.join(SOLVERS_IMPLICIT + SOLVERS_EXPLICIT)}"
            )
        for name, lo, hi in (("rtol", 1e-14, 1.0), ("atol", 1e-16, 1.0)):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not (lo <= v <= hi):
                raise InputError(f"{name}: must be a number in [{lo:g}, {hi:g}], got {v!r}")
        if not isinstance(self.max_steps, int) or self.max_steps < 10:
            raise InputError(f"max_steps: must be an integer >= 10, got {self.max_steps!r}")
        if self.newton not in NEWTONS:
            raise InputError(f"newton: must be one of {', '.join(map(repr, NEWTONS))}, got {self.newton!r}")
        if (
            isinstance(self.kappa, bool)
            or not isinstance(self.kappa, (int, float))
            or not (1e-6 <= self.kappa <= 1.0)
        ):
            raise InputError(f"kappa: must be a number in [1e-06, 1], got {self.kappa!r}")
        if (
            isinstance(self.max_iters, bool)
            or not isinstance(self.max_iters, int)
            or not (1 <= self.max_iters <= 50)
        ):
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
        """Whether the solver is implicit (a diffrax ``AbstractImplicitSolver``)."""
        import diffrax

        return issubclass(getattr(diffrax, self.name), diffrax.AbstractImplicitSolver)

    def replace(self, **changes) -> SolverConfig:
        """A copy with some fields changed (validated like a new SolverConfig).

        Args:
            **changes: fields by name.

        Returns:
            SolverConfig: the copy.

        Raises:
            InputError: a setting out of its range.
        """
        return replace(self, **changes)
