"""The paper's results section (§5, Figs 5–15) reproduced with our model, claim by claim.

`build_report` runs the model at the paper's conditions, draws the analogues of
Figs 5–15 and judges the paper's eight claims with numbers, then writes claims.json,
claims.md and the figures. The study is one module per job:

* ``runs``: the conditions, the report's solver, batches of quasi-steady cycles;
* ``loads``: the nominal mechanism's load line and the sudden-change predictor, and the
  tuned geometry;
* ``metrics``: the claim metrics (pure numpy) and every metric of one cycle;
* ``claims``: the eight claims and their verdicts;
* ``figures``: the figures;
* ``paper`` (this module): the report: what runs, in which order, and what is written.

Two contact dampings are run everywhere (``runs``): ``damped`` (μ = 3.5e7) settles,
``elastic`` is the paper's μ = 2, at which the shaft rattles. the default tripod geometry
is used throughout, and beside it a geometry tuned so that the sudden change falls at
the paper's 113° (``loads.tune_change_angle``).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from .claims import claims_markdown, judge_claims
from .figures import draw_figures
from .loads import geometry_scan, tuned_geometry
from .metrics import cycle_metrics
from .runs import (
    DAMPINGS,
    REPORT_SOLVER,
    SWEEP_RPM,
    Report,
    geometry_sim_scan,
    main_runs,
    paper_params,
    solve_batch,
    speed_sweep,
)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def _simulate_all(rep: Report, *, quick: bool, samples: int, cycles: float, log) -> dict:
    """The simulations of the report (the expensive part).

    Fills rep.runs and rep.sweep and returns the cycle-to-cycle repeat check of the
    elastic run.
    """
    rpms = (75, 429, 1500) if quick else SWEEP_RPM
    t = time.perf_counter()
    rep.runs = main_runs({"model": {}, "tuned": rep.geometry["tuned"]}, cycles, samples)
    rep.timing["main_runs_s"] = time.perf_counter() - t
    log(f"{len(rep.runs)} main runs ({rep.timing['main_runs_s']:.1f} s)")
    t = time.perf_counter()
    rep.sweep = {"model": speed_sweep(rpms, {}, samples, min_cycles=3.0 if quick else 6.0)}
    rep.timing["sweep_s"] = time.perf_counter() - t
    log(f"speed sweep ({rep.timing['sweep_s']:.1f} s)")
    # non-uniqueness at paper μ: the next cycle of the elastic 0.07 mm / 75 rpm run
    t = time.perf_counter()
    nxt = solve_batch([paper_params("elastic")], cycles + 1.0, ["elastic/next"], samples=samples)[0]
    cur = rep.runs["model/elastic/0.07mm/75rpm"]
    mc, mn = cycle_metrics(cur), cycle_metrics(nxt)
    repeat = {
        "cycles": [cycles, cycles + 1.0],
        "delta_alpha_rad": [mc["delta_alpha_rad"], mn["delta_alpha_rad"]],
        "eta_Md_Nm": [mc["eta_Md_Nm"], mn["eta_Md_Nm"]],
        "alpha_rms_diff_rad": float(np.sqrt(np.mean((nxt["alpha"] - cur["alpha"]) ** 2))),
    }
    repeat["spread"] = abs(repeat["eta_Md_Nm"][1] - repeat["eta_Md_Nm"][0]) / max(repeat["eta_Md_Nm"])
    rep.timing["repeat_s"] = time.perf_counter() - t
    t = time.perf_counter()
    rep.geometry["sim_scan"] = geometry_sim_scan(rep.geometry["tuned"], cycles=cycles, samples=samples)
    rep.timing["geometry_sim_scan_s"] = time.perf_counter() - t
    return repeat


def build_report(out_dir, *, quick: bool = False, cache=None, log=print) -> Report:
    """Run everything, draw the figures into `out_dir`, write claims.json and claims.md.

    Args:
        out_dir: the folder written into (made if missing).
        quick: a smoke run (3 cycles, 360 samples, 3 speeds): same code paths, not the
            numbers.
        cache: optional pickle path: if it exists the simulations are loaded from it (to
            redo figures and verdicts without simulating), else they are saved there.
        log: called with one progress line per stage.

    Returns:
        Report: the runs, sweep, geometry study, claims and timing.
    """
    import pickle

    from tbsjax.io import atomic_outputs

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    samples = 360 if quick else 1440
    cycles = 3.0 if quick else 8.0
    rep = Report()
    t0 = time.perf_counter()
    tuned, hist = tuned_geometry()
    rep.geometry = {"tuned": tuned, "newton_history": hist, "scan": geometry_scan()}
    rep.timing["geometry_s"] = time.perf_counter() - t0
    log(f"tuned geometry {tuned} ({rep.timing['geometry_s']:.1f} s)")
    cache = Path(cache) if cache else None
    from_cache = cache is not None and cache.exists()
    if from_cache:
        saved = pickle.loads(cache.read_bytes())
        rep.runs, rep.sweep, repeat = saved["runs"], saved["sweep"], saved["repeat"]
        rep.geometry["sim_scan"] = saved["sim_scan"]
        rep.timing.update(saved["timing"])
        log(f"loaded the simulations from {cache}")
    else:
        repeat = _simulate_all(rep, quick=quick, samples=samples, cycles=cycles, log=log)
        if cache is not None:
            with atomic_outputs(cache) as (tmp,):
                tmp.write_bytes(
                    pickle.dumps(
                        {
                            "runs": rep.runs,
                            "sweep": rep.sweep,
                            "repeat": repeat,
                            "sim_scan": rep.geometry["sim_scan"],
                            "timing": dict(rep.timing),
                        }
                    )
                )
    rep.claims = judge_claims(rep.runs, rep.sweep["model"], tuned, repeat, rep.geometry["sim_scan"])
    t = time.perf_counter()
    # figures go to a scratch folder first and are moved in with the JSON: a failed run
    # leaves the previous report whole
    scratch = Path(tempfile.mkdtemp(prefix=".report.", dir=out))
    try:
        figures = draw_figures(rep, scratch)
        rep.timing["figures_s"] = time.perf_counter() - t
        rep.timing["total_s"] = time.perf_counter() - t0
        summary = {
            "solver": {"name": REPORT_SOLVER.name, "rtol": REPORT_SOLVER.rtol, "atol": REPORT_SOLVER.atol},
            "samples_per_cycle": samples,
            "cycles": cycles,
            "quick": quick,
            "simulations_from_cache": bool(cache is not None and from_cache),
            "dampings_mu": DAMPINGS,
            "geometry": rep.geometry,
            "runs": {k: cycle_metrics(c) for k, c in rep.runs.items()},
            "sweep": rep.sweep,
            "claims": rep.claims,
            "timing_s": rep.timing,
        }
        with atomic_outputs(out / "claims.json", out / "claims.md") as (tj, tm):
            tj.write_text(json.dumps(_jsonable(summary), indent=1, ensure_ascii=False) + "\n")
            tm.write_text(claims_markdown(rep.claims))
            for tmp in (tj, tm):
                os.chmod(tmp, 0o644)  # mkstemp's 0600 is for secrets, not a report
            for f in figures:
                os.replace(f, out / f.name)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    log(f"wrote {out}/claims.json, claims.md and figures ({rep.timing['total_s']:.1f} s in all)")
    return rep
