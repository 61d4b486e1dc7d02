"""Figures (matplotlib).

Built on ``matplotlib.figure.Figure`` directly, never pyplot:
no backend is chosen or changed (a notebook keeps its inline backend) and no display
is needed; ``Figure.savefig`` renders PNG with Agg.
"""

from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.figure import Figure


def subplots(*args, figsize=None, **kw):
    """A figure and its axes like ``pyplot.subplots``, without pyplot's global state.

    Args:
        *args: rows and columns, as for ``Figure.subplots``.
        figsize: (width, height) in inches.
        **kw: further ``Figure.subplots`` keywords (``sharex``, ``squeeze``, ...).

    Returns:
        tuple: (``matplotlib.figure.Figure``, its axes).
    """
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kw)


def save_figure(fig, path, *, title: str | None = None, dpi: int = 110):
    """The common ending of every figure: optional suptitle, tight layout, PNG.

    Args:
        fig: the ``matplotlib.figure.Figure``.
        path: the PNG to write.
        title: a suptitle.
        dpi: resolution.

    Returns:
        the path, as given.
    """
    if title is not None:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi, format="png")
    return path


def plot_trace(trace, path, *, title: str | None = None):
    """α, ÿ3 and M_d (with M_d0) against crank angle: the paper's Figs 5, 8 and 9.

    Args:
        trace: a [`Trace`][tbsjax.Trace]; panels for the observables it has.
        path: the PNG to write.
        title: a suptitle (default: clearance, speed, K, μ and the cycle).

    Returns:
        the path, as given.
    """
    ang = trace.crank_angle_deg
    order = np.argsort(ang)
    ang = ang[order]
    obs = {k: np.asarray(v)[order] for k, v in trace.observables.items()}
    panels = [
        (k, lab)
        for k, lab in (("alpha", "α (mrad)"), ("y3_ddot", "ÿ3 (m/s²)"), ("Md", "M_d (N·m)"))
        if k in obs
    ]
    fig, axes = subplots(len(panels), 1, figsize=(7, 2.4 * len(panels)), sharex=True, squeeze=False)
    for ax, (k, lab) in zip(axes[:, 0], panels):
        scale = 1e3 if k == "alpha" else 1.0
        ax.plot(ang, obs[k] * scale, lw=0.9, label="with clearance")
        if k == "Md" and "Md0" in obs:
            ax.plot(ang, obs["Md0"], "k:", lw=1.2, label="nominal (no clearance)")
            ax.legend(loc="best", fontsize=8)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("crank angle θ1 (deg)")
    axes[-1, 0].set_xlim(0, 360)
    p = trace.params
    fig.suptitle(
        title
        or f"r0 = {float(p.clearance_mm):.3g} mm, {float(p.rpm):.4g} rpm, "
        f"K = {float(p.K):.3g}, μ = {float(p.mu):.3g}  (cycle {trace.cycles})",
        fontsize=10,
    )
    return save_figure(fig, path)


# --- sweeps (tbsjax.sweeps.SweepResult) ------------------------------------------------------


def _sweep_plane(result, **fixed):
    """(clearances (nc,), speeds (nr,), member index (nc, nr)) of the clearance × rpm plane.

    Other swept parameters are held at `fixed` values (default: their first value).
    """
    from .._errors import InputError

    for key in ("clearance_mm", "rpm"):
        if key not in result.swept:
            raise InputError(f"plot: the sweep has no {key!r} axis (swept: {', '.join(result.swept)})")
    mask = np.ones(len(result), bool)
    for name, v in result.swept.items():
        if name in ("clearance_mm", "rpm"):
            continue
        target = fixed.get(name, v[0])
        mask &= np.isclose(v, target, rtol=1e-12, atol=0.0)
    idx = np.flatnonzero(mask)
    cl = np.unique(result.swept["clearance_mm"][idx])
    rpm = np.unique(result.swept["rpm"][idx])
    table = np.full((len(cl), len(rpm)), -1)
    for i in idx:
        table[
            np.searchsorted(cl, result.swept["clearance_mm"][i]), np.searchsorted(rpm, result.swept["rpm"][i])
        ] = i
    return cl, rpm, table


def plot_merit_vs_speed(result, path, *, clearances_mm=None, **fixed):
    """δ_α and η_Md against crank speed, one line per clearance: the paper's Fig. 15.

    Failed members are gaps.

    Args:
        result: a [`SweepResult`][tbsjax.SweepResult] over ``clearance_mm`` and ``rpm``.
        path: the PNG to write.
        clearances_mm: the clearances to draw (nearest swept values); default all, or 5
            spread over the range when there are more than 6.
        **fixed: values of other swept parameters to hold (default: their first).

    Returns:
        the path, as given.

    Raises:
        InputError: the sweep lacks a clearance_mm or rpm axis.
    """
    cl, rpm, table = _sweep_plane(result, **fixed)
    if clearances_mm is None:  # all, or 5 spread over the range when there are many
        rows = (
            range(len(cl))
            if len(cl) <= 6
            else sorted(set(np.linspace(0, len(cl) - 1, 5).round().astype(int).tolist()))
        )
    else:
        rows = sorted({int(np.argmin(np.abs(cl - c))) for c in clearances_mm})
    fig, axes = subplots(1, 2, figsize=(10, 3.8))
    cmap = matplotlib.colormaps["viridis"]
    for n, i in enumerate(rows):
        sel = table[i]
        ok = sel >= 0
        colour = cmap(n / max(len(rows) - 1, 1))
        lab = f"r0 = {cl[i]:.3g} mm"
        axes[0].plot(rpm[ok], result.delta_alpha[sel[ok]] * 1e3, "s-", ms=3, color=colour, label=lab)
        axes[1].plot(rpm[ok], result.eta_Md[sel[ok]], "s-", ms=3, color=colour, label=lab)
    axes[0].set_ylabel("δ_α = α_max − α_min (mrad)")
    axes[1].set_ylabel("η_Md = max |M_d − M_d0| (N·m)")
    for ax in axes:
        ax.set_xlabel("crank speed (rpm)")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.suptitle(
        f"figures of merit vs speed (last of {result.cycles} cycles, {result.solver.name}); paper Fig. 15",
        fontsize=10,
    )
    return save_figure(fig, path)


def plot_eta_map(result, path, **fixed):
    """Heat map of η_Md over (clearance, speed); failed members are grey.

    Args:
        result: a [`SweepResult`][tbsjax.SweepResult] over ``clearance_mm`` and ``rpm``.
        path: the PNG to write.
        **fixed: values of other swept parameters to hold (default: their first).

    Returns:
        the path, as given.

    Raises:
        InputError: the sweep lacks a clearance_mm or rpm axis.
    """
    cl, rpm, table = _sweep_plane(result, **fixed)
    eta = np.where(table >= 0, result.eta_Md[np.maximum(table, 0)], np.nan)
    fig, ax = subplots(figsize=(6.5, 4.5))
    ax.set_facecolor("0.8")  # NaN cells (failed or missing members) show the background
    finite = eta[np.isfinite(eta)]
    # η_Md spans decades between 60 and 1500 rpm: a log scale keeps the slow rows readable
    norm = None
    if finite.size and finite.min() > 0 and finite.max() / finite.min() > 30:
        from matplotlib.colors import LogNorm

        norm = LogNorm(vmin=finite.min(), vmax=finite.max())
    mesh = ax.pcolormesh(
        np.arange(len(rpm) + 1), np.arange(len(cl) + 1), eta, cmap="magma", shading="flat", norm=norm
    )
    ax.set_xticks(np.arange(len(rpm)) + 0.5, [f"{r:.4g}" for r in rpm], rotation=45, fontsize=7)
    step = max(1, len(cl) // 12)
    ax.set_yticks(np.arange(len(cl))[::step] + 0.5, [f"{c:.3g}" for c in cl[::step]], fontsize=7)
    ax.set_xlabel("crank speed (rpm)")
    ax.set_ylabel("clearance r0 (mm)")
    fig.colorbar(mesh, ax=ax, label="η_Md (N·m)")
    ax.set_title(f"η_Md over clearance and speed ({result.solver.name}, grey: failed)", fontsize=10)
    return save_figure(fig, path)


def plot_clearance_traces(result, path, *, rpm=183.0, clearances_mm=(0.07, 0.13), **fixed):
    """α and M_d against crank angle for two or more clearances at one speed (Fig. 14).

    Args:
        result: a [`SweepResult`][tbsjax.SweepResult] over ``clearance_mm`` and ``rpm`` run
            with ``keep_traces=("alpha", "Md")``.
        path: the PNG to write.
        rpm: the speed to draw (nearest swept value).
        clearances_mm: the clearances to draw (nearest swept values).
        **fixed: values of other swept parameters to hold (default: their first).

    Returns:
        the path, as given.

    Raises:
        InputError: the traces were not kept, or an axis is missing.
    """
    from .._errors import InputError

    if "alpha" not in result.traces or "Md" not in result.traces:
        raise InputError("plot: run the sweep with keep_traces=('alpha', 'Md') for trace plots")
    cl, speeds, table = _sweep_plane(result, **fixed)
    j = int(np.argmin(np.abs(speeds - rpm)))
    fig, axes = subplots(2, 1, figsize=(7, 5), sharex=True)
    styles = ["-", "--", ":", "-."]
    for n, c in enumerate(clearances_mm):
        i = table[int(np.argmin(np.abs(cl - c))), j]
        if i < 0:
            continue
        p = result.member_params(int(i))
        ang = np.degrees(np.mod(float(p.theta10) + float(p.omega) * result.t[i], 2 * np.pi))
        order = np.argsort(ang)
        lab = f"r0 = {result.swept['clearance_mm'][i]:.3g} mm"
        axes[0].plot(
            ang[order], result.traces["alpha"][i][order] * 1e3, styles[n % 4], color="k", lw=0.9, label=lab
        )
        axes[1].plot(ang[order], result.traces["Md"][i][order], styles[n % 4], color="k", lw=0.9, label=lab)
    axes[0].set_ylabel("α (mrad)")
    axes[1].set_ylabel("M_d (N·m)")
    axes[1].set_xlabel("crank angle θ1 (deg)")
    axes[1].set_xlim(0, 360)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"effect of clearance at {speeds[j]:.4g} rpm (paper Fig. 14)", fontsize=10)
    return save_figure(fig, path)
