"""The steady sweep (sweep steady='periodic') against settling, and the bifurcation
diagram (docs/sweeps.md). Public API only.

    python benchmarks/sweep_steady.py speed      # 2 clearances x 8 speeds: vs settling 8 cycles
    python benchmarks/sweep_steady.py near       # |m| >= 0.8 (near a period doubling): vs
                                                 # settling to the same accuracy
    python benchmarks/sweep_steady.py diagram --mu 3.5e7 --out /tmp/bif_damped.npz
    python benchmarks/sweep_steady.py plot /tmp/bif_damped.npz /tmp/bif_paper.npz \
        --png docs/figures/bifurcation.png

speed: 0.07 and 0.13 mm x 60-240 rpm (8 speeds), mu = 3.5e7, Tsit5 1e-6 (the periodic
default solver), 90 samples. First each command once through the CLI in a fresh process
(wall time of the whole run: start, persistent-cache loads, solve, files), then both
in this process, compiles done, best of --rounds interleaved rounds; the figures'
differences on the members reported periodic; the paths the members took; and the cost
of one batched fixed-point step (a sensitivity revolution of every member, the core of
periodic_orbit_fixed) against a settled revolution in the pool.
near: 0.07 mm x 342, 342.1, 342.4, 342.5 rpm (|m|max 0.88-0.965, below the period
doubling at ~343 rpm; at 342.2-342.3 the centred start settles on another attractor):
reference orbits by tbsjax.periodic_orbit at Tsit5 1e-9 observed by solve_cycles; the
steady sweep's error and time; the revolutions settling needs for the same error and
the time of that settling sweep.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speed")
    s.add_argument("--rounds", type=int, default=2)
    s.add_argument("--cycles", type=int, default=8, help="revolutions of the settling sweep")
    n = sub.add_parser("near")
    n.add_argument("--rpm", default="342,342.1,342.4,342.5")
    n.add_argument("--clearance-mm", type=float, default=0.07)
    n.add_argument("--max-revolutions", type=int, default=600)
    d = sub.add_parser("diagram")
    d.add_argument("--mu", type=float, default=3.5e7)
    d.add_argument("--clearance-mm", default="0.07,0.13")
    d.add_argument("--rpm", default="60:1500:12:log")
    d.add_argument("--last", type=int, default=8)
    d.add_argument("--max-period", type=int, default=2)
    d.add_argument("--samples", type=int, default=90)
    d.add_argument("--max-newton", type=int, default=10)
    d.add_argument("--out", required=True)
    p = sub.add_parser("plot")
    p.add_argument("npz", nargs="+")
    p.add_argument("--png", required=True)
    return ap.parse_args(argv)


SPEED_GRID = {"clearance_mm": [0.07, 0.13], "rpm": "60:240:8"}
SPEED_ARGV = ["sweep", "--clearance-mm", "0.07,0.13", "--rpm", "60:240:8", "--mu", "3.5e7"]
SPEED_ARGV += ["--solver", "Tsit5", "--rtol", "1e-6", "--atol", "1e-6", "--max-steps", "200000"]
SPEED_ARGV += ["--samples", "90", "--quiet"]


def _cli(argv) -> float:
    """Wall seconds of one `tbsjax ...` run in a fresh process."""
    exe = os.path.join(os.path.dirname(sys.executable), "tbsjax")
    t0 = time.perf_counter()
    subprocess.run([exe, *argv], check=True, capture_output=True)
    return time.perf_counter() - t0


def _rel(a, b):
    return np.abs(np.asarray(a) / np.asarray(b) - 1)


def speed(a):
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
        t0 = time.perf_counter()
        settle = tbsjax.sweep(base, cycles=a.cycles, **kw)
        ts.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        steady = tbsjax.sweep(base, steady="periodic", **kw)
        tp.append(time.perf_counter() - t0)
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
    t0 = time.perf_counter()
    jax.block_until_ready(sens(P, ys))
    t_sens = time.perf_counter() - t0
    one = tbsjax.sweep(base, cycles=1, **kw)
    t0 = time.perf_counter()
    one = tbsjax.sweep(base, cycles=1, **kw)
    t_rev = time.perf_counter() - t0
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


def near(a):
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

    t0 = time.perf_counter()
    steady = tbsjax.sweep(base, steady="periodic", max_period=1, **kw)
    t_steady = time.perf_counter() - t0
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
    t0 = time.perf_counter()
    settle = tbsjax.sweep(base, cycles=need, **kw_settle)
    t_settle = time.perf_counter() - t0
    print(
        f"settling sweep of {need} cycles (the same error, {err(settle.delta_alpha, settle.eta_Md):.1e}): "
        f"{t_settle:.2f} s; steady {t_steady:.2f} s: {t_settle / t_steady:.2f}x faster"
    )
    print(f"load average {os.getloadavg()[0]:.1f}")


def diagram(a):
    import tbsjax
    from tbsjax.periodic import DEFAULT_SOLVER

    base = tbsjax.Params.paper(mu=a.mu)
    t0 = time.perf_counter()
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
        f"mu={a.mu:g}: {len(r)} members in {time.perf_counter() - t0:.1f} s; paths {r.timing['paths']}",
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


def plot(a):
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


def main(argv=None):
    a = _args(argv)
    import tbsjax

    tbsjax.configure()
    {"speed": speed, "near": near, "diagram": diagram, "plot": plot}[a.cmd](a)


if __name__ == "__main__":
    main()
