"""How far do node states read from the data land from the record's true states?

For shipped quasi-steady stand-ins (default: the rattling data/qs_130um_429rpm, its
period-1 sibling data/qs_070um_429rpm and the slow data/qs_070um_075rpm), the generator
is run again with the sidecar's seed and index (identify.synth, the fused Kvaerno5 at
1e-9) keeping its true state at every sample, and identify.models' `nodes_from_data`
reads a node at every sample from the record's α and θ1 (β, β̇ taken as 0). Printed per
record and state component: the median and 95th percentile of |node − truth| in the
component's state scale (tbsjax.model.state_scale: the unit multiple shooting's
continuity is measured in), α's error against α's noise, and β's true range.

    python tools/record_nodes.py                           # ~3 min (three regenerations)
    python tools/record_nodes.py --records qs_130um_429rpm --half-window 2,3,5
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

import tbsjax

tbsjax.configure()

from tbsjax import Params  # noqa: E402
from tbsjax.identify import read_trace  # noqa: E402
from tbsjax.identify.models import FIT_SCENE  # noqa: E402
from tbsjax.identify.models._nodes import nodes_from_data  # noqa: E402
from tbsjax.identify.synth._generate import SynthSpec, quasi_steady_record  # noqa: E402
from tbsjax.model import state_scale  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data"
NAMES = ("θ2", "α", "β", "θ̇2", "α̇", "β̇")


def truth_states(trace):
    """(record, (N, 6) true states): a shipped stand-in regenerated with its true states.

    The generator runs again with the sidecar's seed and index. Where the motion is
    chaotic (the rattling record) the regeneration drifts from the shipped file (another
    XLA build rounds differently); the regenerated record, same spec and noise draws, is
    then the record compared with.
    """
    side, gen = trace.sidecar, trace.sidecar["generator"]
    spec = SynthSpec(
        trace.clearance_mm,
        trace.rpm,
        side["truth"]["K"],
        side["truth"]["mu"],
        sample_rate_hz=trace.sample_rate_hz,
        chain=trace.chain,
    )
    _, _, noisy, std, info = quasi_steady_record(spec, seed=gen["seed"], index=gen["index"], keep_states=True)
    diff = np.nanmax(np.abs(noisy["alpha"] - trace.channels["alpha"])) / std["alpha"]
    print(f"{trace.path.name}: regenerated α within {diff:.3g} of its noise sd", flush=True)
    if diff > 1e-2:
        trace = dataclasses.replace(trace, channels={c: np.asarray(v) for c, v in noisy.items()})
    return trace, info["states"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", default="qs_130um_429rpm,qs_070um_429rpm,qs_070um_075rpm")
    ap.add_argument(
        "--half-window", default="3", help="local polynomial half-widths (samples), comma-separated"
    )
    ap.add_argument("--degree", type=int, default=2)
    a = ap.parse_args(argv)
    print("| record | half-window | component | median err (state scales) | 95 % err | note |")
    print("|---|---|---|---|---|---|")
    for stem in a.records.split(","):
        tr = read_trace(DATA / f"{stem}.csv")
        p = Params.from_rig(clearance_mm=tr.clearance_mm, rpm=tr.rpm)
        tr, truth = truth_states(tr)
        scale = np.asarray(state_scale(FIT_SCENE, p))
        for hw in (int(h) for h in a.half_window.split(",")):
            idx = np.arange(hw, tr.n - hw)
            nodes = nodes_from_data(tr, p, idx, degree=a.degree, half_window=hw)
            err = np.abs(nodes - truth[idx]) / scale
            for c, name in enumerate(NAMES):
                note = ""
                if name == "α":
                    e_rad = np.abs(nodes[:, 1] - truth[idx, 1])
                    note = f"{np.median(e_rad) / tr.noise_std['alpha']:.2f} of α's noise (median)"
                if name == "β":
                    note = f"true β spans {np.ptp(truth[:, 2]) / scale[2]:.3g} scales (taken as 0)"
                if name == "β̇":
                    note = (
                        f"true β̇ rms {np.sqrt(np.mean(truth[:, 5] ** 2)) / scale[5]:.3g} scales (taken as 0)"
                    )
                print(
                    f"| {stem} | ±{hw} | {name} | {np.median(err[:, c]):.3g} | "
                    f"{np.percentile(err[:, c], 95):.3g} | {note} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
