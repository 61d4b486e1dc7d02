"""The quasi-steady model's Jacobian: what it costs against a residual evaluation and
against its alternatives, side by side in one run, and how exact it is.

    python tools/jacobian_layouts.py [records...]        # default: qs_070um 75/183/300
    python tools/jacobian_layouts.py params              # cost against the number of parameters

Default: per record, at the truth's orbit (warm: the orbit converged, as at an LM
iterate), the fastest of ROUNDS interleaved rounds of

* ``residuals``: chord check (one revolution) + sampled revolution + sensor chain;
* ``r and J``: chord check + one revolution with the two tangents (dy*/dz_k, e_k) +
  chain and its tangent (identify's Jacobian, one tangent pass);
* ``J, tangents as one (m, n) array``: the same with the tangents stored the way JAX's
  batching of the solve over its tangents stores them (the layout before);
* ``J by forward / central differences``: 2 or 4 more residual evaluations, each with
  its orbit re-converged by the chord from the warm start (scipy's 2-point / 3-point).

Accuracy: identify's J at the orbit against central differences of the same model's
residuals (h = 1e-3 in z; the differences carry the adaptive solve's jitter, so the
check is on the α rows, as tests/test_identify_steady.py does).

``params``: one revolution at 183 rpm with m = 2, 4, 8 tangent directions (initial
state and Params fields: K, μ, r0, ω, θ10, ...) against forward differences (m + 1
plain revolutions, each a separate solve).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1] / "benchmarks"))  # benchmarks/_timing.py
import jax
import jax.numpy as jnp
import numpy as np
from _timing import interleaved

import tbsjax

DATA = Path(__file__).resolve().parents[1] / "data"
DEFAULT = [DATA / f"qs_070um_{r:03d}rpm.csv" for r in (75, 183, 300)]
TRUE_K, TRUE_MU = 2.0e9, 7.83e7
ROUNDS = 5


def records(paths):
    from tbsjax.identify import coords as C
    from tbsjax.identify.fitting import quasi_steady_problem
    from tbsjax.identify.models import _periodic as S
    from tbsjax.identify.records import read_trace
    from tbsjax.periodic import _flow as F

    prob = quasi_steady_problem([read_trace(p) for p in (paths or DEFAULT)])
    z = C.from_physical(TRUE_K, TRUE_MU)
    prob.evaluate(z, exact=True)  # orbits and tangents converged at z
    # the same sample_tangent with the tangents as one (m, n) array, compiled here
    old = F.TUPLE_TANGENTS
    F.TUPLE_TANGENTS = 0
    stacked = S._compiled.__wrapped__(S.SteadyConfig())[1]
    print(f"{'record':40s} {'r':>7s} {'r+J':>7s} {'ratio':>6s} {'(m,n) J':>8s} {'fwd FD':>7s} {'ctr FD':>7s}")
    h = 1e-3
    try:
        for m in prob.models:
            st = m.steady
            zj, y, D = jnp.asarray(z), jnp.asarray(m.state.y0), jnp.asarray(m.state.dy0_dz)
            if stacked is not None:
                jax.block_until_ready(stacked(st.base, zj, y, D, st.save_ts))

            def fd(points):
                out = [m.residuals(z + dz) for dz in points]
                m.residuals(z)  # back to the orbit at z
                return out

            e = np.eye(2) * h
            t = interleaved(
                {
                    "r": lambda: m.residuals(z),
                    "rJ": lambda: m.residuals_and_jacobian(z),
                    "stacked": lambda: (
                        m.residuals(z),
                        jax.block_until_ready(stacked(st.base, zj, y, D, st.save_ts)),
                    ),
                    "fwd": lambda: (m.residuals(z), fd([e[0], e[1]])),
                    "ctr": lambda: fd([e[0], -e[0], e[1], -e[1]]),
                },
                reps=ROUNDS,
            )
            print(
                f"{m.record.label:40s} {t['r']:7.3f} {t['rJ']:7.3f} {t['rJ'] / t['r']:6.2f} "
                f"{t['stacked']:8.3f} {t['fwd']:7.3f} {t['ctr']:7.3f}"
            )
            r, J = m.residuals_and_jacobian(z, exact=True)
            rp, rm, sp, sm = fd([e[0], -e[0], e[1], -e[1]])
            fdJ = np.stack([(rp - rm) / (2 * h), (sp - sm) / (2 * h)], axis=1)
            n = m.record.trace.n  # the α rows
            err = np.max(np.abs(fdJ[:n] - J[:n])) / np.max(np.abs(J[:n]))
            print(f"    J vs central differences on α: max |ΔJ| / max |J| = {err:.2e}")
    finally:
        F.TUPLE_TANGENTS = old


def params():
    from tbsjax.identify.models import STEADY_SOLVER, SteadyConfig
    from tbsjax.periodic import flow, flow_with_tangents, periodic_orbit

    scene = SteadyConfig().scene
    kw = dict(scene=scene, solver=STEADY_SOLVER)
    p = tbsjax.Params.paper(clearance_mm=0.07, rpm=183, mu=TRUE_MU).replace(K=TRUE_K)
    y0 = jnp.asarray(periodic_orbit(p, **kw).y0)
    ts = jnp.array([float(p.period)])
    names = ["K", "mu", "r0", "omega", "theta10", "m3", "l2", "J3"]
    names = [k for k in names if k in tbsjax.Params.__dataclass_fields__]
    plain = jax.jit(lambda p, y: flow(p, y, ts, **kw))
    print(f"{'m':>3s} {'sensitivities s':>16s} {'forward FD s':>13s} {'FD / sens':>10s}")
    for m in (2, 4, 8):
        k = min(m, len(names))
        dth = {nm: jnp.zeros(m).at[i].set(1.0) for i, nm in enumerate(names[:k])}
        dy0 = jnp.zeros((m, y0.shape[0]))
        sens = jax.jit(lambda p, y, dth=dth, dy0=dy0: flow_with_tangents(p, y, ts, dy0, dth, **kw))

        def fdiff(m=m):
            outs = [plain(p, y0)]
            for i in range(m):
                nm = names[i % len(names)]
                outs.append(plain(p.replace(**{nm: getattr(p, nm) * (1 + 1e-6)}), y0))
            return jax.block_until_ready(outs)

        t = interleaved({"sens": lambda: jax.block_until_ready(sens(p, y0)), "fd": fdiff}, reps=3)
        print(f"{m:3d} {t['sens']:16.3f} {t['fd']:13.3f} {t['fd'] / t['sens']:10.2f}")


if __name__ == "__main__":
    tbsjax.configure()
    args = sys.argv[1:]
    if args[:1] == ["params"]:
        params()
    else:
        records(args)
