# %% [markdown]
# # Tutorial: identify K and μ from your rig records
#
# Read the records, check them, fit the contact stiffness K and damping μ, read the table
# and the intervals, see why a parameter can be flagged as not identifiable, look at
# measured against fitted, then run a small sweep at the fitted values. This page is a
# script (`docs/tutorials/identify.py`, jupytext percent format) that the site build runs
# from top to bottom on the shipped stand-ins in `data/`: every output below was
# computed when the page was built.
#
# The fit goes through the `identify` command (`identify fit ... --json`), whose options
# and output format are stable; the records are read with the library's reader. Swap in
# your own files: a CSV in MODEL.md's trace format with a same-stem JSON sidecar that
# holds at least `clearance_mm` and `rpm` (`data/README.md` describes both).
#
# Run time: two to three minutes on a 2-core CPU, most of it the two fits (measured at
# the end of the page).

# %%
import json
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
from IPython.display import Image

import tbsjax
import tbsjax.io
from tbsjax.identify import read_trace

tbsjax.configure()  # once per program: 64-bit mode, compilation cache
here = Path.cwd()  # the checkout's root, or docs/tutorials/
ROOT = next(d for d in [here, *here.parents] if (d / "data").is_dir())
DATA = ROOT / "data"
out = Path(tempfile.mkdtemp())  # where this page writes its files
t_start = time.perf_counter()

# %% [markdown]
# The `identify` command, run as a user would from a shell (in this page's output folder;
# the records are shown relative to the checkout). A failing command fails the page.


# %%
def shown(a):
    """An argument as typed: a record relative to the checkout."""
    p = Path(str(a))
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(a)


def identify(*args):
    """Run `identify ARGS...`, print what it prints; raise if it fails."""
    print("$ identify " + " ".join(shown(a) for a in args))
    cmd = [sys.executable, "-m", "tbsjax.identify.cli", *map(str, args)]
    run = subprocess.run(cmd, cwd=out, capture_output=True, text=True)
    print(run.stdout.rstrip())
    if run.returncode != 0:
        raise RuntimeError(f"identify exited {run.returncode}: {run.stderr[-2000:]}")


# %% [markdown]
# ## Read the records, and check them
#
# The stand-ins are synthetic records made by the simulator with a stated truth
# (K = 2e9 N/m^1.5, μ = 7.83e7 N·s/m²), passed through a model of the rig's sensors
# (eddy-current α, accelerometer, torque lag, an integrating ADC) with noise. Two kinds
# are shipped: **run-ups** (`rig_*`: the first 0.15 s from a known start) and
# **quasi-steady** records (`qs_*`: the settled motion as a rig records it, the start
# unknown). This page fits two run-ups, which is fast; the quasi-steady records go
# through the same command (the [identify guide](../identify.md) shows that fit).
#
# `read_trace` reads a CSV and its sidecar and checks them: columns and units, evenly
# spaced time, the conditions, the noise. What it found:

# %%
paths = [DATA / "rig_070um_183rpm.csv", DATA / "rig_130um_429rpm.csv"]
records = [read_trace(p) for p in paths]
for r in records:
    kind = "run-up" if "start" in r.sidecar else "quasi-steady"
    print(f"{r.path.name}: {r.clearance_mm} mm, {r.rpm:g} rpm, {kind}")
    print(f"    {r.n} samples at {r.sample_rate_hz:.0f} Hz, channels {sorted(r.channels)}")
    noise = {c: f"{s:.2g}" for c, s in (r.noise_std or {}).items()}
    print(f"    stated noise (SI): {noise}")

# %% [markdown]
# A record that cannot be right is refused before anything is compiled, with one line
# that names the file, the field and what is allowed. Here a copy of a record whose
# sidecar says −183 rpm:

# %%
bad = out / "bad_183rpm.csv"
shutil.copy(paths[0], bad)
side = json.loads(paths[0].with_suffix(".json").read_text())
bad.with_suffix(".json").write_text(json.dumps({**side, "rpm": -183.0}))
try:
    read_trace(bad)
except tbsjax.InputError as err:
    print(f"{type(err).__name__}: {str(err).replace(str(out), '<out>')}")

# %% [markdown]
# ## Fit
#
# One K and one μ are fitted jointly to every record given (the clearance and speed of
# each come from its sidecar). `--json` writes the result, `--plot` the picture.

# %%
outputs = ["--json", "fit.json", "--plot", "fit.png"]
identify("fit", *paths, *outputs, "--max-iter", 10, "--quiet")

# %% [markdown]
# ## Read the table and the intervals
#
# Each parameter has its estimate, a 95 % interval from the Fisher information at the
# optimum (Gauss–Newton, the residuals weighted by the stated noise), the truth where the
# records carry one (stand-ins do, your records will not), and a verdict: identifiable
# or not. The reduced χ² says whether the residuals are the size of the stated noise
# (≈ 1); the correlation of ln K and ln μ says how much one can trade for the other.

# %%
res = json.loads((out / "fit.json").read_text())
for name, unit in (("K", "N/m^1.5"), ("mu", "N*s/m^2")):
    e = res[name]
    lo, hi = e["ci95"]
    print(f"{name:2s} = {e['estimate']:.4g} {unit}, 95 % [{lo:.4g}, {hi:.4g}]")
    print(f"     {hi / lo:.3f}x wide, identifiable: {e['identifiable']}")
    print(f"     truth {e['truth']:.4g}, covered: {e['covers_truth']}")
print(f"reduced chi2 {res['chi2_reduced']:.3f} over {res['n_residuals']} residuals")
print(f"corr(ln K, ln mu) = {res['correlation_lnK_lnmu']:.3f}")
print(f"an impact at 1 cm/s loses {res['energy_loss_1cm_s']:.0%} of its energy")

# %% [markdown]
# ## Why a parameter can be flagged
#
# An interval is only as good as the information behind it. A parameter is reported
# **not identifiable** when its interval spans more than a factor 3, when the
# information is near-singular, when the estimate sits on the search box's edge, or when
# the fit is poor (reduced χ² > 2: the optimum does not reproduce the records, so its
# curvature says nothing). μ is also flagged when an impact at the estimate loses less
# than 1 % of its energy: the records then cannot see the damping
# ([identify guide](../identify.md#uncertainty-and-identifiability)).
#
# To see it, make a run-up stand-in with the paper's μ = 2 (an impact keeps all but
# ~1e-7 of its energy) and fit it. With (almost) elastic impacts the shaft rattles, the
# records cannot see μ, and the optimizer may stop where the model does not reproduce
# the record at all; the interval it would print can look tight and still miss the
# truth. The verdicts are what tell you not to use it:

# %%
identify("synth", "--out", "paper_mu", "--mu", 2, "--clearance-mm", 0.07, "--rpm", 183)
record = "paper_mu/rig_070um_183rpm.csv"
identify("fit", record, "--json", "paper_mu.json", "--max-iter", 10, "--quiet")

# %%
flagged = json.loads((out / "paper_mu.json").read_text())
for name in ("K", "mu"):
    e = flagged[name]
    lo, hi = e["ci95"]
    print(f"{name}: {e['estimate']:.3g} in [{lo:.3g}, {hi:.3g}], truth {e['truth']:.3g}")
    print(f"    covered: {e['covers_truth']}, identifiable: {e['identifiable']}")
    why = textwrap.fill(e.get("reason") or "-", 84, subsequent_indent=" " * 9)
    print(f"    why: {why}")
assert not flagged["mu"]["identifiable"]  # the paper's μ = 2 is invisible in any record

# %% [markdown]
# ## Measured against fitted
#
# The picture `--plot` wrote for the first fit: per record the measured α, ÿ3 and M_d
# (grey dots) and the model at the fitted K and μ through the same sensor chain (red),
# and below the loss at each accepted optimizer step (vertical lines: the next start or
# a longer window).

# %%
Image(out / "fit.png", width=620)

# %% [markdown]
# ## What to measure next
#
# Which record to take next, to shrink the intervals most, is the question `identify
# design` is meant to answer; it does not exist yet.
#
# ## A small sweep at the fitted values
#
# With K and μ fitted, the simulator predicts the conditions you did not record. A
# clearance × speed sweep at the fitted values (explicit solver, 2 cycles per member):

# %%
fitted = tbsjax.Params.paper(K=res["K"]["estimate"], mu=res["mu"]["estimate"])
sweep = tbsjax.sweep(
    fitted,
    grid={"clearance_mm": [0.07, 0.1, 0.13], "rpm": [75, 183, 300, 429]},
    solver=tbsjax.SolverConfig(name="Tsit5"),
    cycles=2,
    samples=180,
)
print(f"{sweep.n_failed} of {len(sweep.eta_Md)} members failed")
print("delta_alpha (mrad), clearance x rpm:")
print(np.array2string(1e3 * sweep.on_grid(sweep.delta_alpha), precision=3))

# %%
tbsjax.io.plot_merit_vs_speed(sweep, out / "sweep_merit.png")
Image(out / "sweep_merit.png", width=760)

# %%
print(f"this page ran in {time.perf_counter() - t_start:.0f} s")
