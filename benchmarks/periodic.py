"""Periodic orbit by Newton vs settling by simulation, and the cost of the map's Jacobian.

    python benchmarks/periodic.py            # ~3-5 min on a loaded 2-core CPU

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
one run; the machine is shared (loaded), so ratios mean more than seconds.
"""

from __future__ import annotations

import functools
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import tbsjax
from tbsjax import periodic as per
from tbsjax.model import state_scale, vector_field
from tbsjax.solve import initial_y

SCENE = tbsjax.Scene()
FIT = per.DEFAULT_SOLVER  # Tsit5 1e-6
CMP = tbsjax.SolverConfig(name="Tsit5", rtol=1e-8, atol=1e-8, max_steps=2_000_000)
REF = tbsjax.SolverConfig(name="Tsit5", rtol=1e-10, atol=1e-10, max_steps=4_000_000)
EPS = 1e-7
CASES = (("0.07 mm, 300 rpm", 0.07, 300.0), ("0.13 mm, 183 rpm", 0.13, 183.0))


def timed(fn, *args, reps=7):
    """(output, fastest of `reps` runs): on a machine shared by other jobs the minimum
    is the stable statistic (the median moves by 3× between runs)."""
    jax.block_until_ready(fn(*args))  # compile / warm up
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    return out, min(ts)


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


def interleaved(fns, reps=9):
    """Fastest of `reps` rounds, each round running every function once: load on a
    shared machine changes over seconds, so functions compared are timed side by side."""
    for fn, args in fns.values():
        jax.block_until_ready(fn(*args))  # compile / warm up
    ts = {k: [] for k in fns}
    for _ in range(reps):
        for k, (fn, args) in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            ts[k].append(time.perf_counter() - t0)
    return {k: min(v) for k, v in ts.items()}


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
    _, t_rev = timed(rev, p, initial_y(p, SCENE))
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

            o, t_newton = timed(newton, p, y_start, reps=3)
            err = float(np.max(np.abs((np.asarray(o.y0) - y_ref) / s)))
            ok = "" if bool(o.ok) else f" status {int(o.status)}"
            print(
                f"  {label:26s} {k_txt} rev {t_settle * 1e3:7.1f} ms   {method:7s} "
                f"{cycles} rev + {int(o.newton_iterations):2d} it {t_newton * 1e3:7.1f} ms "
                f"(err {err:.0e}){ok}  {t_settle / t_newton:5.2f}×"
            )
            label, k_txt, _t_txt = "", "   ", ""


def main():
    tbsjax.configure()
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


if __name__ == "__main__":
    main()
