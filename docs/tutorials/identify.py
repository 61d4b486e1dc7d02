# %% [markdown]
# # Tutorial: identify K and μ from your rig records
#
# The main job, step by step: read three quasi-steady rig records, see what the reader
# understood of them, fit the contact stiffness K and damping μ, read the table, look at
# measured against fitted, walk μ's profile likelihood, and ask which record to take
# next. This page is a script (`docs/tutorials/identify.py`, jupytext percent format)
# that the site build runs from top to bottom on the shipped stand-ins in `data/`: every
# output below was computed when the page was built. Run it yourself with
# `python docs/tutorials/identify.py` (from the checkout's root or from docs/tutorials/).
#
# Every step is a library call; the same job from a shell is
#
# ```bash
# identify inspect data/qs_070um_075rpm.csv data/qs_070um_183rpm.csv data/qs_070um_300rpm.csv
# identify fit data/qs_070um_075rpm.csv data/qs_070um_183rpm.csv data/qs_070um_300rpm.csv --profile mu --json result.json --plot fit.png
# identify design --from-fit result.json --have data/qs_070um_075rpm.csv data/qs_070um_183rpm.csv data/qs_070um_300rpm.csv --clearance-mm 0.07,0.13 --rpm 75,183,300 --best 3
# ```
#
# Swap in your own files: a CSV in docs/conventions.md's record format (or a rig's TDMS,
# MDF, MATLAB or HDF5 file, or a logger's CSV in its own dialect) with a same-stem JSON
# sidecar that holds at least `clearance_mm` and `rpm` (`data/README.md` describes the
# stand-ins). The [identify guide](../identify.md) is the how-to this page follows.
#
# Run time: about 70 s on a busy 2-core CPU with a warm compilation cache (measured at
# the end of the page), most of it the fit (30 s), the profile and the design.

# %%
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules:  # a plain `python` run: no display, files only
    matplotlib.use("Agg")

import tbsjax
from tbsjax.identify import fit, profile, read_trace
from tbsjax.identify.analysis import Condition, design
from tbsjax.identify.cli import design_table, inspect_table, plot_fit, plot_profiles
from tbsjax.identify.records import describe

tbsjax.configure()  # once per program: 64-bit mode, compilation cache
here = Path.cwd()  # the checkout's root, or docs/tutorials/
ROOT = next(d for d in [here, *here.parents] if (d / "data").is_dir())
DATA = ROOT / "data"
out = Path(tempfile.mkdtemp())  # where this page writes its figures
t_start = time.perf_counter()


def show(png, width=760):
    """A figure this page wrote: drawn in a notebook (the site), named when run as a script."""
    if "ipykernel" in sys.modules:
        from IPython.display import Image, display

        display(Image(filename=str(png), width=width))
    else:
        print(f"wrote {png}")


# %% [markdown]
# ## The records, and what the reader understood
#
# A **quasi-steady record** is what a rig gives in ordinary running: the settled motion at
# constant speed, many cycles after the start, on the rig's own clock, so the state at
# its first sample is unknown. The three stand-ins are synthetic records of that kind,
# 0.07 mm clearance at 75, 183 and 300 rpm, made by the simulator with a stated truth
# (K = 2e9 N/m^1.5, μ = 7.83e7 N·s/m²) and passed through a model of the rig's sensors
# (eddy-current α, accelerometer, torque lag, an integrating ADC) with noise.
#
# `read_trace` reads a record and its sidecar and checks them (columns and units, evenly
# spaced time, the conditions, the noise; a record that cannot be right is refused with
# one line naming the file, the row and the column). `describe` says what it understood,
# and `inspect_table` prints that as `identify inspect` does: the file's dialect, each
# source channel with its unit, the samples, the speed θ1 gives against the sidecar's,
# a noise estimate per channel and the faults found and repaired.

# %%
paths = [DATA / f"qs_070um_{rpm:03d}rpm.csv" for rpm in (75, 183, 300)]
records = [read_trace(p) for p in paths]
print(inspect_table([describe(r) for r in records]).replace(str(ROOT) + "/", ""))

# %% [markdown]
# ## Fit
#
# One K and one μ are fitted jointly to every record given (the clearance and speed of
# each come from its sidecar). `fit` picks the model by the kind of record: a
# quasi-steady record that repeats within its noise is fitted by its periodic orbit
# (Levenberg–Marquardt from a scan down K from Hertz's value), one that does not by the
# statistics of its cycles. `result.report()` is the table `identify fit` prints, the
# README's table:

# %%
result = fit(records)
print(result.report())

# %% [markdown]
# How to read it is in the [identify guide](../identify.md#uncertainty-and-identifiability):
# per parameter the estimate and its 95 % interval (widened where the solver's or the
# optimizer's own error matters), whether the records can tell it, which record carries
# the information on each parameter (here K comes from 75 rpm, μ from 300 rpm) and which
# model each record got. The same in Python: `result.parameters` per parameter, and
# `result.status` with `result.message` to say whether to trust them.

# %%
print(f"status: {result.status} ({result.message})")
truth = records[0].truth or {}  # the stand-ins state theirs; your records will not
for name, e in result.parameters.items():
    if e.withheld:
        print(f"{name}: {e.estimate:.6g}, no interval: {e.withheld}")
        continue
    lo, hi = e.ci95
    line = f"{name}: {e.estimate:.6g} in [{lo:.6g}, {hi:.6g}], identifiable {e.identifiable}"
    if name in truth:
        line += f"; truth {truth[name]:.4g} {'inside' if lo <= truth[name] <= hi else 'OUTSIDE'}"
    print(line)

# %% [markdown]
# ## Measured against fitted
#
# Per record, the measured α, ÿ3 and M_d (grey dots) and the model at the fitted K and μ
# through the same sensor chain (red), and the loss per LM step: the figure `identify fit
# --plot fit.png` writes (`plot_fit`).

# %%
plot_fit(result, records, out / "fit.png")
show(out / "fit.png")

# %% [markdown]
# ## μ's profile likelihood
#
# The interval above is Gauss–Newton's: the curvature of the loss at the optimum. The
# profile likelihood checks it without that approximation: μ held at a sequence of values
# and the loss minimised over K at each, on the records re-solved at a tighter tolerance
# (where the loss is smooth enough to read); its 95 % interval is where the profile rises
# above the threshold. `profile(result, "mu")` is `identify fit ... --profile mu`.

# %%
prof = profile(result, "mu")
lo, hi = prof.ci95_profile
glo, ghi = prof.ci95_gauss_newton
print(f"mu: profile 95 % [{lo:.4g}, {hi:.4g}], Gauss-Newton [{glo:.4g}, {ghi:.4g}]")
print("the two agree" if prof.agrees else f"they differ: {prof.words}")
print(f"{len(prof.values)} points, {prof.evaluations} evaluations, at {prof.rtol_factor:g} x the fit's rtol")
plot_profiles([prof.to_dict()], out / "profile_mu.png")
show(out / "profile_mu.png", width=420)

# %% [markdown]
# ## What to record next
#
# `design` predicts, before you record, the interval each candidate clearance × speed
# would give, from the model's sensitivities at the fitted K and μ and the stand-ins'
# noise, and picks the best conditions (D- and A-optimal) to add to the records you have:
# `identify design --from-fit result.json --have ...`. Six candidates here, to keep the
# page short; the [guide](../identify.md#when-a-parameter-is-flagged-or-withheld) runs a
# grid of 2 × 16.

# %%
t0 = time.perf_counter()
candidates = [Condition(c, rpm) for c in (0.07, 0.13) for rpm in (75, 183, 300)]
plan = design(candidates, result.K, result.mu, k=3, have=records)
print(design_table({**plan.to_dict(), "seconds": time.perf_counter() - t0}))

# %%
print(f"this page ran in {time.perf_counter() - t_start:.0f} s")
