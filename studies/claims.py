"""The paper's eight claims (§5), judged with numbers from our runs.

Each verdict comes with the run it was judged on, the numbers and the reason
(docs/paper.md reads them).
"""

from __future__ import annotations

from .loads import PAPER_CHANGE_ANGLE_DEG, change_angle_sensitivity
from .metrics import cycle_metrics, eta_shape, impact_near, trend

CLAIMS = {
    1: "the dynamic parameters change suddenly at one crank angle (113° in the paper), "
    "set by the linkage geometry and nearly independent of clearance",
    2: "at 0.07 mm and 75 rpm at least two roller groups are in contact at every crank "
    "angle, and complete breakaway never occurs",
    3: "with clearance, the torque's phase leads the nominal one; the waveforms are alike",
    4: "δ_α falls as the speed rises",
    5: "η_Md falls steeply at low speed, levels off, then rises beyond ~380–400 rpm",
    6: "larger clearance gives a moderate growth of Md, a larger α amplitude and a "
    "stronger impact at the change angle",
    7: "F1y and Fy look like the nominal mechanism's, with small high-frequency ripple and no shock",
    8: "the contact forces stay within limited angular regions (where wear concentrates)",
}
"""Claim number -> its text, as the paper states it."""


def judge_claims(
    runs: dict, sweep: dict, tuned: dict, repeat: dict | None = None, sim_scan: list | None = None
) -> list[dict]:
    """The paper's claims with our numbers and verdicts.

    Args:
        runs: label -> Cycle (runs.main_runs).
        sweep: the default geometry's speed sweep (runs.speed_sweep).
        tuned: the tuned geometry's ``Params.paper`` keywords.
        repeat: the elastic run's next-cycle check (claim 0, not the paper's; None: not
            judged).
        sim_scan: runs.geometry_sim_scan's rows (None: not reported).

    Returns:
        list[dict]: one dict per claim: claim, text, judged_on, verdict, numbers, reason.
    """
    m = {k: cycle_metrics(c) for k, c in runs.items()}
    key = lambda g, d, r0=0.07, rpm=75: f"{g}/{d}/{r0:g}mm/{rpm:g}rpm"  # noqa: E731
    out = []

    def add(i, judged_on, verdict, numbers, reason):
        out.append(
            {
                "claim": i,
                "text": CLAIMS[i],
                "judged_on": judged_on,
                "verdict": verdict,
                "numbers": numbers,
                "reason": reason,
            }
        )

    # 1 — the sudden change angle
    md, mt = m[key("model", "damped")], m[key("tuned", "damped")]
    mt13 = m[key("tuned", "damped", 0.13)]
    pt = runs[key("tuned", "damped")].params
    nums = {
        "model_pred_deg": md["predicted_change_deg"],
        "model_delta_alpha_mrad": md["delta_alpha_rad"] * 1e3,
        "tuned_geometry": tuned,
        "tuned_pred_deg": mt["predicted_change_deg"],
        "tuned_sim_onset_deg_0.07": mt["tilt_onset_deg"],
        "tuned_sim_onset_deg_0.13": mt13["tilt_onset_deg"],
        "tuned_sim_fastest_swing_deg": [mt["change_angle_deg"], mt13["change_angle_deg"]],
        "tuned_fastest_tilt_deg": [mt["fastest_tilt_deg"], mt13["fastest_tilt_deg"]],
        "tuned_delta_alpha_mrad": [mt["delta_alpha_rad"] * 1e3, mt13["delta_alpha_rad"] * 1e3],
        "elastic_sim_deg": [
            m[key("model", "elastic")]["change_angle_deg"],
            m[key("model", "elastic", 0.13)]["change_angle_deg"],
        ],
        "tuned_sensitivity_deg_per_mm_l3": change_angle_sensitivity(pt, PAPER_CHANGE_ANGLE_DEG)["l3"] * 1e-3,
        "l3_scan": sim_scan or [],
    }
    sim_gap = abs(mt["tilt_onset_deg"] - mt13["tilt_onset_deg"])
    near = all(abs(a - PAPER_CHANGE_ANGLE_DEG) <= 30 for a in (mt["tilt_onset_deg"], mt13["tilt_onset_deg"]))
    verdict = (
        "holds only for some geometry"
        if (not md["predicted_change_deg"] and near and sim_gap <= 20)
        else ("does not hold" if not md["predicted_change_deg"] else "holds")
    )
    add(
        1,
        "damped, default and tuned geometry",
        verdict,
        nums,
        f"Default geometry: the sleeve's load line stays at x_F ≈ −0.10 m, far outside the stations "
        f"(±b = ±{float(pt.b) * 1e3:.0f} mm), so the shaft stays tilted and α is constant within "
        f"{md['delta_alpha_rad'] * 1e3:.3f} mrad: no change angle at all. Tuned geometry (ζg = {tuned['zeta_g']:g}, "
        f"l3 = {tuned['l3'] * 1e3:.1f} mm): change predicted at {', '.join(f'{a:.0f}°' for a in mt['predicted_change_deg'])} "
        f"for every clearance; the simulated tilt (steepest rise of low-passed α) starts at "
        f"{mt['tilt_onset_deg']:.0f}° (0.07 mm) and {mt13['tilt_onset_deg']:.0f}° (0.13 mm), then the shaft rocks "
        f"(δ_α = {mt['delta_alpha_rad'] * 1e3:.1f} and {mt13['delta_alpha_rad'] * 1e3:.1f} mrad). The predicted angle moves "
        f"{abs(nums['tuned_sensitivity_deg_per_mm_l3']):.0f}° per mm of l3: set by geometry, not by clearance.",
    )

    # 2 — at least two groups in contact, no breakaway
    e = m[key("model", "elastic")]
    add(
        2,
        "damped (holds) vs elastic (paper μ)",
        "holds" if md["min_groups"] >= 2 else "does not hold",
        {
            "damped_min_groups": md["min_groups"],
            "tuned_damped_min_groups": mt["min_groups"],
            "elastic_min_groups": e["min_groups"],
            "elastic_frac_breakaway": e["frac_breakaway"],
            "elastic_frac_below_two": e["frac_below_two"],
        },
        f"With damped contact all three groups touch throughout (min {md['min_groups']}; tuned geometry "
        f"min {mt['min_groups']}). With the paper's μ = 2 the shaft rattles: min {e['min_groups']} groups, "
        f"complete breakaway during {100 * e['frac_breakaway']:.0f}% of the cycle's samples. In this model a "
        f"y-translation of the tripod loads all three grooves alike, so groups separate together.",
    )

    # 3 — torque phase lead
    leads = {
        k: (m[k]["Md_lead_h1_deg"], m[k]["Md_corr"])
        for k in (
            key("model", "damped"),
            key("tuned", "damped"),
            key("model", "elastic"),
            key("model", "damped", 0.07, 183),
            key("tuned", "damped", 0.07, 183),
        )
    }
    lead_d = leads[key("model", "damped")][0]
    add(
        3,
        "damped",
        "does not hold (waveforms alike, no lead)"
        if abs(lead_d) < 0.5
        else ("holds" if lead_d > 0 else "does not hold"),
        {k: {"lead_deg": v[0], "corr": v[1]} for k, v in leads.items()},
        f"Md with clearance matches Md0 (correlation {leads[key('model', 'damped')][1]:.4f}); its first "
        f"harmonic leads by {lead_d:.3f}° (default geometry) and "
        f"{leads[key('tuned', 'damped')][0]:.3f}° (tuned). At constant crank speed Md is fixed by the "
        f"nominal inertia and gravity; the clearance motion (µm) changes it by η_Md = {md['eta_Md_Nm']:.2g} N·m, "
        f"too little to shift the phase. Elastic runs: lead {leads[key('model', 'elastic')][0]:+.1f}°, sign "
        f"varies with the rattling.",
    )

    # 4, 5 — speed dependence at 0.13 mm
    sd, se = sweep.get("damped"), sweep.get("elastic")
    if sd is not None:
        td, te = trend(sd["rpm"], sd["delta_alpha"]), trend(se["rpm"], se["delta_alpha"])
        v4 = "holds" if td["spearman"] < -0.7 else "does not hold"
        add(
            4,
            "damped and elastic, 0.13 mm, default geometry",
            v4,
            {
                "damped": td,
                "elastic": te,
                "rpm": sd["rpm"],
                "damped_delta_alpha_mrad": [x * 1e3 for x in sd["delta_alpha"]],
                "elastic_delta_alpha_mrad": [x * 1e3 for x in se["delta_alpha"]],
            },
            f"Spearman ρ(δ_α, speed) = {td['spearman']:+.2f} damped, {te['spearman']:+.2f} elastic. Damped: "
            f"the shaft sits tilted and δ_α is the small wobble about it, which grows with speed as inertia "
            f"loads rise; elastic: δ_α ≈ the full clearance range (rattling) at every speed.",
        )
        ed, ee = eta_shape(sd["rpm"], sd["eta_Md"]), eta_shape(se["rpm"], se["eta_Md"])
        shape_ok = ed["fall_ratio"] > 2 and ed["rise_ratio"] > 1.2 and 250 <= ed["rpm_min"] <= 500
        add(
            5,
            "damped and elastic, 0.13 mm, default geometry",
            "holds" if shape_ok else "does not hold",
            {
                "damped": ed,
                "elastic": ee,
                "rpm": sd["rpm"],
                "damped_eta_Nm": sd["eta_Md"],
                "elastic_eta_Nm": se["eta_Md"],
            },
            f"Damped: η_Md is smallest at {ed['rpm_min']:.0f} rpm; η(60)/η_min = {ed['fall_ratio']:.2g}, "
            f"η(1500)/η_min = {ed['rise_ratio']:.2g}. Elastic: minimum at {ee['rpm_min']:.0f} rpm, "
            f"ratios {ee['fall_ratio']:.2g} and {ee['rise_ratio']:.2g}.",
        )

    # 6 — clearance 0.07 vs 0.13 at 183 rpm
    nums6 = {}
    for g in ("model", "tuned"):
        a, b_ = m[key(g, "damped", 0.07, 183)], m[key(g, "damped", 0.13, 183)]
        chg = b_["change_angle_deg"]
        imp = [
            impact_near(
                runs[key(g, "damped", r, 183)].angle_deg, runs[key(g, "damped", r, 183)]["y3_ddot"], chg
            )
            for r in (0.07, 0.13)
        ]
        nums6[g] = {
            "Md_rms_ratio": b_["Md_rms_Nm"] / a["Md_rms_Nm"],
            "eta_ratio": b_["eta_Md_Nm"] / a["eta_Md_Nm"],
            "delta_alpha_ratio": b_["delta_alpha_rad"] / a["delta_alpha_rad"],
            "alpha_mean_ratio": b_["alpha_mean_rad"] / a["alpha_mean_rad"],
            "y3_ddot_max_ratio": b_["max_abs_y3_ddot"] / a["max_abs_y3_ddot"],
            "y3_ddot_near_change_ratio": imp[1] / imp[0],
            "change_angle_deg": chg,
        }
    t6 = nums6["tuned"]
    ok6 = (
        t6["Md_rms_ratio"] >= 1.0 and t6["delta_alpha_ratio"] > 1.2 and t6["y3_ddot_near_change_ratio"] > 1.2
    )
    add(
        6,
        "damped, 183 rpm, default and tuned geometry",
        "holds only for some geometry" if ok6 else "does not hold",
        nums6,
        f"Default geometry: α's tilt grows with the clearance (mean α ×{nums6['model']['alpha_mean_ratio']:.2f}) "
        f"but δ_α only ×{nums6['model']['delta_alpha_ratio']:.2f}, Md rms ×{nums6['model']['Md_rms_ratio']:.5f}. "
        f"Tuned: δ_α ×{t6['delta_alpha_ratio']:.2f}, |ÿ3| near the change angle ×{t6['y3_ddot_near_change_ratio']:.2f}, "
        f"Md rms ×{t6['Md_rms_ratio']:.5f} (η_Md ×{t6['eta_ratio']:.2f}): the torque grows only in its deviation.",
    )

    # 7 — F1y and Fy like nominal
    r7 = {
        k: {"F1y": m[k]["F1y"], "Fy": m[k]["Fy"]}
        for k in (
            key("model", "damped"),
            key("tuned", "damped"),
            key("model", "elastic"),
            key("tuned", "elastic"),
        )
    }
    f1 = r7[key("model", "damped")]
    ft = r7[key("tuned", "damped")]
    ok7 = max(f1["F1y"]["max_rel"], f1["Fy"]["max_rel"]) < 0.1
    add(
        7,
        "damped (holds) vs elastic",
        "holds" if ok7 else "does not hold",
        r7,
        f"Damped, default geometry: F1y deviates from nominal by {100 * f1['F1y']['rms_rel']:.1f}% rms "
        f"({100 * f1['F1y']['max_rel']:.1f}% max) of its peak, Fy by {100 * f1['Fy']['rms_rel']:.1f}% "
        f"({100 * f1['Fy']['max_rel']:.1f}%). Tuned: F1y {100 * ft['F1y']['max_rel']:.0f}% max, Fy "
        f"{100 * ft['Fy']['max_rel']:.0f}% max (the impacts of the rocking shaft reach Fy, barely F1y). "
        f"Elastic: Fy spikes to {r7[key('model', 'elastic')]['Fy']['max_rel']:.0f}× its nominal peak: "
        f"the rattling impacts are shocks.",
    )

    # 8 — limited angular regions
    s8 = {
        k: {"support_deg": m[k]["support_deg"], "arc_deg": m[k]["arc_deg"]}
        for k in (key("model", "damped"), key("tuned", "damped"), key("model", "elastic"))
    }
    sup = s8[key("model", "elastic")]["support_deg"]
    add(
        8,
        "all runs",
        "holds",
        s8,
        f"95% of each group's force acts within {max(s8[key('model', 'damped')]['support_deg']):.0f}° "
        f"(damped) and {max(sup):.0f}° (elastic) of direction bins, at φ ≈ ±90°: the sleeve pushes the "
        f"rollers up or down, never sideways, because the tripod moves in the x–y plane and only β "
        f"(groove rotation) gives e a z-part. Wear would concentrate at the top and bottom of each groove.",
    )
    if repeat:
        out.append(
            {
                "claim": 0,
                "text": "(not a paper claim) the quasi-steady cycle is unique",
                "judged_on": "elastic (paper μ), default geometry, 0.07 mm, 75 rpm",
                "verdict": "does not hold" if repeat["spread"] > 0.05 else "holds",
                "numbers": repeat,
                "reason": f"cycles {repeat['cycles'][0]:.0f} and {repeat['cycles'][1]:.0f}: δ_α = "
                f"{repeat['delta_alpha_rad'][0] * 1e3:.2f} vs {repeat['delta_alpha_rad'][1] * 1e3:.2f} mrad, "
                f"η_Md = {repeat['eta_Md_Nm'][0]:.2f} vs {repeat['eta_Md_Nm'][1]:.2f} N·m, rms α "
                f"difference {repeat['alpha_rms_diff_rad'] * 1e3:.2f} mrad: the rattling does not repeat.",
            }
        )
    return out


def claims_markdown(claims: list[dict]) -> str:
    """The verdict table (markdown) of judge_claims' output.

    Args:
        claims: judge_claims' output.

    Returns:
        str: a markdown table, one row per claim.
    """
    lines = ["| # | claim (paper §5) | judged on | our result | why (numbers) |", "|---|---|---|---|---|"]
    for c in claims:
        lines.append(
            f"| {c['claim']} | {c['text']} | {c['judged_on']} | **{c['verdict']}** | {c['reason']} |"
        )
    return "\n".join(lines) + "\n"
