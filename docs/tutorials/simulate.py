# %% [markdown]
# # Tutorial: simulate the mechanism, sweep it, find its periodic orbit
#
# A scene, one simulation, a small clearance × speed sweep with its plot, the simulator
# under `jax.jit`, `jax.grad` and `jax.vmap`, and the periodic steady state with its
# Floquet multipliers. This page is a script
# (`docs/tutorials/simulate.py`, jupytext percent format) that the site build runs from top
# to bottom: every output below was computed when the page was built. Run it yourself
# with `python docs/tutorials/simulate.py`, or open it as a notebook with jupytext.
#
# It takes about a minute and a half on a 2-core CPU with a warm compilation cache (most of
# it compiling; `tbsjax.configure()` keeps compiled solves on disk, so a second run is
# faster).

# %%
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules:  # a plain `python` run: no display, files only
    matplotlib.use("Agg")
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import tbsjax
import tbsjax.io

tbsjax.configure()  # once per program: 64-bit mode, compilation cache
out = Path(tempfile.mkdtemp())  # where this page writes its files
t_start = time.perf_counter()


def show(png, width=760):
    """A figure this page wrote: drawn in a notebook (the site), named when run as a script."""
    if "ipykernel" in sys.modules:
        from IPython.display import Image, display

        display(Image(filename=str(png), width=width))
    else:
        print(f"wrote {png}")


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
show(out / "sweep_merit.png")

# %% [markdown]
# ## jit, grad and vmap
#
# The simulator is JAX code: `tbsjax.solve_cycles` is the pure core (`simulate` is it plus
# the status check and numpy), so `jax.jit` compiles it once for every traced parameter
# value, `jax.grad` differentiates through the solver (reverse mode, the default
# `adjoint="recursive"`), and `jax.vmap` runs a batch of parameters as one solve. Here the
# rod-angle swing δ_α of one revolution at 0.07 mm and 300 rpm, as a function of ln μ, on
# an explicit solver at 1e-9 (short and smooth enough for a finite difference to check the
# gradient against).

# %%
p300 = tbsjax.Params.paper(clearance_mm=0.07, rpm=300, mu=3.5e7)
tight = tbsjax.SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9)


@jax.jit
def delta_alpha(ln_mu):
    """δ_α (rad) of one revolution at 0.07 mm, 300 rpm, with μ = exp(ln_mu)."""
    raw = tbsjax.solve_cycles(p300.replace(mu=jnp.exp(ln_mu)), 1, solver=tight, samples=90)
    return raw.merit["delta_alpha"]


ln_mu = jnp.log(p300.mu)
for what in ("compile and run", "run again"):
    t0 = time.perf_counter()
    value = float(delta_alpha(ln_mu))
    print(f"jit, {what}: delta_alpha = {value:.6e} rad in {time.perf_counter() - t0:.2f} s")

# %% [markdown]
# `jax.grad` of the same function: the sensitivity of δ_α to ln μ through every solver
# step, against a central difference of two more solves.

# %%
t0 = time.perf_counter()
slope = float(jax.grad(delta_alpha)(ln_mu))
print(f"grad: d delta_alpha / d ln mu = {slope:.5e} rad ({time.perf_counter() - t0:.1f} s, compile included)")
h = 1e-4
fd = float(delta_alpha(ln_mu + h) - delta_alpha(ln_mu - h)) / (2 * h)
print(f"central difference (h = {h:g}): {fd:.5e} rad, relative difference {abs(slope / fd - 1):.1e}")

# %% [markdown]
# `jax.vmap` over five values of μ: one batched solve, its own compilation. The gradient
# is the tangent of that curve at μ = 3.5e7.

# %%
ln_mus = ln_mu + jnp.linspace(-0.5, 0.5, 5)
t0 = time.perf_counter()
swings = np.asarray(jax.vmap(delta_alpha)(ln_mus))
print(f"vmap: 5 members in {time.perf_counter() - t0:.1f} s (compile included)")
print("mu (N*s/m^2):", np.array2string(np.exp(np.asarray(ln_mus)), precision=3))
print("delta_alpha (mrad):", np.array2string(1e3 * swings, precision=4))

fig, ax = plt.subplots(figsize=(5, 3.2))
ax.plot(np.asarray(ln_mus), 1e3 * swings, "o-", label="vmap: δ_α at five μ")
x = np.array([float(ln_mu) - 0.25, float(ln_mu) + 0.25])
ax.plot(x, 1e3 * (value + slope * (x - float(ln_mu))), "--", label="grad: the tangent at μ = 3.5e7")
ax.set(xlabel="ln μ", ylabel="δ_α (mrad)", title="0.07 mm, 300 rpm, one revolution")
ax.legend(fontsize=8)
fig.tight_layout()

# %% [markdown]
# ## The periodic orbit and its multipliers
#
# Where the settled motion is periodic, `tbsjax.periodic_orbit` finds it directly: Newton
# on the map from one revolution's start to its end. Its Floquet multipliers (the
# eigenvalues of that map's Jacobian at the fixed point) say how fast a disturbance dies:
# all inside the unit circle is a stable orbit ([periodic guide](../periodic.md)).

# %%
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
