"""Forward sensitivities three ways, side by side: which one tbsjax keeps.

    python benchmarks/sensitivities.py           # ~3-6 min on a loaded 2-core CPU

The quasi-steady fit needs, per evaluation, the derivatives of the orbit's flow along a
few directions (the monodromy: n + 2 directions over one revolution; the record: 2
directions at ~2000 save times); the run-up fit the Jacobian of its residuals in (K, μ)
over the record's fine grid. Compared, on the fit's own configurations:

* **augmented** — an ODE on the tuple state (y, S), S (m, n), whose field is f and a
  vmapped JVP of f along the m directions, the error control on y only (the quasi-steady
  model's former private implementation, restated here for the comparison);
* **custom JVP** — ``tbsjax.periodic.flow_with_tangents`` / ``monodromy``: the custom-JVP
  flow under ``jax.vmap(jax.jvp)``, one tangent integrated with the primal per direction
  (batched), error control on the primal only;
* **diffrax forward mode** — ``jax.jacfwd`` through ``tbsjax.solve_cycles(adjoint=
  "forward")`` (the run-up model's former path) and the same residuals through
  ``tbsjax.periodic.flow``.

Times are the fastest of interleaved rounds (each round runs every variant once), all
compiled beforehand; the machine is shared, so the ratios are the result.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from periodic import interleaved  # benchmarks/periodic.py: the side-by-side timer

import tbsjax
from tbsjax import periodic as per
from tbsjax.model import n_states, state_scale, vector_field
from tbsjax.solve import initial_y, stepping

SCENE = tbsjax.Scene(outputs=("alpha", "y3_ddot", "Md"))
STEADY = tbsjax.SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7, max_steps=400_000)
RUNUP = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=200_000)
K, MU = 2.0e9, 7.83e7


def augmented(p, y0, ts, S0, E, solver):
    """(ys, Ss) of the augmented ODE: S (m, n) rows along directions (S0_j, E_j), E (m, 2)
    the (K, μ) part of each direction."""

    def field(t, state, args):
        y, S = state

        def f(yy, th):
            return vector_field(t, yy, (p.replace(K=th[0], mu=th[1]), SCENE))

        th = jnp.stack([p.K, p.mu])
        fy = f(y, th)
        dS = jax.vmap(lambda s, e: jax.jvp(f, (y, th), (s, e))[1])(S, E)
        return fy, dS

    ctrl, stepper = stepping(p, SCENE, solver, norm=lambda err: optx.rms_norm(err[0]))
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        stepper,
        t0=0.0,
        t1=ts[-1],
        dt0=solver.dt0,
        y0=(y0, S0),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=ctrl,
        max_steps=solver.max_steps,
        throw=False,
        adjoint=diffrax.ForwardMode(),
    )
    return sol.ys


def steady_case(label, clearance_mm, rpm, n_save=2048):
    p = tbsjax.Params.from_rig(clearance_mm=clearance_mm, rpm=rpm, K=K, mu=MU)
    orbit = tbsjax.periodic_orbit(p, scene=SCENE, solver=STEADY, max_period=1)
    assert bool(orbit.ok), orbit.status_name
    y0 = jnp.asarray(orbit.y0)
    n = n_states(SCENE)
    T = p.period
    ts_rec = jnp.concatenate([T * jnp.arange(n_save) / n_save, T[None]])
    # directions: the monodromy (n state axes, then K and μ), and two record tangents
    S_map = jnp.eye(n + 2, n)
    E_map = jnp.eye(n + 2, 2, k=-n)
    D = jnp.asarray(np.random.default_rng(0).standard_normal((2, n)) * np.asarray(state_scale(SCENE, p)))
    E_rec = jnp.diag(jnp.array([p.K, p.mu]))
    theta_map = {"K": E_map[:, 0], "mu": E_map[:, 1]}
    theta_rec = {"K": E_rec[:, 0], "mu": E_rec[:, 1]}

    fns = {
        "rev": (jax.jit(lambda p, y: per.revolution_map(p, y, scene=SCENE, solver=STEADY)[0]), (p, y0)),
        "map_aug": (jax.jit(lambda p, y: augmented(p, y, T[None], S_map, E_map, STEADY)), (p, y0)),
        "map_jvp": (
            jax.jit(
                lambda p, y: per.flow_with_tangents(
                    p, y, T[None], S_map, theta_map, scene=SCENE, solver=STEADY
                )
            ),
            (p, y0),
        ),
        "rec": (jax.jit(lambda p, y: per.flow(p, y, ts_rec, scene=SCENE, solver=STEADY)[0]), (p, y0)),
        "rec_aug": (jax.jit(lambda p, y: augmented(p, y, ts_rec, D, E_rec, STEADY)), (p, y0)),
        "rec_jvp": (
            jax.jit(
                lambda p, y: per.flow_with_tangents(p, y, ts_rec, D, theta_rec, scene=SCENE, solver=STEADY)
            ),
            (p, y0),
        ),
    }
    t = interleaved(fns, reps=7)
    scale = np.asarray(state_scale(SCENE, p))
    a = np.asarray(fns["map_aug"][0](p, y0)[1])[0]  # (n + 2, n)
    b = np.asarray(fns["map_jvp"][0](p, y0)[1])[0]
    diff_map = np.max(np.abs(a - b) / scale)
    a = np.asarray(fns["rec_aug"][0](p, y0)[1])  # (M, 2, n)
    b = np.asarray(fns["rec_jvp"][0](p, y0)[1])
    diff_rec = np.max(np.abs(a - b) / scale)
    print(f"\n{label} (Tsit5 1e-7, the quasi-steady fit's solver), n = {n}:")
    rows = (
        ("one revolution (plain solve)", "rev", "rev"),
        (f"monodromy + ∂P/∂(K, μ), {n + 2} directions: augmented", "map_aug", "rev"),
        ("                                 custom JVP", "map_jvp", "rev"),
        (f"record, {n_save + 1} save times (plain solve)", "rec", "rec"),
        ("  + 2 directions: augmented", "rec_aug", "rec"),
        ("  + 2 directions: custom JVP", "rec_jvp", "rec"),
    )
    for text, k, ref in rows:
        print(f"  {text:52s} {t[k] * 1e3:8.1f} ms  {t[k] / t[ref]:5.2f}× {ref}")
    print(
        f"  custom JVP / augmented: monodromy {t['map_jvp'] / t['map_aug']:.2f}×, record {t['rec_jvp'] / t['rec_aug']:.2f}×"
    )
    print(f"  (the two agree to {diff_map:.1e} (map) and {diff_rec:.1e} (record) of the state scales)")


def runup_case(label, clearance_mm, rpm, n_samples=150, oversample=4):
    p = tbsjax.Params.from_rig(clearance_mm=clearance_mm, rpm=rpm, K=K, mu=MU)
    t = np.arange(1, n_samples + 1) * 1e-3
    offs = -1e-3 * (oversample - 1 - np.arange(oversample)) / oversample
    t_fine = jnp.asarray((t[:, None] + offs[None, :]).reshape(-1))
    y0 = initial_y(p, SCENE)

    def with_params(z):
        return p.replace(K=K * jnp.exp(z[0]), mu=MU * jnp.exp(z[1]))

    def obs_diffrax(z):
        sol = tbsjax.solve_cycles(
            with_params(z), 1.0, scene=SCENE, solver=RUNUP, samples=2, t_save=t_fine, adjoint="forward"
        )
        return sol.y

    def obs_flow(z):
        return per.flow(with_params(z), y0, t_fine, scene=SCENE, solver=RUNUP)[0]

    z0 = jnp.zeros(2)
    fns = {
        "plain": (jax.jit(obs_flow), (z0,)),
        "jac_diffrax": (jax.jit(jax.jacfwd(obs_diffrax)), (z0,)),
        "jac_flow": (jax.jit(jax.jacfwd(obs_flow)), (z0,)),
    }
    tm = interleaved(fns, reps=7)
    scale = np.asarray(state_scale(SCENE, p))
    a = np.asarray(fns["jac_diffrax"][0](z0))
    b = np.asarray(fns["jac_flow"][0](z0))
    diff = np.max(np.abs(a - b) / scale[None, :, None])
    print(f"\n{label} run-up, {t_fine.shape[0]} fine points (Tsit5 1e-6, the run-up fit's solver):")
    print(f"  states (plain solve)                                  {tm['plain'] * 1e3:8.1f} ms   1.00×")
    for text, k in (
        ("jacfwd in (K, μ): through diffrax forward mode", "jac_diffrax"),
        ("jacfwd in (K, μ): custom-JVP flow", "jac_flow"),
    ):
        print(f"  {text:52s} {tm[k] * 1e3:8.1f} ms  {tm[k] / tm['plain']:5.2f}×")
    print(f"  custom JVP / diffrax forward mode: {tm['jac_flow'] / tm['jac_diffrax']:.2f}×")
    print(f"  (the two agree to {diff:.1e} of the state scales)")


def main():
    tbsjax.configure()
    print("benchmarks/sensitivities.py (fastest of 7 interleaved rounds; loaded shared machine)")
    for args in (("0.07 mm, 183 rpm", 0.07, 183.0), ("0.07 mm, 75 rpm", 0.07, 75.0)):
        steady_case(*args)
    for args in (("0.07 mm, 183 rpm", 0.07, 183.0), ("0.13 mm, 429 rpm", 0.13, 429.0)):
        runup_case(*args)


if __name__ == "__main__":
    main()
