"""Presenting a fit: the JSON result, the printed table and the overlay plot."""

from __future__ import annotations

import numpy as np

from ..models import local_name
from ..records import CHANNELS

__all__ = [
    "common_truth",
    "design_table",
    "fitted_channels",
    "load_truthful_campaign",
    "offset_starts",
    "plot_design",
    "plot_fit",
    "plot_profiles",
    "result_dict",
    "source_line",
    "source_text",
    "table",
]


def common_truth(traces):
    """The truth {K, mu} if every trace's sidecar states the same one, else None.

    Args:
        traces: MeasuredTraces.

    Returns:
        {"K", "mu"} or None.
    """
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


def source_text(source: dict) -> str:
    """A record's source channels in words: ``theta1 'Crank angle' [deg], ...; t: ...``.

    Args:
        source: MeasuredTrace.source (its ``channels`` and ``time``).

    Returns:
        The text (empty for a record without a source).
    """
    chans = source.get("channels", {})
    parts = [f"{o} {d['name']!r} [{d['unit']}]" for o, d in chans.items() if d.get("name")]
    if "t" in chans and not chans["t"].get("name") and source.get("time"):
        parts.append(f"t from {source['time']}")
    return ", ".join(parts)


def source_line(trace) -> str:
    """The table's line naming a record's file, its format and its channels.

    Args:
        trace: the MeasuredTrace.

    Returns:
        ``record <file> (<format>): <source_text>``.
    """
    src = trace.source or {}
    return f"record {trace.path} ({src.get('format', 'CSV')}): {source_text(src)}"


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
                "format": (t.source or {}).get("format", "CSV"),
                "source": t.source or {},
            }
            for t in traces
        ],
        "units": {"K": "N/m^1.5", "mu": "N*s/m^2 (damping exponent n = 1)"},
        "faults": [{"file": str(t.path), **f} for t, f in zip(traces, result.faults)],
        "methods": result.problem.methods() if result.problem is not None else [],
        "information_shares": list(unc.information_shares),
        **_free_dict(unc, traces),
    }


def _free_dict(unc, traces) -> dict:
    """The per-record parameters, the correlation matrix and the confounded pairs.

    The parameters are named ``"r0@<record stem>"`` (SI), the confounded pairs in words;
    empty when K and μ alone were fitted.
    """
    if not unc.local:
        return {}
    truths = {}
    for t in traces:
        c = t.sidecar.get("truth", {}).get("clearance_mm")
        if c is not None:
            truths[local_name("r0", t.path)] = float(c) * 1e-3
        elif "truth" in t.sidecar:  # a stand-in whose sidecar states the true clearance
            truths[local_name("r0", t.path)] = float(t.clearance_mm) * 1e-3
    out = {est.name: est.to_dict(truths.get(est.name)) for est in unc.local}
    out["correlation"] = {
        "names": list(unc.names),
        "matrix": [[float(v) for v in row] for row in unc.correlation_matrix],
    }
    out["confounded"] = list(unc.confounded)
    return out


_OPTIMIZER_NAMES = {"lbfgs": "L-BFGS (optax)", "lm": "LM"}  # LM: optimistix


def _digits(estimate, ci95) -> int:
    """Significant digits that tell the interval's ends apart (4 at least, 10 at most)."""
    import math

    lo, hi = ci95
    rel = abs(hi - lo) / max(abs(estimate), 1e-300)
    if not (math.isfinite(rel) and rel > 0):
        return 4
    return int(min(10, max(4, math.ceil(-math.log10(rel)) + 2)))


def _interval_text(ci95, g: int, k: float = 1.0) -> str:
    """``[lo, hi]``, or one-sided (``< hi``, ``> lo``) where an end is open (None)."""
    lo, hi = ci95
    if lo is None and hi is None:
        return "unbounded within the profile"
    if lo is None:
        return f"< {hi * k:.{g}g}"
    if hi is None:
        return f"> {lo * k:.{g}g}"
    return f"[{lo * k:.{g}g}, {hi * k:.{g}g}]"


def table(out: dict) -> str:
    """The printed result, from a `result_dict`.

    Estimates, 95% intervals, truth, identifiability, the reasons, the records' sources,
    the rejected samples and the fit's figures.

    Args:
        out: a `result_dict`.

    Returns:
        The table's text.
    """
    rows = [("parameter", "estimate", "95% interval", "truth", "identifiable")]

    def row(label, d, g, k=1.0):
        if d["ci95"] is None:  # no optimum that reproduces the traces: no interval to give
            interval = "withheld (see below)"
        else:
            interval = _interval_text(d["ci95"], g, k)
        return (
            label,
            f"{d['estimate'] * k:.{g}g}",
            interval,
            f"{d['truth'] * k:.{g}g}" if "truth" in d else "-",
            "yes" if d["identifiable"] else "NO",
        )

    for name, unit in (("K", "N/m^1.5"), ("mu", "N·s/m²")):
        d = out[name]
        ends = [v for v in (d["ci95"] or d["ci95_local"]) if v is not None]
        g = _digits(d["estimate"], ends) if len(ends) == 2 else 4
        rows.append(row(f"{name} ({unit})", d, g))
    for name, d in out.items():
        if "@" in name and isinstance(d, dict):
            r0 = name.startswith("r0@")  # r0 printed in µm
            rows.append(row(f"{name} ({'µm' if r0 else d['unit']})", d, 6, 1e6 if r0 else 1.0))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    for name in ("K", "mu"):
        if out[name].get("reason"):
            lines.append(f"{name} not identifiable: {out[name]['reason']}")
        if out[name].get("widened"):
            lines.append(f"{name}: {out[name]['widened']}")
        if out[name].get("withheld"):
            lines.append(f"{name}: no interval reported: {out[name]['withheld']}")
        prof = out[name].get("profile")
        if prof and not out[name].get("withheld"):
            lo, hi = prof["ci95_ellipse"]
            lines.append(
                f"{name}: interval from its profile likelihood (records re-solved at "
                f"{prof['rtol_factor']:g} × the fit's rtol; not identifiable, so not the "
                f"Gauss–Newton ellipse [{lo:.4g}, {hi:.4g}])"
            )
    errs = [(n, out[n].get("solver_error_rel")) for n in ("K", "mu")]
    if all(e is not None for _, e in errs):
        lines.append(
            "solver error (relative, from a re-solve at 10× tighter tolerance): "
            + ", ".join(f"{n} {e:.2g}" for n, e in errs)
        )
    steps = [(n, out[n].get("optimizer_error_rel")) for n in ("K", "mu")]
    if all(e is not None for _, e in steps):
        lines.append(
            "optimizer's step left (relative, to the re-solved model's optimum): "
            + ", ".join(f"{n} {e:.2g}" for n, e in steps)
        )
    for d in out.get("information_shares", []):
        lines.append(f"information share {d['record']} ({d['method']}): K {d['K']:.1%}, mu {d['mu']:.1%}")
    for name, d in out.items():
        if "@" in name and isinstance(d, dict) and d.get("reason"):
            lines.append(f"{name} not identifiable: {d['reason']}")
    if out.get("confounded"):
        lines.append("confounded (|corr| ≥ 0.9): " + "; ".join(out["confounded"]))
    for p in out.get("profiles", []):
        lo, hi = p["ci95_profile"]
        glo, ghi = p["ci95_gauss_newton"]
        verdict = "agrees with" if p["agrees"] else f"differs from ({p['words']})"
        lines.append(
            f"profile {p['parameter']}: 95% [{lo:.6g}, {hi:.6g}] {verdict} Gauss–Newton "
            f"[{glo:.6g}, {ghi:.6g}]; {len(p['values'])} points, jitter {p['jitter']:.2g} in ½χ² "
            f"(threshold {p['threshold']:.3g}), {p['evaluations']} evaluations in {p['seconds']:.0f} s"
        )
    for tr in out.get("traces", []):
        if tr.get("source"):
            lines.append(f"record {tr['file']} ({tr['format']}): {source_text(tr['source'])}")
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
    if not (
        before or after or kept or f.get("encoder_slips") or f.get("missing_rows") or f.get("not_judged")
    ):
        return None

    def per(d):
        return ", ".join(f"{_CHANNEL_NAMES.get(c, c)} {n}" for c, n in d.items()) or "0"

    parts = [
        f"{f['rejected_samples']} samples rejected as spikes/outliers (before fit {per(before)}; "
        f"after fit {per(after)})"
    ]
    if kept:
        parts.append(f"held out and kept (the model explains them) {per(kept)}")
    if f.get("not_judged"):
        parts.append(f["not_judged"])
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
    """[(trace, fitted (3, N) or None)] at the optimum: each record model's prediction.

    identify.models.RecordModel.prediction; None for cycle statistics, which have no
    pointwise model. Masked samples are NaN.
    """
    problem = result.problem
    return [(m.record.trace, m.prediction(np.asarray(result.z))) for m in problem.models]


def plot_fit(result, traces, path):
    """Measured vs fitted α, ÿ3, M_d per record (columns) and the loss history.

    Writes a PNG to path.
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
        f"accepted {_OPTIMIZER_NAMES.get(result.optimizer, 'LM')} step (vertical lines: next start or window)"
    )
    axh.set_ylabel("loss ½Σr²")
    axh.grid(alpha=0.3)
    fig.suptitle(f"K = {result.K:.4g} N/m^1.5, μ = {result.mu:.4g} N·s/m²", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")


def plot_profiles(profiles: list[dict], path) -> None:
    """A PNG of profile likelihoods: Δ½χ² against each parameter.

    With the threshold, the parabola's 95 % interval and the Gauss–Newton one.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(profiles), figsize=(4.5 * len(profiles), 3.6), squeeze=False)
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
    plt.close(fig)


def design_table(out: dict) -> str:
    """The printed design: each condition's predicted relative 95 % half-widths.

    Then the D- and A-optimal choices.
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    conds = out["conditions"]
    cl = sorted({c["clearance_mm"] for c in conds})
    rp = sorted({c["rpm"] for c in conds})
    fig, axes = plt.subplots(1, 2, figsize=(10, 1.2 + 0.6 * len(cl)), squeeze=False)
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
    plt.close(fig)
