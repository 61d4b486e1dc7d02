"""Running the model for the paper study: conditions, solver, batches and the runs read.

The conditions, the solver, batches of quasi-steady cycles and the runs each figure and
claim reads.

Two contact dampings are run everywhere, because the paper's μ = 2 N·s/m (n = 1) is
essentially elastic at K = 1e9 (an impact loses ~1e-7 of its energy): then the shaft
rattles and the quasi-steady cycle need not be unique, while the paper's figures look
like settled contact. ``damped`` (μ = 3.5e7: an impact at 1 cm/s loses ~20 % of its
energy) settles; ``elastic`` is the paper's μ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache

import jax
import jax.numpy as jnp
import numpy as np

from tbsjax.model import Params, Scene, evaluate
from tbsjax.solve import SolverConfig, solve_cycles

from .loads import nominal_loads
from .metrics import Cycle, cycle_metrics

MU_PAPER = 2.0
#: impacts at 1 cm/s lose ~20 % of their energy (tests/conftest.py: MU_DAMPED)
MU_DAMPED = 3.5e7
DAMPINGS = {"damped": MU_DAMPED, "elastic": MU_PAPER}
#: explicit: these runs are not stiff in practice, and an explicit step is far cheaper
#: than a Kvaerno5 step (docs/paper.md)
REPORT_SOLVER = SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7, max_steps=6_000_000)
SWEEP_RPM = (60, 75, 100, 130, 183, 250, 300, 350, 380, 429, 500, 700, 1000, 1500)


def _one_cycle(p, cycles, scene, solver, samples):
    raw = solve_cycles(
        p, cycles, scene=scene, solver=solver, samples=samples, adjoint="forward"
    )  # primal only: the fastest loops
    # α̇ and α̈ from the equations of motion at the saved states (not by differencing)
    ev = jax.vmap(lambda t, y: evaluate(t, y, p, scene))(raw.t, raw.y)
    extra = {"alpha_dot": ev.u[:, 2], "alpha_ddot": ev.u_dot[:, 2]}
    th1 = p.theta10 + p.omega * raw.t
    nom = jax.vmap(lambda a: nominal_loads(a, p, scene.gravity))(th1)
    return raw, extra, nom


@cache
def _compiled(scene: Scene, solver: SolverConfig, samples: int, batched: bool):
    fn = lambda p, c: _one_cycle(p, c, scene, solver, samples)  # noqa: E731
    return jax.jit(jax.vmap(fn) if batched else fn)


def stack_params(params: list[Params]) -> Params:
    """B parameter sets as one Params with a leading axis B (for jax.vmap).

    Args:
        params: B parameter sets.

    Returns:
        Params: every field a (B,) array.
    """
    return jax.tree.map(lambda *xs: jnp.stack(xs), *params)


def solve_batch(
    params: list[Params],
    cycles,
    labels=None,
    *,
    scene: Scene = Scene(),
    solver: SolverConfig = REPORT_SOLVER,
    samples: int = 1440,
    batched: bool = False,
) -> list[Cycle]:
    """Solve several parameter sets with one compiled function.

    Args:
        params: B parameter sets.
        cycles: revolutions per set, a number or (B,) (the last one is observed).
        labels: B names of the runs (None: their indices).
        scene: what the solves model.
        solver: the solver settings.
        samples: saved samples over the observed revolution.
        batched: True: one jax.vmap call (members step in lockstep, so it costs B × the
            slowest member's steps); False (default): a loop over one jitted solve, which
            costs the sum of the members' steps. On a CPU the loop is the cheaper
            (tools/paper_report.py measures both, docs/paper.md); a batch pays where a
            step of B members costs about one member's (accelerators).

    Returns:
        list[Cycle]: B cycles, each sorted by crank angle over the last revolution.
    """
    B = len(params)
    cyc = np.broadcast_to(np.asarray(cycles, np.float64), (B,))
    fn = _compiled(scene, solver, samples, batched)
    if batched:
        res = jax.block_until_ready(fn(stack_params(params), jnp.asarray(cyc)))
        members = [jax.tree.map(lambda x: x[i], res) for i in range(B)]
    else:
        members = [jax.block_until_ready(fn(p, jnp.asarray(c))) for p, c in zip(params, cyc)]
    out = []
    for i, (raw, extra, nom) in enumerate(members):
        ang = np.degrees(np.mod(np.asarray(raw.observables["theta1"]), 2 * np.pi))
        order = np.argsort(ang)
        obs = {k: np.asarray(v)[order] for k, v in raw.observables.items()}
        obs.update({k: np.asarray(v)[order] for k, v in extra.items()})
        nm = {k: np.asarray(v)[order] for k, v in nom.items()}
        out.append(
            Cycle(
                labels[i] if labels else str(i),
                params[i],
                ang[order],
                obs,
                nm,
                float(cyc[i]),
                int(raw.steps),
                bool(raw.ok),
            )
        )
    return out


def paper_params(damping: str, **kw) -> Params:
    """The paper's parameters with one of the two dampings (``"damped"``, ``"elastic"``).

    Args:
        damping: a key of DAMPINGS.
        **kw: further ``Params.paper`` keywords (clearance_mm, rpm, geometry, ...).

    Returns:
        Params: the paper's parameters with μ of that damping.
    """
    return Params.paper(mu=DAMPINGS[damping], **kw)


def main_runs(geometries: dict, cycles: float, samples: int) -> dict[str, Cycle]:
    """Runs of Figs 5–14: each geometry × damping × (0.07 and 0.13 mm at 75 and 183 rpm).

    Args:
        geometries: geometry name -> its ``Params.paper`` keywords.
        cycles: revolutions per run (the last one is observed).
        samples: saved samples over the observed revolution.

    Returns:
        dict: "geometry/damping/clearance/speed" label -> its Cycle.
    """
    conds = [(0.07, 75.0), (0.13, 75.0), (0.07, 183.0), (0.13, 183.0)]
    params, labels = [], []
    for gname, geo in geometries.items():
        for d in DAMPINGS:
            for r0, rpm in conds:
                params.append(paper_params(d, clearance_mm=r0, rpm=rpm, **geo))
                labels.append(f"{gname}/{d}/{r0:g}mm/{rpm:g}rpm")
    cyc = solve_batch(params, cycles, labels, samples=samples)
    return {c.label: c for c in cyc}


def speed_sweep(rpms, geo: dict, samples: int, min_cycles: float = 6.0, clearance_mm: float = 0.13) -> dict:
    """δ_α and η_Md against speed (Fig. 15), both dampings.

    Faster runs get more revolutions (min_cycles·√(rpm/75), at most 30) so that they
    also settle: 6 cycles are 4.8 s of simulated time at 75 rpm, 27 cycles 1.1 s at
    1500 rpm.

    Args:
        rpms: the crank speeds, rpm.
        geo: the geometry's ``Params.paper`` keywords.
        samples: saved samples over the observed revolution.
        min_cycles: revolutions at 75 rpm (and at least this many at any speed).
        clearance_mm: the radial clearance, mm.

    Returns:
        dict: damping -> {"rpm", "delta_alpha" (rad), "eta_Md" (N·m), "cycles", "steps",
        "ok", "min_groups"}, lists in speed order.
    """
    params, cycles, keys = [], [], []
    for d in DAMPINGS:
        for rpm in rpms:
            params.append(paper_params(d, clearance_mm=clearance_mm, rpm=float(rpm), **geo))
            cycles.append(float(np.clip(np.ceil(min_cycles * math.sqrt(rpm / 75.0)), min_cycles, 30)))
            keys.append((d, rpm))
    res = solve_batch(params, cycles, [f"{d}/{r}" for d, r in keys], samples=samples)
    out = {
        d: {"rpm": [], "delta_alpha": [], "eta_Md": [], "cycles": [], "steps": [], "ok": [], "min_groups": []}
        for d in DAMPINGS
    }
    for (d, rpm), c in zip(keys, res):
        m = cycle_metrics(c)
        s = out[d]
        s["rpm"].append(float(rpm))
        s["delta_alpha"].append(m["delta_alpha_rad"])
        s["eta_Md"].append(m["eta_Md_Nm"])
        s["cycles"].append(c.cycles)
        s["steps"].append(c.steps)
        s["ok"].append(c.ok)
        s["min_groups"].append(m["min_groups"])
    return out


def geometry_sim_scan(
    tuned: dict, offsets_mm=(-2.0, -1.0, 1.0, 2.0), cycles: float = 8.0, samples: int = 1440
) -> list[dict]:
    """Simulated check of the predictor's fragility: the tuned geometry with l3 moved by a few mm.

    Damped, 0.07 mm, 75 rpm: predicted change angles against the simulated tilt onset
    and δ_α.

    Args:
        tuned: the tuned geometry's ``Params.paper`` keywords (l3 among them, m).
        offsets_mm: the offsets of l3, mm.
        cycles: revolutions per run (the last one is observed).
        samples: saved samples over the observed revolution.

    Returns:
        list[dict]: one row per offset (predicted and simulated angles, deg; δ_α, mrad).
    """
    ps = [paper_params("damped", **{**tuned, "l3": tuned["l3"] + o * 1e-3}) for o in offsets_mm]
    rows = []
    for off, c in zip(
        offsets_mm, solve_batch(ps, cycles, [f"{o:+g}mm" for o in offsets_mm], samples=samples)
    ):
        m = cycle_metrics(c)
        rows.append(
            {
                "l3_offset_mm": off,
                "predicted_deg": m["predicted_change_deg"],
                "sim_onset_deg": m["tilt_onset_deg"],
                "delta_alpha_mrad": m["delta_alpha_rad"] * 1e3,
                "min_groups": m["min_groups"],
                "ok": c.ok,
            }
        )
    return rows


@dataclass
class Report:
    """What a report run holds: its runs, speed sweep, geometry study, claims, timing.

    Attributes:
        runs: run name -> its Cycle.
        sweep: damping -> the speed sweep's {"rpm", "delta_alpha", "eta_Md", ...}.
        geometry: the geometry study (tuned geometry, scans).
        claims: the judged claims, one dict each.
        timing: what each part of the report took, s.
    """

    runs: dict = field(default_factory=dict)  # name -> Cycle
    sweep: dict = field(default_factory=dict)  # damping -> {'rpm','delta_alpha','eta_Md',...}
    geometry: dict = field(default_factory=dict)
    claims: list = field(default_factory=list)
    timing: dict = field(default_factory=dict)
