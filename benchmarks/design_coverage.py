"""Coverage of `identify design`'s predicted intervals over noise seeds, with full refits.

For a condition, the stand-in generator (identify.synth, the fused Kvaerno5 at 1e-9 — not
the fit's model) makes the settled record once; its clean channels are kept and 20 noise
draws (the generator's noise levels) are added, each written as a record and fitted alone
(the whole `fit` + `assess` path, statistical intervals). Counted per parameter: how
often the truth lies inside estimate · exp(± the *predicted* relative half-width), and
inside the fit's own interval; and the spread of the estimates against the prediction.

    python benchmarks/design_coverage.py                 # 0.13 mm and 0.07 mm at 300 rpm
    python benchmarks/design_coverage.py 0.13 300 20     # one condition, N seeds
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import tbsjax

tbsjax.configure()

from tbsjax.identify import fit, read_trace, write_trace  # noqa: E402
from tbsjax.identify import synth as S  # noqa: E402
from tbsjax.identify.analysis import Condition, assess, design
from tbsjax.identify.records import CHANNELS
from tbsjax.identify.synth import _generate as G

TRUE_K, TRUE_MU = S.TRUE_K, S.TRUE_MU


def clean_record(clearance_mm, rpm, folder):
    """The generator's record of the condition and its clean channels (before noise)."""
    kept = {}
    add = G._add_noise  # the generator's noise step, wrapped to keep the clean channels

    def keep(clean, std, rng):
        kept["clean"], kept["std"] = {c: np.asarray(clean[c]) for c in CHANNELS}, dict(std)
        return add(clean, std, rng)

    G._add_noise = keep
    try:
        (path,) = S.make_quasi_steady_files(
            folder, conditions=[(clearance_mm, rpm)], progress=lambda *_: None
        )
    finally:
        G._add_noise = add
    return path, kept["clean"], kept["std"]


def run(clearance_mm, rpm, n_seeds):
    cycles = S.QS_RECORD_CYCLES.get(float(rpm), 3.0)
    d = design([Condition(clearance_mm, rpm, cycles)], TRUE_K, TRUE_MU, k=1)
    pred = d.conditions[0]["ci95_rel"]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path, clean, std = clean_record(clearance_mm, rpm, tmp)
        gen_s = time.perf_counter() - t0
        base = read_trace(path)
        sidecar = json.loads(Path(path).with_suffix(".json").read_text())
        rows = []
        t0 = time.perf_counter()
        for seed in range(n_seeds):
            rng = np.random.default_rng([1000 + seed])
            noisy = {c: clean[c] + std[c] * rng.standard_normal(clean[c].shape) for c in CHANNELS}
            out = Path(tmp) / f"seed{seed:02d}.csv"
            write_trace(
                out,
                t=base.t,
                theta1=base.theta1,
                channels=noisy,
                clearance_mm=clearance_mm,
                rpm=rpm,
                sidecar=sidecar,
                digits_time=12,
            )
            res = fit([read_trace(out)])
            unc = assess(res, budget=False)
            rows.append((unc.K, unc.mu))
        fit_s = time.perf_counter() - t0
    print(
        f"--- {clearance_mm:g} mm, {rpm:g} rpm, {cycles:g} cycles: {n_seeds} seeds "
        f"(generator {gen_s:.0f} s, fits {fit_s:.0f} s)"
    )
    for i, (name, truth) in enumerate((("K", TRUE_K), ("mu", TRUE_MU))):
        est = np.array([r[i].estimate for r in rows])
        in_pred = sum(abs(math.log(e / truth)) <= pred[name] for e in est)
        in_fit = sum(r[i].ci95[0] <= truth <= r[i].ci95[1] for r in rows)
        flagged = sum(not r[i].identifiable for r in rows)
        spread = 1.96 * float(np.std(np.log(est), ddof=1))
        print(
            f"{name:3s} predicted ±{pred[name]:.3g}; 1.96 × sd of ln estimates over seeds {spread:.3g} "
            f"(ratio {spread / pred[name]:.2f}); truth inside predicted {in_pred}/{n_seeds}, "
            f"inside the fit's own {in_fit}/{n_seeds}; flagged {flagged}"
        )


def main(argv):
    if len(argv) > 1:
        run(float(argv[1]), float(argv[2]), int(argv[3]) if len(argv) > 3 else 20)
        return
    for c in (0.13, 0.07):
        run(c, 300.0, 20)


if __name__ == "__main__":
    main(sys.argv)
