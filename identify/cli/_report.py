"""Presenting a fit beyond its table and JSON (identify.analysis): the plots, the design's table, the benchmarks' campaigns."""

from __future__ import annotations

import numpy as np

from ..analysis import OPTIMIZER_NAMES, common_truth
from ..records import CHANNELS

__all__ = [
    "design_table",
    "fitted_channels",
    "load_truthful_campaign",
    "offset_starts",
    "plot_design",
    "plot_fit",
    "plot_profiles",
]


def load_truthful_campaign(files=None, pattern="data/rig_*.csv"):
    """(traces, K_true, mu_true) of the synthetic traces `files`.

    For benchmarks, which need a stated common truth to score against.

    Args:
        files: the record files (None: those `pattern` matches).
        pattern: a glob (default: the shipped run-up stand-ins).

    Returns:
        (traces, K_true, mu_true).

    Raises:
        ValueError: the sidecars do not state one common truth.
    """
    import glob

    from ..records import read_trace

    traces = [read_trace(f) for f in (files or sorted(glob.glob(pattern)))]
    truth = common_truth(traces)
    if truth is None:
        raise ValueError("traces: these benchmarks need sidecars stating one common truth")
    return traces, truth["K"], truth["mu"]


def offset_starts(K_true, mu_true, *, physics_start, factors=(0.1, 10.0)):
    """The benchmarks' start set: [(label, (K, μ))].

    The physics start and the corners K·f × μ·f for f in `factors` (10× too low / too
    high in each parameter).

    Args:
        K_true: the true K, N/m^1.5.
        mu_true: the true μ, N·s/m².
        physics_start: (K, μ) of the physics start.
        factors: the corners' factors.

    Returns:
        [(label, (K, μ))].
    """
    starts = [("physics (Hertz, e=0.9)", physics_start)]
    for fk in factors:
        for fm in factors:
            starts.append((f"K×{fk:g}, μ×{fm:g}", (K_true * fk, mu_true * fm)))
    return starts


def fitted_channels(result):
    """[(trace, fitted (3, N) or None)] at the optimum: each record model's prediction.

    identify.models.RecordModel.prediction; None for cycle statistics, which have no
    pointwise model. Masked samples are NaN.
    """
    problem = result.problem
    return [(m.record.trace, m.prediction(np.asarray(result.z))) for m in problem.models]


def plot_fit(result, traces, path):
    """Measured vs fitted α, ÿ3, M_d per record (columns) and the loss history.

    The figure `identify fit --plot` writes.

    Args:
        result: the fit (identify.fit's Fit, or a FitResult).
        traces: its records (identify.read_trace), in the fit's order.
        path: the PNG to write.
    """
    from tbsjax.io import subplots

    pairs = fitted_channels(result)
    n = len(pairs)
    fig, axes = subplots(4, n, figsize=(2.6 * n + 1, 8.5), squeeze=False)
    labels = {"alpha": "α (mrad)", "y3_ddot": "ÿ3 (m/s²)", "Md": "M_d (N·m)"}
    for j, (tr, fitted) in enumerate(pairs):
        t_ms = (tr.t - tr.t[0]) * 1e3
        for i, c in enumerate(CHANNELS):
            s = 1e3 if c == "alpha" else 1.0
            ax = axes[i, j]
            if c not in tr.channels:
                ax.text(0.5, 0.5, "not recorded", ha="center", va="center", transform=ax.transAxes)
                continue
            ax.plot(t_ms, tr.channels[c] * s, ".", ms=2, color="0.5", label="measured")
            if fitted is not None:
                ax.plot(t_ms, fitted[i] * s, "-", lw=1.0, color="C3", label="fitted")
            elif i == 0:
                ax.text(
                    0.02, 0.95, "fitted by cycle statistics", fontsize=7, va="top", transform=ax.transAxes
                )
            if j == 0:
                ax.set_ylabel(labels[c])
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
        axes[0, j].set_title(f"{tr.clearance_mm:g} mm, {tr.rpm:g} rpm", fontsize=9)
        axes[2, j].set_xlabel("t − t_first (ms)", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="best")
    gs = axes[3, 0].get_gridspec()
    for ax in axes[3, :]:
        ax.remove()
    axh = fig.add_subplot(gs[3, :])
    loss = np.array([h["loss"] for h in result.history if h.get("accepted", True)])
    stage = [h.get("stage") for h in result.history if h.get("accepted", True)]
    axh.semilogy(np.arange(1, len(loss) + 1), loss, "o-", ms=3)
    for k in range(1, len(stage)):
        if stage[k] != stage[k - 1]:
            axh.axvline(k + 0.5, color="0.7", lw=0.8)
    axh.set_xlabel(
        f"accepted {OPTIMIZER_NAMES.get(result.optimizer, 'LM')} step (vertical lines: next start or window)"
    )
    axh.set_ylabel("loss ½Σr²")
    axh.grid(alpha=0.3)
    fig.suptitle(f"K = {result.K:.4g} N/m^1.5, μ = {result.mu:.4g} N·s/m²", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")


def plot_profiles(profiles: list[dict], path) -> None:
    """A PNG of profile likelihoods: Δ½χ² against each parameter.

    With the threshold, the parabola's 95 % interval and the Gauss–Newton one: the figure
    `identify fit --profile-plot` writes.

    Args:
        profiles: each profile's ``to_dict()`` (identify.profile's Profile).
        path: the PNG to write.
    """
    from tbsjax.io import subplots  # no pyplot: a caller's backend stays as it was

    fig, axes = subplots(1, len(profiles), figsize=(4.5 * len(profiles), 3.6), squeeze=False)
    for ax, p in zip(axes[0], profiles):
        ax.plot(p["values"], p["delta_loss"], "o-", label="profile")
        ax.axhline(p["threshold"], color="k", lw=0.8, ls=":", label="95% threshold")
        for (lo, hi), style, label in (
            (p["ci95_profile"], "-", "profile 95%"),
            (p["ci95_gauss_newton"], "--", "Gauss–Newton 95%"),
        ):
            for i, v in enumerate((lo, hi)):
                if v == v and abs(v) != float("inf"):
                    ax.axvline(
                        v,
                        color="C3" if style == "-" else "C2",
                        ls=style,
                        lw=1,
                        label=label if i == 0 else None,
                    )
        ax.set_xlabel(p["parameter"])
        ax.set_ylabel("Δ ½χ²")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def design_table(out: dict) -> str:
    """The printed design: each condition's predicted relative 95 % half-widths.

    Then the D- and A-optimal choices: what `identify design` prints.

    Args:
        out: the design's ``to_dict()`` (identify.analysis.design) with ``"seconds"``
            (the time it took) added.

    Returns:
        The table.
    """
    g = out["guess"]
    lines = [f"predicted 95% intervals (relative half-width) at K = {g['K']:.4g}, mu = {g['mu']:.4g}:"]
    lines.append(f"{'clearance mm':>12}  {'rpm':>7}  {'cycles':>6}  {'K':>9}  {'mu':>9}")
    for c in out["conditions"]:
        ci = c["ci95_rel"]
        tail = (
            f"{ci['K']:9.3g}  {ci['mu']:9.3g}"
            if ci
            else f"{'-':>9}  {'-':>9}  excluded: {c.get('excluded', '')}"
        )
        lines.append(f"{c['clearance_mm']:12g}  {c['rpm']:7.1f}  {c['cycles']:6g}  {tail}")
    if out.get("have"):
        h = out["have"]["ci95_rel"]
        lines.append(f"the records you have: K ±{h['K']:.3g}, mu ±{h['mu']:.3g}")
    for kind in ("D", "A"):
        b = out["best"][kind]
        picks = ", ".join(f"{c:g} mm {r:g} rpm" for c, r in zip(b["conditions"], b["rpm"]))
        ci = b["ci95_rel"]
        what = f": K ±{ci['K']:.3g}, mu ±{ci['mu']:.3g}" if ci else ""
        lines.append(f"{kind}-optimal {len(b['indices'])}: {picks}{what}")
    lines.append(f"{len(out['conditions'])} conditions in {out['seconds']:.1f} s")
    return "\n".join(lines)


def plot_design(out: dict, path) -> None:
    """A PNG heat map per parameter: the predicted relative 95 % half-width.

    Over clearance × speed (log colour scale; excluded conditions blank).
    """
    from matplotlib.colors import LogNorm

    from tbsjax.io import subplots  # no pyplot: a caller's backend stays as it was

    conds = out["conditions"]
    cl = sorted({c["clearance_mm"] for c in conds})
    rp = sorted({c["rpm"] for c in conds})
    fig, axes = subplots(1, 2, figsize=(10, 1.2 + 0.6 * len(cl)), squeeze=False)
    for ax, name in zip(axes[0], ("K", "mu")):
        grid = np.full((len(cl), len(rp)), np.nan)
        for c in conds:
            if c["ci95_rel"]:
                grid[cl.index(c["clearance_mm"]), rp.index(c["rpm"])] = c["ci95_rel"][name]
        finite = grid[np.isfinite(grid) & (grid > 0)]
        norm = LogNorm(vmin=finite.min(), vmax=finite.max()) if finite.size else None
        im = ax.imshow(grid, aspect="auto", origin="lower", norm=norm, cmap="viridis_r")
        ax.set_xticks(range(len(rp)), [f"{r:.0f}" for r in rp], rotation=60, fontsize=7)
        ax.set_yticks(range(len(cl)), [f"{c:g}" for c in cl])
        ax.set_xlabel("rpm")
        ax.set_ylabel("clearance, mm")
        ax.set_title(f"{name}: predicted 95% half-width (relative)", fontsize=9)
        fig.colorbar(im, ax=ax)
        for i in out["best"]["D"]["indices"]:
            c = conds[i]
            ax.plot(rp.index(c["rpm"]), cl.index(c["clearance_mm"]), "r*", ms=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
