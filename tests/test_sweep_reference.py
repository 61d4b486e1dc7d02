"""A sweep with the project's default solver against independent solves.

The default sweep path is the pool (tbsjax/solve/_pool.py) stepping the *batched* fused
Kvaerno5 (a fresh Jacobian every step, no in-step retry: tbsjax/solve/_fused_kvaerno.py), a different code path
from `simulate`'s single fused solve. Its members are compared with single `simulate`
runs and with the tight Dopri8 reference of conftest (another method at 1e-10).

Compile budget: the pool executable of tests/test_sweep.py::test_default_solver_sweeps_on_one_device
(the same grid, cycles, samples and chunk: one compile for both, ~60 s on a loaded CPU),
one `simulate` and one Dopri8 reference of that run (1 cycle, 30 samples).
"""

import numpy as np
import pytest

import tbsjax

GRID = {"rpm": "75,183"}


RUN = dict(cycles=1, samples=30)  # as test_sweep.py::test_default_solver_sweeps_on_one_device


@pytest.fixture(scope="module")
def default_sweep(damped_params):
    return tbsjax.sweep(damped_params, grid=GRID, chunk_size=2, **RUN)


@pytest.fixture(scope="module")
def reference(damped_params):
    """Dopri8 at 1e-10 (conftest.REFERENCE) of member 0, the sweep's observables."""
    import jax
    from conftest import REFERENCE

    from tbsjax.sweeps import SWEEP_OUTPUTS

    scene = tbsjax.Scene().replace(outputs=SWEEP_OUTPUTS)
    raw = jax.jit(
        lambda pp: tbsjax.solve_cycles(pp, 1.0, scene=scene, solver=REFERENCE, samples=30, adjoint="forward")
    )(damped_params)
    assert bool(raw.ok)
    return raw


def _figures(obs):
    """The sweep's figures from one trace's observables (independent of tbsjax.sweeps)."""
    a, md = np.asarray(obs["alpha"]), np.asarray(obs["Md"])
    return {
        "delta_alpha": np.ptp(a),
        "eta_Md": np.max(np.abs(md - np.asarray(obs["Md0"]))),
        "max_abs_y3_ddot": np.max(np.abs(np.asarray(obs["y3_ddot"]))),
        "max_contact_force": max(np.max(np.asarray(obs[f"Fa_{k}"])) for k in (1, 2, 3)),
    }


def test_default_sweep_takes_the_pool_with_the_batched_fused_kvaerno(default_sweep):
    assert default_sweep.timing["schedule"] == "pool"
    assert list(default_sweep.status_names) == ["successful"] * 2
    assert default_sweep.swept["rpm"].tolist() == [75.0, 183.0]


def test_default_sweep_member_matches_a_dopri8_reference(default_sweep, reference):
    """Member 0 (75 rpm) against Dopri8 at 1e-10: the figures to the accuracy of rtol 1e-6
    (docs/accuracy.md: each signal within ~1.5e-3 of its range)."""
    ref = _figures(reference.observables)
    assert ref["delta_alpha"] == pytest.approx(float(reference.merit["delta_alpha"]), rel=1e-12)
    for name, value in ref.items():
        got = float(getattr(default_sweep, name)[0])
        assert got == pytest.approx(value, rel=2e-3), name


def test_default_sweep_members_equal_single_simulate(default_sweep):
    """Against `simulate` (unbatched fused Kvaerno5, Jacobian re-use and stage retry): not
    the same steps (docs/sweeps.md: a batched solve takes slightly different step
    sequences: a fresh Jacobian every step, a failed stage rejects the step), the same
    figures to the solver's accuracy (docs/accuracy.md: 1.5e-3 of a signal's range).
    Measured 2026-12-16: this run (1 cycle, the first fall into contact) max|ÿ3| 1.1e-3
    relative at 75 rpm; with 2 cycles, 360 samples 6366 steps batched vs 6772 single (6%),
    every figure within 1e-3."""
    singles = [tbsjax.simulate(default_sweep.member_params(i), **RUN) for i in (0, 1)]
    assert float(singles[1].params.rpm) == pytest.approx(183.0)
    for i, tr in enumerate(singles):
        fig = _figures(tr.observables)
        assert tr.delta_alpha == pytest.approx(fig["delta_alpha"], rel=1e-12)
        for name, value in fig.items():
            assert float(getattr(default_sweep, name)[i]) == pytest.approx(value, rel=2e-3), (i, name)
        frac = [np.mean(tr[f"lam_{k}"]) for k in (1, 2, 3)]
        np.testing.assert_allclose(default_sweep.contact_fraction[i], frac, atol=0.02)
        assert abs(int(default_sweep.steps[i]) - tr.solver.steps) <= 0.12 * tr.solver.steps
