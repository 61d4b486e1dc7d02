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
# Everything goes through public names: `tbsjax.identify`'s `read_trace`, `fit` and
# `assess`, and `tbsjax.identify.analysis.analyse`; the same fit from a shell is
# `identify fit FILES... --json result.json --plot fit.png`. Swap in your own files: a CSV in docs/conventions.md's trace format with a
# same-stem JSON sidecar that holds at least `clearance_mm` and `rpm` (`data/README.md`
# describes both).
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

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image

import tbsjax
import tbsjax.io
from tbsjax.identify import assess, fit, read_trace
from tbsjax.identify.analysis import analyse

tbsjax.configure()  # once per program: 64-bit mode, compilation cache
here = Path.cwd()  # the checkout's root, or docs/tutorials/
ROOT = next(d for d in [here, *here.parents] if (d / "data").is_dir())
DATA = ROOT / "data"
out = Path(tempfile.mkdtemp())  # where this page writes its files
t_start = time.perf_counter()

# %% [markdown]
# The `identify` command, run as a user would from a shell (in this page's output folder;
# files in the checkout are shown relative to it): used below to make a stand-in. A
# failing command fails the page.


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
# unknown). This page fits two run-ups, which is fast; quasi-steady records go through
# the same `fit` (the [identify guide](../identify.md) shows that fit: minutes per record
# on this CPU).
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
# each come from its sidecar); `fit` picks the model by the kind of record (here: the
# run-up from its known start, optax L-BFGS over growing windows). `max_iter` bounds the
# optimizer's iterations per stage, to keep this page short.

# %%
result = fit(records, max_iter=10)
print(f"K = {result.K:.4g} N/m^1.5, mu = {result.mu:.4g} N*s/m^2 ({result.kind})")
print(f"{result.iterations} iterations in {result.seconds:.0f} s, loss {result.loss:.1f}")

# %% [markdown]
# ## Read the table and the intervals
#
# `assess` turns the optimum into intervals (the analysis `identify fit` prints): a 95 % interval per parameter from the
# Fisher information (Gauss–Newton, the residuals weighted by the stated noise), a
# verdict (identifiable or not, and why not), the reduced χ² (≈ 1 when the residuals are
# the size of the stated noise) and the correlation of ln K and ln μ (how much one can
# trade for the other). The stand-ins carry their truth in the sidecar (yours will not):

# %%
unc = assess(result)
truth = records[0].sidecar["truth"]
for e in (unc.K, unc.mu):
    lo, hi = e.ci95
    covered = lo <= truth[e.name] <= hi
    print(f"{e.name:2s} = {e.estimate:.4g}, 95 % [{lo:.4g}, {hi:.4g}] ({hi / lo:.3f}x wide)")
    print(f"     identifiable: {e.identifiable}; truth {truth[e.name]:.4g}, covered: {covered}")
print(f"reduced chi2 {unc.chi2_reduced:.3f} over {result.n_residuals} residuals")
print(f"corr(ln K, ln mu) = {unc.correlation:.3f}")
print(f"an impact at 1 cm/s loses {unc.energy_loss_1cm_s:.0%} of its energy")

# %% [markdown]
# ## What each record tells
#
# The fit's Jacobian has one block of rows per record. Analysed alone, each block gives
# the interval that record would give by itself: which record carries the information
# about which parameter.

# %%
counts = [int(m.used().sum()) for m in result.problem.models]
assert sum(counts) == result.jacobian.shape[0]
edges = np.cumsum([0, *counts])
alone = []
for rec, a, b in zip(records, edges[:-1], edges[1:]):
    u = analyse(result.z, result.jacobian[a:b], result.residuals[a:b])
    alone.append(u)
    widths = ", ".join(f"{e.name} x{e.ci95[1] / e.ci95[0]:.3f}" for e in (u.K, u.mu))
    print(f"{rec.path.name} alone: 95 % interval {widths}")

labels = [f"{r.clearance_mm:g} mm, {r.rpm:g} rpm" for r in records] + ["together"]
fig, ax = plt.subplots(figsize=(7, 3))
for k, name in enumerate(("K", "mu")):
    sd = [getattr(u, name).sd_log for u in [*alone, unc]]
    ax.barh(np.arange(len(sd)) + 0.2 * (2 * k - 1), sd, height=0.4, label=f"ln {name}")
ax.set(yticks=range(len(labels)), yticklabels=labels, xscale="log")
ax.set(xlabel="standard deviation of the log (smaller: more information)")
ax.legend()
fig.tight_layout()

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
# the record at all; the loss's curvature there can look tight and still miss the
# truth, so `assess` then reports no interval (`withheld` says why; the curvature's
# interval stays in `ci95`, and the JSON writes it as `ci95_local`). The verdicts are
# what tell you not to use it:

# %%
identify("synth", "--out", "paper_mu", "--mu", 2, "--clearance-mm", 0.07, "--rpm", 183)
elastic = read_trace(out / "paper_mu" / "rig_070um_183rpm.csv")
flagged_fit = fit([elastic], max_iter=10)
flagged = assess(flagged_fit)
for e in (flagged.K, flagged.mu):
    lo, hi = e.ci95
    t = elastic.sidecar["truth"][e.name]
    if e.withheld:
        print(
            f"{e.name}: {e.estimate:.3g}, no interval (the curvature says [{lo:.3g}, {hi:.3g}]), truth {t:.3g}"
        )
    else:
        print(f"{e.name}: {e.estimate:.3g} in [{lo:.3g}, {hi:.3g}], truth {t:.3g}")
    print(f"    identifiable: {e.identifiable}")
    why = textwrap.fill(e.reason or "-", 84, subsequent_indent=" " * 9)
    print(f"    why: {why}")
assert not flagged.mu.identifiable  # the paper's μ = 2 is invisible in any record

# %% [markdown]
# ## Measured against fitted
#
# Per record, the measured α, ÿ3 and M_d (grey dots) and the model at the fitted K and μ
# through the same sensor chain (red): each record model's `prediction` at the optimum.
# (`identify fit ... --plot fit.png` draws the same, with the loss per step.)

# %%
names = [("α (mrad)", 1e3), ("ÿ3 (m/s²)", 1.0), ("M_d (N·m)", 1.0)]
n = len(result.problem.models)
fig, axes = plt.subplots(3, n, figsize=(4.2 * n, 6.5), sharex="col", squeeze=False)
for j, model in enumerate(result.problem.models):
    rec = model.record
    fitted = model.prediction(result.z)
    t_ms = 1e3 * (rec.trace.t - rec.trace.t[0])
    for i, (label, scale) in enumerate(names):
        ax = axes[i, j]
        seen = np.where(rec.mask[i], rec.measured[i], np.nan)
        ax.plot(t_ms, scale * seen, ".", ms=3, color="0.55", label="measured")
        ax.plot(t_ms, scale * fitted[i], "-", lw=1.2, color="C3", label="fitted")
        if j == 0:
            ax.set_ylabel(label)
    axes[0, j].set_title(f"{rec.trace.clearance_mm:g} mm, {rec.trace.rpm:g} rpm")
    axes[-1, j].set_xlabel("t − t_first (ms)")
axes[0, 0].legend()
fig.tight_layout()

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
fitted = tbsjax.Params.paper(K=result.K, mu=result.mu)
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
