# %% [markdown]
# # Tutorial: simulate the mechanism, sweep it, find its periodic orbit
#
# A scene, one simulation, a small clearance × speed sweep with its plot, and the periodic
# steady state with its Floquet multipliers. This page is a script
# (`docs/tutorials/simulate.py`, jupytext percent format) that the site build runs from top
# to bottom: every output below was computed when the page was built. Run it yourself
# with `python docs/tutorials/simulate.py`, or open it as a notebook with jupytext.
#
# It takes about a minute on a 2-core CPU with a warm compilation cache (most of it
# compiling; `tbsjax.configure()` keeps compiled solves on disk, so a second run is
# faster).

# %%
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image

import tbsjax
import tbsjax.io

tbsjax.configure()  # once per program: 64-bit mode, compilation cache
out = Path(tempfile.mkdtemp())  # where this page writes its files
t_start = time.perf_counter()

# %% [markdown]
# ## A scene and its parameters
#
# Two objects describe a run. A `Scene` is static: which effects exist (the clearance
# joint, gravity, the groove's rotation, the contact damping law, …) and which observables
# are computed; changing it compiles a new solve. `Params` are traced numbers (K, μ, r0,
# ω, masses, …): changing them never recompiles. Rig units (mm, rpm) are accepted at the
# edge and converted to SI inside.
#
# The paper's μ = 2 makes the contact practically elastic (the shaft rattles, the cycle is
# chaotic); μ = 3.5e7 N·s/m² makes a 1 cm/s impact lose about 20 % of its energy and the
# shaft settles into contact ([the model](../model.md)).

# %%
scene = tbsjax.Scene()  # the paper's: clearance joint, gravity, damping law
p = tbsjax.Params.paper(clearance_mm=0.07, rpm=75, mu=3.5e7)
print(scene)
print(f"r0 = {p.r0:.2e} m, omega = {p.omega:.3f} rad/s")
print(f"K = {p.K:.2e} N/m^1.5, mu = {p.mu:.2e} N*s/m^2")

# %% [markdown]
# The same scene can come from a file (`scenes/*.toml`, rig units; the
# [effects guide](../effects.md) lists the fields). `tbsjax simulate --scene FILE` reads
# it the same way.

# %%
# the checkout's root: this page runs from it, or from docs/tutorials/
here = Path.cwd()
ROOT = next(d for d in [here, *here.parents] if (d / "scenes").is_dir())
sf = tbsjax.io.load_scene(ROOT / "scenes" / "rig_damped.toml")
print(sf.description)
print(sf.params, sf.cycles, sf.samples)

# %% [markdown]
# ## One simulation
#
# `tbsjax.simulate` integrates whole crank revolutions (the default solver, Kvaerno5 at
# rtol = atol = 1e-6) and observes the last one at `samples` equally spaced crank angles.
# It checks the solver's status and raises `SimulationError` when a solve did not finish.

# %%
trace = tbsjax.simulate(p, cycles=2, samples=360)
print(f"delta_alpha = {trace.delta_alpha:.3e} rad")
print(f"eta_Md = {trace.eta_Md:.3e} N*m")

theta = np.degrees(np.unwrap(trace["theta1"]))
panels = [("alpha", "α (rad)"), ("y3_ddot", "ÿ3 (m/s²)"), ("Md", "M_d (N·m)")]
fig, ax = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
for a, (name, label) in zip(ax, panels):
    a.plot(theta, trace[name], label="clearance joint")
    a.set_ylabel(label)
ax[2].plot(theta, trace["Md0"], "--", label="ideal joint (Md0)")
ax[2].legend()
ax[2].set_xlabel("crank angle θ1 (deg)")
fig.tight_layout()

# %% [markdown]
# The same trace as files: docs/conventions.md's CSV, a JSON sidecar (scene, parameters, solver
# statistics), and the figure `tbsjax simulate` draws.

# %%
tbsjax.io.write_trace(trace, out / "run.csv")
print(sorted(f.name for f in out.iterdir()))

# %% [markdown]
# ## A clearance × speed sweep
#
# `tbsjax.sweep` runs a Cartesian grid as batched, jit-compiled solves (one compiled
# executable for every member) and returns one row per member: the paper's figures of
# merit δ_α and η_Md, peaks, contact fractions, steps and status. An explicit solver is
# much cheaper here than the implicit default ([sweeps guide](../sweeps.md)). A small
# grid, to keep this page quick:

# %%
res = tbsjax.sweep(
    tbsjax.Params.paper(mu=3.5e7),
    grid={"clearance_mm": [0.07, 0.13, 0.3], "rpm": [75, 183, 300, 429]},
    solver=tbsjax.SolverConfig(name="Tsit5"),
    cycles=2,
    samples=180,
)
print(f"{res.n_failed} of {len(res.eta_Md)} members failed")
print("statuses:", sorted(set(res.status_names)))
print("eta_Md (N*m), clearance x rpm:")
print(np.array2string(res.on_grid(res.eta_Md), precision=3))

# %%
tbsjax.io.plot_merit_vs_speed(res, out / "sweep_merit.png")
Image(out / "sweep_merit.png", width=760)

# %% [markdown]
# ## The periodic orbit and its multipliers
#
# Where the settled motion is periodic, `tbsjax.periodic_orbit` finds it directly: Newton
# on the map from one revolution's start to its end. Its Floquet multipliers (the
# eigenvalues of that map's Jacobian at the fixed point) say how fast a disturbance dies:
# all inside the unit circle is a stable orbit ([periodic guide](../periodic.md)).

# %%
p300 = tbsjax.Params.paper(clearance_mm=0.07, rpm=300, mu=3.5e7)
orbit = tbsjax.periodic_orbit(p300)
m = np.asarray(orbit.multipliers)
print(orbit.status_name, "period", int(orbit.period))
print(f"residual {float(orbit.residual):.1e}")
print("|multipliers| =", np.array2string(np.abs(m), precision=3))

fig, ax = plt.subplots(figsize=(4, 4))
ax.add_patch(plt.Circle((0, 0), 1, fill=False, color="0.5"))
ax.plot(m.real, m.imag, "o")
ax.set(xlim=(-1.1, 1.1), ylim=(-1.1, 1.1), aspect="equal")
ax.set(xlabel="Re m", ylabel="Im m", title="Floquet multipliers, 0.07 mm, 300 rpm")

# %% [markdown]
# The orbit's start state `orbit.y0` seeds a neighbour without settling (continuation),
# and `tbsjax.periodic_orbit_fixed` is the pure, differentiable core (jit, vmap,
# `jax.jacfwd` with respect to any `Params` field). The [API reference](../api/periodic.md)
# lists them.

# %%
print(f"this page ran in {time.perf_counter() - t_start:.0f} s")
