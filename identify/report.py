"""Presenting a fit: the JSON result, the printed table and the overlay plot."""

from __future__ import annotations

import numpy as np

from .records import CHANNELS

__all__ = [
    "common_truth",
    "fitted_channels",
    "load_truthful_campaign",
    "offset_starts",
    "plot_fit",
    "result_dict",
    "table",
]


def common_truth(traces):
    """The truth {K, mu} if every trace's sidecar states the same one, else None."""
    truths = [t.truth for t in traces]
    if not truths or any(t is None for t in truths):
        return None
    first = truths[0]
    if all(
        abs(t["K"] / first["K"] - 1) < 1e-9 and abs(t["mu"] - first["mu"]) <= 1e-9 * max(first["mu"], 1)
        for t in truths
    ):
        return first
    return None


def load_truthful_campaign(files=None, pattern="data/rig_*.csv"):
    """(traces, K_true, mu_true) of the synthetic traces `files` (default: the shipped
    stand-ins); for benchmarks, which need a stated common truth to score against."""
    import glob

    from .records import read_trace

    traces = [read_trace(f) for f in (files or sorted(glob.glob(pattern)))]
    truth = common_truth(traces)
    if truth is None:
        raise ValueError("traces: these benchmarks need sidecars stating one common truth")
    return traces, truth["K"], truth["mu"]


def offset_starts(K_true, mu_true, *, physics_start, factors=(0.1, 10.0)):
    """The benchmarks' start set: the physics start and the corners K·f × μ·f for f in
    `factors` (10× too low / too high in each parameter). [(label, (K, μ))]"""
    starts = [("physics (Hertz, e=0.9)", physics_start)]
    for fk in factors:
        for fm in factors:
            starts.append((f"K×{fk:g}, μ×{fm:g}", (K_true * fk, mu_true * fm)))
    return starts


def result_dict(result, unc, traces) -> dict:
    """The fit as JSON-ready data.

    Args:
        result: the FitResult.
        unc: its Uncertainty.
        traces: the records fitted (their truth, when all state one, is compared).

    Returns:
        {"K": {...}, "mu": {...}, "loss", "iterations", "seconds", ..., "faults",
        "methods"}.
    """
    truth = common_truth(traces)
    return {
        "K": unc.K.to_dict(truth["K"] if truth else None),
        "mu": unc.mu.to_dict(truth["mu"] if truth else None),
        "correlation_lnK_lnmu": unc.correlation,
        "energy_loss_1cm_s": unc.energy_loss_1cm_s,
        "loss": result.loss,
        "chi2_reduced": unc.chi2_reduced,
        "n_residuals": result.n_residuals,
        "optimizer": result.optimizer,
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        "seconds": result.seconds,
        "converged": result.converged,
        "noise": result.noise_source,
        "covariance_lnK_lnmu": unc.cov_log.tolist(),
        "stages": [
            {"window_s": s.window_s, "iterations": s.iterations, "loss": s.loss} for s in result.stages
        ],
        "starts": result.starts,
        "traces": [
            {
                "file": str(t.path),
                "clearance_mm": t.clearance_mm,
                "rpm": t.rpm,
                "samples": t.n,
                "channels": list(t.present),
                "sensors": "declared" if t.sidecar.get("sensors") else "ideal (no sensors block)",
            }
            for t in traces
        ],
        "units": {"K": "N/m^1.5", "mu": "N*s/m^2 (damping exponent n = 1)"},
        "faults": [{"file": str(t.path), **f} for t, f in zip(traces, result.faults)],
        "methods": result.problem.methods() if result.problem is not None else [],
        "information_shares": list(unc.information_shares),
    }


_OPTIMIZER_NAMES = {"lbfgs": "L-BFGS (optax)", "lm": "LM"}  # LM: optimistix


def _digits(estimate, ci95) -> int:
    """Significant digits that tell the interval's ends apart (4 at least, 10 at most)."""
    import math

    lo, hi = ci95
    rel = abs(hi - lo) / max(abs(estimate), 1e-300)
    if not (math.isfinite(rel) and rel > 0):
        return 4
    return int(min(10, max(4, math.ceil(-math.log10(rel)) + 2)))


def table(out: dict) -> str:
    """The printed result: estimates, 95% intervals, truth, identifiability, the reasons,
    the rejected samples and the fit's figures, from a :func:`result_dict`."""
    rows = [("parameter", "estimate", "95% interval", "truth", "identifiable")]
    for name, unit in (("K", "N/m^1.5"), ("mu", "N·s/m²")):
        d = out[name]
        g = _digits(d["estimate"], d["ci95"])
        rows.append(
            (
                f"{name} ({unit})",
                f"{d['estimate']:.{g}g}",
                f"[{d['ci95'][0]:.{g}g}, {d['ci95'][1]:.{g}g}]",
                f"{d['truth']:.{g}g}" if "truth" in d else "-",
                "yes" if d["identifiable"] else "NO",
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    for name in ("K", "mu"):
        if out[name].get("reason"):
            lines.append(f"{name} not identifiable: {out[name]['reason']}")
        if out[name].get("widened"):
            lines.append(f"{name}: {out[name]['widened']}")
    errs = [(n, out[n].get("solver_error_rel")) for n in ("K", "mu")]
    if all(e is not None for _, e in errs):
        lines.append(
            "solver error (relative, from a re-solve at 10× tighter tolerance): "
            + ", ".join(f"{n} {e:.2g}" for n, e in errs)
        )
    for d in out.get("information_shares", []):
        lines.append(f"information share {d['record']} ({d['method']}): K {d['K']:.1%}, mu {d['mu']:.1%}")
    for f in out.get("faults", []):
        line = _fault_line(f)
        if line:
            lines.append(line)
    lines.append(
        f"corr(ln K, ln mu) = {out['correlation_lnK_lnmu']:.3f}; loss {out['loss']:.6g} "
        f"(reduced chi2 {out['chi2_reduced']:.3f}, {out['n_residuals']} residuals); "
        f"{out['iterations']} {_OPTIMIZER_NAMES.get(out.get('optimizer'), 'LM')} "
        f"iterations in {out['seconds']:.1f} s"
    )
    return "\n".join(lines)


_CHANNEL_NAMES = {"alpha": "α", "y3_ddot": "ÿ3", "Md": "M_d"}


def _fault_line(f: dict) -> str | None:
    """One line per record of what screening and the fit found (None: nothing)."""
    before = {c: n for c, n in f.get("spikes_before_fit", {}).items() if n}
    after = {c: n for c, n in f.get("outliers_after_fit", {}).items() if n}
    kept = {c: n for c, n in f.get("kept_after_fit", {}).items() if n}
    if not (before or after or kept or f.get("encoder_slips") or f.get("missing_rows")):
        return None

    def per(d):
        return ", ".join(f"{_CHANNEL_NAMES.get(c, c)} {n}" for c, n in d.items()) or "0"

    parts = [
        f"{f['rejected_samples']} samples rejected as spikes/outliers (before fit {per(before)}; "
        f"after fit {per(after)})"
    ]
    if kept:
        parts.append(f"held out and kept (the model explains them) {per(kept)}")
    slips = f.get("slips") or []
    if f.get("encoder_slips"):
        at = ", ".join(
            f"t = {s['t_s']:.6g} s" + ("" if s["counts"] is None else f" {s['counts']:+d} counts")
            for s in slips
        )
        of = f" of {f['encoder_counts_per_rev']}/rev" if f.get("encoder_counts_per_rev") else ""
        parts.append(f"{f['encoder_slips']} encoder slips undone ({at}{of})")
    if f.get("missing_rows"):
        parts.append(f"{f['missing_rows']} missing rows masked")
    return f"{f['file']}: " + "; ".join(parts)


def fitted_channels(result):
    """[(trace, fitted (3, N) or None)] at the optimum: each record model's prediction
    (identify.problem.RecordModel.prediction; None for cycle statistics, which have no
    pointwise model). Masked samples are NaN."""
    problem = result.problem
    return [(m.record.trace, m.prediction(np.asarray(result.z))) for m in problem.models]


def plot_fit(result, traces, path):
    """Measured vs fitted α, ÿ3, M_d per record (columns) and the loss history; writes a
    PNG to path."""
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
        f"accepted {_OPTIMIZER_NAMES.get(result.optimizer, 'LM')} step (vertical lines: next start or window)"
    )
    axh.set_ylabel("loss ½Σr²")
    axh.grid(alpha=0.3)
    fig.suptitle(f"K = {result.K:.4g} N/m^1.5, μ = {result.mu:.4g} N·s/m²", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")
