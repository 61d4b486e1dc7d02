"""The bodies of benchmarks/sweep.py's ``throughput`` and ``steady`` subcommands (what
each measures: its ``--help``).

Imported by benchmarks/sweep.py after it has set XLA_FLAGS (``throughput``: the forced CPU
host devices) and called ``tbsjax.configure()``: it imports jax at once.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile

import jax
import numpy as np
from _timing import clock, timed

import tbsjax
from tbsjax.sweeps import SWEEP_OUTPUTS, expand_grid, member_fields, member_figures

# --- throughput ----------------------------------------------------------------------------


def batch_scaling(args):
    """CPU time per member-step of a vmapped solve of B identical members (1500 rpm, 0.13 mm)."""
    from tbsjax.sweeps import member_solve

    solver = tbsjax.SolverConfig(name=args.solver, rtol=args.tol, atol=args.tol)
    scene = tbsjax.Scene().replace(outputs=SWEEP_OUTPUTS)
    p = tbsjax.Params.paper(clearance_mm=0.13, rpm=1500, mu=args.mu)
    f = lambda pp: member_solve(
        pp,
        float(args.cycles),
        scene=scene,
        solver=solver,  # noqa: E731
        samples=args.samples,
    )["steps"]
    single = jax.jit(f)
    steps1 = int(single(p))
    print(
        f"{solver.name} rtol=atol={args.tol:g}, {args.cycles} cycle(s) at 1500 rpm, 0.13 mm: "
        f"{steps1} steps; best of 3, CPU time"
    )
    print(f"{'batch':>6s} {'us/member-step':>15s} {'single solve us/step':>21s} {'ratio':>6s}")
    for b in (2, 4, 8, 16, 64, 256):
        pb = jax.tree.map(lambda x: jax.numpy.broadcast_to(x, (b,)), p)
        batched = jax.jit(jax.vmap(f))
        steps = int(jax.block_until_ready(batched(pb)).max())
        best_b = best_1 = math.inf
        for _ in range(3):
            best_b = min(best_b, timed(lambda: jax.block_until_ready(batched(pb)))[2])
            best_1 = min(best_1, timed(lambda: jax.block_until_ready(single(p)))[2])
        per_b, per_1 = best_b / b / steps * 1e6, best_1 / steps1 * 1e6
        print(f"{b:6d} {per_b:15.2f} {per_1:21.2f} {per_1 / per_b:6.2f}", flush=True)


def run_throughput(args):
    if args.batch_scaling:
        return batch_scaling(args)
    solver = tbsjax.SolverConfig(name=args.solver, rtol=args.tol, atol=args.tol)
    base = tbsjax.Params.paper(mu=args.mu)
    grid = {"clearance_mm": args.clearance_mm, "rpm": args.rpm}
    run = dict(solver=solver, cycles=args.cycles, samples=args.samples)
    lockstep = dict(run, schedule="lockstep", chunk_size=args.chunk_size)
    pool = dict(run, schedule="pool", slots=args.slots, chunk_size=args.pool_chunk_size)
    names, values, shape = expand_grid(grid)
    fields = member_fields(base, names, values)
    m = len(values)
    devs = jax.devices()
    print(
        f"jax {jax.__version__}, {len(devs)} {devs[0].platform} devices, {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"grid clearance_mm={args.clearance_mm} x rpm={args.rpm}: {m} members, mu={args.mu:g}, "
        f"{solver.name} rtol=atol={args.tol:g}, {args.cycles} cycle(s), {args.samples} samples, "
        f"lockstep chunk {args.chunk_size}, pool slots {args.slots or 'auto'}"
    )

    # --- 1. Python loop of single jitted solves (compile once, then one call per member)
    scene = tbsjax.Scene().replace(outputs=SWEEP_OUTPUTS)
    # cycles compiled in, as the pool does (a constant: 15-20% faster than an argument)
    cyc = float(args.cycles)
    single = jax.jit(
        lambda p: member_figures(
            tbsjax.solve_cycles(p, cyc, scene=scene, solver=solver, samples=args.samples, adjoint="forward")
        )
    )
    members = [tbsjax.Params(**{k: v[i] for k, v in fields.items()}) for i in range(m)]
    t0 = clock()
    single_c = single.lower(members[0]).compile()
    compile_single = clock() - t0

    def loop():
        return [jax.block_until_ready(single_c(p)) for p in members]

    configs = [
        ("pool, cost order", "cost", devs[:1], pool),
        ("lockstep, grid order", "given", devs[:1], lockstep),
        ("lockstep, cost order", "cost", devs[:1], lockstep),
        (f"pool, cost order, {len(devs)} devices", "cost", devs, pool),
    ]
    compiles = [f"single solve {compile_single:.1f} s"]
    runs = {"Python loop of single jitted solves": loop}
    for label, order, devices, kw in configs:
        first = tbsjax.sweep(base, grid=grid, order=order, devices=devices, **kw)  # compiles
        compiles.append(f"{label}: {first.timing['compile_s']:.1f} s")
        runs[label] = lambda o=order, d=devices, kw=kw: tbsjax.sweep(
            base, grid=grid, order=o, devices=d, **kw
        )
    # Interleave the configurations and keep each one's fastest round: on a shared machine
    # the load changes from second to second, and the minimum is the least disturbed run.
    best = {k: (math.inf, math.inf, None) for k in runs}
    for _ in range(args.rounds):
        for label, fn in runs.items():
            out, wall, cpu = timed(fn)
            if wall < best[label][0]:
                best[label] = (wall, cpu, out)
    loop_out = best["Python loop of single jitted solves"][2]
    loop_steps = np.array([int(o["steps"]) for o in loop_out])
    loop_eta = np.array([float(o["eta_Md"]) for o in loop_out])
    # A batched implicit solve takes other step sequences than a single one (the fused
    # Kvaerno re-linearises every step under vmap instead of when its iteration slows,
    # see the fused Kvaerno, tbsjax/solve/_fused_kvaerno.py), so its members agree only to the tolerance's accuracy, and the
    # rattling members (high speed) are chaotic: their η_Md agrees only to ~5%.
    implicit = tbsjax.SolverConfig(name=args.solver).implicit
    steps_rtol, eta_rtol = (None, 0.1) if implicit else (0.02, 1e-6)
    for label, *_ in configs:
        r = best[label][2]
        if steps_rtol is not None:
            assert np.allclose(r.steps, loop_steps, rtol=steps_rtol), "sweep and loop disagree on steps"
        else:
            print(
                f"{label}: steps / loop's steps: median {np.median(r.steps / loop_steps):.3f}, "
                f"range {np.min(r.steps / loop_steps):.3f}-{np.max(r.steps / loop_steps):.3f}"
            )
        np.testing.assert_allclose(r.eta_Md, loop_eta, rtol=eta_rtol, equal_nan=True)

    total = loop_steps.sum()
    print(
        f"\nsteps per member: min {loop_steps.min()}, median {int(np.median(loop_steps))}, "
        f"max {loop_steps.max()} (sum {total}); failed: {int(np.sum(np.isnan(loop_eta)))}"
    )
    print("compile: " + "; ".join(compiles))
    print(f"best of {args.rounds} interleaved rounds:")
    print(
        f"{'run':44s} {'wall s':>7s} {'cpu s':>6s} {'cpu/wall':>8s} {'us/member-step':>14s} "
        f"{'lockstep eff.':>13s} {'speed-up':>8s}"
    )
    lw, lc, _ = best["Python loop of single jitted solves"]
    for label in runs:
        wall, cpu, r = best[label]
        eff = 1.0 if label.startswith("Python") else r.lockstep_efficiency
        print(
            f"{label:44s} {wall:7.2f} {cpu:6.2f} {cpu / wall:8.2f} {wall / total * 1e6:14.1f} "
            f"{eff:13.2f} {lw / wall:8.2f}"
        )
    p1, g, c1, p2 = (best[label] for label, *_ in configs)
    print(
        f"\npool vs Python loop: {lw / p1[0]:.2f}x wall, {lc / p1[1]:.2f}x cpu time "
        f"(efficiency {p1[2].lockstep_efficiency:.2f}, {p1[2].timing['slots']} slots)"
    )
    print(f"lockstep (cost order) vs Python loop: {lw / c1[0]:.2f}x wall, {lc / c1[1]:.2f}x cpu time")
    print(f"pool vs lockstep (cost order): {c1[0] / p1[0]:.2f}x wall, {c1[1] / p1[1]:.2f}x cpu time")
    print(
        f"lockstep: cost order vs grid order: {g[0] / c1[0]:.2f}x wall, {g[1] / c1[1]:.2f}x cpu time "
        f"(efficiency {c1[2].lockstep_efficiency:.2f} vs {g[2].lockstep_efficiency:.2f})"
    )
    print(f"{len(devs)} devices vs 1 (pool, cost order): {p1[0] / p2[0]:.2f}x wall")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


# --- steady --------------------------------------------------------------------------------

SPEED_GRID = {"clearance_mm": [0.07, 0.13], "rpm": "60:240:8"}
SPEED_ARGV = ["sweep", "--clearance-mm", "0.07,0.13", "--rpm", "60:240:8", "--mu", "3.5e7"]
SPEED_ARGV += ["--solver", "Tsit5", "--rtol", "1e-6", "--atol", "1e-6", "--max-steps", "200000"]
SPEED_ARGV += ["--samples", "90", "--quiet"]


def _cli(argv) -> float:
    """Wall seconds of one `tbsjax ...` run in a fresh process."""
    exe = os.path.join(os.path.dirname(sys.executable), "tbsjax")
    return timed(subprocess.run, [exe, *argv], check=True, capture_output=True)[1]


def _rel(a, b):
    return np.abs(np.asarray(a) / np.asarray(b) - 1)


def steady_speed(a):
    import jax
    import jax.numpy as jnp

    import tbsjax
    from tbsjax.periodic import DEFAULT_SOLVER, flow_with_sensitivities

    print(f"load average {os.getloadavg()[0]:.1f}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        w_settle = _cli(SPEED_ARGV + ["--cycles", str(a.cycles), "--out", f"{tmp}/s.csv"])
        w_steady = _cli(SPEED_ARGV + ["--steady", "periodic", "--out", f"{tmp}/p.csv"])
    print(
        f"CLI, one fresh process each: settling {a.cycles} cycles {w_settle:.2f} s, "
        f"--steady periodic {w_steady:.2f} s: {w_steady / w_settle:.2f}x",
        flush=True,
    )
    base = tbsjax.Params.paper(mu=3.5e7)
    kw = dict(grid=SPEED_GRID, solver=DEFAULT_SOLVER, samples=90)
    settle = tbsjax.sweep(base, cycles=a.cycles, **kw)  # compiles
    steady = tbsjax.sweep(base, steady="periodic", **kw)
    ts, tp = [], []
    for _ in range(a.rounds):
        t0 = clock()
        settle = tbsjax.sweep(base, cycles=a.cycles, **kw)
        ts.append(clock() - t0)
        t0 = clock()
        steady = tbsjax.sweep(base, steady="periodic", **kw)
        tp.append(clock() - t0)
    st = steady.steady
    per = st["label"] == "periodic"
    print(
        f"in process, compiled, best of {a.rounds}: settling {min(ts):.2f} s "
        f"({int(settle.steps.sum())} steps), steady {min(tp):.2f} s ({int(steady.steps.sum())} steps): "
        f"{min(tp) / min(ts):.2f}x"
    )
    print(f"paths: {steady.timing['paths']}; Newton tried on {steady.timing['newton_tried']}")
    print(f"revolutions of settling per member: {st['revolutions'].tolist()}")
    print(f"contraction per revolution: {np.round(st['contraction'], 3).tolist()}")
    print(
        f"{per.sum()} of {len(steady)} periodic; |steady / settled {a.cycles} - 1|: delta_alpha max "
        f"{_rel(steady.delta_alpha, settle.delta_alpha)[per].max():.1e}, eta_Md max "
        f"{_rel(steady.eta_Md, settle.eta_Md)[per].max():.1e}"
    )
    # one batched fixed-point step for every member: the sensitivity revolution that
    # periodic_orbit_fixed pays per Newton iteration (and once more for the multipliers),
    # from the settled states, against a plain revolution in the pool from the same states
    ps = [steady.member_params(i) for i in range(len(steady))]
    P = jax.tree.map(lambda *x: jnp.stack(x), *ps)
    ys, _ = jax.jit(
        jax.vmap(lambda p: tbsjax.periodic.settle(p, tbsjax.solve.initial_y(p, tbsjax.Scene()), 8.0))
    )(P)
    sens = jax.jit(
        jax.vmap(lambda p, y: flow_with_sensitivities(p, y, p.period[None], solver=DEFAULT_SOLVER, wrt=()))
    )
    jax.block_until_ready(sens(P, ys))
    t0 = clock()
    jax.block_until_ready(sens(P, ys))
    t_sens = clock() - t0
    one = tbsjax.sweep(base, cycles=1, **kw)
    t0 = clock()
    one = tbsjax.sweep(base, cycles=1, **kw)
    t_rev = clock() - t0
    print(
        f"a batched fixed-point step (jit(vmap) sensitivity revolution of all {len(ps)} members, "
        f"from settled states): {t_sens:.2f} s = {t_sens / t_rev:.1f} pool revolutions "
        f"({t_rev:.2f} s, {int(one.steps.sum())} steps) = {t_sens / min(ts):.2f}x the whole settling "
        f"sweep of {a.cycles} cycles"
    )
    # continuation: how far a neighbour's orbit is, against the settled state's distance
    scale = np.asarray(jax.vmap(lambda p: tbsjax.model.state_scale(tbsjax.Scene(), p))(P))
    y = np.asarray(ys).reshape(2, -1, ys.shape[-1])
    d = np.max(np.abs(np.diff(y, axis=1)) / scale.reshape(y.shape)[:, 1:], axis=-1)
    print(
        f"neighbour's settled state (next speed, 26 rpm apart) from a member's: "
        f"{d.min():.2f}-{d.max():.2f} state scales (Newton's basin ~1e-2; a settled member is "
        f"within {steady.timing['settle_tol']:g} of its own)"
    )
    print(f"load average {os.getloadavg()[0]:.1f}")


def steady_near(a):
    import jax
    import jax.numpy as jnp

    import tbsjax
    from tbsjax.periodic import DEFAULT_SOLVER

    print(f"load average {os.getloadavg()[0]:.1f}", flush=True)
    base = tbsjax.Params.paper(mu=3.5e7)
    grid = {"clearance_mm": [a.clearance_mm], "rpm": a.rpm}
    kw = dict(grid=grid, solver=DEFAULT_SOLVER, samples=90)
    # the reference: tight orbits (Tsit5 1e-9), one member at a time, observed by solve_cycles
    tight = tbsjax.SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9, max_steps=2_000_000)
    first = tbsjax.sweep(base, steady="periodic", max_period=1, **kw)  # compiles
    ref_da, ref_eta, mult = [], [], []
    for i in range(len(first)):
        p = first.member_params(i)
        ref_solver = tight
        orbit = tbsjax.periodic_orbit(p, solver=tight, max_period=1, settle_cycles=60)
        if not bool(orbit.ok):  # |m| ~ 0.96: 60 revolutions may leave it outside Newton's basin
            long = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=4_000_000)
            guess = tbsjax.periodic_orbit(p, solver=long, max_period=1, settle_cycles=300, max_newton=20)
            print(
                f"member {i}: tight orbit from 60 revolutions {orbit.status_name}; from the 1e-6 "
                f"orbit after 300: {guess.status_name}",
                flush=True,
            )
            orbit = tbsjax.periodic_orbit(
                p, solver=tight, max_period=1, y_guess=guess.y0, settle_cycles=0, max_newton=20
            )
            if not bool(orbit.ok):  # the reference is then the 1e-6 orbit (the sweep's solver)
                print(f"member {i}: tight Newton from it {orbit.status_name}; reference at 1e-6", flush=True)
                orbit, ref_solver = guess, long
        assert bool(orbit.ok), orbit.status_name
        raw = tbsjax.solve_cycles(p, 1.0, solver=ref_solver, samples=90, y0=orbit.y0, adjoint="forward")
        ref_da.append(float(raw.merit["delta_alpha"]))
        ref_eta.append(float(raw.merit["eta_Md"]))
        mult.append(float(orbit.max_multiplier))
    ref_da, ref_eta = np.array(ref_da), np.array(ref_eta)
    print(f"|m|max of the reference orbits: {np.round(mult, 3).tolist()}")

    def err(da, eta):
        return float(max(_rel(da, ref_da).max(), _rel(eta, ref_eta).max()))

    t0 = clock()
    steady = tbsjax.sweep(base, steady="periodic", max_period=1, **kw)
    t_steady = clock() - t0
    e_steady = err(steady.delta_alpha, steady.eta_Md)
    st = steady.steady
    print(
        f"steady: {t_steady:.2f} s, error {e_steady:.1e}; paths {steady.timing['paths']}; "
        f"revolutions of settling {st['revolutions'].tolist()}; Newton iterations "
        f"{st['newton_iterations'].tolist()}; |m|max {np.round(st['max_multiplier'], 3).tolist()}"
    )
    # settling: the state after each revolution (vmapped), then one observed revolution
    # from some of them, to find how many revolutions reach the steady sweep's error
    ps = [steady.member_params(i) for i in range(len(steady))]
    P = jax.tree.map(lambda *x: jnp.stack(x), *ps)
    n = a.max_revolutions
    # one solve over all n revolutions: its step budget must cover them (~5k steps each)
    long_settle = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=8000 * n)
    ys, _ = jax.jit(
        jax.vmap(
            lambda p: tbsjax.periodic.settle(
                p, tbsjax.solve.initial_y(p, tbsjax.Scene()), n, solver=long_settle, save_each=True
            )
        )
    )(P)
    observe = jax.jit(
        jax.vmap(
            lambda p, y: (
                tbsjax.solve_cycles(p, 1.0, solver=DEFAULT_SOLVER, samples=90, y0=y, adjoint="forward").merit
            )
        )
    )
    need = None
    for c in sorted({10, 20, 40, 60, 80, 100, 150, 200, 300, 400, 500, n} & set(range(1, n + 1))):
        m = observe(P, ys[:, c - 1])
        e = err(np.asarray(m["delta_alpha"]), np.asarray(m["eta_Md"]))
        print(f"settling {c:4d} revolutions, then one observed: error {e:.1e}", flush=True)
        if e <= e_steady:
            need = c + 1
            break
    if need is None:
        print(f"settling does not reach the steady sweep's error within {n} revolutions")
        need = n + 1
    kw_settle = dict(
        kw, solver=tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=8000 * need)
    )
    settle = tbsjax.sweep(base, cycles=need, **kw_settle)  # compiles the pool for `need` cycles
    t0 = clock()
    settle = tbsjax.sweep(base, cycles=need, **kw_settle)
    t_settle = clock() - t0
    print(
        f"settling sweep of {need} cycles (the same error, {err(settle.delta_alpha, settle.eta_Md):.1e}): "
        f"{t_settle:.2f} s; steady {t_steady:.2f} s: {t_settle / t_steady:.2f}x faster"
    )
    print(f"load average {os.getloadavg()[0]:.1f}")


def steady_diagram(a):
    import tbsjax
    from tbsjax.periodic import DEFAULT_SOLVER

    base = tbsjax.Params.paper(mu=a.mu)
    t0 = clock()
    r = tbsjax.sweep(
        base,
        grid={"clearance_mm": a.clearance_mm, "rpm": a.rpm},
        solver=DEFAULT_SOLVER,
        samples=a.samples,
        steady="periodic",
        last=a.last,
        settle_cycles=max(20, a.last + 1),
        max_period=a.max_period,
        max_newton=a.max_newton,
        progress=True,
    )
    print(
        f"mu={a.mu:g}: {len(r)} members in {clock() - t0:.1f} s; paths {r.timing['paths']}",
        flush=True,
    )
    cols = {k: np.asarray(v) for k, v in r.columns().items()}
    cols = {k: (v.astype(str) if v.dtype == object else v) for k, v in cols.items()}
    cols["mu"] = np.full(len(r), a.mu)
    np.savez(a.out, **cols)
    for i in range(len(r)):
        print(
            f"  {r.swept['clearance_mm'][i]:.2f} mm {r.swept['rpm'][i]:7.1f} rpm  "
            f"{r.steady['label'][i]:13s} {r.steady['path'][i]:9s} |m| {r.steady['max_multiplier'][i]:.3f}  "
            f"d_alpha {r.delta_alpha[i]:.3e} ± {r.steady['delta_alpha_spread'][i]:.1e}  "
            f"eta {r.eta_Md[i]:.3e} ± {r.steady['eta_Md_spread'][i]:.1e}"
        )


def steady_plot(a):
    from matplotlib.figure import Figure

    data = [dict(np.load(p)) for p in a.npz]  # this script's own `diagram` files
    fig = Figure(figsize=(5.2 * len(data), 6.4), layout="constrained")
    axes = fig.subplots(2, len(data), squeeze=False, sharex=True)
    paper_rpm = (60, 75, 183, 429, 1500)
    for j, d in enumerate(data):
        n = sum(1 for k in d if k.startswith("alpha_strobe_"))
        for c, col in zip(sorted(set(d["clearance_mm"].tolist())), ("tab:blue", "tab:red")):
            s = d["clearance_mm"] == c
            x = np.repeat(d["rpm"][s], n)
            per = np.repeat(d["steady"][s] != "not periodic", n)
            for row, stem, scale in ((0, "alpha_strobe_{}_rad", 1e3), (1, "Md_dev_strobe_{}_Nm", 1.0)):
                y = np.stack([d[stem.format(k + 1)][s] for k in range(n)], 1).reshape(-1) * scale
                ax = axes[row, j]
                ax.scatter(x[per], y[per], s=10, color=col, label=f"{c:g} mm: orbit" if row == 0 else None)
                ax.scatter(
                    x[~per],
                    y[~per],
                    s=10,
                    color=col,
                    marker="x",
                    alpha=0.6,
                    label=f"{c:g} mm: not periodic" if row == 0 else None,
                )
        print(
            f"mu = {d['mu'][0]:g}: "
            + ", ".join(
                f"{c:g} mm {r:.0f} rpm {lab}" for c, r, lab in zip(d["clearance_mm"], d["rpm"], d["steady"])
            )
        )
        axes[0, j].set_title(f"μ = {d['mu'][0]:g} N·s/m^(1+n)")
        axes[0, j].set_ylabel("α at θ10, once per revolution (mrad)")
        axes[1, j].set_ylabel("Md − Md0 at θ10, once per revolution (N·m)")
        axes[1, j].set_xlabel("crank speed (rpm)")
        for ax in axes[:, j]:
            ax.set_xscale("log")
            for r in paper_rpm:
                ax.axvline(r, color="0.6", lw=0.8, ls=":")
        axes[0, j].legend(fontsize=7)
    fig.suptitle(
        f"Bifurcation diagram: last {n} revolutions per member, sampled at θ10\n"
        "dots: periodic, crosses: not periodic; dotted: the paper's speeds",
        fontsize=9,
    )
    fig.savefig(a.png, dpi=110)
    print("wrote", a.png)
