"""Why the fit uses windows of the run-up from a known start (numbers for docs/identify.md).

At 0.07 mm and 429 rpm (true K, μ of the stand-ins) the damped shaft rattles every
cycle. For windows of 1, 2 and 3 crank cycles from the paper's §5 start this prints,
per channel (α, ÿ3, M_d, sampled at the same 120 points per window):
  * solver spread: max |Tsit5 rtol 1e-6 − Tsit5 rtol 1e-9| / range — how much the
    trajectory itself depends on numerics (chaos amplifies rounding);
  * sensitivity: max |∂y/∂ln K| / range (forward mode) — a pointwise residual's gradient;
  * FD agreement: |central difference (h = 1e-3) − forward mode| / |forward mode|.
And for the settled-cycle alternative, the same numbers for cycle 3 of 3 vs cycle 5 of
5 (the quasi-steady cycle is not unique: two more cycles move α by a large fraction).
Usage: python tools/identify_wellposed.py
"""

import jax
import jax.numpy as jnp
import numpy as np

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax import Params, SolverConfig, solve_cycles
from tbsjax.identify import synth as S
from tbsjax.identify.models import FIT_SCENE, FIT_SOLVER

N = 120
TIGHT = SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9, max_steps=1_000_000)


def channels(lnK, base, ts, solver):
    p = base.replace(K=jnp.exp(lnK))
    s = solve_cycles(p, 1.0, scene=FIT_SCENE, solver=solver, samples=2, t_save=ts, adjoint="forward")
    return jnp.stack([s.observables[c] for c in ("alpha", "y3_ddot", "Md")])


def main():
    base = Params.from_rig(clearance_mm=0.07, rpm=429.0, K=S.TRUE_K, mu=S.TRUE_MU)
    T = float(base.period)
    f = jax.jit(channels, static_argnums=3)
    jac = jax.jit(jax.jacfwd(channels), static_argnums=3)
    lnK = jnp.log(S.TRUE_K)
    print(
        f"{'window':<22} {'solver spread / range':>30} {'max|dy/dlnK| / range':>30} "
        f"{'|FD − fwd| / |fwd|':>26}"
    )
    print(
        f"{'':<22} {'α':>9} {'ÿ3':>9} {'M_d':>9}  {'α':>9} {'ÿ3':>9} {'M_d':>9}  "
        f"{'α':>7} {'ÿ3':>7} {'M_d':>7}"
    )
    for label, t_start, t_end in [
        ("cycle 1 (run-up)", 0.0, 1.0),
        ("cycles 1–2 (run-up)", 0.0, 2.0),
        ("cycles 1–3 (run-up)", 0.0, 3.0),
        ("cycle 3 of 3 (settled?)", 2.0, 3.0),
        ("cycle 5 of 5 (settled?)", 4.0, 5.0),
    ]:
        ts = jnp.asarray(T * (t_start + (t_end - t_start) * np.arange(1, N + 1) / N))
        y = np.asarray(f(lnK, base, ts, FIT_SOLVER))
        yr = np.asarray(f(lnK, base, ts, TIGHT))
        rng = np.ptp(yr, axis=1)
        J = np.asarray(jac(lnK, base, ts, FIT_SOLVER))
        h = 1e-3
        fd = (np.asarray(f(lnK + h, base, ts, FIT_SOLVER)) - np.asarray(f(lnK - h, base, ts, FIT_SOLVER))) / (
            2 * h
        )
        spread = np.max(np.abs(y - yr), axis=1) / rng
        sens = np.max(np.abs(J), axis=1) / rng
        agree = np.linalg.norm(fd - J, axis=1) / np.linalg.norm(J, axis=1)
        print(
            f"{label:<22} "
            + " ".join(f"{v:9.2e}" for v in spread)
            + "  "
            + " ".join(f"{v:9.3g}" for v in sens)
            + "  "
            + " ".join(f"{v:7.2f}" for v in agree),
            flush=True,
        )
    # the settled-cycle alternative: does cycle 3 equal cycle 5 (a unique quasi-steady cycle)?
    ts3 = jnp.asarray(T * (2.0 + np.arange(1, N + 1) / N))
    ts5 = jnp.asarray(T * (4.0 + np.arange(1, N + 1) / N))
    a3 = np.asarray(f(lnK, base, ts3, TIGHT))
    a5 = np.asarray(f(lnK, base, ts5, TIGHT))
    d = np.max(np.abs(a3 - a5), axis=1) / np.ptp(a5, axis=1)
    print(
        "cycle 3 vs cycle 5 (same crank angles, tight solver): max |Δ| / range = "
        + ", ".join(f"{n} {v:.2f}" for n, v in zip(("α", "ÿ3", "M_d"), d))
    )


if __name__ == "__main__":
    main()
