"""Parameter sweeps: one vmapped, jit-compiled solve per chunk, sharded over devices.

Contract
--------
``sweep(base, grid={"clearance_mm": "0.06:1.5:16", "rpm": [60, 75, 183]}, ...)`` runs
the Cartesian product of the grid (M members, the first key varying slowest) with
:func:`tbsjax.solve_cycles` under ``jax.vmap`` and returns a :class:`SweepResult` of
numpy arrays of shape (M,) (contact fractions (M, 3)) in the grid's order:

* ``delta_alpha`` (rad) and ``eta_Md`` (N·m): the paper's figures of merit (eq. 20–21);
* ``max_abs_y3_ddot`` (m/s²): max |ÿ3| over the saved samples of the last cycle;
* ``max_contact_force`` (N): max over roller groups and samples of Fa_i;
* ``contact_fraction`` (M, 3): mean of λ_i over the saved samples (fraction of the
  cycle with roller group i in contact);
* ``steps``, ``rejected_steps``, ``status`` (diffrax RESULTS codes), ``ok``.

A member that fails (step budget, Newton divergence…) keeps its status and NaN
observables; the other members are unaffected (solve_cycles never raises).

Grid keys are any :class:`tbsjax.Params` field in SI units (``K``, ``mu``, ``r0``…)
or the rig units ``clearance_mm`` (→ r0) and ``rpm`` (→ ω).

Scheduling
----------
By default (``schedule="pool"``, :mod:`tbsjax.pool`) each device steps ``slots``
members together and hands a finished member's slot to the next member of its share
of the chunk at once, so the batch stays full until the chunk runs dry: members whose
step counts differ 20× (60 against 1500 rpm) no longer wait for each other. Its
members take exactly the steps of single solves (the same diffrax solver and
controller calls, in the same order).

``schedule="lockstep"`` (needed for gradients, ``wrt``) is one vmapped diffrax solve
per chunk: one ``while_loop`` for the whole batch that iterates until the slowest
member has finished, every iteration evaluating the vector field of every member
(finished ones are masked, not skipped). A chunk therefore costs about
``chunk_size × max(steps in chunk)`` member-steps.

Either way, by default (``order="cost"``) members are sorted by expected cost (steps
per cycle grow with the period — 60 rpm needs ~8× the steps of 1500 rpm — and with
contact stiffness, and fall with the clearance) before they are cut into chunks, and
within a chunk they are dealt to the devices round-robin so every device gets the same
mix; the pool then starts the costliest first and ends on the cheapest. Results are
returned in grid order whatever the execution order. ``SweepResult.lockstep_efficiency``
is Σ steps / Σ (slot capacity used): for the lockstep, capacity is members × the
slowest member of their device block; for the pool, slots × the batch's steps.

Devices
-------
Each chunk is laid out along a 1-D ``jax.sharding.Mesh`` over ``devices`` (default:
all of ``jax.devices()``, every host's after ``jax.distributed.initialize()``) with a
``NamedSharding`` of the member axis; the chunk is padded to a multiple of the device
count with copies of its last member. The solve runs under ``jax.shard_map`` so each
device runs its own while-loop over its own members: no cross-device reduction per
step, and a device whose members finish early stops early.
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import dataclass, field, fields

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .errors import InputError
from .params import MM, RPM, Params
from .scene import OBSERVABLES, Scene, SolverConfig
from .pool import run_pool
from .solve import check_run_args, solve_cycles, status_name

#: rig-unit grid keys: name -> (Params field, SI value per rig unit)
RIG_UNITS = {"clearance_mm": ("r0", MM), "rpm": ("omega", RPM)}
#: observables every sweep needs to compute its per-member figures
SWEEP_OUTPUTS = ("alpha", "y3_ddot", "Md", "Md0", "Fa_1", "Fa_2", "Fa_3",
                 "lam_1", "lam_2", "lam_3")
#: per-member figures that have a gradient (contact fractions are piecewise constant)
DIFFERENTIABLE = ("delta_alpha", "eta_Md", "max_abs_y3_ddot", "max_contact_force")
#: CSV column (unit-suffixed) of each per-member figure
COLUMNS = {"delta_alpha": "delta_alpha_rad", "eta_Md": "eta_Md_Nm",
           "max_abs_y3_ddot": "max_abs_y3_ddot_m_s2", "max_contact_force": "max_contact_force_N"}
_FIELD_UNITS_CSV = {"r0": "m", "omega": "rad_s", "K": "N_m1.5", "mu": "N_s_m1+n"}
MESH_AXIS = "members"
ORDERS = ("cost", "given")
SCHEDULES = ("pool", "lockstep")
DEFAULT_SLOTS = 32


# --- grid specification ---------------------------------------------------------------

def _param_names():
    return {f.name for f in fields(Params)}


def check_name(name: str) -> str:
    """A grid key must be a Params field (SI) or a rig unit (clearance_mm, rpm)."""
    if name in RIG_UNITS or name in _param_names():
        return name
    allowed = ", ".join(sorted(RIG_UNITS) + sorted(_param_names()))
    raise InputError(f"unknown sweep parameter {name!r}; allowed: {allowed}")


def parse_values(name: str, spec) -> np.ndarray:
    """Values of one swept parameter, as a 1-D float64 array.

    spec: a number; a sequence of numbers; or text — ``"start:stop:count"`` (count
    evenly spaced values, both ends included), ``"start:stop:count:log"`` (geometric
    spacing, start and stop > 0) or a comma-separated list ``"60,75,183"``.
    Raises InputError naming the parameter for malformed or non-finite values.
    """
    if isinstance(spec, str):
        text = spec.strip()
        if not text:
            raise InputError(f"{name}: empty value list")
        if ":" in text:
            parts = [s.strip() for s in text.split(":")]
            log = len(parts) == 4 and parts[3].lower() == "log"
            if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
                raise InputError(f"{name}: a range must be start:stop:count or start:stop:count:log, "
                                 f"got {spec!r}")
            start, stop = (_number(name, s, spec) for s in parts[:2])
            try:
                count = int(parts[2])
            except ValueError:
                raise InputError(f"{name}: count in start:stop:count must be an integer >= 1, "
                                 f"got {parts[2]!r}") from None
            if count < 1 or count > 1_000_000:
                raise InputError(f"{name}: count in start:stop:count must be in [1, 1000000], "
                                 f"got {count}")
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
    """Cartesian product of the grid: (names, values (M, len(names)), grid shape).
    The first key varies slowest (C order), so ``values.reshape(shape + (k,))``."""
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
    """SI field arrays (M,) of every member: base values with the swept ones set."""
    m = values.shape[0]
    out = {f.name: np.full(m, float(getattr(base, f.name))) for f in fields(Params)}
    for j, n in enumerate(names):
        fld, scale = RIG_UNITS.get(n, (n, 1.0))
        out[fld] = values[:, j] * scale
    return out


def _check_members(names, values, fields_si):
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


def execution_plan(cost: np.ndarray | None, m: int, chunk: int, n_dev: int,
                   return_valid: bool = False):
    """Member index for every slot of every chunk: (n_chunks, chunk) int array.

    Members sorted by descending cost (or kept in grid order when cost is None) are cut
    into chunks; inside a chunk, slot d·(chunk/n_dev) + k of device d holds the member
    of rank k·n_dev + d (round-robin), so each device's block has the same mix. The last
    chunk is padded with its own last member (a valid, equally cheap duplicate); with
    return_valid, also the (n_chunks, chunk) bool mask that is False on the padding."""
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


# --- the compiled chunk -----------------------------------------------------------------

def member_figures(raw) -> dict[str, jnp.ndarray]:
    """Per-member figures from one RawSolution (scalars; NaN for a failed member)."""
    obs = raw.observables
    force = jnp.stack([obs[f"Fa_{i}"] for i in (1, 2, 3)])  # (3, N)
    lam = jnp.stack([obs[f"lam_{i}"] for i in (1, 2, 3)])
    return {
        "delta_alpha": raw.merit["delta_alpha"],
        "eta_Md": raw.merit["eta_Md"],
        "max_abs_y3_ddot": jnp.max(jnp.abs(obs["y3_ddot"])),
        "max_contact_force": jnp.max(force),
        "contact_fraction": jnp.mean(lam, axis=-1),  # (3,)
        "steps": raw.steps,
        "rejected_steps": raw.rejected_steps,
        "status": raw.status,
        "ok": raw.ok,
    }


def kept_figures(raw, keep: tuple = ()) -> dict:
    """member_figures plus the kept traces (and their times when any are kept)."""
    figs = member_figures(raw)
    figs["traces"] = {k: raw.observables[k] for k in keep}
    if keep:
        figs["t"] = raw.t
    return figs


def member_solve(p: Params, cycles, *, scene: Scene, solver: SolverConfig, samples: int,
                 keep: tuple = (), wrt: tuple = (), of: tuple = ()):
    """One member: figures (and kept traces, and d figures/d wrt) — pure, vmap-able.

    wrt: SI Params fields; the derivatives (len(of), len(wrt)) come from forward-mode
    differentiation through the solve (diffrax ForwardMode: one JVP per field)."""
    def run(theta):
        pp = p.replace(**dict(zip(wrt, theta))) if wrt else p
        raw = solve_cycles(pp, cycles, scene=scene, solver=solver, samples=samples,
                           adjoint="forward",  # no reverse mode here: the fast loops
                           batched=True)  # always run under vmap
        figs = kept_figures(raw, keep)
        return jnp.stack([figs[k] for k in of]) if of else jnp.zeros(0), figs

    theta0 = jnp.stack([getattr(p, k) for k in wrt]) if wrt else jnp.zeros(0)
    if not wrt:
        return run(theta0)[1]
    jac, figs = jax.jacfwd(run, has_aux=True)(theta0)
    figs["jacobian"] = jac  # (len(of), len(wrt))
    return figs


_COMPILED: dict = {}


def make_mesh(devices=None) -> Mesh:
    """1-D mesh over `devices` (default all visible devices, every host's)."""
    devs = list(jax.devices() if devices is None else devices)
    if not devs:
        raise InputError("devices: need at least one device")
    return Mesh(np.array(devs), (MESH_AXIS,))


def _chunk_function(mesh: Mesh, *, scene, solver, samples, keep, wrt, of):
    """jit(shard_map(vmap(member_solve))) over the mesh's member axis."""
    batched = jax.vmap(lambda p, c: member_solve(p, c, scene=scene, solver=solver,
                                                 samples=samples, keep=keep, wrt=wrt, of=of),
                       in_axes=(0, None))
    if mesh.devices.size == 1:
        return jax.jit(batched)
    if solver.implicit and solver.newton != "fused":
        # diffrax's own implicit stages (lineax) fail inside shard_map ("pytree does not
        # match out_structure"), so they are partitioned by XLA from the sharded member
        # axis instead: correct, but the devices' loops then advance in lockstep. The
        # fused Kvaerno (the default) has no lineax call and takes the shard_map path.
        member = NamedSharding(mesh, PartitionSpec(MESH_AXIS))
        return jax.jit(batched, in_shardings=(member, NamedSharding(mesh, PartitionSpec())),
                       out_shardings=member)
    # Each device runs its own while-loop over its own members (no per-step collective);
    # check_vma is off because diffrax's internals carry unannotated loop state.
    sharded = jax.shard_map(batched, mesh=mesh, in_specs=(PartitionSpec(MESH_AXIS), PartitionSpec()),
                            out_specs=PartitionSpec(MESH_AXIS), check_vma=False)
    return jax.jit(sharded)


def _pool_function(mesh: Mesh, *, scene, solver, samples, keep, slots, cycles):
    """jit(shard_map(run_pool)): each device re-batches its own share of the queue.

    `cycles` is compiled in (a constant): measured 15-20% faster per sweep than passing
    it as an argument, for a recompile when it changes."""
    def run(p, valid):
        out, stats = run_pool(p, valid, float(cycles), scene=scene, solver=solver,
                              samples=samples, slots=slots,
                              figures=lambda raw: kept_figures(raw, keep))
        return out, jax.tree.map(lambda x: x[None], stats)  # (1,) per device

    if mesh.devices.size == 1:
        return jax.jit(run)
    if solver.implicit and solver.newton != "fused":  # see _chunk_function
        member = NamedSharding(mesh, PartitionSpec(MESH_AXIS))
        return jax.jit(run, in_shardings=(member, member),
                       out_shardings=(member, NamedSharding(mesh, PartitionSpec())))
    spec = PartitionSpec(MESH_AXIS)
    return jax.jit(jax.shard_map(run, mesh=mesh, in_specs=(spec, spec),
                                 out_specs=(spec, spec), check_vma=False))


def _put(tree, sharding):
    """Place a host pytree (leading member axis) on the mesh; every process passes the
    same full arrays and contributes its addressable shards (multi-host safe)."""
    def one(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])
    return jax.tree.map(one, tree)


def _to_host(tree):
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.tree.map(np.asarray, tree)


# --- results -------------------------------------------------------------------------------

@dataclass
class SweepResult:
    """A sweep's per-member results (numpy, grid order; M members).

    swept              name -> (M,) value of each swept parameter in the grid's units
    grid_shape         shape of the Cartesian grid (values reshape to it, C order)
    delta_alpha        (M,) rad;  eta_Md (M,) N·m;  max_abs_y3_ddot (M,) m/s²
    max_contact_force  (M,) N;  contact_fraction (M, 3) in [0, 1]
    steps, rejected_steps, status (M,) int;  ok (M,) bool
    gradients          {(figure, wrt): (M,)} derivatives, per unit of `wrt` as named
    traces             name -> (M, samples) kept observables;  t (M, samples) s
    timing             compile_s, run_s, chunks, chunk_size, devices, order, ...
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

    def __len__(self):
        return len(self.steps)

    @property
    def status_names(self) -> list[str]:
        return [status_name(s) for s in self.status]

    @property
    def n_failed(self) -> int:
        return int(np.sum(~self.ok))

    @property
    def lockstep_efficiency(self) -> float:
        return self.timing.get("lockstep_efficiency", float("nan"))

    def on_grid(self, values) -> np.ndarray:
        """Reshape an (M, ...) member array to the grid's shape (first key = axis 0)."""
        values = np.asarray(values)
        return values.reshape(self.grid_shape + values.shape[1:])

    def member_params(self, i: int) -> Params:
        """The Params of member i (SI), e.g. to re-run it with tbsjax.simulate."""
        kw = {}
        for n, v in self.swept.items():
            fld, scale = RIG_UNITS.get(n, (n, 1.0))
            kw[fld] = float(v[i]) * scale
        return self.base.replace(**kw)

    def columns(self) -> dict[str, np.ndarray]:
        """CSV columns: swept parameters first, then the figures, steps and status."""
        cols = {swept_column(n): v for n, v in self.swept.items()}
        for k, col in COLUMNS.items():
            cols[col] = getattr(self, k)
        for i in range(3):
            cols[f"contact_fraction_{i + 1}"] = self.contact_fraction[:, i]
        for (fig, wrt), g in self.gradients.items():
            cols[gradient_column(fig, wrt)] = g
        cols["steps"] = self.steps
        cols["rejected_steps"] = self.rejected_steps
        cols["status"] = np.asarray(self.status_names, dtype=object)
        return cols

    def sidecar(self) -> dict:
        from dataclasses import asdict

        return {
            "grid": {swept_column(n): v.tolist() for n, v in self.swept.items()},
            "grid_shape": list(self.grid_shape),
            "cycles": self.cycles, "samples": self.samples,
            "scene": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self.scene).items()},
            "solver": asdict(self.solver),
            "base_params": self.base.to_dict(),
            "members": len(self), "failed": self.n_failed,
            "timing": self.timing,
        }

    def to_csv(self, path, *, sidecar: bool = True):
        """Write the CSV (one row per member) and a JSON sidecar (same stem), atomically."""
        import json
        from pathlib import Path

        from .io import atomic_outputs

        path = Path(path)
        paths = [path] + ([path.with_suffix(".json")] if sidecar else [])
        with atomic_outputs(*paths) as tmp:
            write_columns(tmp[0], self.columns())
            if sidecar:
                tmp[1].write_text(json.dumps(self.sidecar(), indent=2) + "\n")
        return paths


def swept_column(name: str) -> str:
    """CSV header of a swept parameter: rig units as given, SI fields unit-suffixed."""
    if name in RIG_UNITS:
        return name
    unit = _FIELD_UNITS_CSV.get(name) or _si_unit(name)
    return name if unit == "-" else f"{name}_{unit}"  # dimensionless (n): bare name


def gradient_column(figure: str, wrt: str) -> str:
    """e.g. ('delta_alpha', 'r0') -> 'd_delta_alpha_rad__d_r0_m'."""
    return f"d_{COLUMNS[figure]}__d_{swept_column(wrt)}"


def _si_unit(name):
    from .params import _UNITS

    return _UNITS[name].replace("·", "_").replace("/", "_").replace("^", "").replace("²", "2")


def write_columns(path, columns: dict):
    """CSV with a header; floats at full precision, ints and strings as they are."""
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


def _progress(file, chunk, chunks, done, members, elapsed_s):
    """One line per chunk; on a terminal, a bar redrawn in place."""
    text = f"sweep: chunk {chunk}/{chunks} ({done}/{members} members) {elapsed_s:.1f} s"
    if getattr(file, "isatty", lambda: False)():
        filled = round(30 * chunk / chunks)
        end = "\n" if chunk == chunks else ""
        print(f"\r[{'#' * filled}{'.' * (30 - filled)}] {text}", end=end, file=file, flush=True)
    else:
        print(text, file=file, flush=True)


# --- the entry point -----------------------------------------------------------------------

def sweep(base: Params | None = None, *, grid: dict, scene: Scene | None = None,
          solver: SolverConfig | None = None, cycles: int = 3, samples: int = 360,
          chunk_size: int | None = None, order: str = "cost", devices=None, keep_traces=(),
          wrt=(), of=("delta_alpha", "eta_Md"), progress=False, schedule: str | None = None,
          slots: int | None = None) -> SweepResult:
    """Run the Cartesian grid of parameters as vmapped, chunked, sharded solves.

    base         Params every member starts from (default: the paper's, Params.paper())
    grid         {name: spec}: name a Params field (SI) or 'clearance_mm' / 'rpm'; spec a
                 number, a list, "start:stop:count[:log]" or "a,b,c" (parse_values)
    scene        Scene (default Scene()); the sweep adds the observables it needs
    solver       SolverConfig (default tbsjax's, Kvaerno5); Tsit5 is ~10× cheaper per
                 cycle on CPU for damped contact (docs/sweeps.md)
    cycles       crank revolutions per member (the last is observed); samples per cycle
    chunk_size   members per compiled call (bounds memory; rounded up to a multiple of
                 the device count; one compile serves every chunk). Default 256 for
                 the pool, 64 for lockstep
    order        'cost' (sort members by expected step count to limit lockstep waste) or
                 'given' (grid order)
    schedule     'pool' (default without `wrt`): `slots` members per device stepped
                 together, a finished member's slot refilled at once from the chunk
                 (tbsjax.pool); 'lockstep': one vmapped diffeqsolve per chunk, which
                 runs until its slowest member is done (needed for `wrt`)
    slots        members stepped together per device by the pool; default: a chunk's
                 members per device / 2.5, at most 32 (the fastest on this 2-core CPU,
                 docs/sweeps.md: 32 for the issue's 80 members on one device, 16 on two)
    devices      devices of the 1-D mesh (default jax.devices())
    keep_traces  observable names whose (M, samples) traces to keep (for Fig. 14 plots)
    wrt          parameters to differentiate by (SI Params fields or clearance_mm/rpm);
                 adds gradients[(figure, name)] (M,) for each figure in `of`
    progress     True (stderr) or a file object: one line per chunk

    Raises InputError for a bad grid or bad values; never raises for a member that
    fails to solve (see SweepResult.status / ok).
    """
    base = Params.paper() if base is None else base
    if not isinstance(base, Params):
        raise InputError(f"base: must be a tbsjax.Params, got {type(base).__name__}")
    scene = Scene() if scene is None else scene
    solver = SolverConfig() if solver is None else solver
    if scene.joint != "clearance":
        raise InputError("scene.joint: a sweep needs joint = 'clearance' (contact figures)")
    check_run_args(cycles, samples)
    if chunk_size is not None and (isinstance(chunk_size, bool) or
                                   not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1):
        raise InputError(f"chunk_size: must be an integer >= 1, got {chunk_size!r}")
    if order not in ORDERS:
        raise InputError(f"order: must be one of {', '.join(map(repr, ORDERS))}, got {order!r}")
    if schedule is not None and schedule not in SCHEDULES:
        raise InputError(f"schedule: must be one of {', '.join(map(repr, SCHEDULES))}, "
                         f"got {schedule!r}")
    if slots is not None and (isinstance(slots, bool) or not isinstance(slots, (int, np.integer))
                              or not 1 <= slots <= 4096):
        raise InputError(f"slots: must be an integer in [1, 4096], got {slots!r}")
    keep = tuple(keep_traces)
    for k in keep:
        if k not in OBSERVABLES:
            raise InputError(f"keep_traces: unknown observable {k!r}")
    wrt = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    of = (of,) if isinstance(of, str) else tuple(of)
    for k in of:
        if k not in DIFFERENTIABLE:
            raise InputError(f"of: must be among {', '.join(DIFFERENTIABLE)}, got {k!r}")
    # SI fields to differentiate by, each once (r0 and clearance_mm share one JVP)
    wrt_field = [RIG_UNITS[w][0] if w in RIG_UNITS else check_name(w) for w in wrt]
    wrt_si = tuple(dict.fromkeys(wrt_field))
    if schedule is None:
        schedule = "lockstep" if wrt_si else "pool"
    if schedule == "pool" and wrt_si:
        raise InputError("schedule: 'pool' computes no derivatives; use schedule='lockstep' "
                         "(the default when wrt is given)")
    if chunk_size is None:
        chunk_size = 256 if schedule == "pool" else 64
    # only what the sweep keeps: each further observable costs at every harvest (measured
    # with all 18 of the default scene: the 80-member grid 1.11 s against 0.80 s)
    scene = scene.replace(outputs=tuple(set(SWEEP_OUTPUTS) | set(keep)))

    names, values, shape = expand_grid(grid)
    fields_si = member_fields(base, names, values)
    _check_members(names, values, fields_si)
    m = values.shape[0]

    mesh = make_mesh(devices)
    n_dev = mesh.devices.size
    chunk = min(int(chunk_size), m)
    chunk = -(-chunk // n_dev) * n_dev
    cost = expected_cost(fields_si, float(cycles)) if order == "cost" else None
    plan, valid = execution_plan(cost, m, chunk, n_dev, return_valid=True)
    pool = schedule == "pool"

    per_dev = chunk // n_dev
    if slots is None:  # members per slot ≈ 2.5: the fastest on this CPU (docs/sweeps.md)
        slots = min(DEFAULT_SLOTS, max(1, math.ceil(per_dev / 2.5)))
    slots = min(int(slots), per_dev)  # run_pool uses no more slots than a device has members
    key = (scene, solver, samples, keep, wrt_si, of if wrt_si else (), chunk, tuple(mesh.devices.flat),
           schedule, (slots, int(cycles)) if pool else None)
    sharding = NamedSharding(mesh, PartitionSpec(MESH_AXIS))
    cyc = jnp.asarray(float(cycles))

    def call_args(c):
        p = _put(Params(**{k: v[plan[c]] for k, v in fields_si.items()}), sharding)
        return (p, _put(valid[c], sharding)) if pool else (p, cyc)

    compile_s = 0.0
    fn = _COMPILED.get(key)
    if fn is None:
        t0 = time.perf_counter()
        if pool:
            jitted = _pool_function(mesh, scene=scene, solver=solver, samples=samples, keep=keep,
                                    slots=slots, cycles=int(cycles))
        else:
            jitted = _chunk_function(mesh, scene=scene, solver=solver, samples=samples, keep=keep,
                                     wrt=wrt_si, of=of if wrt_si else ())
        fn = jitted.lower(*call_args(0)).compile()
        compile_s = time.perf_counter() - t0
        _COMPILED[key] = fn

    out = file = None
    if progress:
        file = sys.stderr if progress is True else progress
    capacity = 0
    t_run = time.perf_counter()
    for c, idx in enumerate(plan):
        res = _to_host(jax.block_until_ready(fn(*call_args(c))))
        if pool:
            res, stats = res
            capacity += int(np.sum(stats["iterations"])) * slots
        if out is None:
            out = jax.tree.map(lambda a: np.empty((m,) + a.shape[1:], a.dtype), res)
        # padding: the lockstep repeats a real member (writing it twice stores the same
        # value); the pool's padding rows are not solved and are dropped here
        keep_rows = valid[c]
        jax.tree.map(lambda dst, src: dst.__setitem__(idx[keep_rows], src[keep_rows]), out, res)
        if file is not None:
            _progress(file, c + 1, len(plan), min((c + 1) * chunk, m), m,
                      time.perf_counter() - t_run)
    run_s = time.perf_counter() - t_run

    steps = out["steps"].astype(np.int64)
    if pool:  # the members' steps over the slots' capacity
        efficiency = float(steps.sum() / capacity) if capacity else 1.0
    else:  # each device block runs until its slowest member is done
        block_max = steps[plan].reshape(len(plan), n_dev, per_dev).max(axis=-1)  # (chunks, dev)
        efficiency = float(steps.sum() / (block_max.sum() * per_dev))
    timing = {
        "compile_s": round(compile_s, 3), "run_s": round(run_s, 3), "members": m,
        "chunks": len(plan), "chunk_size": chunk, "devices": n_dev, "order": order,
        "solver": solver.name, "schedule": schedule,
        "slots": slots if pool else None,
        "lockstep_efficiency": efficiency,
    }
    gradients = {}
    if wrt_si:
        jac = out["jacobian"]  # (M, len(of), len(wrt))
        for i, fig in enumerate(of):
            for w, fld in zip(wrt, wrt_field):
                scale = RIG_UNITS[w][1] if w in RIG_UNITS else 1.0  # chain rule to rig units
                gradients[(fig, w)] = jac[:, i, wrt_si.index(fld)] * scale
    swept = {n: values[:, j].copy() for j, n in enumerate(names)}
    return SweepResult(
        swept=swept, grid_shape=shape, delta_alpha=out["delta_alpha"], eta_Md=out["eta_Md"],
        max_abs_y3_ddot=out["max_abs_y3_ddot"], max_contact_force=out["max_contact_force"],
        contact_fraction=out["contact_fraction"], steps=steps,
        rejected_steps=out["rejected_steps"].astype(np.int64), status=out["status"].astype(np.int64),
        ok=out["ok"].astype(bool), base=base, scene=scene, solver=solver, cycles=int(cycles),
        samples=int(samples), gradients=gradients, traces=out["traces"], t=out.get("t"),
        timing=timing)
