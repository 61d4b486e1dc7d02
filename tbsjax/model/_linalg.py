"""Small dense linear algebra written out in scalar operations.

The equations of motion solve M(q) u̇ = f with M the 2×2 … 4×4 symmetric positive
definite mass matrix of the free coordinates, at every right-hand-side evaluation and
inside every Jacobian. On CPU, ``jnp.linalg.solve`` lowers to LAPACK calls whose fixed
cost dwarfs the arithmetic of a 3×3 system (docs/accuracy.md measures what it costs the
vector field and its jacfwd). An unrolled Cholesky factorisation
is a handful of fused elementwise operations instead, differentiates to the same kind
of code, and is exact to rounding for an SPD matrix (no pivoting needed).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: largest system solved by the unrolled factorisation (the trace grows as n³)
MAX_UNROLLED = 6


def solve_spd(A: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """The solution x of A x = b for a symmetric positive definite A (n, n) and b (n,).

    n ≤ MAX_UNROLLED: Cholesky A = L Lᵀ unrolled at trace time; larger n falls back
    to ``jnp.linalg.solve``. A matrix that is not positive definite gives NaN (the
    solver then rejects the step) rather than a silently wrong answer.
    """
    n = A.shape[0]
    if n > MAX_UNROLLED:
        return jnp.linalg.solve(A, b)
    zero = jnp.zeros((), A.dtype)
    # entries above the diagonal of L (and x before its back substitution) are never read
    L: list[list[jax.Array]] = [[zero] * n for _ in range(n)]
    for j in range(n):
        d = jnp.sqrt(A[j, j] - sum((L[j][k] ** 2 for k in range(j)), zero))
        L[j][j] = d
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), zero)) / d
    z: list[jax.Array] = []
    for i in range(n):  # L z = b
        z.append((b[i] - sum((L[i][k] * z[k] for k in range(i)), zero)) / L[i][i])
    x: list[jax.Array] = [zero] * n
    for i in reversed(range(n)):  # Lᵀ x = z
        x[i] = (z[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), zero)) / L[i][i]
    return jnp.stack(x)
