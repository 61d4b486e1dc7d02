"""The paper study's figures: Figs 5–15 of the paper, redrawn from our runs.

The panel layouts, and `draw_figures`, which draws each figure from a report's runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tbsjax.io import save_figure, subplots

from .loads import PAPER_CHANGE_ANGLE_DEG, load_line
from .metrics import cycle_metrics
from .runs import Report


def paper_crank_panels(path, panels, *, title: str, marks=(), dpi: int = 100):
    """Stacked panels of quantities against crank angle (the paper's Figs 5–11, 14).

    Args:
        path: the PNG to write.
        panels: list of (ylabel, curves); a curve is a dict with 'x' (deg), 'y', 'label'
            and optional matplotlib keywords ('color', 'lw', 'ls', 'alpha').
        title: the figure's title.
        marks: list of (angle_deg, label): dashed vertical lines (e.g. the change angle).
        dpi: the PNG's resolution.

    Returns:
        the path, as given.
    """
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
    """The paper's Fig. 12: each roller group's contact force (radius, N) against its direction.

    The direction φ_i is the angle from +z toward +y.

    Args:
        path: the PNG to write.
        runs: list of (subtitle, [(phi (N,) rad, Fa (N,) N, label)]), one polar panel each.
        title: the figure's title.
        dpi: the PNG's resolution.

    Returns:
        the path, as given.
    """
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
    """The paper's Fig. 13: contact state λ_i of each roller group over one cycle.

    Separated stretches are shaded red, contact blue.

    Args:
        path: the PNG to write.
        runs: list of (subtitle, angle_deg (N,), [lam_1, lam_2, lam_3]), one panel each.
        title: the figure's title.
        dpi: the PNG's resolution.

    Returns:
        the path, as given.
    """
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

    Args:
        path: the PNG to write.
        series: list of (label, rpm (M,), delta_alpha_rad (M,), eta_Md_Nm (M,)).
        title: the figure's title.
        dpi: the PNG's resolution.

    Returns:
        the path, as given.
    """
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


FIGURE_RUNS = (
    ("model/damped", "default geometry, damped (μ = 3.5e7)", "C0"),
    ("tuned/damped", "tuned geometry, damped", "C2"),
    ("model/elastic", "default geometry, paper μ = 2 (elastic)", "C1"),
)


def draw_figures(rep: Report, out: Path) -> list[Path]:
    """Every figure of the report into folder `out`.

    Args:
        rep: the report whose runs (and sweep) are drawn.
        out: the folder written into.

    Returns:
        list[Path]: the PNG paths.
    """
    runs = rep.runs
    base = "0.07mm/75rpm"
    cond = "r0 = 0.07 mm, 75 rpm"
    paths = []
    tuned_pred = cycle_metrics(runs[f"tuned/damped/{base}"])["predicted_change_deg"]
    marks = [(PAPER_CHANGE_ANGLE_DEG, "paper 113°")]

    def per_run(name, ylabel, fn, nominal_fn=None, title=""):
        panels = []
        for key, lab, col in FIGURE_RUNS:
            c = runs[f"{key}/{base}"]
            curves = [{"x": c.angle_deg, "y": fn(c), "label": lab, "color": col, "lw": 0.8}]
            if nominal_fn is not None:
                curves.append(
                    {
                        "x": c.angle_deg,
                        "y": nominal_fn(c),
                        "label": "nominal (no clearance)",
                        "color": "k",
                        "ls": ":",
                        "lw": 1.2,
                    }
                )
            panels.append((ylabel, curves))
        paths.append(paper_crank_panels(out / name, panels, title=f"{title} ({cond})", marks=marks))

    per_run("fig05_alpha.png", "α (mrad)", lambda c: c["alpha"] * 1e3, title="Fig. 5 analogue: α")
    per_run(
        "fig06_alpha_ddot.png",
        "α̈ (rad/s²)",
        lambda c: c["alpha_ddot"],
        title="Fig. 6 analogue: α̈ from the equations of motion",
    )
    per_run(
        "fig07_y3.png",
        "y3 (µm)",
        lambda c: c["y3"] * 1e6,
        lambda c: c.nominal["y3"] * 1e6,
        title="Fig. 7 analogue: y3 of C3",
    )
    per_run(
        "fig08_y3_ddot.png",
        "ÿ3 (m/s²)",
        lambda c: c["y3_ddot"],
        lambda c: c.nominal["y3_ddot"],
        title="Fig. 8 analogue: ÿ3",
    )
    per_run(
        "fig09_Md.png",
        "M_d (N·m)",
        lambda c: c["Md"],
        lambda c: c["Md0"],
        title="Fig. 9 analogue: input torque, with and without clearance",
    )
    panels = []
    for key, lab, col in FIGURE_RUNS:
        c = runs[f"{key}/{base}"]
        panels.append(
            (
                "F_y (N)",
                [
                    {"x": c.angle_deg, "y": c["Fy"], "label": lab, "color": col, "lw": 0.8},
                    {
                        "x": c.angle_deg,
                        "y": c.nominal["Fy"],
                        "label": "nominal",
                        "color": "k",
                        "ls": ":",
                        "lw": 1.2,
                    },
                ],
            )
        )
        panels.append(
            (
                "F_a,1 (N)",
                [{"x": c.angle_deg, "y": c["Fa_1"], "label": "roller group 1", "color": col, "lw": 0.8}],
            )
        )
    paths.append(
        paper_crank_panels(
            out / "fig10_Fy_Fa.png",
            panels,
            marks=marks,
            title=f"Fig. 10 analogue: sleeve force F_y and contact force F_a ({cond})",
        )
    )
    per_run(
        "fig11_F1y.png",
        "F_1y (N)",
        lambda c: c["F1y"],
        lambda c: c.nominal["F1y"],
        title="Fig. 11 analogue: F1y at O2, with and without clearance",
    )
    polar = []
    for key, lab, _ in FIGURE_RUNS:
        c = runs[f"{key}/{base}"]
        polar.append((lab, [(c[f"phi_{i}"], c[f"Fa_{i}"], f"group {i}") for i in (1, 2, 3)]))
    paths.append(
        paper_polar_figure(
            out / "fig12_polar.png",
            polar,
            title=f"Fig. 12 analogue: contact force (N) vs direction φ_i from +z ({cond})",
        )
    )
    states = []
    for key, lab, _ in FIGURE_RUNS:
        c = runs[f"{key}/{base}"]
        states.append((lab, c.angle_deg, [c["lam_1"], c["lam_2"], c["lam_3"]]))
    paths.append(
        paper_contact_state_figure(
            out / "fig13_contact_state.png",
            states,
            title=f"Fig. 13 analogue: contact state of each roller group ({cond})",
        )
    )
    panels = []
    for g, lab in (("model", "default geometry"), ("tuned", "tuned geometry")):
        ca = [
            {
                "x": runs[f"{g}/damped/{r}mm/183rpm"].angle_deg,
                "y": runs[f"{g}/damped/{r}mm/183rpm"]["alpha"] * 1e3,
                "label": f"r0 = {r} mm",
                "ls": "-" if r == "0.13" else "--",
                "color": "C3" if r == "0.13" else "C0",
            }
            for r in ("0.07", "0.13")
        ]
        cm = [
            {
                "x": runs[f"{g}/damped/{r}mm/183rpm"].angle_deg,
                "y": runs[f"{g}/damped/{r}mm/183rpm"]["Md"] - runs[f"{g}/damped/{r}mm/183rpm"]["Md0"],
                "label": f"r0 = {r} mm",
                "ls": "-" if r == "0.13" else "--",
                "color": "C3" if r == "0.13" else "C0",
            }
            for r in ("0.07", "0.13")
        ]
        panels += [(f"α (mrad), {lab}", ca), (f"M_d − M_d0 (N·m), {lab}", cm)]
    paths.append(
        paper_crank_panels(
            out / "fig14_clearance_183rpm.png",
            panels,
            marks=marks,
            title="Fig. 14 analogue: effect of clearance at 183 rpm (damped)",
        )
    )
    series = [
        (f"{g}, {d}", s["rpm"], s["delta_alpha"], s["eta_Md"])
        for g, sw in rep.sweep.items()
        for d, s in sw.items()
    ]
    paths.append(
        paper_speed_figure(
            out / "fig15_speed.png", series, title="Fig. 15 analogue: δ_α and η_Md vs speed (r0 = 0.13 mm)"
        )
    )
    # the sudden-change predictor: where the sleeve's load acts along the shaft
    ang = np.arange(0.0, 360.0, 0.5)
    panels = []
    for g in ("model", "tuned"):
        curves = []
        for rpm, ls in ((75, "-"), (183, "--"), (429, ":")):
            p = runs[f"{g}/damped/{base}"].params.replace(omega=rpm * 2 * np.pi / 60)
            # clipped: x_F = M/N runs off to ±∞ where the sleeve's force N passes zero
            curves.append(
                {
                    "x": ang,
                    "y": np.clip(load_line(p, ang) * 1e3, -150, 150),
                    "label": f"{rpm} rpm",
                    "ls": ls,
                    "color": "C0",
                }
            )
        b = float(runs[f"{g}/damped/{base}"].params.b) * 1e3
        curves += [{"x": ang, "y": np.full_like(ang, v), "color": "C3", "lw": 0.7} for v in (-b, b)]
        panels.append((f"x_F (mm), {g}", curves))
    paths.append(
        paper_crank_panels(
            out / "fig_load_line.png",
            panels,
            marks=[(a, f"{a:.0f}°") for a in tuned_pred[:1]],
            title="Change-angle predictor: the sleeve's load line x_F vs the bearing stations ±b (red)",
        )
    )
    return paths
