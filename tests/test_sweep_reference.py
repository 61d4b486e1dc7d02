"""A sweep with the project's default solver against independent solves (issue 16, finding 4).

The default sweep path is the pool (tbsjax.pool) stepping the *batched* fused Kvaerno5
(a fresh Jacobian every step, no in-step retry: tbsjax.esdirk), a different code path
from `simulate`'s single fused solve. Its members are compared with single `simulate`
runs and with the tight Dopri8 reference of conftest (another method at 1e-10).

Compile budget: one pool executable (default solver, 2 cycles, 360 samples, chunk 2);
`simulate` and the reference are the session's (conftest: damped_trace, damped_reference).
"""

import numpy as np
import pytest

import tbsjax

GRID = {"rpm": "75,183"}


@pytest.fixture(scope="module")
def default_sweep(damped_params):
    return tbsjax.sweep(damped_params, grid=GRID, cycles=2, samples=360, chunk_size=2)


def _figures(obs):
    """The sweep's figures from one trace's observables (independent of tbsjax.sweeps)."""
    a, md = np.asarray(obs["alpha"]), np.asarray(obs["Md"])
    return {"delta_alpha": np.ptp(a), "eta_Md": np.max(np.abs(md - np.asarray(obs["Md0"]))),
            "max_abs_y3_ddot": np.max(np.abs(np.asarray(obs["y3_ddot"]))),
            "max_contact_force": max(np.max(np.asarray(obs[f"Fa_{k}"])) for k in (1, 2, 3))}


def test_default_sweep_takes_the_pool_with_the_batched_fused_kvaerno(default_sweep):
    assert default_sweep.timing["schedule"] == "pool"
    assert list(default_sweep.status_names) == ["successful"] * 2
    assert default_sweep.swept["rpm"].tolist() == [75.0, 183.0]


def test_default_sweep_member_matches_a_dopri8_reference(default_sweep, damped_reference):
    """Member 0 (75 rpm) against Dopri8 at 1e-10: the figures to the accuracy of rtol 1e-6
    (docs/accuracy.md: each signal within ~1.5e-3 of its range; measured here: δ_α 4e-5,
    η_Md 2e-4 relative, the peak contact force 1e-4)."""
    ref = _figures(damped_reference.observables)
    assert ref["delta_alpha"] == pytest.approx(float(damped_reference.merit["delta_alpha"]), rel=1e-12)
    for name, value in ref.items():
        got = float(getattr(default_sweep, name)[0])
        assert got == pytest.approx(value, rel=2e-3), name


def test_default_sweep_members_equal_single_simulate(default_sweep, damped_params, damped_trace):
    """Against `simulate` (unbatched fused Kvaerno5, Jacobian re-use and stage retry): not
    the same steps (docs/sweeps.md: a batched solve takes slightly different step
    sequences: a fresh Jacobian every step, a failed stage rejects the step), the same
    figures to the solver's accuracy. Measured 2026-12-16 at 75 rpm: 6366 steps batched vs
    6772 single (6%), every figure within 1e-3 relative."""
    singles = [damped_trace, tbsjax.simulate(default_sweep.member_params(1), cycles=2, samples=360)]
    assert float(singles[1].params.rpm) == pytest.approx(183.0)
    for i, tr in enumerate(singles):
        fig = _figures(tr.observables)
        assert tr.delta_alpha == pytest.approx(fig["delta_alpha"], rel=1e-12)
        for name, value in fig.items():
            assert float(getattr(default_sweep, name)[i]) == pytest.approx(value, rel=1e-3), (i, name)
        frac = [np.mean(tr[f"lam_{k}"]) for k in (1, 2, 3)]
        np.testing.assert_allclose(default_sweep.contact_fraction[i], frac, atol=0.02)
        assert abs(int(default_sweep.steps[i]) - tr.solver.steps) <= 0.12 * tr.solver.steps
