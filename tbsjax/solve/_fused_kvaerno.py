"""A fused Kvaerno ESDIRK step for diffrax: the same method, a cheaper stage solve.

diffrax's ``diffrax.Kvaerno5`` solves each of its six implicit stages with an
optimistix root finder: a while loop whose every iteration runs termination tests,
a lineax LU solve (a pivot gather and two triangular-solve library calls) and
diffrax's stage bookkeeping, with a fresh Jacobian per step or per iteration. On this
model's 6–8 states those small operations, not the arithmetic, set the cost of a step
(docs/accuracy.md has the measurements).

``FusedKvaerno`` is a ``diffrax.AbstractAdaptiveSolver`` that takes the
Kvaerno tableau from diffrax (Kvaerno3, 4 or 5: the same coefficients, stage
predictor, embedded error estimate and Hermite dense output — the same method) and
solves the stages with the simplified Newton iteration of Hairer & Wanner (Solving
ODEs II, §IV.8), written for small systems:

* J = ∂f/∂y is kept in the solver state and re-used across steps, as in RADAU5; it is
  recomputed (forward mode, all columns in one batched pass) only after a step whose
  iteration converged slowly, or inside a step whose iteration failed;
* one explicit inverse of W = I − γhJ per step (every stage shares γ), so an iteration
  is one vector-field evaluation and one n×n mat-vec, which XLA fuses;
* the tableau's stage predictor as the first iterate;
* the convergence test: with θ = ‖Δ_k‖/‖Δ_{k−1}‖ the remaining iteration error is
  ≈ η‖Δ_k‖, η = θ/(1−θ); η carries over from the previous stage (as max(η, ε)^0.8) so a
  well-predicted stage is accepted after one iteration. Accept when η‖Δ_k‖ ≤ κ in the
  step-size controller's weighted RMS norm; stop at once when θ ≥ 1 (diverging);
* a stage that fails (diverges, or not converged in ``max_iters``) is linearised again
  at its current iterate and iterated once more; if that fails too the step's error
  estimate is +inf and the controller rejects and shrinks the step (diffrax's rule);
* the stages run in a ``fori_loop`` (the tableau as matrices), so the compiled graph
  holds the vector field twice (iteration and retry) and its Jacobian twice, not once
  per stage: compile time stays that of diffrax's Kvaerno5. (Unrolled stages with one
  retry per step, and a retry test inside the iteration, measured slower per step.)

Loops: ``loop="lax"`` (a plain while loop, fastest; forward-mode derivatives go
through it) or ``loop="bounded"`` (equinox's bounded while loop, which reverse-mode
differentiation needs; more overhead per step). ``tbsjax.solve.make_solver``
picks "bounded" only for the checkpointed reverse-mode adjoint.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._compat import kvaerno_tableau, while_loop

_TABLEAUS = {k: kvaerno_tableau(k) for k in (3, 4, 5)}
_TINY = 1e-300


def _rms(x, w):
    return jnp.sqrt(jnp.mean((x / w) ** 2))


class FusedState(eqx.Module):
    """What one step hands to the next (kept only when the step is accepted)."""

    f0: jax.Array  # f(t0, y0): the FSAL derivative
    jac: jax.Array  # (n, n) the Jacobian in use
    refresh: jax.Array  # () bool: recompute the Jacobian at the start of the next step
    eta: jax.Array  # () the last stage's convergence-rate estimate η
    iterations: jax.Array  # () int32: Newton iterations so far (accepted steps)
    jacobians: jax.Array  # () int32: Jacobian evaluations so far (accepted steps)
    retries: jax.Array  # () int32: stages re-linearised and iterated again (accepted steps)


class FusedKvaerno(diffrax.AbstractAdaptiveSolver):
    """Kvaerno's ESDIRK method (order 3, 4 or 5) with a fused simplified-Newton stage solve.

    A ``diffrax.AbstractAdaptiveSolver`` for a flat array state: use it as any diffrax
    solver, with an adaptive step-size controller whose tolerances are also given here.
    The final solver state (``diffrax.SaveAt(solver_state=True)``) counts the Newton
    iterations, Jacobian evaluations and stage retries of the accepted steps.

    Attributes:
        rtol: relative weight of the Newton iteration's norm (the step-size
            controller's rtol).
        atol: absolute weight of that norm (the controller's atol; may be a per-state
            array).
        kappa: accept a stage when its estimated iteration error is ≤ kappa in that norm
            (Hairer & Wanner use 0.01–0.1 of the step tolerance).
        slow_theta: recompute the Jacobian for the next step when a stage converged with
            a rate θ above this.
        order_: 3, 4 or 5 (the tableau of diffrax.Kvaerno3/4/5); static.
        max_iters: Newton iterations per stage and Jacobian; static.
        loop: ``"lax"`` (a plain while loop, forward-mode differentiable) or
            ``"bounded"`` (reverse-mode differentiable, e.g. with
            ``diffrax.RecursiveCheckpointAdjoint``); static.
        batched: True when the solve runs under ``jax.vmap`` (a sweep): a ``lax.cond``
            whose predicate differs between members becomes a select that runs both
            branches, so there the Jacobian is recomputed every step and a failed stage
            rejects the step instead of re-linearising; static.
    """

    rtol: float | jax.Array
    atol: float | jax.Array
    kappa: float | jax.Array = 0.05
    slow_theta: float | jax.Array = 0.3
    order_: int = eqx.field(static=True, default=5)
    max_iters: int = eqx.field(static=True, default=6)
    loop: Literal["lax", "bounded"] = eqx.field(static=True, default="lax")
    batched: bool = eqx.field(static=True, default=False)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.ThirdOrderHermitePolynomialInterpolation

    def __check_init__(self):
        if self.order_ not in _TABLEAUS:
            raise ValueError(f"order_: must be 3, 4 or 5, got {self.order_!r}")
        if self.loop not in ("lax", "bounded"):
            raise ValueError(f"loop: must be 'lax' or 'bounded', got {self.loop!r}")

    def order(self, terms):
        """The method's order (diffrax's solver interface).

        Args:
            terms: the diffrax term (unused: the order is the tableau's).

        Returns:
            int: 3, 4 or 5 (``order_``).
        """
        del terms
        return self.order_

    def func(self, terms, t0, y0, args):
        """The vector field at (t0, y0) (diffrax's solver interface).

        Args:
            terms: the diffrax term whose vector field is evaluated.
            t0: the time, s.
            y0: (n,) the state.
            args: the term's arguments.

        Returns:
            jax.Array: (n,) dy/dt at (t0, y0).
        """
        return terms.vf(t0, y0, args)

    def _jacobian(self, terms, t, y, args):
        # Only the iteration matrix: the converged stages do not depend on it, so it is
        # not differentiated (derivatives of the step flow through the iteration itself).
        return jax.lax.stop_gradient(jax.jacfwd(lambda yy: terms.vf(t, yy, args))(y))

    def init(self, terms, t0, t1, y0, args):
        """The solver state before the first step (diffrax's solver interface).

        Args:
            terms: the diffrax term of the solve.
            t0: the start time of the solve, s.
            t1: the end time of the first step, s (unused).
            y0: (n,) the initial state.
            args: the term's arguments.

        Returns:
            FusedState: f(t0, y0), no Jacobian yet (the first step computes it), zero
            counters.
        """
        zero = jnp.zeros((), jnp.int32)
        # no Jacobian yet: the first step computes it (one copy fewer in the compiled graph)
        n = y0.shape[0]
        return FusedState(
            terms.vf(t0, y0, args),
            jnp.zeros((n, n), y0.dtype),
            jnp.ones((), bool),
            jnp.ones((), y0.dtype),
            zero,
            zero,
            zero,
        )

    def step(self, terms, t0, t1, y0, args, solver_state: FusedState, made_jump):
        """One ESDIRK step from t0 to t1 (diffrax's solver interface).

        Args:
            terms: the diffrax term of the solve.
            t0: the step's start time, s.
            t1: the step's end time, s.
            y0: (n,) the state at t0.
            args: the term's arguments.
            solver_state: what the previous accepted step handed on.
            made_jump: whether the vector field jumped at t0 (then f(t0, y0) is
                re-evaluated); the Python ``False`` when it never does.

        Returns:
            tuple: (y1 (n,), the embedded error estimate (n,; inf where a stage failed,
            so the controller rejects the step), the dense output's information, the new
            solver state, ``diffrax.RESULTS.successful``).
        """
        tab = _TABLEAUS[self.order_]
        # an ESDIRK tableau always has them; diffrax types both optional (explicit methods)
        assert tab.a_diagonal is not None and tab.a_predictor is not None
        st = solver_state
        f0 = st.f0
        if made_jump is not False:
            f0 = jax.lax.cond(made_jump, lambda: terms.vf(t0, y0, args), lambda: f0)
        h = t1 - t0
        gamma = float(tab.a_diagonal[1])
        n = y0.shape[0]
        s = len(tab.a_diagonal)
        dtype = y0.dtype
        weights = self.atol + self.rtol * jnp.abs(y0)
        eye = jnp.eye(n, dtype=dtype)
        # the tableau as (s, s) matrices: row i holds stage i's coefficients
        A_np = np.zeros((s, s))
        P_np = np.zeros((s, s))
        for i in range(1, s):
            A_np[i, :i] = tab.a_lower[i - 1]
            P_np[i, :i] = tab.a_predictor[i - 1]
        A, P = jnp.asarray(A_np, dtype), jnp.asarray(P_np, dtype)
        c = jnp.asarray(np.concatenate([[0.0], tab.c]), dtype)
        int0 = jnp.zeros((), jnp.int32)
        false = jnp.zeros((), bool)

        def w_inverse(J):
            return jnp.linalg.inv(eye - (gamma * h) * J)

        def jacobian(t, y):
            return self._jacobian(terms, t, y, args)

        if self.batched:  # no branches under vmap: a fresh Jacobian every step
            J, n_jac = jacobian(t0, y0), st.jacobians + 1
        else:  # the Jacobian the last step found slow is recomputed here (else skipped)
            J, n_jac = jax.lax.cond(
                st.refresh, lambda: (jacobian(t0, y0), st.jacobians + 1), lambda: (st.jac, st.jacobians)
            )

        def stage(i, carry):
            ks, J, W_inv, eta, ok, slow, iters, n_jac, n_retry = carry
            base = y0 + A[i] @ ks
            Y_pred = base + gamma * (P[i] @ ks)
            t_i = t0 + c[i] * h

            def newton(Y, J, W_inv, eta):
                """Iterate Y = base + γh f(t_i, Y) from Y with the matrix W_inv."""

                def cond(z):
                    done, failed = z[4], z[5]
                    return ~done & ~failed

                def body(z):
                    k, Y, prev, eta, _, _, th_max = z
                    G = Y - base - (gamma * h) * terms.vf(t_i, Y, args)
                    dY = -(W_inv @ G)
                    Y = Y + dY
                    nrm = _rms(dY, weights)
                    theta = jnp.where(k == 0, 0.0, nrm / jnp.maximum(prev, _TINY))
                    eta = jnp.where(k == 0, eta, theta / jnp.maximum(1.0 - theta, _TINY))
                    finite = jnp.all(jnp.isfinite(Y))
                    done = finite & (theta < 1.0) & ((eta * nrm <= self.kappa) | (nrm <= 1e-12))
                    failed = ~done & (~finite | (theta >= 1.0) | (k + 1 >= self.max_iters))
                    return k + 1, Y, nrm, eta, done, failed, jnp.maximum(th_max, theta)

                z0 = (
                    int0,
                    Y,
                    jnp.full((), jnp.inf, dtype),
                    jnp.maximum(eta, 1e-16) ** 0.8,
                    false,
                    false,
                    jnp.zeros((), dtype),
                )
                k, Y, _, eta, done, _, th_max = while_loop(
                    cond, body, z0, max_steps=self.max_iters, kind=self.loop
                )
                return Y, done, k, eta, th_max

            Y, done, k1, eta, th_max = newton(Y_pred, J, W_inv, eta)

            def relinearise():
                # the Jacobian is stale (e.g. a contact began inside the step): linearise
                # again at the stage's current iterate and iterate once more
                Ys = jnp.where(jnp.all(jnp.isfinite(Y)), Y, Y_pred)
                Jn = jacobian(t_i, Ys)
                Wn = w_inverse(Jn)
                Y2, done2, k2, eta2, th2 = newton(Ys, Jn, Wn, jnp.ones((), dtype))
                # θ = 1 marks the step slow: the next one starts from a fresh Jacobian
                return Y2, done2, k2, eta2, jnp.ones((), dtype), Jn, Wn, n_jac + 1, n_retry + 1

            if self.batched:
                k2 = int0
            else:
                Y, done, k2, eta, th_max, J, W_inv, n_jac, n_retry = jax.lax.cond(
                    done, lambda: (Y, done, int0, eta, th_max, J, W_inv, n_jac, n_retry), relinearise
                )
            ks = ks.at[i].set((Y - base) / gamma)
            return (
                ks,
                J,
                W_inv,
                eta,
                ok & done,
                slow | (th_max > self.slow_theta),
                iters + k1 + k2,
                n_jac,
                n_retry,
            )

        ks = jnp.zeros((s, n), dtype).at[0].set(h * f0)
        carry = (ks, J, w_inverse(J), st.eta, jnp.ones((), bool), false, st.iterations, n_jac, st.retries)
        ks, J, _, eta, ok, slow, iters, n_jac, n_retry = jax.lax.fori_loop(1, s, stage, carry)

        b_sol = jnp.asarray(tab.b_sol, dtype)
        b_err = jnp.asarray(tab.b_error, dtype)
        y1 = y0 + b_sol @ ks
        y_error = jnp.where(ok, b_err @ ks, jnp.inf)
        f1 = ks[-1] / h
        new_state = FusedState(f1, J, slow, eta, iters, n_jac, n_retry)
        dense_info = dict(y0=y0, y1=y1, k0=ks[0], k1=ks[-1])
        return y1, y_error, dense_info, new_state, diffrax.RESULTS.successful
