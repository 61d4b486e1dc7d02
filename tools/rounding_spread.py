"""How far rounding moves a sweep member's step count and figures.

A batched solve (two devices, or a pool whose slots hold other members) rounds
differently from a single one, and an adaptive solver's step sequence then drifts. This
measures that drift directly: the same members swept with K perturbed by a few units
in the 13th digit (far below any physical meaning, the size of a reordered sum), on one
device. The spread of steps and η_Md over the perturbations is what rounding alone can
move them by; tests that compare one device with two bound the difference by a margin
over it.

    python tools/rounding_spread.py [--perturbations 8]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import tbsjax


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--perturbations", type=int, default=8)
    args = ap.parse_args(argv)
    tbsjax.configure()
    grid = {"clearance_mm": "0.07,0.13", "rpm": "75,429"}
    steps, eta = [], []
    for k in range(args.perturbations):
        base = tbsjax.Params.paper(mu=3.5e7)
        base = base.replace(K=base.K * (1.0 + 1e-13 * k))
        r = tbsjax.sweep(base, grid=grid, cycles=1, samples=30, chunk_size=4)
        assert r.status_names == ["successful"] * 4, r.status_names
        steps.append(r.steps.astype(float))
        eta.append(r.eta_Md)
    steps, eta = np.array(steps), np.array(eta)
    spread_steps = (steps.max(0) - steps.min(0)) / steps.min(0)
    spread_eta = (eta.max(0) - eta.min(0)) / np.abs(eta).min(0)
    print(
        json.dumps(
            {
                "members": [f"{c} mm, {n} rpm" for c in (0.07, 0.13) for n in (75, 429)],
                "steps_min": steps.min(0).tolist(),
                "steps_max": steps.max(0).tolist(),
                "steps_spread_rel": spread_steps.round(4).tolist(),
                "eta_spread_rel": spread_eta.tolist(),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
