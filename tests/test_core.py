"""Core model: kinematics (Appendix A), nominal mechanism, contact law, Kane's
equations, energy balance, limits and symmetries, observables, CLI."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import FAST, MU_DAMPED

import tbsjax
from tbsjax import Params, Scene, SolverConfig
from tbsjax.model import _nominal as nominal
from tbsjax.model import evaluate, mechanical_energy, vector_field
from tbsjax.model._effects.tbs_contact import eccentricity, tbs_contact
from tbsjax.model._kinematics import partial_velocity_matrix
from tbsjax.solve import initial_y, solve_cycles

# --- kinematics ------------------------------------------------------------------------


def test_partial_velocities_match_appendix_a():
    """The paper's Appendix A matrix v (ζg = 0), typed in from the paper."""
    p = Params.paper()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q1, q2, q3, q4 = rng.uniform(-np.pi, np.pi, 4)
        v = np.asarray(partial_velocity_matrix(jnp.array([q1, q2, q3, q4]), p))
        r1, l1, r2, l2, r3 = 0.017, 0.03, 0.046, 0.15, 0.105
        paper = np.zeros((4, 4, 2))
        paper[0, 0] = -r1 * np.array([np.sin(q1), -np.cos(q1)])
        paper[0, 1] = -l1 * np.array([np.sin(q1), -np.cos(q1)])
        paper[0, 2] = -l1 * np.array([np.sin(q1), -np.cos(q1)])
        paper[1, 1] = -r2 * np.array([np.sin(q2), np.cos(q2)])
        paper[1, 2] = -l2 * np.array([np.sin(q2), np.cos(q2)])
        paper[2, 2] = -r3 * np.array([np.sin(q3), -np.cos(q3)])
        np.testing.assert_allclose(v, paper, atol=1e-15)


# --- nominal mechanism -----------------------------------------------------------------


def _nominal_energy_numpy(th1, omega, gravity=True):
    """T + V of the ideal mechanism written out by hand (independent of tbsjax)."""
    m1, m2, m3 = 0.2, 0.2, 1.05
    l1, l2, r1, r2, _r3 = 0.03, 0.15, 0.017, 0.046, 0.105
    J1, J2 = 1.43e-4, 6.6e-4
    th2 = np.arcsin(l1 * np.sin(th1) / l2)
    dth2 = l1 * np.cos(th1) / (l2 * np.cos(th2)) * omega
    v1 = r1 * omega * np.array([-np.sin(th1), np.cos(th1)])
    vo2 = l1 * omega * np.array([-np.sin(th1), np.cos(th1)])
    v2 = vo2 + r2 * dth2 * np.array([-np.sin(th2), -np.cos(th2)])
    v3 = vo2 + l2 * dth2 * np.array([-np.sin(th2), -np.cos(th2)])
    T = 0.5 * (m1 * v1 @ v1 + m2 * v2 @ v2 + m3 * v3 @ v3 + J1 * omega**2 + J2 * dth2**2)
    y1 = r1 * np.sin(th1)
    y2 = l1 * np.sin(th1) - r2 * np.sin(th2)
    V = 9.81 * (m1 * y1 + m2 * y2 + m3 * 0.0) if gravity else 0.0
    return T + V


@pytest.mark.parametrize("rpm", [75.0, 429.0])
def test_nominal_torque_is_energy_rate(rpm):
    """Md0·ω = dE/dt ⇒ Md0 = dE/dθ1 (central differences of a hand-written energy)."""
    p = Params.paper(rpm=rpm)
    w = float(p.omega)
    th = np.linspace(0, 2 * np.pi, 37)
    h = 1e-5
    dE = np.array([(_nominal_energy_numpy(a + h, w) - _nominal_energy_numpy(a - h, w)) / (2 * h) for a in th])
    md0_fn = jax.jit(jax.vmap(lambda a, pp: nominal.input_torque(a, pp), in_axes=(0, None)))
    md0 = np.asarray(md0_fn(jnp.asarray(th), p))
    np.testing.assert_allclose(md0, dE, atol=1e-8 * np.abs(dE).max() + 1e-10)
    # and a full cycle needs no net work
    grid = jnp.linspace(0, 2 * np.pi, 2001)[:-1]
    assert abs(float(jnp.mean(md0_fn(grid, p)))) < 1e-12


def test_nominal_joint_forces_balance():
    """Newton–Euler forces: the crank's torque balance about O1 gives Md0 again."""
    p = Params.paper(rpm=183.0)
    forces = jax.jit(nominal.joint_forces)
    torque = jax.jit(nominal.input_torque)
    for th in np.linspace(0.1, 6.2, 7):
        F12, _, _ = forces(jnp.asarray(th), p)
        # crank B1 at constant speed: Md + (O2 × (−F12)) − m1 g ρ1 cos θ1 = J1·0 + m1 ρ1... (no
        # angular acceleration; centripetal force passes through O1)
        o2 = 0.03 * np.array([np.cos(th), np.sin(th)])
        moment_link = o2[0] * (-F12[1]) - o2[1] * (-F12[0])
        md = -moment_link + 0.2 * 9.81 * 0.017 * np.cos(th)
        assert md == pytest.approx(float(torque(jnp.asarray(th), p)), abs=1e-10)


# --- contact law -----------------------------------------------------------------------


def test_initial_state_is_centred_and_gradients_finite():
    p = Params.paper(mu=MU_DAMPED)
    sc = Scene()
    q0, u0 = nominal.initial_state(p)
    ecc, _ = eccentricity(q0, p)
    assert float(jnp.abs(ecc).max()) < 1e-15
    y0 = initial_y(p, sc)
    J = jax.jit(jax.jacfwd(lambda y, pp: vector_field(0.0, y, (pp, sc))))(y0, p)
    assert np.all(np.isfinite(np.asarray(J)))
    # gradient of the contact force w.r.t. parameters at zero eccentricity and at onset
    grad = jax.jit(jax.grad(lambda pp, q: jnp.sum(tbs_contact(q, u0, pp, "paper").Q ** 2)))
    for q in (q0, q0.at[2].set(0.07e-3 / 0.2)):
        g = grad(p, q)
        assert all(np.isfinite(float(x)) for x in jax.tree.leaves(g))


def test_contact_generalized_force_is_potential_gradient():
    """With μ = 0 the contact is conservative: Q = −∂V_c/∂q (V_c = Σ 2/5 K δ^{5/2})."""
    p = Params.paper(mu=0.0)
    q = jnp.array([0.3, nominal.link_angle(0.3, p) + 2e-4, 1e-3, 2e-4])
    c = tbs_contact(q, jnp.zeros(4), p, "paper")
    assert float(c.force.max()) > 1.0  # really in contact
    dV = jax.grad(lambda qq: tbs_contact(qq, jnp.zeros(4), p, "paper").potential)(q)
    np.testing.assert_allclose(np.asarray(c.Q), -np.asarray(dV), rtol=1e-10, atol=1e-9)
    # Hertz law per station
    i = int(jnp.argmax(c.force))
    assert float(c.force[i]) == pytest.approx(1e9 * float(c.delta[i]) ** 1.5, rel=1e-12)


def test_damping_never_pulls():
    p = Params.paper(mu=1e12)
    d = jnp.array([1e-6, 1e-6, -1e-6])
    v = jnp.array([-1.0, 1.0, -1.0])
    f, _, lam = tbsjax.model.contact_force(d, v, p, "paper")
    np.testing.assert_array_equal(np.asarray(lam), [1, 1, 0])
    assert float(f[0]) == 0.0 and float(f[1]) > 0 and float(f[2]) == 0.0


# --- the solved model ------------------------------------------------------------------

ENERGY_SCENE = Scene(energy_audit=True)
TIGHT = SolverConfig(name="Tsit5", rtol=1e-9, atol=1e-9, max_steps=400_000)


@pytest.fixture(scope="module")
def energy_solve():
    return jax.jit(lambda p: solve_cycles(p, 1.0, scene=ENERGY_SCENE, solver=TIGHT, samples=200))


@jax.jit
def _energies(ts, ys, p):
    def energy(t, y):
        return mechanical_energy(evaluate(t, y, p, ENERGY_SCENE), p, ENERGY_SCENE)

    return jax.vmap(energy)(ts, ys), energy(0.0, initial_y(p, ENERGY_SCENE))


def _energy_residual(raw, p):
    ts, ys = raw.t, raw.y
    E, E0 = _energies(ts, ys, p)
    W, D = np.asarray(ys[:, -2]), np.asarray(ys[:, -1])
    res = W - D - (np.asarray(E) - float(E0))
    scale = max(np.abs(W).max(), np.ptp(np.asarray(E)))
    return np.abs(res).max() / scale, W, D


@pytest.mark.parametrize("mu", [0.0, 2.0, MU_DAMPED])
def test_energy_balance(energy_solve, mu):
    """Work of Md = Δ(T+V) + energy dissipated by contact damping, over one cycle."""
    p = Params.paper(mu=mu)
    raw = energy_solve(p)
    assert bool(raw.ok)
    rel, W, D = _energy_residual(raw, p)
    assert rel < 1e-6
    if mu == 0.0:
        assert np.abs(D).max() == 0.0  # no damping, no dissipation
    elif mu == MU_DAMPED:
        assert D[-1] > 1e-3 * np.abs(W).max()  # dissipation really happens
        assert np.all(np.diff(D) >= -1e-12)


def test_no_recompile_when_parameters_change(energy_solve):
    energy_solve(Params.paper(mu=1.0))
    n = energy_solve._cache_size()
    for kw in (dict(K=2e9), dict(mu=5.0), dict(clearance_mm=0.13), dict(rpm=183.0)):
        energy_solve(Params.paper(**kw))
    assert energy_solve._cache_size() == n == 1


def test_simulate_reuses_compiled_code(damped_trace, damped_params):
    tr = tbsjax.simulate(damped_params.replace(K=1.2e9), cycles=2, samples=360)
    assert tr.solver.compile_s == 0.0
    assert tr.solver.status == "successful"
    assert tr.delta_alpha != damped_trace.delta_alpha


def test_default_run_figures(damped_trace):
    tr = damped_trace
    s = tr.solver
    assert s.name == "Kvaerno5" and s.status == "successful"
    assert 0 < s.rejected_steps < s.steps
    obs = tr.observables
    assert set(obs) == set(tbsjax.OBSERVABLES)
    for k, v in obs.items():
        assert np.all(np.isfinite(v)), k
    # settled damped contact: the shaft is tilted against its stations (α ≈ r0/b plus the
    # contact deflection), all three roller groups bear, α hardly moves over the cycle
    assert 0.95 * 0.07e-3 / 0.015 < np.mean(obs["alpha"]) < 1.2 * 0.07e-3 / 0.015
    assert 0 < tr.delta_alpha < 1e-4
    for i in (1, 2, 3):
        assert obs[f"lam_{i}"].min() == 1.0
    assert tr.eta_Md == pytest.approx(np.abs(obs["Md"] - obs["Md0"]).max())
    # symmetry: groups 2 and 3 mirror each other about the vertical plane, so β stays 0
    assert np.abs(obs["beta"]).max() < 1e-10
    np.testing.assert_allclose(obs["Fa_2"], obs["Fa_3"], rtol=1e-6, atol=1e-6)
    # weight: mean vertical force of the groove on the shaft supports part of the slider
    assert 0 < np.mean(obs["Fy"]) < 2 * 1.05 * 9.81 + 5


@pytest.fixture(scope="module")
def dense_damped():
    p = Params.paper(mu=MU_DAMPED)
    raw = jax.jit(lambda pp: solve_cycles(pp, 2.0, scene=Scene(), solver=FAST, samples=4000))(p)
    return p, raw


def test_y3_ddot_is_second_derivative_of_y3(dense_damped):
    p, raw = dense_damped
    y3 = np.asarray(raw.observables["y3"])
    a = np.asarray(raw.observables["y3_ddot"])
    h = float(raw.t[1] - raw.t[0])
    fd = (y3[2:] - 2 * y3[1:-1] + y3[:-2]) / h**2
    err = np.abs(fd - a[1:-1])
    assert np.median(err) < 1e-3 * np.ptp(a)
    assert np.percentile(err, 95) < 2e-2 * np.ptp(a)


def test_md_is_power_balance(dense_damped):
    """Md·ω = dE/dt + dissipated power (pointwise, E by central differences)."""
    p, raw = dense_damped
    sc = Scene()

    @jax.jit
    def energy_and_dissipation(ts, ys, pp):
        def one(t, y):
            ev = evaluate(t, y, pp, sc)
            return mechanical_energy(ev, pp, sc), ev.contact.dissipation

        return jax.vmap(one)(ts, ys)

    E, diss = map(np.asarray, energy_and_dissipation(raw.t, raw.y, p))
    h = float(raw.t[1] - raw.t[0])
    dE = (E[2:] - E[:-2]) / (2 * h)
    md = np.asarray(raw.observables["Md"])[1:-1]
    err = np.abs(md * float(p.omega) - dE - diss[1:-1])
    assert np.median(err) < 1e-4 * np.abs(md * float(p.omega)).max()


def test_results_independent_of_sample_count(dense_damped):
    p, raw = dense_damped
    coarse = jax.jit(lambda pp: solve_cycles(pp, 2.0, scene=Scene(), solver=FAST, samples=400))(p)
    assert int(coarse.steps) == int(raw.steps)
    for k in ("alpha", "Md", "y3_ddot"):
        fine = np.asarray(raw.observables[k])[::10]
        np.testing.assert_allclose(np.asarray(coarse.observables[k]), fine, atol=1e-9 * np.ptp(fine) + 1e-15)


def test_converges_to_nominal_as_clearance_closes():
    """r0 → 0, K → ∞: Md → Md0 and α → 0 (Hunt–Crossley damping settles every case)."""
    sc = Scene(damping="hunt_crossley")
    cases = [(0.07e-3, 1e9), (0.01e-3, 1e10)]
    ps = [Params.paper(chi=100.0).replace(r0=r, K=k) for r, k in cases]
    P = jax.tree.map(lambda *a: jnp.stack(a), *ps)
    raw = jax.jit(jax.vmap(lambda pp: solve_cycles(pp, 1.5, scene=sc, solver=FAST, samples=180)))(P)
    assert bool(jnp.all(raw.ok))
    dev = np.abs(np.asarray(raw.observables["Md"] - raw.observables["Md0"])).max(axis=1)
    alpha = np.abs(np.asarray(raw.observables["alpha"])).max(axis=1)
    rng = np.ptp(np.asarray(raw.observables["Md0"][0]))
    assert dev[1] < dev[0] / 3 and dev[1] < 2e-3 * rng
    assert alpha[1] < alpha[0] / 5
    # α is bounded by the clearance over the roller stations' lever (r0/b plus deflection)
    assert alpha[0] < 0.07e-3 / 0.015 * 1.2


def test_ideal_joint_is_nominal_closed_form():
    p = Params.paper(rpm=183.0)
    sc = Scene(joint="ideal", outputs=("theta1", "alpha", "y3_ddot", "Md", "Md0", "F1y"))
    tr = tbsjax.simulate(p, scene=sc, cycles=3, samples=90)
    assert tr.solver.steps == 0
    np.testing.assert_array_equal(tr["Md"], tr["Md0"])
    assert np.abs(tr["alpha"]).max() == 0.0 and np.abs(tr["y3_ddot"]).max() < 1e-12
    th = tr["theta1"]
    np.testing.assert_allclose(th, 4 * np.pi + 2 * np.pi * np.arange(90) / 90, rtol=1e-12)


# --- command line ----------------------------------------------------------------------


def test_cli_simulate_writes_trace_sidecar_plot(tmp_path, damped_trace, capsys):
    from tbsjax.cli import main

    out = tmp_path / "run.csv"
    rc = main(
        [
            "simulate",
            "--clearance-mm",
            "0.07",
            "--rpm",
            "75",
            "--mu",
            str(MU_DAMPED),
            "--cycles",
            "2",
            "--samples",
            "360",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header[:3] == ["t_s", "theta1_rad", "alpha_rad"]
    for col in ("y3_ddot_m_s2", "Md_Nm", "Md0_Nm", "Fa_1_N", "phi_3_rad", "lam_2_bool", "F1y_N"):
        assert col in header
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (360, len(header))
    np.testing.assert_allclose(data[:, header.index("alpha_rad")], damped_trace["alpha"], rtol=1e-12)
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["clearance_mm"] == pytest.approx(0.07) and side["rpm"] == pytest.approx(75)
    assert set(side["solver"]) == {
        "name",
        "rtol",
        "atol",
        "steps",
        "rejected_steps",
        "compile_s",
        "run_s",
        "status",
    }
    assert side["solver"]["status"] == "successful"
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # written under temporary names, then renamed: the usual file mode, no leftovers
    import os

    umask = os.umask(0)
    os.umask(umask)
    assert (out.stat().st_mode & 0o777) == (0o666 & ~umask)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.json", "run.png"]
    assert "δ_α" in capsys.readouterr().out


def test_cli_bad_value_exits_2_without_output(tmp_path, capsys):
    from tbsjax.cli import main

    out = tmp_path / "x.csv"
    assert main(["simulate", "--K", "-1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "K: must be > 0" in err
    assert list(tmp_path.iterdir()) == []
