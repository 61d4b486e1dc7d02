"""How a fit reads: its JSON (`result_dict`) and its printed table (`table`).

Pure formatting of a fit and its Uncertainty: what ``identify fit`` prints and writes,
and what [`Fit.report`][identify.Fit.report] and [`Fit.to_dict`][identify.Fit.to_dict]
give (one place for both).
"""

from __future__ import annotations

import math

from ..models import MAX_CHI2_REDUCED, local_name
from ..records import REQUIRED

__all__ = [
    "OPTIMIZER_NAMES",
    "STATUSES",
    "common_truth",
    "fit_status",
    "result_dict",
    "source_line",
    "source_text",
    "table",
]

#: a fit's status -> what it means, the first that applies in this order
STATUSES = {
    "not converged": "the optimizer stopped short of an optimum (its iteration limit, or "
    "a stall above the loss's jitter): no interval is reported",
    "poor fit": f"at the optimum the reduced chi2 exceeds {MAX_CHI2_REDUCED:g}: the model "
    "does not reproduce the records, no interval is reported",
    "not identifiable": "K or mu is flagged not identifiable (its reason says why; its "
    "interval is its profile's or withheld)",
    "converged": "an optimum that reproduces the records, K and mu identifiable, both intervals reported",
}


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


def fit_status(result, unc) -> tuple[str, str]:
    """A fit's status (a key of STATUSES) and a one-line message that says why.

    Args:
        result: the FitResult.
        unc: its Uncertainty.

    Returns:
        (status, message).
    """
    chi2 = unc.chi2_reduced
    if not result.converged:
        status, why = "not converged", STATUSES["not converged"]
    elif chi2 > MAX_CHI2_REDUCED:
        status = "poor fit"
        why = f"reduced chi2 {chi2:.3g} > {MAX_CHI2_REDUCED:g}: the model does not reproduce the records, "
        why += "no interval is reported"
    else:
        flagged = [est for est in (unc.K, unc.mu) if not est.identifiable]
        if flagged:
            status = "not identifiable"
            why = "; ".join(f"{est.name}: {est.reason.split('; ')[0]}" for est in flagged)
        else:
            status, why = "converged", f"K and mu identifiable, reduced chi2 {chi2:.3g}"
    return status, " ".join(f"{status}: {why}".split())  # one line, whatever the reasons hold


def result_dict(result, unc, traces) -> dict:
    """The fit as JSON-ready data.

    Args:
        result: the FitResult.
        unc: its Uncertainty.
        traces: the records fitted (their truth, when all state one, is compared).

    Returns:
        {"status", "message" (`fit_status`), "K": {...}, "mu": {...}, "loss",
        "iterations", "seconds", ..., "faults", "methods", "information_shares"}.
    """
    truth = common_truth(traces)
    status, message = fit_status(result, unc)
    return {
        "status": status,
        "message": message,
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


#: the optimizers in words (LM: optimistix)
OPTIMIZER_NAMES = {"lbfgs": "L-BFGS (optax)", "lm": "LM"}


def _digits(estimate, ci95) -> int:
    """Significant digits that tell the interval's ends apart (4 at least, 10 at most)."""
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
    """The printed result, from a `result_dict`: what ``identify fit`` prints.

    Estimates, 95% intervals, truth, identifiability, the reasons, the records' sources,
    the rejected samples, the fit's figures and each record's method (and why).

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
            lo, hi = (math.inf if v is None else v for v in prof["ci95_ellipse"])
            if prof.get("union_with_ellipse"):  # a jittery profile may widen, never narrow
                lines.append(
                    f"{name}: interval the union of its profile likelihood's (records re-solved at "
                    f"{prof['rtol_factor']:g} × the fit's rtol) and the Gauss–Newton ellipse "
                    f"[{lo:.4g}, {hi:.4g}]: the profile is at the loss's jitter floor"
                )
            else:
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
        src = tr.get("source") or {}
        if src and not _our_own_csv(src):  # our CSV as we write it: nothing to say
            dialect = src.get("dialect")
            fmt = tr["format"] + (f": {dialect['words']}" if dialect and not _our_dialect(dialect) else "")
            lines.append(f"record {tr['file']} ({fmt}): {source_text(src)}")
    for f in out.get("faults", []):
        line = _fault_line(f)
        if line:
            lines.append(line)
    lines.append(
        f"corr(ln K, ln mu) = {out['correlation_lnK_lnmu']:.3f}; loss {out['loss']:.6g} "
        f"(reduced chi2 {out['chi2_reduced']:.3f}, {out['n_residuals']} residuals); "
        f"{out['iterations']} {OPTIMIZER_NAMES.get(out.get('optimizer'), 'LM')} "
        f"iterations in {out['seconds']:.1f} s"
    )
    for m in out.get("methods", []):
        lines.append(f"{m['record']}: {m['method']} ({m['reason']})")
    return "\n".join(lines)


_CHANNEL_NAMES = {"alpha": "α", "y3_ddot": "ÿ3", "Md": "M_d"}


#: the dialect tbsjax writes its CSV in (identify.records' Dialect, as a dict)
OUR_DIALECT = {"delimiter": ",", "decimal": ".", "header_row": 1, "units_row": False}


def _our_dialect(dialect: dict) -> bool:
    """Whether a text table's dialect is the one tbsjax writes."""
    return all(dialect.get(k) == v for k, v in OUR_DIALECT.items())


def _our_own_csv(source: dict) -> bool:
    """Whether a record was read from docs/conventions.md's CSV as tbsjax writes it."""
    names = {d.get("name") for d in source.get("channels", {}).values()}
    return (
        source.get("format") == "CSV"
        and names <= set(REQUIRED.values())
        and _our_dialect(source.get("dialect") or OUR_DIALECT)
    )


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
