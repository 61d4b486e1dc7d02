"""Scenes: only the effects a scene asks for exist in the graph, and switching one off
changes the result exactly as its physics says.

Graph checks trace (no compile); "used parameters" are the inputs the traced graph still
depends on after dead-code elimination, so an effect that is switched off must leave its
parameters unused. Two explicit (Tsit5) solves are compiled once per module and shared.
"""

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import FAST, MU_DAMPED
from jax._src.interpreters import partial_eval as pe  # dce_jaxpr: inputs a graph depends on

import tbsjax
from tbsjax import Params, Scene, solve_cycles
from tbsjax.cli import build_parser, run_cli
from tbsjax.io import load_scene, parse_scene
from tbsjax.model import _equations as equations
from tbsjax.model import contact_force, damping_factor, observe, restitution
from tbsjax.solve import initial_y

NAMES = [f.name for f in dataclasses.fields(Params)]
SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"


def used_parameters(fn, p):
    """Params fields that the traced graph of fn(p) depends on (after DCE)."""
    closed = jax.make_jaxpr(fn)(p)
    _, used = pe.dce_jaxpr(closed.jaxpr, [True] * len(closed.jaxpr.outvars))
    assert len(used) == len(NAMES)
    return {n for n, u in zip(NAMES, used) if u}


def primitives(jaxpr) -> set:
    """Names of all primitives in a jaxpr, nested jaxprs (while, cond, pjit, …) included."""
    jaxpr = getattr(jaxpr, "jaxpr", jaxpr)
    out = set()
    for eqn in jaxpr.eqns:
        out.add(eqn.primitive.name)
        for v in eqn.params.values():
            for sub in v if isinstance(v, (tuple, list)) else (v,):
                if hasattr(sub, "eqns") or hasattr(getattr(sub, "jaxpr", None), "eqns"):
                    out |= primitives(sub)
    return out


# --- state size and graph contents ---------------------------------------------------------


def test_state_size_shrinks_when_an_effect_is_off():
    assert equations.n_states(Scene()) == 6  # θ2, θ3, θ4 and their rates
    assert equations.n_states(Scene(groove_rotation=False)) == 4  # no β, no β̇
    assert equations.n_states(Scene(drive="motor")) == 8  # θ1 becomes a state
    assert equations.n_states(Scene(energy_audit=True)) == 8  # + W_drive, E_dissipated
    assert equations.n_states(Scene(joint="ideal")) == 0  # closed form, nothing integrated


@pytest.mark.parametrize(
    "scene, size, present, absent",
    [
        (
            Scene(),
            6,
            {"g", "K", "r0", "mu", "n", "J4"},
            {
                "chi",
                "friction_viscous",
                "friction_coulomb",
                "friction_smoothing",
                "motor_slope",
                "flywheel_inertia",
            },
        ),
        (
            Scene(gravity=False, groove_rotation=False, damping="none"),
            4,
            {"K", "r0"},
            {"g", "mu", "n", "chi", "friction_viscous", "motor_slope", "flywheel_inertia"},
        ),
        (
            Scene(damping="hunt_crossley", groove_friction="viscous", drive="motor"),
            8,
            {"g", "K", "chi", "friction_viscous", "motor_slope", "flywheel_inertia"},
            {"mu", "n", "friction_coulomb", "friction_smoothing"},
        ),
    ],
    ids=["default", "all-off", "optional-on"],
)
def test_vector_field_graph_holds_only_the_scene_effects(scene, size, present, absent):
    p = Params.paper()
    y0 = initial_y(p, scene)
    shape = jax.eval_shape(lambda pp: equations.vector_field(0.1, y0, (pp, scene)), p).shape
    assert shape == (size,)  # one equation per state: no θ4 equation for a fixed sleeve
    used = used_parameters(lambda pp: equations.vector_field(0.1, y0, (pp, scene)), p)
    assert present <= used
    assert not (absent & used), absent & used


def test_ideal_joint_graph_has_no_solve_and_no_contact(monkeypatch):
    import tbsjax.solve._simulate as solve_mod

    def no_ode(*a, **k):
        raise AssertionError("diffeqsolve called for an ideal joint")

    # tracing would call diffeqsolve if the ideal joint integrated anything
    monkeypatch.setattr(solve_mod.diffrax, "diffeqsolve", no_ode)
    p = Params.paper()
    scene = Scene(joint="ideal")
    fn = lambda pp: solve_cycles(pp, 1.0, scene=scene, samples=16)  # noqa: E731
    jaxpr = jax.make_jaxpr(fn)(p)
    assert "while" not in primitives(jaxpr)
    _, used = pe.dce_jaxpr(jaxpr.jaxpr, [True] * len(jaxpr.jaxpr.outvars))
    used = {n for n, u in zip(NAMES, used) if u}
    # no contact law and no tripod geometry (J3, J4 enter M(q) only times a zero Jacobian)
    assert not (used & {"K", "mu", "n", "chi", "r0", "l3", "R_d", "b", "zeta_o"}), used
    assert {"m3", "l2", "omega"} <= used


@pytest.mark.parametrize(
    "outputs, contact, equations_of_motion",
    [
        (("alpha", "Md0"), False, None),  # coordinates + nominal closed form only
        (("alpha", "Fy"), True, False),  # contact state, but no equations of motion
        (("Md",), True, True),  # M_d needs Kane's equations solved
    ],
)
def test_observe_computes_only_what_outputs_need(outputs, contact, equations_of_motion):
    p = Params.paper()
    scene = Scene(outputs=outputs)
    y = initial_y(p, scene) + 1e-5
    fn = lambda pp: observe(0.1, y, pp, scene)  # noqa: E731
    assert set(jax.eval_shape(fn, p)) == set(outputs)
    used = used_parameters(fn, p)
    assert ("K" in used) == contact
    if equations_of_motion is not None:
        # the link's inertia J2 enters only the mass matrix of Kane's equations (and the
        # nominal inertia behind Md0, hence no check for that row)
        assert ("J2" in used) == equations_of_motion


# --- physics of each effect ----------------------------------------------------------------


def nominal_torque_numpy(theta1, p, gravity):
    """Md0 = ½ M'(θ1) ω² + V'(θ1) from the slider–crank closed form, central differences
    (independent of tbsjax's Kane code and autodiff)."""
    f = {k: float(getattr(p, k)) for k in NAMES}
    l1, l2, r1, r2, r3 = f["l1"], f["l2"], f["rho1"], f["rho2"], f["rho3"]

    def geometry(t1):
        t2 = np.arcsin(l1 * np.sin(t1) / l2)
        c2 = np.array([l1 * np.cos(t1) + r2 * np.cos(t2), l1 * np.sin(t1) - r2 * np.sin(t2)])
        x3 = l1 * np.cos(t1) + l2 * np.cos(t2) + r3 * np.cos(f["zeta_g"])
        return t2, c2, x3

    h = 1e-5

    def inertia(t1):  # generalized inertia of the one-DOF mechanism about θ1
        (a2, c2a, xa), (b2, c2b, xb) = geometry(t1 - h), geometry(t1 + h)
        dt2, dc2, dx3 = (b2 - a2) / (2 * h), (c2b - c2a) / (2 * h), (xb - xa) / (2 * h)
        return f["J1"] + f["m1"] * r1**2 + f["m2"] * dc2 @ dc2 + f["J2"] * dt2**2 + f["m3"] * dx3**2

    def potential(t1):
        _, c2, _ = geometry(t1)
        return f["g"] * (f["m1"] * r1 * np.sin(t1) + f["m2"] * c2[1])  # slider stays at y = 0

    H = 1e-4
    md = 0.5 * (inertia(theta1 + H) - inertia(theta1 - H)) / (2 * H) * f["omega"] ** 2
    if gravity:
        md = md + (potential(theta1 + H) - potential(theta1 - H)) / (2 * H)
    return md


@pytest.fixture(scope="module")
def nominal_scene():
    return load_scene(SCENES_DIR / "nominal.toml").scene


@pytest.mark.parametrize("gravity", [True, False])
def test_nominal_torque_has_gravity_term_only_with_gravity(nominal_scene, gravity):
    p = Params.paper(rpm=150.0)
    tr = tbsjax.simulate(p, scene=nominal_scene.replace(gravity=gravity), cycles=1, samples=36)
    th1 = tr["theta1"]
    expect = np.array([nominal_torque_numpy(t, p, gravity) for t in th1])
    span = np.ptp(expect)
    np.testing.assert_allclose(tr["Md0"], expect, atol=1e-6 * span)
    np.testing.assert_array_equal(tr["Md"], tr["Md0"])  # ideal joint: Md is the nominal torque
    if not gravity:  # Md0 = ½M'ω² is quadratic in ω: no speed-independent part is left
        tr2 = tbsjax.simulate(p.replace(omega=2 * p.omega), scene=tr.scene, cycles=1, samples=36)
        np.testing.assert_allclose(tr2["Md0"], 4 * tr["Md0"], atol=1e-9 * span)


@pytest.fixture(scope="module")
def compiled_solves():
    """Two explicit solves of one crank cycle, compiled once: a fixed sleeve, and the motor
    drive with viscous groove friction; damped contact, energy audit on."""
    runs = {}
    cases = {
        "fixed_sleeve": (Scene(groove_rotation=False, energy_audit=True), Params.paper(mu=MU_DAMPED)),
        "motor_friction": (
            Scene(drive="motor", groove_friction="viscous", energy_audit=True),
            Params.paper(mu=MU_DAMPED, friction_viscous=0.01),
        ),
    }
    for name, (scene, p) in cases.items():

        def solve_and_energy(pp, c, scene=scene):
            # E − E0 from the saved states, in the same compiled function (one compile)
            raw = solve_cycles(pp, c, scene=scene, solver=FAST, samples=60)

            def energy(t, y):
                return equations.mechanical_energy(equations.evaluate(t, y, pp, scene), pp, scene)

            return raw, jax.vmap(energy)(raw.t, raw.y) - energy(0.0, initial_y(pp, scene))

        traced = jax.jit(solve_and_energy).trace(p, 1.0)
        raw, dE = traced.lower().compile()(p, 1.0)
        assert bool(raw.ok), tbsjax.solve.status_name(raw.status)
        runs[name] = (scene, p, raw, traced.jaxpr, np.asarray(dE))
    return runs


@pytest.mark.parametrize("name", ["fixed_sleeve", "motor_friction"])
def test_energy_balance_closes(compiled_solves, name):
    """ΔE = W_drive − E_dissipated: the scene's effects are the only sources and sinks."""
    scene, p, raw, _, dE = compiled_solves[name]
    W, D = np.asarray(raw.y[:, -2]), np.asarray(raw.y[:, -1])
    swing = np.ptp(dE)
    assert swing > 1e-3  # the mechanism's energy does change over a cycle
    np.testing.assert_allclose(dE, W - D, atol=1e-5 * swing)
    assert D[-1] > 0 and np.all(np.diff(D) >= -1e-12)  # dissipation only ever grows


def test_fixed_sleeve_has_no_beta(compiled_solves):
    scene, p, raw, jaxpr, _ = compiled_solves["fixed_sleeve"]
    assert raw.y.shape[1] == 2 * 2 + 2  # θ2, θ3, rates, audit
    assert np.all(np.asarray(raw.observables["beta"]) == 0.0)
    assert "while" in primitives(jaxpr)  # the detector used on the ideal joint does see a solve


def test_motor_drive_torque_and_speed_fluctuation(compiled_solves):
    scene, p, raw, _, _ = compiled_solves["motor_friction"]
    u1 = np.asarray(raw.y[:, 4])  # y = [θ1..θ4, θ̇1..θ̇4, W, D]
    w = float(p.omega)
    # independent of drive.py's formula: the drive's power Md·θ̇1 from the observables,
    # integrated here by the trapezoid rule over the 60 saved samples, follows the work
    # state W the solver integrated (a test that restated M_d = c_m(ω − θ̇1) could not
    # fail on a wrong drive law). 60 samples through impacts are coarse: measured max deviation
    # 6.1e-3 J of a W swing ~0.11 J, correlation of the increments 0.978.
    t, md, W = np.asarray(raw.t), np.asarray(raw.observables["Md"]), np.asarray(raw.y[:, -2])
    power = md * u1
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))])
    assert np.corrcoef(np.diff(W), np.diff(work))[0, 1] > 0.95
    assert np.max(np.abs(W - W[0] - work)) < 0.1 * np.max(np.abs(W - W[0]))
    # the crank speed fluctuates with the load (a constant-speed drive would keep ptp = 0)
    assert 1e-5 * w < np.ptp(u1) < 0.05 * w


def state_in_contact(p, beta_dot=0.0):
    """(q, u) with the shaft tilted into the groove (δ > 0 at some stations)."""
    q0, u0 = tbsjax.nominal.initial_state(p)
    return q0.at[0].set(0.7).at[2].set(1.5 * float(p.r0) / float(p.l3)), u0.at[3].set(beta_dot)


def full_state(scene, q, u):
    free = list(scene.free_coordinates)
    return jnp.concatenate([q[jnp.array(free)], u[jnp.array(free)]])


def test_fixed_sleeve_is_the_limit_of_an_infinitely_heavy_groove():
    p = Params.paper()
    q, u = state_in_contact(p)
    fixed = Scene(groove_rotation=False, damping="none")
    free = Scene(damping="none")
    a_fixed = equations.evaluate(0.0, full_state(fixed, q, u), p, fixed)
    heavy = p.replace(J4=1e12)
    a_free = equations.evaluate(0.0, full_state(free, q, u), heavy, free)
    assert float(jnp.max(a_fixed.contact.delta)) > 0
    np.testing.assert_allclose(a_fixed.u_dot[1:3], a_free.u_dot[1:3], rtol=1e-8)
    assert abs(float(a_free.u_dot[3])) < 1e-9 * abs(float(a_free.u_dot[2]))


@pytest.mark.parametrize(
    "law, moment",
    [
        ("viscous", lambda bd: -0.02 * bd),
        ("coulomb", lambda bd: -0.03 * np.tanh(bd / 0.05)),
    ],
)
def test_groove_friction_is_a_bearing_moment_on_beta(law, moment):
    p = Params.paper(friction_viscous=0.02, friction_coulomb=0.03, friction_smoothing=0.05)
    beta_dot = 0.3
    q, u = state_in_contact(p, beta_dot)
    on, off = Scene(groove_friction=law, energy_audit=True), Scene(energy_audit=True)
    y = jnp.concatenate([full_state(on, q, u), jnp.zeros(2)])
    e_on, e_off = (equations.evaluate(0.0, y, p, s) for s in (on, off))
    bs = e_on.bodies
    M = tbsjax.model.kane.mass_matrix(bs)[1:, 1:]
    # M Δu̇ = Q_friction: a moment about the groove axis only, of the law's value
    dQ = np.asarray(M @ (e_on.u_dot - e_off.u_dot)[1:])
    mf = moment(beta_dot)
    np.testing.assert_allclose(dQ, [0.0, 0.0, mf], atol=1e-9 * abs(mf))
    # and its power −M_f β̇ > 0 is booked as dissipation
    rate_on = equations.vector_field(0.0, y, (p, on))[-1]
    rate_off = equations.vector_field(0.0, y, (p, off))[-1]
    np.testing.assert_allclose(float(rate_on - rate_off), -mf * beta_dot, rtol=1e-12)


def test_damping_laws_and_restitution():
    p = Params.paper()
    delta = jnp.array([1e-6, 2e-6, 3e-6])
    delta_dot = jnp.array([-0.02, 0.0, 0.01])
    hc = contact_force(delta, delta_dot, p.replace(chi=7.0), "hunt_crossley")[0]
    ln = contact_force(delta, delta_dot, p.replace(chi=7.0), "lankarani_nikravesh")[0]
    np.testing.assert_array_equal(hc, ln)  # one force law; names differ in calibrating χ
    np.testing.assert_allclose(hc, 1e9 * np.asarray(delta) ** 1.5 * (1 + 7.0 * np.asarray(delta_dot)))

    e_hc = jax.jit(
        jax.vmap(lambda chi, v: restitution(p.replace(chi=chi), v_impact=v, damping="hunt_crossley"))
    )
    e = np.asarray(e_hc(jnp.array([10.0, 1.0, 0.0]), jnp.array([0.01, 0.1, 0.01])))
    assert abs(e[0] - e[1]) < 1e-6  # e depends on χ·v only
    assert abs(e[2] - 1.0) < 1e-6  # χ = 0 is elastic
    chi = damping_factor(0.99, 0.01, "lankarani_nikravesh")
    e99 = float(e_hc(jnp.array([chi]), jnp.array([0.01]))[0])
    assert abs(e99 - 0.99) < 1e-3  # the first-order calibration is good near e = 1

    # paper law, one compile: μ = 0 is elastic; n = 1: dimensional analysis gives
    # 1 − e ∝ μ v^{3/5} for light damping; n = 1/4: e does not depend on v at all
    e_paper = jax.jit(jax.vmap(lambda mu, n, v: restitution(p.replace(mu=mu, n=n), v_impact=v)))
    e = np.asarray(
        e_paper(
            jnp.array([0.0, 1e6, 1e6, 3e3, 3e3]),
            jnp.array([1.0, 1.0, 1.0, 0.25, 0.25]),
            jnp.array([1e-2, 1e-4, 1e-3, 1e-3, 1e-1]),
        )
    )
    assert abs(e[0] - 1.0) < 1e-6
    np.testing.assert_allclose((1 - e[2]) / (1 - e[1]), 10**0.6, rtol=0.03)
    assert e[3] < 0.95 and abs(e[3] - e[4]) < 1e-6


# --- scene files and the command line ------------------------------------------------------


def test_shipped_scene_files_load():
    files = sorted(SCENES_DIR.glob("*.toml"))
    assert {f.stem for f in files} >= {"rig", "nominal", "fixed_sleeve", "motor_drive"}
    for f in files:
        sf = load_scene(f)
        sf.build_params()
    rig = load_scene(SCENES_DIR / "rig.toml")
    assert rig.scene == Scene() and rig.cycles == 5
    p = rig.build_params()
    assert float(p.r0) == pytest.approx(0.07e-3) and float(p.omega) == pytest.approx(75 * tbsjax.RPM)
    assert not load_scene(SCENES_DIR / "fixed_sleeve.toml").scene.groove_rotation
    assert load_scene(SCENES_DIR / "motor_drive.toml").scene.drive == "motor"


@pytest.mark.parametrize(
    "data, key",
    [
        ({"scene": {"jiont": "ideal"}}, "scene.jiont"),
        ({"params": {"clearance": 0.07}}, "params.clearance"),
        ({"solver": {"method": "Tsit5"}}, "solver.method"),
        ({"run": {"steps": 3}}, "run.steps"),
        ({"extra": {}}, "extra"),
        ({"params": {"r0": 7e-5}}, "params.r0"),
        ({"params": {"omega": 7.8}}, "params.omega"),
        ({"params": {"K": "big"}}, "params.K"),
        ({"params": {"K": -1.0}}, "params.K"),
        ({"scene": {"damping": "hunt_crossley"}, "params": {"mu": 3e7}}, "params.mu"),
        ({"scene": {"gravity": False}, "params": {"g": 9.81}}, "params.g"),
        ({"params": {"motor_slope": 5.0}}, "params.motor_slope"),
        ({"scene": {"joint": "ideal"}, "params": {"clearance_mm": 0.07}}, "params.clearance_mm"),
        ({"scene": {"groove_rotation": False}, "params": {"J4": 1.0}}, "params.J4"),
        ({"scene": {"joint": "ideal", "groove_friction": "viscous"}}, "scene.groove_friction"),
        ({"scene": {"groove_rotation": False, "groove_friction": "coulomb"}}, "scene.groove_friction"),
        ({"scene": {"joint": "ideal", "outputs": ["alpha", "Fy"]}}, "scene.outputs"),
        ({"scene": {"gravity": "yes"}}, "scene.gravity"),
        ({"scene": {"outputs": "alpha"}}, "scene.outputs"),
        ({"run": {"cycles": 0}}, "run.cycles"),
    ],
)
def test_scene_file_errors_name_the_key(data, key):
    with pytest.raises(tbsjax.InputError, match=key.replace(".", r"\.")):
        parse_scene(data)


def test_cli_scene_file_with_flag_overrides(tmp_path, capsys):
    out = tmp_path / "nominal.csv"
    rc = run_cli(
        build_parser(),
        [
            "simulate",
            "--scene",
            str(SCENES_DIR / "nominal.toml"),
            "--rpm",
            "150",
            "--cycles",
            "1",
            "--samples",
            "36",
            "--no-plot",
            "--out",
            str(out),
        ],
    )
    assert rc == 0
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["rpm"] == 150.0 and side["clearance_mm"] == 0.0  # flag beats file; ideal: no r0
    assert side["scene"]["joint"] == "ideal" and side["samples"] == 36
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["t_s", "theta1_rad", "y3_m", "y3_ddot_m_s2", "Md_Nm", "Md0_Nm", "F1y_N"]

    bad = tmp_path / "bad.toml"
    bad.write_text('[scene]\ndamping = "paper"\nfoo = 1\n')
    for argv, key in (
        (["--scene", str(bad)], "scene.foo"),
        (["--scene", str(SCENES_DIR / "nominal.toml"), "--mu", "3"], "--mu"),
        (["--scene", str(SCENES_DIR / "nominal.toml"), "--groove-friction", "viscous"], "groove_friction"),
    ):
        target = tmp_path / "never.csv"
        rc = run_cli(build_parser(), ["simulate", *argv, "--out", str(target)])
        assert rc == 2 and not target.exists()
        assert key in capsys.readouterr().err
