"""The Jacobian with 8 free parameters: forward sensitivities against finite differences.

The README's three records with ``--free K,mu,r0,Md_gain``: θ has 2 + 3 × 2 = 8
coordinates. One Jacobian by the fit's path (``Problem.evaluate``: per record one solve
of the orbit with its 3 solve tangents, K, μ and r0, the gain's column in closed form)
against forward differences on the same residuals (``Problem.residuals`` at θ and at θ +
h e_k for each of the 8 coordinates, every orbit warm-started from the previous point,
as scipy's 2-point rule would evaluate them), interleaved, fastest of 3 rounds, at the
README's optimum.

    python benchmarks/identify_free_jacobian.py
"""

from __future__ import annotations

import time

import numpy as np

import tbsjax

tbsjax.configure()

from tbsjax.identify import coords as C
from tbsjax.identify import parse_free, read_trace  # noqa: E402
from tbsjax.identify.fitting import quasi_steady_problem

FILES = ["data/qs_070um_075rpm.csv", "data/qs_070um_183rpm.csv", "data/qs_070um_300rpm.csv"]


def main():
    prob = quasi_steady_problem([read_trace(f) for f in FILES], free=parse_free("K,mu,r0,Md_gain"))
    theta = prob.extend(C.from_physical(2.00004e9, 8.257e7))
    P = theta.size
    h = np.array([1e-3, 1e-3] + [0.05, 1.0] * 3)  # z_K, z_D; r0 in µm, gain in 1e-3
    r, J = prob.evaluate(theta)  # compile and settle once
    prob.residuals(theta)
    t_sens, t_fd = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        r, J = prob.evaluate(theta)
        t_sens.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        r0 = prob.residuals(theta)
        J_fd = np.empty((r0.size, P))
        for k in range(P):
            e = np.zeros(P)
            e[k] = h[k]
            J_fd[:, k] = (prob.residuals(theta + e) - r0) / h[k]
        t_fd.append(time.perf_counter() - t0)
    print(f"{P} free parameters ({', '.join(prob.names())})")
    print(
        f"r + J by sensitivities {min(t_sens):.2f} s; forward differences (1 + {P} residual "
        f"evaluations) {min(t_fd):.2f} s: ratio FD / sensitivities {min(t_fd) / min(t_sens):.2f}"
    )
    n = read_trace(FILES[0]).n
    for k, name in enumerate(prob.names()):
        a, f = J[:n, k], J_fd[:n, k]  # α of the first record
        if np.linalg.norm(a) > 0:
            print(
                f"  {name}: |J − J_fd| / |J| on α of the first record {np.linalg.norm(f - a) / np.linalg.norm(a):.2g}"
            )


if __name__ == "__main__":
    main()
