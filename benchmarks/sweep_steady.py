"""Settled behaviour by shooting (sweep steady='periodic') against settling by
simulation, and the bifurcation diagram (docs/sweeps.md).

    python benchmarks/sweep_steady.py diagram --mu 3.5e7 --out /tmp/bif_damped.npz
    python benchmarks/sweep_steady.py diagram --mu 2 --out /tmp/bif_paper.npz
    python benchmarks/sweep_steady.py plot /tmp/bif_damped.npz /tmp/bif_paper.npz \
        --png docs/figures/bifurcation.png
    python benchmarks/sweep_steady.py compare      # shooting vs settling, equal accuracy

diagram: steady='periodic' over 0.07 and 0.13 mm x --rpm (log-spaced), continuation
along rpm, --last revolutions observed; saves the result's columns (npz).
compare: on --rpm at 0.07 mm, mu = 3.5e7: a tight settled reference (Tsit5 1e-9, 25
revolutions), then the shooting sweep and settling sweeps of increasing revolutions
(Tsit5 1e-6, the pool), timing each and the error of delta_alpha and eta_Md on the
members shooting found periodic.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("diagram")
    d.add_argument("--mu", type=float, default=3.5e7)
    d.add_argument("--clearance-mm", default="0.07,0.13")
    d.add_argument("--rpm", default="60:1500:12:log")
    d.add_argument("--last", type=int, default=8)
    d.add_argument("--max-period", type=int, default=2)
    d.add_argument("--samples", type=int, default=90)
    d.add_argument(
        "--max-newton",
        type=int,
        default=10,
        help="Newton iterations per try (from 5 settled revolutions it converges in 3-4)",
    )
    d.add_argument("--out", required=True)
    p = sub.add_parser("plot")
    p.add_argument("npz", nargs="+")
    p.add_argument("--png", required=True)
    c = sub.add_parser("compare")
    c.add_argument("--rpm", default="270:330:7")
    c.add_argument("--samples", type=int, default=90)
    return ap.parse_args(argv)


def diagram(a):
    import tbsjax
    from tbsjax.periodic import DEFAULT_SOLVER

    base = tbsjax.Params.paper(mu=a.mu)
    t0 = time.perf_counter()
    from tbsjax.sweeps import SWEEP_OUTPUTS
    from tbsjax.sweeps._steady import steady_sweep

    r = steady_sweep(
        base,
        {"clearance_mm": a.clearance_mm, "rpm": a.rpm},
        scene=tbsjax.Scene(outputs=SWEEP_OUTPUTS),
        solver=DEFAULT_SOLVER,
        samples=a.samples,
        last=a.last,
        max_period=a.max_period,
        max_newton=a.max_newton,
        progress=True,
    )
    print(
        f"mu={a.mu:g}: {len(r)} members in {time.perf_counter() - t0:.1f} s; "
        f"warm starts {r.timing['warm_starts']}",
        flush=True,
    )
    cols = {k: np.asarray(v) for k, v in r.columns().items()}
    cols = {k: (v.astype(str) if v.dtype == object else v) for k, v in cols.items()}
    cols["mu"] = np.full(len(r), a.mu)
    np.savez(a.out, **cols)
    for i in range(len(r)):
        print(
            f"  {r.swept['clearance_mm'][i]:.2f} mm {r.swept['rpm'][i]:7.1f} rpm  "
            f"{r.steady['label'][i]:13s} |m| {r.steady['max_multiplier'][i]:.3f}  "
            f"d_alpha {r.delta_alpha[i]:.3e} ± {r.steady['delta_alpha_spread'][i]:.1e}  "
            f"eta {r.eta_Md[i]:.3e} ± {r.steady['eta_Md_spread'][i]:.1e}"
        )


def _labels(d, n):
    """The steady labels, recomputed from the strobe samples with the library's rule
    (tbsjax.sweeps._steady.minimal_period), so files written before that rule agree."""
    from tbsjax.sweeps._steady import SETTLED_RTOL, SHOT_RTOL, minimal_period, period_label

    out = []
    for i in range(len(d["rpm"])):
        sa = [d[f"alpha_strobe_{k + 1}_rad"][i] for k in range(n)]
        sd = [d[f"Md_dev_strobe_{k + 1}_Nm"][i] for k in range(n)]
        shot = (
            int(d["period_rev"][i])
            if str(d.get("steady_source", ["shooting"] * len(d["rpm"]))[i]) == "shooting"
            else 0
        )
        if "steady_source" not in d and not np.isfinite(d["max_abs_multiplier"][i]):
            shot = 0
        out.append(period_label(minimal_period(sa, sd, 4, SHOT_RTOL if shot else SETTLED_RTOL, shot)))
    return np.array(out)


def plot(a):
    from matplotlib.figure import Figure

    # files of this script's own `diagram` (trusted); older ones hold object columns
    data = [dict(np.load(p, allow_pickle=True)) for p in a.npz]
    fig = Figure(figsize=(5.2 * len(data), 6.4), layout="constrained")
    axes = fig.subplots(2, len(data), squeeze=False, sharex=True)
    paper_rpm = (60, 75, 183, 429, 1500)
    for j, d in enumerate(data):
        n = sum(1 for k in d if k.startswith("alpha_strobe_"))
        for c, col in zip(sorted(set(d["clearance_mm"].tolist())), ("tab:blue", "tab:red")):
            s = d["clearance_mm"] == c
            x = np.repeat(d["rpm"][s], n)
            per = np.repeat(_labels(d, n)[s] != "not periodic", n)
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
        labels = _labels(d, n)
        print(
            f"mu = {d['mu'][0]:g}: "
            + ", ".join(
                f"{c:g} mm {r:.0f} rpm {lab}" for c, r, lab in zip(d["clearance_mm"], d["rpm"], labels)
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


def compare(a):
    import tbsjax
    from tbsjax.periodic import DEFAULT_SOLVER

    base = tbsjax.Params.paper(mu=3.5e7)
    grid = {"clearance_mm": [0.07], "rpm": a.rpm}
    # the reference: settled 25 revolutions at 1e-9 (|m| <= 0.3: 0.3^25 ~ 1e-13 left)
    tight = tbsjax.SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9, max_steps=2_000_000)
    ref = tbsjax.sweep(base, grid=grid, solver=tight, samples=a.samples, cycles=25)
    assert ref.ok.all(), ref.status_names
    tbsjax.sweep(
        base, grid=grid, solver=DEFAULT_SOLVER, samples=a.samples, steady="periodic", last=1, max_period=1
    )  # compiles
    t0 = time.process_time()
    w0 = time.perf_counter()
    sh = tbsjax.sweep(
        base, grid=grid, solver=DEFAULT_SOLVER, samples=a.samples, steady="periodic", last=1, max_period=1
    )
    sh_cpu, sh_wall = time.process_time() - t0, time.perf_counter() - w0
    per = sh.steady["label"] == "periodic"

    def err(r):
        return max(
            np.max(np.abs(r.delta_alpha[per] / ref.delta_alpha[per] - 1)),
            np.max(np.abs(r.eta_Md[per] / ref.eta_Md[per] - 1)),
        )

    print(
        f"{len(sh)} members, {per.sum()} periodic; shooting: CPU {sh_cpu:.2f} s, wall "
        f"{sh_wall:.2f} s, max rel. error of d_alpha, eta_Md on periodic members {err(sh):.2e}"
    )
    # errors of settling after C revolutions: the lockstep takes C as an argument (one
    # compile for every C); its figures equal the pool's (tests/test_sweep.py)
    need = None
    for cycles in (3, 6, 9, 12, 16, 20, 25, 30):
        st = tbsjax.sweep(
            base, grid=grid, solver=DEFAULT_SOLVER, samples=a.samples, cycles=cycles, schedule="lockstep"
        )
        e = err(st)
        print(f"settling {cycles:2d} revolutions: error {e:.2e}", flush=True)
        if need is None and e <= err(sh):
            need = cycles
    for cycles in sorted({6, need or 30}):
        tbsjax.sweep(base, grid=grid, solver=DEFAULT_SOLVER, samples=a.samples, cycles=cycles)
        t0, w0 = time.process_time(), time.perf_counter()
        st = tbsjax.sweep(base, grid=grid, solver=DEFAULT_SOLVER, samples=a.samples, cycles=cycles)
        cpu, wall = time.process_time() - t0, time.perf_counter() - w0
        print(
            f"settling (pool) {cycles} revolutions: CPU {cpu:.2f} s, wall {wall:.2f} s, "
            f"error {err(st):.2e}; shooting CPU / settling CPU = {sh_cpu / cpu:.2f}"
            + (" (equal accuracy)" if cycles == need else ""),
            flush=True,
        )


def main(argv=None):
    a = _args(argv)
    import tbsjax

    tbsjax.configure()
    {"diagram": diagram, "plot": plot, "compare": compare}[a.cmd](a)


if __name__ == "__main__":
    main()
