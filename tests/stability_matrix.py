"""Hard-case stability matrix: every case solved, measured and checked.

    python tests/stability_matrix.py            # the whole matrix, prints docs/stability.md's table
    python tests/stability_matrix.py --quick    # 1 K value only (a smoke run)
    python tests/stability_matrix.py --compare-vmap   # vmapped batch vs sequential, one run
    python tests/stability_matrix.py --bad-input      # the bad-input corpus and its messages

The matrix is K ∈ {1e8, 1e9, 1e10, 1e11} N/m^1.5 × r0 ∈ {0, 1 µm, 0.06, 0.13, 1.5 mm}
× {60, 429, 1500} rpm × μ ∈ {0, 2 (paper), 3.5e7 (strong damping)}, each over a short
horizon of a quarter crank cycle from the paper's centred (zero-eccentricity) start,
plus a few extra cases: ≥ 50-cycle horizons and a start with the rollers pressed into
the grooves. For every case it records

* steps, wall and CPU seconds of the solve and its diffrax status,
* whether every saved state and observable is finite,
* δ_max, the deepest station penetration over the saved states (tbsjax.model
  .evaluate(...).contact.delta), against the energy bound δ_E below,
* the energy residual W − E − [E_mech(t) − E_mech(0)] relative to the work scale,
* a forward-mode directional derivative of a trace loss w.r.t. (K, μ, r0) along a
  direction with every component non-zero (finite iff the whole gradient is finite),
  and on the smooth cases (settled damped contact) each component against central
  finite differences.

Cost design (the CI budget is 4 min on 2 cores): ONE compiled primal solve and ONE
compiled forward-mode derivative serve every case (parameters, save times and the initial press are
traced arguments; shapes are fixed), and cases run one after the other. A vmapped
batch would also need one compile, but inside a vmapped while-loop every member steps
until the slowest has finished (38k steps at K = 1e11 against ~70 at 1500 rpm), and
`--compare-vmap` measured the 45 K = 1e9 cases 2.3× slower vmapped than in sequence.

tests/test_stress.py imports this module and asserts on the same records.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
import tbsjax
from tbsjax import Params, Scene, SolverConfig, solve_cycles
from tbsjax.model import evaluate, mechanical_energy
from tbsjax.solve import initial_y, status_name

K_VALUES = (1e8, 1e9, 1e10, 1e11)  # N/m^1.5
R0_VALUES = (0.0, 1e-6, 0.06e-3, 0.13e-3, 1.5e-3)  # m
RPM_VALUES = (60.0, 429.0, 1500.0)
MU_VALUES = (0.0, 2.0, 3.5e7)  # 0, the paper's, strong damping (tests/conftest.py MU_DAMPED)
#: horizon of the matrix cases, crank revolutions (1/4 cycle: 250 ms at 60 rpm, 10 ms at 1500)
MATRIX_CYCLES = 0.25

SCENE = Scene(outputs=("alpha", "y3", "Md"), energy_audit=True)
#: Tsit5 for every family: the contact is stiff only in the sense of short contact
#: times (≥ 10 µs at K = 1e11), which an explicit solver resolves at ~20 µs/step, while
#: Kvaerno5 costs ~0.3 ms/step and a second compile.
SOLVER = SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7, max_steps=200_000)
N_SAVE = 801  # saved states per case: δ_max and the energy balance are read from them

#: energy residual tolerance, relative to the work scale max|W| + max|E|: the loosest
#: bound (energy_bound gives each case its own, a few × the measured worst of its class)
ENERGY_RTOL = 1.5e-3


def energy_bound(case) -> float:
    """The energy-residual bound of one case: ~3-5× the worst measured in its class
    (docs/stability.md, run of 2026-12-16; residuals span 1e-10 … 5.5e-4, median 2e-8,
    growing with the number of hard impacts per unit time).

    rpm ≥ 429 (≤ 1/4 cycle, or 50 cycles for [long]): worst 9.5e-7 → 3e-6
    60 rpm, damped (μ ≥ 1e7):                        worst 2.2e-5 (K = 1e11) → 1e-4
    60 rpm, elastic (μ = 0 or the paper's 2):        worst 5.5e-4 (1.5 mm) → 1.5e-3
    """
    if case.rpm >= 429.0:
        return 3e-6
    if case.mu >= 1e7:
        return 1e-4
    return ENERGY_RTOL


#: finite-difference agreement on the smooth cases (relative, per parameter)
FD_RTOL = 2e-2
FD_STEP = 1e-3  # relative central-difference step
#: depth of the pressed start: every station 10 µm into its groove
PRESS_DEPTH = 10e-6  # m
#: loss scales: α in 0.1 mrad, y3 in 10 µm
ALPHA_SCALE = 1e-4
Y3_SCALE = 1e-5


@dataclass(frozen=True)
class Case:
    """One hard case (SI, rpm at the edge)."""

    K: float
    r0: float
    rpm: float
    mu: float
    cycles: float = MATRIX_CYCLES
    press: float = 0.0  # m; > 0: start with every station pressed this deep
    family: str = "matrix"

    @property
    def smooth(self) -> bool:
        """Settled damped contact: strong damping at the slowest speed with the shaft in
        permanent contact, i.e. no clearance (r0 = 0), or r0 = 1 µm where K ≤ 1e10 makes
        the measured penetration (≥ 2.8 µm) exceed r0. Gradients there are smooth
        functions of (K, μ, r0) and finite differences must agree with them. (At K = 1e11
        and r0 = 1 µm the shaft, 0.9 µm deep, bounces: not smooth.)"""
        return (
            self.family == "matrix"
            and self.mu >= 1e7
            and self.rpm == 60.0
            and (self.r0 == 0.0 or (self.r0 <= 1e-6 and self.K <= 1e10))
        )

    @property
    def name(self) -> str:
        r0 = "0" if self.r0 == 0 else (f"{self.r0 * 1e6:g}µm" if self.r0 < 1e-5 else f"{self.r0 * 1e3:g}mm")
        s = f"K={self.K:.0e} r0={r0} {self.rpm:g}rpm μ={self.mu:g}"
        if self.family != "matrix":
            s = f"[{self.family}] {s} {self.cycles:g}cyc"
        return s

    def params(self) -> Params:
        return Params.from_rig(rpm=self.rpm, K=self.K, mu=self.mu, r0=self.r0)


def matrix_cases(k_values=K_VALUES) -> list[Case]:
    return [
        Case(K, r0, rpm, mu)
        for K, r0, rpm, mu in itertools.product(k_values, R0_VALUES, RPM_VALUES, MU_VALUES)
    ]


def extra_cases() -> list[Case]:
    """Long horizons at cheap conditions (1500 rpm: ~1000 steps per cycle) and pressed starts."""
    return [
        Case(1e9, 0.13e-3, 1500.0, 3.5e7, cycles=50, family="long"),
        Case(1e9, 0.0, 1500.0, 2.0, cycles=50, family="long"),
        Case(1e9, 0.07e-3, 60.0, 2.0, cycles=0.25, press=PRESS_DEPTH, family="pressed"),
        Case(1e9, 0.07e-3, 60.0, 3.5e7, cycles=0.25, press=PRESS_DEPTH, family="pressed"),
        Case(1e11, 0.07e-3, 429.0, 3.5e7, cycles=0.25, press=1e-6, family="pressed"),
    ]


def all_cases(k_values=K_VALUES) -> list[Case]:
    return matrix_cases(k_values) + extra_cases()


# --- the solve, shared by every case --------------------------------------------------------


def start_state(p: Params, press):
    """Initial state: the paper's centred start (press = 0), or the shaft lowered so that
    every station is `press` (m) into its groove, with O3 at rest vertically.

    O3_y = l1 sin θ1 − l2 sin θ2 (docs/conventions.md); at θ3 = θ4 = 0 every station's
    eccentricity is (O3_y, 0), so O3_y = −(r0 + press) presses all six equally."""
    y = initial_y(p, SCENE)
    offset = jnp.where(press > 0, p.r0 + press, 0.0)
    th2 = jnp.arcsin((p.l1 * jnp.sin(p.theta10) + offset) / p.l2)
    th2_dot = p.l1 * jnp.cos(p.theta10) * p.omega / (p.l2 * jnp.cos(th2))
    nf = len(SCENE.free_coordinates)  # y = [θ2, θ3, θ4, θ̇2, θ̇3, θ̇4, W, E]
    return y.at[0].set(th2).at[nf].set(th2_dot)


def save_times(p: Params, cycles):
    return jnp.linspace(0.0, cycles * p.period, N_SAVE)


def _solve(p, cycles, press, adjoint="recursive"):
    return solve_cycles(
        p,
        1.0,
        scene=SCENE,
        solver=SOLVER,
        samples=N_SAVE,
        t_save=save_times(p, cycles),
        y0=start_state(p, press),
        adjoint=adjoint,
    )


def trace_loss(sol):
    """A trace loss of the kind identify/ minimises: mean squared α and y3 (scaled)."""
    return jnp.mean((sol.observables["alpha"] / ALPHA_SCALE) ** 2) + jnp.mean(
        (sol.observables["y3"] / Y3_SCALE) ** 2
    )


def _diagnostics(sol, p):
    """δ_max (m), energy residual (J), work scale (J), all-finite flag of one solution."""

    def at(t, y):
        ev = evaluate(t, y, p, SCENE)
        return jnp.max(ev.contact.delta), mechanical_energy(ev, p, SCENE)

    delta, e_mech = jax.vmap(at)(sol.t, sol.y)
    W, E = sol.y[:, -2], sol.y[:, -1]
    residual = W - E - (e_mech - e_mech[0])
    scale = jnp.max(jnp.abs(W)) + jnp.max(jnp.abs(E))
    finite = (
        jnp.all(jnp.isfinite(sol.y))
        & jnp.all(jnp.isfinite(sol.t))
        & jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in sol.observables.values()]))
    )
    any_inf = jnp.any(jnp.isinf(sol.y)) | jnp.any(
        jnp.stack([jnp.any(jnp.isinf(v)) for v in sol.observables.values()])
    )
    # safe_norm maps a NaN eccentricity to r = 0: report NaN, not −r0, for a failed solve
    delta_max = jnp.where(jnp.all(jnp.isfinite(sol.y)), jnp.max(delta), jnp.nan)
    return {
        "delta_max": delta_max,
        "delta_start": delta[0],
        "any_inf": any_inf,
        "energy_residual": jnp.max(jnp.abs(residual)),
        "work_scale": scale,
        "e_mech_swing": jnp.max(e_mech) - jnp.min(e_mech),
        "finite": finite,
        "loss": trace_loss(sol),
    }


@jax.jit
def primal(p, cycles, press):
    sol = _solve(p, cycles, press)
    return sol.steps, sol.rejected_steps, sol.status, _diagnostics(sol, p)


@jax.jit
def loss_and_jvp(theta, direction, p, cycles, press):
    """L and its directional derivative ∂L/∂θ · v, θ = (K, μ, r0), by forward mode.

    One tangent costs ~2.5 primal solves (a full 3-column Jacobian ~10). Along a
    direction with every component non-zero, a NaN or inf in any component of ∂L/∂θ
    makes the directional derivative NaN or inf, so one JVP proves the whole gradient
    finite; the smooth cases add the three coordinate directions for the FD check."""

    def loss(th):
        q = p.replace(K=th[0], mu=th[1], r0=th[2])
        return trace_loss(_solve(q, cycles, press, adjoint="forward"))

    return jax.jvp(loss, (theta,), (direction,))


def energy_depth_bound(case: Case, work_scale, e_mech_swing):
    """δ_E: the penetration at which ONE station would store all the energy in play,
    0.4·K·δ_E^2.5 = max|W| + max|E| + (E_mech swing) + 6·0.4·K·press^2.5 (docs/conventions.md's
    elastic energy). No physical motion can press a station deeper."""
    stored0 = 6 * 0.4 * case.K * case.press**2.5
    energy = work_scale + e_mech_swing + stored0
    return (energy / (0.4 * case.K)) ** 0.4


@dataclass
class Record:
    case: Case
    steps: int
    rejected: int
    status: str
    seconds: float  # wall
    cpu_seconds: float  # process CPU time of the solve (less sensitive to a shared machine)
    finite: bool  # every saved state, time and observable finite
    any_inf: bool  # an inf anywhere (never allowed, not even in a failed solve)
    delta_max: float  # m
    delta_start: float  # m, deepest station at t = 0 (−r0 from the centred start)
    delta_bound: float  # m
    energy_rel: float  # |residual| / work scale
    work_scale: float  # J
    loss: float
    dloss: float  # ∂L/∂θ · log_scale, θ = (K, μ, r0)
    grad_finite: bool | None  # None: gradients not checked (--no-gradients)
    fd_rel: np.ndarray | None  # (3,) relative disagreement with finite differences, smooth cases
    grad_seconds: float

    @property
    def sensitivity(self) -> float:
        """|∂L/∂θ · v| / L: the loss's relative change per unit change of log K, log μ and
        log r0 together. O(1) on smooth cases; through impacts at large K it reaches 1e18
        (finite, but no optimiser can use it)."""
        return abs(self.dloss) / max(abs(self.loss), 1e-300)

    @property
    def start_ok(self) -> bool:
        """The saved t = 0 state is the requested start: zero eccentricity (δ = −r0
        exactly) or every station `press` deep (to 1 nm: asin/sin round-off)."""
        want = self.case.press if self.case.press > 0 else -self.case.r0
        return abs(self.delta_start - want) <= (1e-9 if self.case.press > 0 else 1e-15)

    @property
    def ok(self) -> bool:
        return (
            self.status == "successful"
            and self.start_ok
            and self.finite
            and not self.any_inf
            and self.delta_max <= self.delta_bound
            and self.energy_rel <= energy_bound(self.case)
            and self.grad_finite is not False
            and (self.fd_rel is None or bool(np.all(self.fd_rel <= FD_RTOL)))
        )


def log_scale(case: Case):
    """Per-parameter scale v of the directional derivatives: ∂L/∂θ·v ≈ ∂L/∂log θ
    (μ = 0 and r0 = 0 get 1e3 N·s/m² and 1 µm so every component is non-zero)."""
    return np.array([case.K, max(case.mu, 1e3), max(case.r0, 1e-6)])


def _loss(p, case):
    return float(primal(p, *_horizon(case))[3]["loss"])


def fd_check(case: Case):
    """Forward-mode ∂L/∂θ_i·v_i against central differences, i = K, μ, r0.

    Returns (jvp (3,), fd (3,), relative disagreement (3,))."""
    p = case.params()
    theta = jnp.array([case.K, case.mu, case.r0])
    v = log_scale(case)
    jv, fd = np.empty(3), np.empty(3)
    for i, name in enumerate(("K", "mu", "r0")):
        e = np.zeros(3)
        e[i] = v[i]
        jv[i] = float(loss_and_jvp(theta, jnp.asarray(e), p, *_horizon(case))[1])
        h = FD_STEP * v[i]
        base = float(getattr(p, name))
        lp = _loss(p.replace(**{name: base + h}), case)
        lm = _loss(p.replace(**{name: base - h}), case)
        fd[i] = (lp - lm) / (2 * FD_STEP)
    # each component's error relative to the largest sensitivity (the usual gradient check,
    # ‖·‖∞): a component far smaller than that, like ∂L/∂log μ in settled contact, is below
    # the solver's noise over the FD step (rtol 1e-7 moves L by ~1e-6 relative)
    scale = max(float(np.max(np.abs(fd))), 1e-300)
    return jv, fd, np.abs(jv - fd) / scale


def _horizon(case: Case):
    """(cycles, press) as float64 arrays: the same avals every call, so no retrace."""
    return jnp.asarray(case.cycles, jnp.float64), jnp.asarray(case.press, jnp.float64)


def run_case(case: Case, *, gradients: bool = True) -> Record:
    p = case.params()
    cyc, press = _horizon(case)
    t0, c0 = time.perf_counter(), time.process_time()
    steps, rejected, status, d = jax.block_until_ready(primal(p, cyc, press))
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    d = {k: float(v) for k, v in d.items()}
    djvp, grad_finite, fd_rel, gsec = float("nan"), None, None, 0.0
    if gradients:
        t0 = time.perf_counter()
        theta = jnp.array([case.K, case.mu, case.r0])
        _, dl = jax.block_until_ready(loss_and_jvp(theta, jnp.asarray(log_scale(case)), p, cyc, press))
        djvp = float(dl)
        grad_finite = math.isfinite(djvp)
        if case.smooth:
            fd_rel = fd_check(case)[2]
        gsec = time.perf_counter() - t0
    work = max(d["work_scale"], 1e-12)
    return Record(
        case,
        int(steps),
        int(rejected),
        status_name(status),
        seconds,
        cpu,
        bool(d["finite"]),
        bool(d["any_inf"]),
        d["delta_max"],
        d["delta_start"],
        energy_depth_bound(case, d["work_scale"], d["e_mech_swing"]),
        d["energy_residual"] / work,
        d["work_scale"],
        d["loss"],
        djvp,
        grad_finite,
        fd_rel,
        gsec,
    )


def compile_all(case: Case):
    """Compile the primal and the gradient once (timings of the cases then exclude it)."""
    p = case.params()
    args = (p, *_horizon(case))
    t0 = time.perf_counter()
    jax.block_until_ready(primal(*args))
    t1 = time.perf_counter()
    theta = jnp.array([case.K, case.mu, case.r0])
    jax.block_until_ready(loss_and_jvp(theta, jnp.asarray(log_scale(case)), *args))
    return t1 - t0, time.perf_counter() - t1


def format_table(records: list[Record]) -> str:
    lines = [
        "| case | steps (rej.) | wall s | CPU s | δ_max µm | δ_E µm | energy resid. / work | gradient check |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        if r.grad_finite is None:
            g = "not checked"
        elif not r.grad_finite:
            g = "NOT finite"
        elif r.fd_rel is not None:
            g = f"finite (\\|∂L·v\\|/L = {r.sensitivity:.1e}), FD agrees to " + "/".join(
                f"{x:.0e}" for x in r.fd_rel
            )
        else:
            g = f"finite (\\|∂L·v\\|/L = {r.sensitivity:.1e})"
        flag = "" if r.ok else " **FAIL**"
        lines.append(
            f"| {r.case.name}{flag} | {r.steps} ({r.rejected}) | {r.seconds:.3f} | {r.cpu_seconds:.3f} | "
            f"{r.delta_max * 1e6:.3g} | {r.delta_bound * 1e6:.3g} | {r.energy_rel:.1e} | {g} |"
        )
    return "\n".join(lines)


def bad_input_table() -> str:
    """The corpus of tests/test_bad_input.py with the message each input gets (no solve)."""
    import contextlib
    import importlib.util
    import io
    import tempfile
    from pathlib import Path

    from tbsjax.cli import main as cli_main

    path = Path(__file__).resolve().parents[1] / "tests" / "test_bad_input.py"
    spec = importlib.util.spec_from_file_location("tbsjax_bad_input_corpus", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    rows = ["| door | bad input | message |", "|---|---|---|"]
    for label, call, _ in mod.API_CASES:
        try:
            call()
            msg = "(accepted!)"
        except Exception as exc:  # noqa: BLE001 - the table shows whatever comes out
            msg = f"{type(exc).__name__}: {exc}"
        rows.append(f"| Python | {label} | `{msg}` |")
    with tempfile.TemporaryDirectory() as d:
        dp = Path(d)
        (dp / "adir.csv").mkdir()
        (dp / "taken.json").mkdir()
        (dp / "afile.txt").write_text("x\n")
        for label, argv, _ in mod.CLI_CASES:
            argv = [a.replace("{d}", "OUT") for a in argv]
            shown = " ".join(argv)
            argv = [a.replace("OUT", d) for a in argv]
            if "--out" not in argv:
                argv += ["--out", str(dp / "run.csv")]
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                try:
                    rc = cli_main(["simulate", *argv])
                except SystemExit as exc:
                    rc = exc.code
            line = next((ln for ln in err.getvalue().splitlines() if "error:" in ln), "")
            rows.append(f"| `tbsjax simulate` (exit {rc}) | `{shown}` | `{line.replace(d, 'OUT')}` |")
        try:
            from tbsjax.identify import records as traces
        except ImportError:
            traces = None
        if traces is not None:
            for label, kw, _ in mod.CSV_CASES:
                sub = dp / label.replace(" ", "_").replace("'", "").replace("!", "")
                sub.mkdir()
                try:
                    traces.read_trace(mod._write(sub, **kw))
                    msg = "(accepted!)"
                except Exception as exc:  # noqa: BLE001
                    msg = f"{type(exc).__name__}: {str(exc).replace(str(sub) + '/', '')}"
                rows.append(f"| `identify.records.read_trace` | {label} | `{msg}` |")
        try:
            from tbsjax.identify.cli import main as identify_main
        except ImportError:
            identify_main = None
        if identify_main is not None:
            for label, kw, _ in mod.CSV_CASES[:4] + mod.CSV_CASES[-3:]:
                sub = dp / ("fit_" + label.replace(" ", "_").replace("'", "").replace("!", ""))
                sub.mkdir()
                csv = mod._write(sub, **kw)
                err = io.StringIO()
                with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                    try:
                        rc = identify_main(["fit", str(csv), "--json", str(sub / "result.json")])
                    except SystemExit as exc:
                        rc = exc.code
                line = next((ln for ln in err.getvalue().splitlines() if "error:" in ln), "")
                rows.append(
                    f"| `identify fit` (exit {rc}) | {label} | `{line.replace(str(sub) + '/', '')}` |"
                )
    return "\n".join(rows)


def compare_vmap(k_values=(1e9,)) -> str:
    """Side by side in one run: the matrix cases of `k_values` (no gradients) as one
    vmapped batch against one after the other, both through one compile each."""
    cases = matrix_cases(k_values)
    ps = [c.params() for c in cases]
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *ps)
    cyc = jnp.full(len(cases), MATRIX_CYCLES)
    press = jnp.zeros(len(cases))
    batched = jax.jit(jax.vmap(lambda p, c, q: primal.__wrapped__(p, c, q)))
    jax.block_until_ready(batched(stacked, cyc, press))  # compile
    jax.block_until_ready(primal(ps[0], *_horizon(cases[0])))
    t0 = time.perf_counter()
    steps_b = np.asarray(jax.block_until_ready(batched(stacked, cyc, press))[0])
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    steps_s = [int(jax.block_until_ready(primal(p, *_horizon(c)))[0]) for p, c in zip(ps, cases)]
    t_seq = time.perf_counter() - t0
    same = int(np.sum(steps_b == np.asarray(steps_s)))
    return (
        f"{len(cases)} cases (K in {k_values}), {sum(steps_s)} steps in all, the slowest "
        f"{max(steps_s)}: vmapped batch {t_batch:.2f} s, one after the other {t_seq:.2f} s, "
        f"ratio {t_batch / t_seq:.2f} (step counts identical in {same} of {len(cases)})"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="K = 1e9 only")
    ap.add_argument("--no-gradients", action="store_true")
    ap.add_argument(
        "--bad-input",
        action="store_true",
        help="print the bad-input corpus and the message each gets, then exit",
    )
    ap.add_argument(
        "--compare-vmap",
        action="store_true",
        help="time the K = 1e9 cases vmapped against sequential, then exit",
    )
    args = ap.parse_args(argv)
    if args.compare_vmap:
        print(compare_vmap())
        return 0
    if args.bad_input:
        print(bad_input_table())
        return 0
    cases = all_cases((1e9,) if args.quick else K_VALUES)
    t_start, cpu_start = time.perf_counter(), time.process_time()
    c_primal, c_grad = compile_all(cases[0])
    records = [run_case(c, gradients=not args.no_gradients) for c in cases]
    total, cpu_total = time.perf_counter() - t_start, time.process_time() - cpu_start
    print(format_table(records))
    n_ok = sum(r.ok for r in records)
    smooth = [r for r in records if r.fd_rel is not None]
    print(
        f"\n{n_ok} of {len(records)} cases pass; solver {SOLVER.name} rtol={SOLVER.rtol:g} "
        f"atol={SOLVER.atol:g} max_steps={SOLVER.max_steps}; {N_SAVE} saved states per case"
    )
    print(
        f"compile: primal {c_primal:.1f} s, gradient {c_grad:.1f} s; total wall {total:.1f} s, "
        f"CPU {cpu_total:.1f} s "
        f"(solves {sum(r.seconds for r in records):.1f} s, gradients+FD "
        f"{sum(r.grad_seconds for r in records):.1f} s); {len(smooth)} smooth cases FD-checked"
    )
    wild = [r for r in records if r.sensitivity > 1e3]
    print(
        f"{len(wild)} cases have a finite but exploding derivative, |∂L·v|/L > 1e3 "
        f"(largest {max(r.sensitivity for r in records):.1e}): "
        + f"{sum(r.case.smooth for r in wild)} of them smooth; by K: "
        + ", ".join(f"{k:.0e}: {sum(r.case.K == k for r in wild)}" for k in K_VALUES)
    )
    worst = max(records, key=lambda r: r.energy_rel)
    print(
        f"worst energy residual {worst.energy_rel:.2e} of the work scale ({worst.case.name}); "
        f"deepest penetration {max(r.delta_max for r in records) * 1e6:.3g} µm; "
        f"most steps {max(r.steps for r in records)}"
    )
    return 0 if n_ok == len(records) else 1


if __name__ == "__main__":
    sys.exit(main())
