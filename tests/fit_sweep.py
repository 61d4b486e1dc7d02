"""The fit sweep: `identify fit` on records it must survive, each alone, as a user runs it.

    python tests/fit_sweep.py                      # the whole sweep, prints docs/testing.md's table
    python tests/fit_sweep.py --only qsl           # the remade lightly damped records only
    python tests/fit_sweep.py --out docs/runs/fit_sweep_run.txt

The records: every shipped quasi-steady record (data/qs*_*.csv), and the lightly damped
remakes (data/qsl10_*, data/qsl100_*: identify synth at μ/10 and μ/100, at 0.07 mm 75 rpm and
0.13 mm 429 rpm, of the stand-ins'
7.83e7, with spikes in every channel and an encoder slip added by `add_faults`). Each is
fitted by the command line in a fresh process, `--json` written; the outcome is

* **fitted**: exit 0, K and μ identifiable, each interval printed;
* **flagged**: exit 0, a parameter not identifiable (its interval printed, e.g. a
  profile's, one-sided where open);
* **withheld**: exit 0, an interval withheld with its reason;
* **refused**: exit 2 with a one-line message (the line is kept);
* **FAILED**: any other exit, or a traceback on stderr.

Beside the outcome, for each parameter whose interval is printed: whether it holds the
truth of the record's sidecar (a printed interval that misses is a defect like a
traceback). tests/test_identify_never_misleads.py imports this module and asserts on the
same rows.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
#: the remade records: (prefix, μ divisor); each from identify synth at 7.83e7 / divisor
REMAKES = (("qsl10", 10), ("qsl100", 100))
MU_STAND_IN = 7.83e7
#: (clearance mm, rpm) remade: the slow record that repeats and the fast one that rattles
REMADE_CONDITIONS = ((0.07, 75.0), (0.13, 429.0))
ENCODER_COUNTS = 4096


def shipped_records() -> list[Path]:
    """Every quasi-steady record in data/ (the remakes included), sorted by name."""
    return sorted(p for p in DATA.glob("qs*_*.csv") if p.with_suffix(".json").exists())


def add_faults(src: Path, dst: Path, *, seed: int = 7, fraction: float = 0.005, slip_counts: int = 3) -> Path:
    """A copy of record src with rig faults: spikes and an encoder slip.

    `fraction` of each channel's samples moved by ±50 σ (σ its stated noise std), and θ1
    stepped back `slip_counts` encoder counts from half-way on. The sidecar keeps the
    truth and says what was added (``faults``).
    """
    from tbsjax.identify.records import CHANNELS, read_trace, write_trace

    tr = read_trace(src)
    side = json.loads(src.with_suffix(".json").read_text())
    rng = np.random.default_rng(seed)
    ch = {c: np.array(v, float) for c, v in tr.channels.items()}
    m = int(round(fraction * tr.n))
    spikes = {}
    for c in CHANNELS:
        idx = np.sort(rng.choice(tr.n, m, replace=False))
        ch[c][idx] += 50 * tr.noise_std[c] * rng.choice([-1.0, 1.0], m)
        spikes[c] = idx.tolist()
    k = tr.n // 2
    theta1 = tr.theta1 - slip_counts * 2 * np.pi / ENCODER_COUNTS * (np.arange(tr.n) >= k)
    side = {key: v for key, v in side.items() if key not in ("samples", "sample_rate_hz")}
    side["faults"] = {
        "added_by": "tests/fit_sweep.py add_faults",
        "spikes_50_sigma": spikes,
        "encoder_slip": {"sample": int(k), "counts": -slip_counts},
    }
    write_trace(
        dst,
        t=tr.t,
        theta1=theta1,
        channels=ch,
        clearance_mm=tr.clearance_mm,
        rpm=tr.rpm,
        sidecar=side,
        digits_time=12,
    )
    return dst


def remake(clearance_mm: float, rpm: float, prefix: str, divisor: float, out: Path, seed: int = 11) -> Path:
    """identify synth's quasi-steady record at μ/divisor, then `add_faults`: the path written."""
    name = f"{prefix}_{round(clearance_mm * 1000):03d}um_{round(rpm):03d}rpm.csv"
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-m",
            "tbsjax.identify.cli",
            "synth",
            "--quasi-steady",
            "--mu",
            f"{MU_STAND_IN / divisor:g}",
            "--clearance-mm",
            f"{clearance_mm:g}",
            "--rpm",
            f"{rpm:g}",
            "--seed",
            str(seed),
            "--prefix",
            "clean",
            "--out",
            tmp,
        ]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        (src,) = Path(tmp).glob("clean_*.csv")
        return add_faults(src, out / name)


def run_fit(path: Path, timeout_s: float = 900.0) -> dict:
    """`identify fit PATH --json` in a fresh process: the row of the sweep's table."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "fit.json"
        cmd = [sys.executable, "-m", "tbsjax.identify.cli", "fit", str(path), "--json", str(out)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, cwd=tmp)
        seconds = time.perf_counter() - t0
        result = json.loads(out.read_text()) if out.exists() and proc.returncode == 0 else None
    return classify(path.name, proc.returncode, proc.stdout, proc.stderr, result, seconds)


def classify(name: str, rc: int, stdout: str, stderr: str, result: dict | None, seconds: float) -> dict:
    """The outcome of one fit (module docstring) and, per parameter, whether its interval holds."""
    row = {"record": name, "rc": rc, "seconds": round(seconds, 1), "line": "", "holds": {}}
    lines = [ln for ln in stderr.replace("\r", "\n").splitlines() if ln.strip()]
    if "Traceback (most recent call last)" in stderr or rc not in (0, 2):
        row["outcome"] = "FAILED"
        row["line"] = lines[-1] if lines else f"exit {rc}"
        return row
    if rc == 2:
        row["outcome"] = "refused"
        errors = [ln for ln in lines if ln.startswith("identify: error:")]
        row["line"] = errors[-1] if errors else (lines[-1] if lines else "")
        row["one_line"] = len(errors) == 1
        return row
    assert result is not None, "exit 0 without its JSON"
    params = {k: result[k] for k in ("K", "mu")}
    for k, p in params.items():
        if p.get("withheld") or p.get("ci95") is None:
            row["holds"][k] = None
            continue
        lo, hi = (
            (-np.inf if p["ci95"][0] is None else p["ci95"][0]),
            (np.inf if p["ci95"][1] is None else p["ci95"][1]),
        )
        truth = p.get("truth")
        row["holds"][k] = None if truth is None else bool(lo <= truth <= hi)
    if any(p.get("withheld") for p in params.values()):
        row["outcome"] = "withheld"
        row["line"] = "; ".join(f"{k}: {p['withheld']}" for k, p in params.items() if p.get("withheld"))
    elif not all(p["identifiable"] for p in params.values()):
        row["outcome"] = "flagged"
        row["line"] = "; ".join(
            f"{k}: {p.get('reason', '')}" for k, p in params.items() if not p["identifiable"]
        )
    else:
        row["outcome"] = "fitted"
    row["estimates"] = {k: (p["estimate"], p.get("truth")) for k, p in params.items()}
    row["profiles"] = {
        k: {
            "jittery": "jitters by" in p["profile"].get("words", ""),
            "union": bool(p["profile"].get("union_with_ellipse")),
            "ellipse": p["profile"].get("ci95_ellipse"),
            "ci95": p.get("ci95"),
        }
        for k, p in params.items()
        if p.get("profile") and p.get("interval_from") == "profile"
    }
    return row


def table(rows: list[dict]) -> str:
    """The markdown table of docs/testing.md."""
    out = [
        "| record | outcome | K interval holds | μ interval holds | s | message |",
        "|---|---|---|---|---|---|",
    ]
    word = {True: "yes", False: "**NO**", None: "—"}
    for r in rows:
        msg = r["line"].replace("|", "/")
        msg = msg if len(msg) < 160 else msg[:157] + "..."
        out.append(
            f"| {r['record']} | {r['outcome']} | {word[r['holds'].get('K')]} | {word[r['holds'].get('mu')]} "
            f"| {r['seconds']:.0f} | {msg} |"
        )
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="fit only the records whose name starts with this")
    ap.add_argument("--remake", action="store_true", help="remake data/qsl10_*, data/qsl100_* first")
    ap.add_argument("--out", default=None, help="also write the table and the rows to this file")
    args = ap.parse_args(argv)
    if args.remake:
        for prefix, divisor in REMAKES:
            for c, r in REMADE_CONDITIONS:
                print("wrote", remake(c, r, prefix, divisor, DATA), flush=True)
    rows = []
    for path in shipped_records():
        if not path.name.startswith(args.only):
            continue
        rows.append(run_fit(path))
        print(json.dumps(rows[-1]), flush=True)
    text = table(rows)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n\n" + "\n".join(json.dumps(r) for r in rows) + "\n")
    return 0 if all(r["outcome"] != "FAILED" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
