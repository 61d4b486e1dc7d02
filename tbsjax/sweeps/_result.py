"""A sweep's results (the *assemble* phase of [`tbsjax.sweep`][tbsjax.sweep]).

The [`SweepResult`][tbsjax.SweepResult] dataclass, its CSV columns and JSON sidecar.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model._params import Params
from ..model._scene import Scene
from ..solve._config import SolverConfig
from ..solve._simulate import status_name
from ._grid import RIG_UNITS

COLUMNS = {
    "delta_alpha": "delta_alpha_rad",
    "eta_Md": "eta_Md_Nm",
    "max_abs_y3_ddot": "max_abs_y3_ddot_m_s2",
    "max_contact_force": "max_contact_force_N",
}
"""Per-member figure -> its unit-suffixed CSV column."""
_FIELD_UNITS_CSV = {"r0": "m", "omega": "rad_s", "K": "N_m1.5", "mu": "N_s_m1+n"}


@dataclass
class SweepResult:
    """A sweep's per-member results: numpy arrays over M members, in grid order.

    A failed member keeps its status and has NaN figures; ``len(result)`` is M.

    Attributes:
        swept: name -> (M,) value of each swept parameter, in the grid's units.
        grid_shape: shape of the Cartesian grid (member arrays reshape to it, C order;
            [`on_grid`][tbsjax.SweepResult.on_grid]).
        delta_alpha: (M,) δ_α (rad, paper eq. 20).
        eta_Md: (M,) η_Md (N·m, paper eq. 21).
        max_abs_y3_ddot: (M,) max |ÿ3| over the saved samples (m/s²).
        max_contact_force: (M,) max over roller groups and samples of Fa_i (N).
        contact_fraction: (M, 3) mean of λ_i over the saved samples, in [0, 1].
        steps: (M,) solver steps, accepted and rejected.
        rejected_steps: (M,) rejected steps.
        status: (M,) diffrax RESULTS codes (0 = successful; [`status_names`][tbsjax.SweepResult.status_names]).
        ok: (M,) bool, status == 0.
        base: the [`Params`][tbsjax.Params] every member started from.
        scene: the [`Scene`][tbsjax.Scene] solved.
        solver: the [`SolverConfig`][tbsjax.SolverConfig] used.
        cycles: revolutions per member (the last observed).
        samples: saved samples per cycle.
        gradients: {(figure, wrt): (M,)} derivatives per unit of ``wrt`` as named.
        traces: name -> (M, samples) kept observables.
        t: (M, samples) their times (s), or None when none were kept.
        timing: how the sweep ran: ``compile_s``, ``run_s``, chunks, devices, order,
            schedule, slots, ``lockstep_efficiency``, ...
        steady: with ``steady="periodic"``: per-member label, period, source, largest
            multiplier, contraction, orbit_status, path (settled / newton / unsettled /
            failed), Newton iterations, revolutions, spreads and strobe samples; else
            empty.
    """

    swept: dict[str, np.ndarray]
    grid_shape: tuple[int, ...]
    delta_alpha: np.ndarray
    eta_Md: np.ndarray
    max_abs_y3_ddot: np.ndarray
    max_contact_force: np.ndarray
    contact_fraction: np.ndarray
    steps: np.ndarray
    rejected_steps: np.ndarray
    status: np.ndarray
    ok: np.ndarray
    base: Params
    scene: Scene
    solver: SolverConfig
    cycles: int
    samples: int
    gradients: dict = field(default_factory=dict)
    traces: dict = field(default_factory=dict)
    t: np.ndarray | None = None
    timing: dict = field(default_factory=dict)
    steady: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.steps)

    @property
    def status_names(self) -> list[str]:
        """The members' status names (``"successful"``, ``"max_steps_reached"``, ...)."""
        return [status_name(s) for s in self.status]

    @property
    def n_failed(self) -> int:
        """How many members did not reach their end."""
        return int(np.sum(~self.ok))

    @property
    def lockstep_efficiency(self) -> float:
        """Σ steps / Σ slot capacity used (1 = no idle slot; NaN when not measured)."""
        return self.timing.get("lockstep_efficiency", float("nan"))

    def on_grid(self, values) -> np.ndarray:
        """Reshape a member array to the grid's shape (first key = axis 0).

        Args:
            values: (M, ...) per-member values.

        Returns:
            numpy.ndarray: (*grid_shape, ...) the same values.
        """
        values = np.asarray(values)
        return values.reshape(self.grid_shape + values.shape[1:])

    def member_params(self, i: int) -> Params:
        """The parameters of one member, e.g. to re-run it with [`tbsjax.simulate`][tbsjax.simulate].

        Args:
            i: the member's index (grid order).

        Returns:
            Params: the base with the member's swept values set (SI).
        """
        kw = {}
        for n, v in self.swept.items():
            fld, scale = RIG_UNITS.get(n, (n, 1.0))
            kw[fld] = float(v[i]) * scale
        return self.base.replace(**kw)

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns: swept parameters first, then the figures, steps and status.

        Returns:
            dict[str, numpy.ndarray]: unit-suffixed column name -> (M,) values.
        """
        cols = {swept_column(n): v for n, v in self.swept.items()}
        for k, col in COLUMNS.items():
            cols[col] = getattr(self, k)
        for i in range(3):
            cols[f"contact_fraction_{i + 1}"] = self.contact_fraction[:, i]
        for (fig, wrt), g in self.gradients.items():
            cols[gradient_column(fig, wrt)] = g
        if self.steady:  # steady="periodic" (_steady.py)
            st = self.steady
            cols["steady"] = st["label"]
            cols["period_rev"] = st["period"]
            cols["steady_source"] = st["source"]
            cols["steady_path"] = st["path"]
            cols["max_abs_multiplier"] = st["max_multiplier"]
            cols["contraction"] = st["contraction"]
            cols["settling_revolutions"] = st["revolutions"]
            cols["delta_alpha_spread_rad"] = st["delta_alpha_spread"]
            cols["eta_Md_spread_Nm"] = st["eta_Md_spread"]
            for j in range(st["strobe_alpha"].shape[1]):
                cols[f"alpha_strobe_{j + 1}_rad"] = st["strobe_alpha"][:, j]
            for j in range(st["strobe_Md_dev"].shape[1]):
                cols[f"Md_dev_strobe_{j + 1}_Nm"] = st["strobe_Md_dev"][:, j]
        cols["steps"] = self.steps
        cols["rejected_steps"] = self.rejected_steps
        cols["status"] = np.asarray(self.status_names, dtype=object)
        return cols

    def sidecar(self) -> dict:
        """The JSON sidecar: grid, scene, solver, base parameters, counts, timing.

        Returns:
            dict: JSON-serialisable.
        """
        from dataclasses import asdict

        return {
            "grid": {swept_column(n): v.tolist() for n, v in self.swept.items()},
            "grid_shape": list(self.grid_shape),
            "cycles": self.cycles,
            "samples": self.samples,
            "scene": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self.scene).items()},
            "solver": asdict(self.solver),
            "base_params": self.base.to_dict(),
            "members": len(self),
            "failed": self.n_failed,
            "timing": self.timing,
        }

    def to_csv(self, path, *, sidecar: bool = True):
        """Write the CSV (one row per member) and a JSON sidecar (same stem), atomically.

        Args:
            path: the CSV's path; the sidecar gets the same stem and ``.json``.
            sidecar: also write the sidecar.

        Returns:
            list[Path]: the paths written.
        """
        import json
        from pathlib import Path

        from ..io._traces import atomic_outputs

        path = Path(path)
        paths = [path] + ([path.with_suffix(".json")] if sidecar else [])
        with atomic_outputs(*paths) as tmp:
            write_columns(tmp[0], self.columns())
            if sidecar:
                tmp[1].write_text(json.dumps(self.sidecar(), indent=2) + "\n")
        return paths


def swept_column(name: str) -> str:
    """The CSV header of a swept parameter.

    Args:
        name: a grid key (a Params field or a rig unit).

    Returns:
        str: rig units as given (``rpm``), SI fields unit-suffixed (``r0_m``), a
        dimensionless field bare (``n``).
    """
    if name in RIG_UNITS:
        return name
    unit = _FIELD_UNITS_CSV.get(name) or _si_unit(name)
    return name if unit == "-" else f"{name}_{unit}"  # dimensionless (n): bare name


def gradient_column(figure: str, wrt: str) -> str:
    """The CSV header of a sweep gradient.

    Args:
        figure: a [`DIFFERENTIABLE`][tbsjax.sweeps.DIFFERENTIABLE] figure.
        wrt: the grid key it is differentiated by.

    Returns:
        str: e.g. ``('delta_alpha', 'r0') -> 'd_delta_alpha_rad__d_r0_m'``.
    """
    return f"d_{COLUMNS[figure]}__d_{swept_column(wrt)}"


def _si_unit(name):
    from ..model._params import _UNITS

    return _UNITS[name].replace("·", "_").replace("/", "_").replace("^", "").replace("²", "2")


def write_columns(path, columns: dict):
    """Write named columns as CSV: floats at full precision, ints and strings as they are.

    Args:
        path: the file to write (not atomically: wrap in [`tbsjax.io.atomic_outputs`][tbsjax.io.atomic_outputs]).
        columns: header name -> (M,) values, all of one length.
    """
    import csv

    names = list(columns)
    cols = [np.asarray(columns[n]) for n in names]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*cols):
            w.writerow([_cell(x) for x in row])


def _cell(x):
    if isinstance(x, (str, np.str_)):
        return str(x)
    if isinstance(x, (bool, np.bool_)):
        return int(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    return repr(float(x))
