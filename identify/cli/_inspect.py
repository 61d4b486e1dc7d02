"""`identify inspect`: what the reader understood of each record, as a table and a plot."""

from __future__ import annotations

import numpy as np

from ..records import CHANNELS

__all__ = [
    "inspect_table",
    "plot_inspect",
]

_SYMBOL = {"t": "t", "theta1": "θ1", "alpha": "α", "y3_ddot": "ÿ3", "Md": "M_d"}


def _g(x, digits=4) -> str:
    """A number for the table (``-`` for None)."""
    return "-" if x is None else f"{x:.{digits}g}"


def inspect_table(records: list[dict]) -> str:
    """The printed inspection, one block per record.

    Args:
        records: `identify.records.describe` of each record.

    Returns:
        The text: per record its file and format, a table of source channel →
        observable with units, noise and masked samples, then samples, rate, duration,
        revolutions, the measured speed against the sidecar's, and the faults.
    """
    out = []
    for r in records:
        dialect = f": {r['dialect']['words']}" if r.get("dialect") else ""
        out.append(f"{r['file']}  ({r['format']}{dialect}; time: {r['time']})")
        rows = [
            (
                "observable",
                "source channel",
                "unit",
                "file's unit",
                "SI",
                "noise std (est., SI)",
                "sidecar's",
                "masked",
            )
        ]
        for c in r["channels"]:
            o = c["observable"]
            ns = r["noise_std"].get(o, {})
            rows.append(
                (
                    f"{o} ({_SYMBOL[o]})",
                    repr("/".join(x for x in (c.get("group"), c["name"]) if x))
                    if c.get("name")
                    else "(the file's timing)",
                    str(c["unit"]),
                    str(c.get("file_unit") or "-"),
                    c["si_unit"],
                    _g(ns.get("estimated"), 3) if o in CHANNELS else "",
                    _g(ns.get("sidecar"), 3) if o in CHANNELS else "",
                    str(r["masked_samples"].get(o, "")),
                )
            )
        widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
        out += ["  " + "  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip() for row in rows]
        out.append(
            f"  {r['samples']} samples at {r['sample_rate_hz']:.6g} Hz over {r['duration_s']:.6g} s "
            f"(t from {r['t_first_s']:.9g} s): {r['revolutions']:.4g} revolutions; speed "
            f"{r['rpm_measured']:.3f} rpm measured (θ1's slope), {r['rpm_sidecar']:g} rpm in the "
            f"sidecar ({100 * r['rpm_difference']:+.3f} %)"
        )
        out.append(
            f"  clearance {r['clearance_mm']:g} mm; {r['kind'].replace('_', '-')} record; sensors {r['sensors']}"
        )
        f = r["faults"]
        slips = f"{f['encoder_slips']} encoder slips undone"
        if f["slips"]:
            slips += " (" + ", ".join(f"t = {s['t_s']:.6g} s" for s in f["slips"]) + ")"
        spikes = ", ".join(f"{_SYMBOL[c]} {n}" for c, n in f["spikes"].items()) or "none screened"
        out.append(
            f"  faults: {slips}; {f['missing_rows']} missing rows put back as masked samples; "
            f"spikes found before a fit: {spikes} (α, M_d masked; ÿ3 held out for the fit to judge)"
        )
        out.append("")
    return "\n".join(out).rstrip()


def plot_inspect(traces, records: list[dict], path) -> None:
    """A PNG of each record's raw channels (in the file's units) over its crank angle.

    Args:
        traces: the MeasuredTraces.
        records: their `identify.records.describe`.
        path: the PNG to write.
    """
    from tbsjax.io import save_figure, subplots

    n = len(traces)
    fig, axes = subplots(len(CHANNELS), n, figsize=(3.2 * n + 1, 7.0), squeeze=False)
    for j, (tr, r) in enumerate(zip(traces, records)):
        chans = {c["observable"]: c for c in r["channels"]}
        x = np.degrees(tr.theta1 - tr.theta1[0])
        for i, c in enumerate(CHANNELS):
            ax = axes[i, j]
            if c not in tr.channels:
                ax.text(0.5, 0.5, "not recorded", ha="center", va="center", transform=ax.transAxes)
                continue
            d = chans.get(c, {"name": c, "unit": "SI", "factor": 1.0})
            ax.plot(x, tr.channels[c] / d["factor"], ".", ms=2, color="C0")
            ax.set_ylabel(f"{d['name']} [{d['unit']}]" if d.get("name") else c, fontsize=8)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
        axes[0, j].set_title(f"{tr.path.name} ({r['format']})", fontsize=9)
        axes[-1, j].set_xlabel("crank angle from the first sample (deg)", fontsize=8)
    save_figure(fig, path, title="raw channels over crank angle (identify inspect)")
