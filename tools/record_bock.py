"""Bock's multiple shooting on a rattling record: where its steps go from the data's nodes.

data/qs_130um_429rpm (0.13 mm, 429 rpm; truth K 2e9, μ 7.83e7) cut into segments of L
samples (identify.models._trajectory), its nodes read from the data (`nodes_from_data`,
then `TrajectorySegments.synchronise`: rates and filters from a run synchronised to the
data's positions). At the truth, printed: the data's χ²/n with those nodes, the gaps
(state scales), and for Bock's step (every linearised gap closed) and relaxed steps
(a share of each gap closed) the predicted data loss and what the record's model gives
along them; then Bock's method (ℓ1 merit, line search) from the truth and from starts
off it.

    python tools/record_bock.py                 # ~3 min
    python tools/record_bock.py --samples 5 --starts 1,1 1.2,1 1,1.2
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import tbsjax

tbsjax.configure()

from tbsjax.identify import coords as C  # noqa: E402
from tbsjax.identify import read_trace  # noqa: E402
from tbsjax.identify.models._trajectory import (  # noqa: E402
    TrajectorySegments,
    constrained_step,
    fit_trajectory,
)
from tbsjax.identify.records import prepare  # noqa: E402

RECORD = Path(__file__).resolve().parents[1] / "data" / "qs_130um_429rpm.csv"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--record", type=Path, default=RECORD)
    ap.add_argument("--samples", type=int, default=10, help="samples per segment")
    ap.add_argument(
        "--starts", default="1,1 1.2,1 1,1.2", help="'fK,fmu ...': starts as factors of the truth"
    )
    ap.add_argument("--max-iter", type=int, default=15)
    a = ap.parse_args(argv)
    tr = read_trace(a.record)
    K0, mu0 = tr.truth["K"], tr.truth["mu"]
    seg = TrajectorySegments(prepare(tr), samples=a.samples)
    z = C.from_physical(K0, mu0)
    print(
        f"{a.record.name}: {seg.M} segments of {seg.L} samples, {seg.q} unknowns per node, {seg.n_used} residuals"
    )
    for label in ("nodes from the data", "synchronised at the truth"):
        if label.startswith("synchronised"):
            seg.synchronise(z)
        r, end = seg.residuals(z, seg.u)
        c = end[:-1] - seg.u[1:]
        med = np.array2string(np.median(np.abs(c), axis=0), precision=2)
        print(
            f"  {label}: χ²/n {np.sum(r**2) / seg.n_used:.3g}; gaps median {med}, max {np.abs(c).max():.3g}"
        )
    r, D, E, c, G, P = seg.linearise(z, seg.u)
    loss = 0.5 * float(np.sum(r**2))
    print(f"  at the truth: ½χ² {loss:.6g}, ℓ1 gap {np.sum(np.abs(c)):.4g}")
    for close in (1.0, 0.3, 0.1, 0.0):
        dz, du = constrained_step(r, D, E, c, G, P, lam=1e-2, close=close)
        lin = r + np.einsum("mrq,mq->mr", D, du) + E @ dz
        along = []
        for s in (1.0, 0.3, 0.1):
            rt, et = seg.residuals(z + s * dz, seg.u + s * du)
            ct = et[:-1] - (seg.u + s * du)[1:]
            along.append(f"{s:g}: ½χ² {0.5 * np.sum(rt**2):.4g} gap {np.sum(np.abs(ct)):.4g}")
        print(
            f"  step closing {close:.0%} of each gap: Δz {np.array2string(dz, precision=3)}, largest node move "
            f"{np.abs(du).max():.3g} scales, predicted ½χ² {0.5 * np.sum(lin**2):.4g}; along it "
            + "; ".join(along)
        )
    for spec in a.starts.split():
        fK, fm = (float(v) for v in spec.split(","))
        seg.u = seg.nodes_from_data()
        zs = C.from_physical(K0 * fK, mu0 * fm)
        seg.synchronise(zs)
        res = fit_trajectory(seg, zs, max_iter=a.max_iter)
        print(
            f"  Bock from K×{fK:g}, μ×{fm:g}: {'converged' if res.converged else 'not converged'} after "
            f"{res.iterations} iterations: K×{res.K / K0:.4f}, μ×{res.mu / mu0:.4f}, χ²/n "
            f"{2 * res.loss / res.n_used:.3g}, largest gap {res.gap:.3g}",
            flush=True,
        )


if __name__ == "__main__":
    main()
