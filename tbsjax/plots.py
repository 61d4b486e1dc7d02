"""Figures (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_trace(trace, path, *, title: str | None = None):
    """α, ÿ3 and M_d (with M_d0) against crank angle: the paper's Figs 5, 8 and 9."""
    ang = trace.crank_angle_deg
    order = np.argsort(ang)
    ang = ang[order]
    obs = {k: np.asarray(v)[order] for k, v in trace.observables.items()}
    panels = [(k, lab) for k, lab in (("alpha", "α (mrad)"), ("y3_ddot", "ÿ3 (m/s²)"),
                                      ("Md", "M_d (N·m)")) if k in obs]
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.4 * len(panels)), sharex=True,
                             squeeze=False)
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
    fig.suptitle(title or f"r0 = {float(p.clearance_mm):.3g} mm, {float(p.rpm):.4g} rpm, "
                 f"K = {float(p.K):.3g}, μ = {float(p.mu):.3g}  (cycle {trace.cycles})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
