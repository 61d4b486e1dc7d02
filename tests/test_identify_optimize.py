"""identify.fitting on closed-form problems (no ODE solves): optimistix LM and optax
L-BFGS reach the least-squares solution numpy computes, and two fits at once (threads)
each reach their own objective."""

import io
import threading

import numpy as np
import pytest

from tbsjax.identify.fitting import _optimize as O


class Quadratic:
    """r(z) = A z − b (weighted residuals of a linear model), J = A."""

    def __init__(self, seed, n=60):
        rng = np.random.default_rng(seed)
        self.A = rng.standard_normal((n, 2)) * [3.0, 1.0]
        self.z_true = rng.uniform(-1, 1, 2)
        self.b = self.A @ self.z_true + 0.1 * rng.standard_normal(n)
        self.calls = 0

    def evaluate(self, z, window_s=None):
        self.calls += 1
        return self.A @ np.asarray(z) - self.b, self.A.copy()

    @property
    def solution(self):
        return np.linalg.lstsq(self.A, self.b, rcond=None)[0]


class Rosenbrock:
    """r = (10 (z1 − z0²), 1 − z0): minimum 0 at (1, 1); curved valley."""

    def evaluate(self, z, window_s=None):
        z0, z1 = z
        return np.array([10 * (z1 - z0**2), 1 - z0]), np.array([[-20 * z0, 10.0], [-1.0, 0.0]])


@pytest.mark.parametrize("optimizer", O.OPTIMIZERS)
def test_linear_least_squares_solution(optimizer):
    p = Quadratic(0)
    z, r, J, c, it, conv = O.minimise(
        optimizer, p, np.array([2.0, -2.0]), carry={}, max_iter=50, loss_tol=1e-10
    )
    np.testing.assert_allclose(z, p.solution, atol=1e-5)
    assert c == pytest.approx(0.5 * np.sum((p.A @ p.solution - p.b) ** 2), rel=1e-8)
    np.testing.assert_allclose(J, p.A)


def test_lm_follows_a_curved_valley():
    z, r, J, c, it, conv = O.levenberg_marquardt(
        Rosenbrock(), np.array([-1.2, 1.0]), max_iter=100, loss_tol=1e-14, xtol=1e-12
    )
    np.testing.assert_allclose(z, [1.0, 1.0], atol=1e-6)


def test_outside_the_box_is_rejected_not_evaluated():
    # a start near the box edge whose full Gauss–Newton step leaves the box: the step is
    # rejected (no evaluation outside), the trust region shrinks, the fit stays inside
    from tbsjax.identify import coords as L

    p = Quadratic(1)
    p.b = p.A @ (L.Z_UPPER + 5.0)  # optimum far outside the box
    seen = []
    orig = p.evaluate

    def spy(z, w=None):
        seen.append(np.asarray(z).copy())
        return orig(z, w)

    p.evaluate = spy
    z, *_ = O.levenberg_marquardt(p, L.Z_UPPER - 0.5, max_iter=20)
    assert all(np.all(s <= L.Z_UPPER) and np.all(s >= L.Z_LOWER) for s in seen)
    assert np.all(z <= L.Z_UPPER)


@pytest.mark.parametrize("optimizer", O.OPTIMIZERS)
def test_two_fits_in_threads_do_not_share_an_objective(optimizer):
    problems = [Quadratic(s) for s in (2, 3, 4, 5)]
    out = {}

    def run(k):
        out[k] = O.minimise(optimizer, problems[k], np.zeros(2), carry={}, max_iter=50, loss_tol=1e-10)[0]

    threads = [threading.Thread(target=run, args=(k,)) for k in range(len(problems))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k, p in enumerate(problems):
        np.testing.assert_allclose(out[k], p.solution, atol=1e-5)
    assert O._OBJECTIVES == {}  # every objective closed its handle


def test_closed_objective_is_an_error():
    import jax.numpy as jnp

    with O.HostObjective(Quadratic(0), None) as host:
        h = host.handle
        v = float(O.objective(jnp.zeros(2), h))
    assert v == pytest.approx(0.5 * np.sum(Quadratic(0).b ** 2))
    with pytest.raises(Exception, match="not open"):
        float(O.objective(jnp.zeros(2), h))


class Jittery(Quadratic):
    """The linear model whose residuals jitter like an adaptive solve's: a deterministic
    pseudo-random offset per z (a solve's accept/reject pattern changes with z), of a size
    that moves ½‖r‖² by ~1, with the smooth model's J."""

    def evaluate(self, z, window_s=None):
        r, J = super().evaluate(z)
        seed = int.from_bytes(np.asarray(z, float).tobytes()[:8], "little") % (2**32)
        return r + 0.12 * np.random.default_rng(seed).standard_normal(r.size), J


def test_lm_stops_at_the_jitter_floor_without_waiting_for_six_rejections():
    # from far away LM descends to the smooth optimum's neighbourhood (the jitter moves
    # the optimum by ~0.02 sd here), then the trust region rejects step after step;
    # with the jitter rule it stops after two, without it only after six
    runs = {}
    for decrement in (2.0, 0.0):
        p = Quadratic.__new__(Jittery)
        Quadratic.__init__(p, 3)
        z, r, J, c, it, conv = O.levenberg_marquardt(
            p, np.array([2.0, -2.0]), max_iter=40, loss_tol=1e-12, xtol=0.0, jitter_decrement=decrement
        )
        sd = np.sqrt(np.diag(np.linalg.inv(p.A.T @ p.A)))
        assert np.all(np.abs(z - p.solution) < 0.5 * sd), decrement
        runs[decrement] = p.calls
    assert runs[2.0] <= runs[0.0] - 3, runs


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_redraws_only_on_a_terminal():
    """A log file gets one plain line per stage (no carriage returns, no redrawn bars);
    a terminal gets the bar redrawn in place, and a new line when the stage ends."""
    from tbsjax.identify.fitting import end_stage, text_progress

    log, term = io.StringIO(), _Terminal()
    for stream in (log, term):
        show = text_progress(stream)
        for it in (1, 2, 3):
            show("stage A", it, 3, 10.0 / it, 2e9, 7.8e7)
        end_stage(show)
        show("stage B", 1, 5, float("nan"), float("nan"), float("nan"))
        end_stage(show)
        end_stage(show)  # a closed stage writes nothing more
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and len(lines) == 2
    assert lines[0].startswith("stage A") and "3/3" in lines[0] and "loss      3.33333" in lines[0]
    assert lines[1].startswith("stage B") and "1/5" in lines[1] and "loss" not in lines[1]
    assert term.getvalue().count("\r") == 4 and term.getvalue().count("\n") == 2
    end_stage(lambda *a: None)  # a plain callback has no stages


class TrappedStart(Quadratic):
    """The linear model with a loss that is higher than the start's everywhere but at the
    start: the Gauss–Newton model predicts a large decrease that no step finds (the
    solver's jitter around a start that a scan picked)."""

    def __init__(self, seed, z0):
        super().__init__(seed)
        self.z0 = np.asarray(z0, float)

    def evaluate(self, z, window_s=None):
        r, J = super().evaluate(z)
        if not np.allclose(z, self.z0, rtol=0, atol=1e-12):
            r = r + 10.0 * np.sign(r)  # every trial point worse than the start
        return r, J


def test_lm_that_never_leaves_its_start_says_it_did_not_converge():
    p = TrappedStart(1, [0.8, -0.7])
    decrement = O.gauss_newton_decrement(*p.evaluate(p.z0))
    assert decrement > 10  # far from the optimum by the model's own account
    z, r, J, c, it, conv = O.levenberg_marquardt(p, p.z0, max_iter=30)
    np.testing.assert_array_equal(z, p.z0)  # no step taken
    assert not conv and it == 6  # six rejections in a row: a stall, not an optimum


def test_lm_at_the_jitter_floor_converges():
    # the same trap at the least-squares solution: the decrement left is ~0, so the
    # rejected steps there are the jitter floor, and that is convergence
    p = TrappedStart(1, Quadratic(1).solution)
    z, r, J, c, it, conv = O.levenberg_marquardt(p, p.z0, max_iter=30, loss_tol=1e-30)
    assert conv and it <= 2
    np.testing.assert_allclose(z, p.z0, atol=1e-9)
