"""Periodic orbits and their derivatives, one subcommand each.

    python benchmarks/periodic.py newton          # orbit by Newton vs settling (~3-5 min loaded)
    python benchmarks/periodic.py shooting        # period-2 by two shooting segments (~40 s)
    python benchmarks/periodic.py sensitivities   # forward sensitivities three ways (~3-6 min loaded)

``python benchmarks/periodic.py SUBCOMMAND --help`` says what each measures. Times are the
fastest of repeated runs (benchmarks/_timing.py), compiled beforehand, measured side by
side in one run; the machine is shared (loaded), so ratios mean more than seconds.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
from pathlib import Path

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from _timing import clock, fastest, interleaved

import tbsjax
from tbsjax import SolverConfig
from tbsjax import periodic as per
from tbsjax.identify import coords, read_trace
from tbsjax.identify.fitting import quasi_steady_problem
from tbsjax.model import n_states, state_scale, vector_field
from tbsjax.periodic import revolution_map, shooting_orbit
from tbsjax.solve import initial_y, stepping

NEWTON = """Periodic orbit by Newton vs settling by simulation, and the cost of the map's Jacobian.

    python benchmarks/periodic.py newton            # ~3-5 min on a loaded 2-core CPU

Prints, for 0.07 mm at 300 rpm and 0.13 mm at 183 rpm (damped, μ = 3.5e7):

1. the cost of one revolution (plain solve), of the revolution map's Jacobian by the
   forward sensitivities of tbsjax.periodic (one augmented solve, error control on the
   primal) and by ``jax.jacfwd`` through a plain adaptive diffrax solve (forward mode),
   at the quasi-steady fit's solver (Tsit5 1e-6); the same for a 36-sample record's
   Jacobian with respect to (y0, K, μ);
2. the time to reach ‖y* − y_ref‖∞ ≤ 1e-7 of the state scales by settling and by Newton
   (cold: from the paper's centred start; warm: from the orbit of a neighbour 1 %
   slower), at Tsit5 1e-8, with y_ref from 50 revolutions of settling at Tsit5 1e-10.

Times are the fastest of repeated runs, compiled beforehand, measured side by side in
one run; the machine is shared (loaded), so ratios mean more than seconds."""

SHOOTING = """Period-N orbits by multiple shooting on the record that repeats every two revolutions
(data/qs_130um_429rpm, 0.13 mm, 429 rpm) at its generator's truth (K 2e9, μ 7.83e7).

Prints, side by side in one run:

* shooting (tbsjax.periodic.shooting_orbit, two one-revolution segments) from 20 and
  from 60 revolutions settled after the centred start: status, residual history,
  iterations, Floquet multipliers, wall time;
* the revolution map's own noise at the orbit: ‖P(s + ε e_1) − P(s)‖∞ (scaled) for
  ε = 1e-10, 1e-8, 1e-6, at the fit's tolerance (Tsit5 1e-7) and at 1e-9 — the floor
  below which no orbit solver can close the segments;
* the orbit's closure under an independent tight solve (Dopri8 1e-11);
* how well the record follows the orbit: χ²/n of the record against the orbit on each
  of its two branches (the record's first revolution may be either), against the
  motion settled 48 revolutions (the generator's own recipe), through the record's
  sensor chain (identify's periodic record model).

    python benchmarks/periodic.py shooting            # ~40 s on 2 cores"""

SENSITIVITIES = """Forward sensitivities three ways, side by side: which one tbsjax keeps.

    python benchmarks/periodic.py sensitivities           # ~3-6 min on a loaded 2-core CPU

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
compiled beforehand; the machine is shared, so the ratios are the result."""

# --- newton --------------------------------------------------------------------------------

SCENE = tbsjax.Scene()
FIT = per.DEFAULT_SOLVER  # Tsit5 1e-6
CMP = tbsjax.SolverConfig(name="Tsit5", rtol=1e-8, atol=1e-8, max_steps=2_000_000)
REF = tbsjax.SolverConfig(name="Tsit5", rtol=1e-10, atol=1e-10, max_steps=4_000_000)
EPS = 1e-7
CASES = (("0.07 mm, 300 rpm", 0.07, 300.0), ("0.13 mm, 183 rpm", 0.13, 183.0))


def plain_map(solver):
    """One revolution by a plain diffrax solve (forward mode, no custom JVP)."""

    def fn(p, y0):
        ctrl, stepper = tbsjax.solve.stepping(p, SCENE, solver)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field),
            stepper,
            0.0,
            p.period,
            solver.dt0,
            y0,
            args=(p, SCENE),
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=ctrl,
            max_steps=solver.max_steps,
            adjoint=diffrax.ForwardMode(),
            throw=False,
        )
        return sol.ys[-1]

    return fn


def plain_flow(solver, ts):
    def fn(p, y0):
        ctrl, stepper = tbsjax.solve.stepping(p, SCENE, solver)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field),
            stepper,
            0.0,
            ts[-1],
            solver.dt0,
            y0,
            args=(p, SCENE),
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=ctrl,
            max_steps=solver.max_steps,
            adjoint=diffrax.ForwardMode(),
            throw=False,
        )
        return sol.ys

    return fn


def jacobian_costs(p, y0):
    ts = p.period * jnp.arange(1, 37) / 36

    def record(y, k, mu):
        return plain_flow(FIT, ts)(p.replace(K=k, mu=mu), y)

    def model(k, mu):  # the quasi-steady fit's model: the orbit (warm start), sampled
        q = p.replace(K=k, mu=mu)
        orbit = per.periodic_orbit_fixed(q, y0, solver=FIT, multipliers=False)
        return per.flow(q, orbit.y0, ts, solver=FIT)[0]

    fns = {
        "rev": (jax.jit(plain_map(FIT)), (p, y0)),
        "J_sens": (jax.jit(jax.jacfwd(lambda y: per.revolution_map(p, y, solver=FIT)[0])), (y0,)),
        "J_ad": (jax.jit(jax.jacfwd(lambda y: plain_map(FIT)(p, y))), (y0,)),
        "rec": (jax.jit(plain_flow(FIT, ts)), (p, y0)),
        "rec_full": (
            jax.jit(lambda p, y: per.flow_with_sensitivities(p, y, ts, solver=FIT, wrt=("K", "mu"))),
            (p, y0),
        ),
        "rec_ad": (jax.jit(jax.jacfwd(record, argnums=(0, 1, 2))), (y0, p.K, p.mu)),
        "rec_dir": (
            jax.jit(
                jax.jacfwd(
                    lambda k, mu: per.flow(p.replace(K=k, mu=mu), y0, ts, solver=FIT)[0], argnums=(0, 1)
                )
            ),
            (p.K, p.mu),
        ),
        "model": (jax.jit(model), (p.K, p.mu)),
        "model_jac": (jax.jit(jax.jacfwd(model, argnums=(0, 1))), (p.K, p.mu)),
    }
    t = interleaved(fns)
    Js = fns["J_sens"][0](y0)
    Ja = fns["J_ad"][0](y0)
    s = np.asarray(state_scale(SCENE, p))
    diff = np.max(np.abs((np.asarray(Js) - np.asarray(Ja)) * s[None, :] / s[:, None]))
    rows = (
        ("one revolution (plain solve)", "rev", "rev"),
        ("∂P/∂y, custom-JVP sensitivities", "J_sens", "rev"),
        ("∂P/∂y, jax.jacfwd through diffrax", "J_ad", "rev"),
        ("36-sample record (plain solve)", "rec", "rec"),
        ("  + ∂/∂(y0, K, μ), flow_with_sensitivities", "rec_full", "rec"),
        ("  + ∂/∂(y0, K, μ), jax.jacfwd through diffrax", "rec_ad", "rec"),
        ("  + ∂/∂(K, μ) at fixed y0, jacfwd of flow", "rec_dir", "rec"),
        ("orbit (warm Newton) + record", "model", "rec"),
        ("  + ∂/∂(K, μ) through the orbit (IFT)", "model_jac", "rec"),
    )
    for label, k, ref in rows:
        print(f"  {label:48s} {t[k] * 1e3:8.1f} ms  {t[k] / t[ref]:5.1f}× {ref}")
    print(f"  (the two ∂P/∂y agree to {diff:.1e} of the state scales)")


def settle_vs_newton(p, y_neighbour):
    s = np.asarray(state_scale(SCENE, p))
    y_ref, st = jax.jit(lambda p, y: per.settle(p, y, 50.0, solver=REF))(p, initial_y(p, SCENE))
    assert int(st) == 0, st
    y_ref = np.asarray(y_ref)
    rev = jax.jit(lambda p, y: per.settle(p, y, 1.0, solver=CMP)[0])
    _, t_rev = fastest(rev, p, initial_y(p, SCENE))
    hist = jax.jit(lambda p, y: per.settle(p, y, 40, solver=CMP, save_each=True)[0])
    settle_fn = jax.jit(functools.partial(per.settle, scene=SCENE, solver=CMP))
    print(f"  one revolution at Tsit5 1e-8: {t_rev * 1e3:.1f} ms; y_ref: 50 revolutions at 1e-10")
    print(f"  {'start':26s} {'settling':>20s}   {'method':7s} {'Newton':>36s}   ratio")
    for label, y_start in (
        ("cold (centred start)", initial_y(p, SCENE)),
        ("warm (neighbour's orbit)", jnp.asarray(y_neighbour)),
    ):
        d = np.max(np.abs((np.asarray(hist(p, y_start)) - y_ref) / s), axis=1)
        assert np.all(np.isfinite(d)), "settling failed"
        above = np.nonzero(d > EPS)[0]
        k = int(above[-1]) + 2 if above.size else 1  # first cycle after which d stays ≤ EPS
        k_txt = f"{k:3d}" if k <= 40 else "> 40"
        t_settle = k * t_rev
        cycles = 5 if label.startswith("cold") else 0
        for method in ("newton", "chord"):
            fixed = jax.jit(
                functools.partial(
                    per.periodic_orbit_fixed,
                    period=1,
                    scene=SCENE,
                    solver=CMP,
                    tol=per.default_tol(CMP),
                    max_newton=10,
                    method=method,
                )
            )

            def newton(p, y):
                if cycles:
                    y = settle_fn(p, y, float(cycles))[0]
                return fixed(p, y)

            o, t_newton = fastest(newton, p, y_start, reps=3)
            err = float(np.max(np.abs((np.asarray(o.y0) - y_ref) / s)))
            ok = "" if bool(o.ok) else f" status {int(o.status)}"
            print(
                f"  {label:26s} {k_txt} rev {t_settle * 1e3:7.1f} ms   {method:7s} "
                f"{cycles} rev + {int(o.newton_iterations):2d} it {t_newton * 1e3:7.1f} ms "
                f"(err {err:.0e}){ok}  {t_settle / t_newton:5.2f}×"
            )
            label, k_txt, _t_txt = "", "   ", ""


def run_newton():
    print("benchmarks/periodic.py (loaded shared 2-core machine; fastest of repeated runs)")
    for label, c_mm, rpm in CASES:
        p = tbsjax.Params.paper(clearance_mm=c_mm, rpm=rpm, mu=3.5e7)
        orbit = tbsjax.periodic_orbit(p)
        m = np.sort(np.abs(np.asarray(orbit.multipliers)))[::-1]
        print(
            f"\n{label}: orbit {orbit.status_name}, period {int(orbit.period)}, |m| "
            + ", ".join(f"{v:.3f}" for v in m[:4])
            + f", residual {float(orbit.residual):.1e}"
        )
        print(" Jacobian of the revolution map at Tsit5 1e-6 (the fit's solver):")
        jacobian_costs(p, jnp.asarray(orbit.y0))
        neighbour = tbsjax.periodic_orbit(p.replace(omega=p.omega * 0.99))
        print(f" time to ‖y* − y_ref‖∞ ≤ {EPS:g} of the state scales:")
        settle_vs_newton(p, neighbour.y0)


# --- shooting ------------------------------------------------------------------------------

RECORD = Path(__file__).resolve().parents[1] / "data" / "qs_130um_429rpm.csv"
TRUTH = (2e9, 7.83e7)
TIGHT = SolverConfig(name="Dopri8", rtol=1e-11, atol=1e-11, max_steps=2_000_000)


def run_shooting() -> None:
    model = quasi_steady_problem([read_trace(RECORD)], max_period=2).models[0]
    z = np.asarray(coords.from_physical(*TRUTH), float)
    p, scene, solver = model._params(z), model.cfg.scene, model.cfg.solver
    scale = np.asarray(state_scale(scene, p))
    print(f"record {RECORD.name}: {model.reason}")
    print(f"truth K {TRUTH[0]:.3g}, mu {TRUTH[1]:.3g}; fit solver {solver.name} {solver.rtol:g}\n")

    print("shooting, period 2 (tol 1e-3, accepted at 1e-2):")
    orbit = None
    for settle in (20, 60):
        t0 = clock()
        o = shooting_orbit(
            p, period=2, scene=scene, solver=solver, settle_cycles=settle, tol=1e-3, max_iter=30
        )
        wall = clock() - t0
        hist = np.log10(o.history[: int(o.iterations) + 1])
        print(
            f"  from {settle:2d} settled revolutions: {o.status_name}, residual {float(o.residual):.2e} "
            f"after {int(o.iterations)} iterations ({wall:.1f} s incl. compile), |m| "
            f"{np.round(np.abs(o.multipliers[:3]), 3)}; log10 residual {np.round(hist, 2)}"
        )
        if o.status_name in ("successful", "unstable"):
            orbit = o
    if orbit is None:
        print("no orbit found")
        return

    print("\nthe revolution map's noise at the orbit (scaled, max norm):")
    for rtol in (solver.rtol, 1e-9):
        s = dataclasses.replace(solver, rtol=rtol, atol=rtol)
        f = jax.jit(lambda y, s=s: revolution_map(p, y, scene=scene, solver=s)[0])
        base = np.asarray(f(orbit.states[0]))
        moves = [
            float(
                np.max(
                    np.abs(
                        (np.asarray(f(orbit.states[0] + e * scale * np.eye(len(scale))[0])) - base) / scale
                    )
                )
            )
            for e in (1e-10, 1e-8, 1e-6)
        ]
        print(f"  {s.name} {rtol:g}: eps 1e-10, 1e-8, 1e-6 move P by " + ", ".join(f"{m:.1e}" for m in moves))

    tight = jax.jit(lambda y: revolution_map(p, y, scene=scene, solver=TIGHT)[0])
    c = [
        float(np.max(np.abs((np.asarray(tight(orbit.states[i])) - orbit.states[1 - i]) / scale)))
        for i in (0, 1)
    ]
    gap = float(np.max(np.abs((orbit.states[1] - orbit.states[0]) / scale)))
    print(f"\nclosure under Dopri8 1e-11: {c[0]:.1e}, {c[1]:.1e}; |s1 − s0| = {gap:.1f} (a genuine period 2)")

    used = model.used()

    def chi2(y):
        obs, _, _ = model._sample(model.steady.base, model._zs(z), jnp.asarray(y), model.steady.save_ts)
        r = model._weighted(obs, z)[used]
        return float(np.sum(r**2) / used.sum())

    print("\nthe record against the model (chi2/n, sensor chain included):")
    for k in (0, 1):
        print(f"  period-2 orbit, branch {k}: {chi2(orbit.states[k]):.3f}")
    y = np.asarray(initial_y(p, scene))
    y = model._settled(z, y, 48)
    for k in (0, 1):
        print(f"  settled {48 + k} revolutions: {chi2(y):.3f}")
        y = model._settled(z, y, 1)


# --- sensitivities -------------------------------------------------------------------------

SENS_SCENE = tbsjax.Scene(outputs=("alpha", "y3_ddot", "Md"))
STEADY = tbsjax.SolverConfig(name="Tsit5", rtol=1e-7, atol=1e-7, max_steps=400_000)
RUNUP = tbsjax.SolverConfig(name="Tsit5", rtol=1e-6, atol=1e-6, max_steps=200_000)
K, MU = 2.0e9, 7.83e7


def augmented(p, y0, ts, S0, E, solver):
    """(ys, Ss) of the augmented ODE: S (m, n) rows along directions (S0_j, E_j), E (m, 2)
    the (K, μ) part of each direction."""

    def field(t, state, args):
        y, S = state

        def f(yy, th):
            return vector_field(t, yy, (p.replace(K=th[0], mu=th[1]), SENS_SCENE))

        th = jnp.stack([p.K, p.mu])
        fy = f(y, th)
        dS = jax.vmap(lambda s, e: jax.jvp(f, (y, th), (s, e))[1])(S, E)
        return fy, dS

    ctrl, stepper = stepping(p, SENS_SCENE, solver, norm=lambda err: optx.rms_norm(err[0]))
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
    orbit = tbsjax.periodic_orbit(p, scene=SENS_SCENE, solver=STEADY, max_period=1)
    assert bool(orbit.ok), orbit.status_name
    y0 = jnp.asarray(orbit.y0)
    n = n_states(SENS_SCENE)
    T = p.period
    ts_rec = jnp.concatenate([T * jnp.arange(n_save) / n_save, T[None]])
    # directions: the monodromy (n state axes, then K and μ), and two record tangents
    S_map = jnp.eye(n + 2, n)
    E_map = jnp.eye(n + 2, 2, k=-n)
    D = jnp.asarray(np.random.default_rng(0).standard_normal((2, n)) * np.asarray(state_scale(SENS_SCENE, p)))
    E_rec = jnp.diag(jnp.array([p.K, p.mu]))
    theta_map = {"K": E_map[:, 0], "mu": E_map[:, 1]}
    theta_rec = {"K": E_rec[:, 0], "mu": E_rec[:, 1]}

    fns = {
        "rev": (jax.jit(lambda p, y: per.revolution_map(p, y, scene=SENS_SCENE, solver=STEADY)[0]), (p, y0)),
        "map_aug": (jax.jit(lambda p, y: augmented(p, y, T[None], S_map, E_map, STEADY)), (p, y0)),
        "map_jvp": (
            jax.jit(
                lambda p, y: per.flow_with_tangents(
                    p, y, T[None], S_map, theta_map, scene=SENS_SCENE, solver=STEADY
                )
            ),
            (p, y0),
        ),
        "rec": (jax.jit(lambda p, y: per.flow(p, y, ts_rec, scene=SENS_SCENE, solver=STEADY)[0]), (p, y0)),
        "rec_aug": (jax.jit(lambda p, y: augmented(p, y, ts_rec, D, E_rec, STEADY)), (p, y0)),
        "rec_jvp": (
            jax.jit(
                lambda p, y: per.flow_with_tangents(
                    p, y, ts_rec, D, theta_rec, scene=SENS_SCENE, solver=STEADY
                )
            ),
            (p, y0),
        ),
    }
    t = interleaved(fns, reps=7)
    scale = np.asarray(state_scale(SENS_SCENE, p))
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
    y0 = initial_y(p, SENS_SCENE)

    def with_params(z):
        return p.replace(K=K * jnp.exp(z[0]), mu=MU * jnp.exp(z[1]))

    def obs_diffrax(z):
        sol = tbsjax.solve_cycles(
            with_params(z), 1.0, scene=SENS_SCENE, solver=RUNUP, samples=2, t_save=t_fine, adjoint="forward"
        )
        return sol.y

    def obs_flow(z):
        return per.flow(with_params(z), y0, t_fine, scene=SENS_SCENE, solver=RUNUP)[0]

    z0 = jnp.zeros(2)
    fns = {
        "plain": (jax.jit(obs_flow), (z0,)),
        "jac_diffrax": (jax.jit(jax.jacfwd(obs_diffrax)), (z0,)),
        "jac_flow": (jax.jit(jax.jacfwd(obs_flow)), (z0,)),
    }
    tm = interleaved(fns, reps=7)
    scale = np.asarray(state_scale(SENS_SCENE, p))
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


def run_sensitivities():
    print("benchmarks/sensitivities.py (fastest of 7 interleaved rounds; loaded shared machine)")
    for args in (("0.07 mm, 183 rpm", 0.07, 183.0), ("0.07 mm, 75 rpm", 0.07, 75.0)):
        steady_case(*args)
    for args in (("0.07 mm, 183 rpm", 0.07, 183.0), ("0.13 mm, 429 rpm", 0.13, 429.0)):
        runup_case(*args)


# --- command line --------------------------------------------------------------------------

COMMANDS = {
    "newton": (NEWTON, run_newton),
    "shooting": (SHOOTING, run_shooting),
    "sensitivities": (SENSITIVITIES, run_sensitivities),
}


def parse_args(argv=None):
    raw = argparse.RawDescriptionHelpFormatter
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="SUBCOMMAND")
    for name, (text, _) in COMMANDS.items():
        sub.add_parser(
            name, help=text.splitlines()[0].replace("%", "%%"), description=text, formatter_class=raw
        )
    return ap.parse_args(argv)


def main(argv=None):
    a = parse_args(argv)
    tbsjax.configure()
    COMMANDS[a.cmd][1]()


if __name__ == "__main__":
    sys.exit(main())
