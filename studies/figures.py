"""The paper study's figures (Figs 5–15 of the paper, redrawn from our runs)."""

from __future__ import annotations

import numpy as np

from tbsjax.io import save_figure, subplots


def paper_crank_panels(path, panels, *, title: str, marks=(), dpi: int = 100):
    """Stacked panels of quantities against crank angle (the paper's Figs 5–11, 14).

    panels  list of (ylabel, curves); a curve is a dict with 'x' (deg), 'y', 'label' and
            optional matplotlib keywords ('color', 'lw', 'ls', 'alpha')
    marks   list of (angle_deg, label): dashed vertical lines (e.g. the change angle)"""
    fig, axes = subplots(len(panels), 1, figsize=(7, 2.3 * len(panels) + 0.6), sharex=True, squeeze=False)
    for ax, (ylabel, curves) in zip(axes[:, 0], panels):
        for c in curves:
            kw = {k: c[k] for k in ("color", "lw", "ls", "alpha") if k in c}
            kw.setdefault("lw", 0.9)
            ax.plot(c["x"], c["y"], label=c.get("label"), **kw)
        for ang, lab in marks:
            ax.axvline(ang, color="0.4", ls="--", lw=0.7)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if any(c.get("label") for c in curves):
            ax.legend(loc="best", fontsize=7)
    for ang, lab in marks:
        axes[0, 0].annotate(
            lab,
            (ang, 1.0),
            xycoords=("data", "axes fraction"),
            fontsize=7,
            ha="left",
            va="bottom",
            color="0.3",
        )
    axes[-1, 0].set_xlabel("crank angle θ1 (deg)")
    axes[-1, 0].set_xlim(0, 360)
    axes[-1, 0].set_xticks(range(0, 361, 45))
    return save_figure(fig, path, title=title, dpi=dpi)


def paper_polar_figure(path, runs, *, title: str, dpi: int = 100):
    """The paper's Fig. 12: each roller group's contact force (radius, N) against its
    direction φ_i (angle from +z toward +y). runs: list of (subtitle, [(phi, Fa, label)])."""
    fig, axes = subplots(
        1, len(runs), figsize=(4.2 * len(runs), 4.4), subplot_kw={"projection": "polar"}, squeeze=False
    )
    for ax, (sub, groups) in zip(axes[0], runs):
        for phi, fa, lab in groups:
            sel = np.asarray(fa) > 0
            ax.scatter(np.asarray(phi)[sel], np.asarray(fa)[sel], s=3, label=lab, alpha=0.6)
        ax.set_title(sub, fontsize=8)
        ax.legend(loc="lower left", fontsize=7, markerscale=3)
        ax.tick_params(labelsize=7)
    return save_figure(fig, path, title=title, dpi=dpi)


def paper_contact_state_figure(path, runs, *, title: str, dpi: int = 100):
    """The paper's Fig. 13: contact state λ_i of each roller group over one cycle; shaded
    = separated. runs: list of (subtitle, angle_deg (N,), [lam_1, lam_2, lam_3])."""
    fig, axes = subplots(len(runs), 1, figsize=(7, 1.5 * len(runs) + 0.8), squeeze=False, sharex=True)
    for ax, (sub, ang, lams) in zip(axes[:, 0], runs):
        ang = np.asarray(ang)
        for i, lam in enumerate(lams):
            free = np.asarray(lam) < 0.5
            ax.fill_between(ang, i + 0.6, i + 1.4, where=free, step="mid", color="C3", alpha=0.7, lw=0)
            ax.fill_between(ang, i + 0.6, i + 1.4, where=~free, step="mid", color="C0", alpha=0.25, lw=0)
        ax.set_yticks([1, 2, 3])
        ax.set_yticklabels(["group 1", "group 2", "group 3"], fontsize=7)
        ax.set_title(sub + "   (red: separated, blue: contact)", fontsize=8)
    axes[-1, 0].set_xlabel("crank angle θ1 (deg)")
    axes[-1, 0].set_xlim(0, 360)
    axes[-1, 0].set_xticks(range(0, 361, 45))
    return save_figure(fig, path, title=title, dpi=dpi)


def paper_speed_figure(path, series, *, title: str, dpi: int = 100):
    """The paper's Fig. 15: δ_α (mrad) and η_Md (N·m) against crank speed (rpm).

    series  list of (label, rpm (M,), delta_alpha_rad (M,), eta_Md_Nm (M,))"""
    fig, axes = subplots(1, 2, figsize=(9, 3.6))
    for lab, rpm, da, eta in series:
        axes[0].plot(rpm, np.asarray(da) * 1e3, "s-", ms=3, lw=0.9, label=lab)
        axes[1].plot(rpm, eta, "s-", ms=3, lw=0.9, label=lab)
    axes[0].set_ylabel("δ_α (mrad)")
    axes[1].set_ylabel("η_Md (N·m)")
    for ax in axes:
        ax.set_xlabel("crank speed (rpm)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        ax.axvspan(380, 400, color="0.85", lw=0)
    return save_figure(fig, path, title=title, dpi=dpi)
