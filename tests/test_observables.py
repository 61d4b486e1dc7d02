"""Each channel the fit reads (α, ÿ3, M_d) and each figure of merit the docs quote (δ_α,
η_Md, the contact forces Fa_i and Fy, F1y) against a computation that shares no code with
tbsjax: the mechanism written out here from docs/conventions.md's formulas alone.

The independent model (below, plain jax): positions of the mass centres and of the roller
stations as functions of q; velocities and accelerations by differentiating them along
time (jvp); the contact law p = λ·max(0, Kδ^{3/2} + μ δ δ̇); the accelerations u̇ from
**Lagrange's** equations of T − V (autodiff of the energies), not Kane's (which tbsjax
uses); M_d and F1y by Newton–Euler on the crank and on link + slider; M_d0 as dE/dθ1 of
the nominal mechanism's energy. It is evaluated at the saved times and states of the
default solve (conftest's ``damped_trace``) and compared with that solve's observables,
so what is pinned is everything between the states and a channel: the kinematics, Kane's
equations, the contact observables, the observation and the saving of samples.

Bounds are relative to the signal where it is large: the largest |error| / |reference|
over the samples where |reference| ≥ 10 % of its largest value (`_rel_error`). A 1 %
scale error gives 1e-2 there, a sign error 2; the bounds are orders of magnitude below
(the measured errors, in docs/testing.md, are rounding).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tbsjax

# --- the mechanism from docs/conventions.md, written out (no tbsjax code) ------------------------------

#: group angles γ_i and station offsets s_k = ∓b (k = 0 at −b), station j = 2(i−1) + k
_GAMMA = np.repeat(np.deg2rad([0.0, 120.0, 240.0]), 2)
_SIDE = np.tile([-1.0, 1.0], 3)


def _positions(q, p):
    """Mass centres C1, C2, C3 (x, y) of crank, link and slider at q (docs/conventions.md)."""
    th1, th2, th3 = q[0], q[1], q[2]
    e1 = jnp.array([jnp.cos(th1), jnp.sin(th1)])
    e2 = jnp.array([jnp.cos(th2), -jnp.sin(th2)])  # θ2 clockwise from +x
    o2 = p.l1 * e1
    c1 = p.rho1 * e1
    c2 = o2 + p.rho2 * e2
    c3 = o2 + p.l2 * e2 + p.rho3 * jnp.array([jnp.cos(th3 + p.zeta_g), jnp.sin(th3 + p.zeta_g)])
    return c1, c2, c3


def _stations(q, p):
    """Station points S_ik (6, 2) on the shaft axis and eccentricities e_ik (6, 2) in the
    y–z plane: A = O3 + l3 (cos(θ3+ζo), sin(θ3+ζo)), S = A + s e3, roller centre
    P = S + R_d (cos γ n3 + sin γ ẑ), groove axis at R_d (cos(γ+θ4), sin(γ+θ4))."""
    th1, th2, th3, th4 = q
    o3 = p.l1 * jnp.array([jnp.cos(th1), jnp.sin(th1)]) + p.l2 * jnp.array([jnp.cos(th2), -jnp.sin(th2)])
    a = o3 + p.l3 * jnp.array([jnp.cos(th3 + p.zeta_o), jnp.sin(th3 + p.zeta_o)])
    e3 = jnp.array([jnp.cos(th3), jnp.sin(th3)])
    n3 = jnp.array([-jnp.sin(th3), jnp.cos(th3)])
    s = _SIDE * p.b
    S = a[None, :] + s[:, None] * e3[None, :]
    P_y = S[:, 1] + p.R_d * np.cos(_GAMMA) * n3[1]
    P_z = p.R_d * np.sin(_GAMMA)
    ecc = jnp.stack([P_y - p.R_d * jnp.cos(_GAMMA + th4), P_z - p.R_d * jnp.sin(_GAMMA + th4)], axis=-1)
    return S, ecc


def _radius(q, p):
    return jnp.sqrt(jnp.sum(_stations(q, p)[1] ** 2, axis=-1))


def _contact(q, u, p):
    """Per-station force p_ik ≥ 0 (6,), unit normal n_ik (6, 2) (y, z) and Q_c (4,)."""
    r, r_dot = jax.jvp(lambda qq: _radius(qq, p), (q,), (u,))
    delta = r - p.r0
    on = delta > 0
    d = jnp.where(on, delta, 0.0)
    force = jnp.where(on, jnp.maximum(p.K * d**1.5 + p.mu * d**p.n * r_dot, 0.0), 0.0)
    normal = _stations(q, p)[1] / r[:, None]
    dr_dq = jax.jacfwd(lambda qq: _radius(qq, p))(q)
    return force, normal, -force @ dr_dq


def _kinetic(q, u, p):
    vs = jax.jvp(lambda qq: _positions(qq, p), (q,), (u,))[1]
    trans = sum(m * v @ v for m, v in zip((p.m1, p.m2, p.m3), vs))
    rot = p.J1 * u[0] ** 2 + p.J2 * u[1] ** 2 + p.J3 * u[2] ** 2 + p.J4 * u[3] ** 2
    return 0.5 * (trans + rot)


def _potential(q, p):
    return p.g * sum(m * c[1] for m, c in zip((p.m1, p.m2, p.m3), _positions(q, p)))


def _lagrange(q, u, p):
    """u̇ (4,) with u̇1 = 0 (constant crank speed) and the crank torque M_d from Lagrange's
    equations d/dt ∂T/∂u − ∂T/∂q + ∂V/∂q = Q_c + M_d e1."""
    Mq = jax.hessian(_kinetic, argnums=1)(q, u, p)
    dT_du_dq = jax.jacfwd(jax.grad(_kinetic, argnums=1), argnums=0)(q, u, p)
    rest = dT_du_dq @ u - jax.grad(_kinetic, argnums=0)(q, u, p) + jax.grad(_potential)(q, p)
    rest = rest - _contact(q, u, p)[2]
    free = np.array([1, 2, 3])
    u_dot = jnp.zeros(4).at[free].set(jnp.linalg.solve(Mq[np.ix_(free, free)], -rest[free]))
    return u_dot, Mq[0] @ u_dot + rest[0]


def _along_time(f, q, u, u_dot):
    """f(q(τ)) and its second τ-derivative at τ = 0 on q(τ) = q + u τ + ½ u̇ τ²."""

    def first(x, v):
        return jax.jvp(f, (x,), (v,))[1]

    return jax.jvp(lambda tau: first(q + u * tau + 0.5 * u_dot * tau**2, u + u_dot * tau), (0.0,), (1.0,))[1]


def _nominal_torque(theta1, p):
    """M_d0 = dE/dθ1 of the nominal mechanism's T + V at constant ω (θ2 = asin(l1 sin θ1 / l2),
    θ3 = θ4 = 0): M_d0·ω = dE/dt."""

    def qn(th):
        return jnp.stack([th, jnp.arcsin(p.l1 * jnp.sin(th) / p.l2), 0.0 * th, 0.0 * th])

    def energy(th):
        return _kinetic(qn(th), jax.jacfwd(qn)(th) * p.omega, p) + _potential(qn(th), p)

    return jax.grad(energy)(theta1)


@jax.jit
def independent(t, ys, p):
    """The channels (dict of (N,)) at saved times t (N,) and states ys (N, 6) = [θ2, θ3, θ4,
    θ̇2, θ̇3, θ̇4] (constant crank speed: θ1 = θ10 + ωt)."""

    def one(tk, y):
        q = jnp.concatenate([jnp.stack([p.theta10 + p.omega * tk]), y[:3]])
        u = jnp.concatenate([jnp.stack([p.omega]), y[3:]])
        u_dot, md_lagrange = _lagrange(q, u, p)
        S, _ = _stations(q, p)
        force, normal, _ = _contact(q, u, p)
        f_shaft = -force[:, None] * normal  # groove on shaft, (y, z) per station
        a = [_along_time(lambda qq, i=i: _positions(qq, p)[i], q, u, u_dot) for i in range(3)]
        # Newton on link + slider: F12 + F_contact + gravity = m2 a2 + m3 a3 (x–y plane)
        F_contact = jnp.stack([0.0, jnp.sum(f_shaft[:, 0])])
        F12 = p.m2 * a[1] + p.m3 * a[2] - F_contact + (p.m2 + p.m3) * p.g * jnp.array([0.0, 1.0])
        # crank about its fixed pivot O1, constant speed: M_d + O2 × (−F12) + C1 × m1 g⃗ = 0
        o2 = p.l1 * jnp.array([jnp.cos(q[0]), jnp.sin(q[0])])
        md = o2[0] * F12[1] - o2[1] * F12[0] + p.m1 * p.g * p.rho1 * jnp.cos(q[0])
        return {
            # tilt of the shaft axis through two of its station points
            "alpha": jnp.arctan2(S[1, 1] - S[0, 1], S[1, 0] - S[0, 0]),
            "y3_ddot": a[2][1],
            "Md": md,
            "Md_lagrange": md_lagrange,
            "Md0": _nominal_torque(q[0], p),
            "Fy": jnp.sum(f_shaft[:, 0]),
            "Fa": force.reshape(3, 2).sum(axis=1),
            "F1y": F12[1],
            "u_dot": u_dot[1:],
        }

    return jax.vmap(one)(t, ys)


def _rel_error(x, ref):
    """max |x − ref| / |ref| over the samples where |ref| ≥ 10 % of max |ref|."""
    x, ref = np.asarray(x), np.asarray(ref)
    big = np.abs(ref) >= 0.1 * np.abs(ref).max()
    return float(np.max(np.abs(x[big] - ref[big]) / np.abs(ref[big])))


@pytest.fixture(scope="module")
def pinned(damped_trace):
    tr = damped_trace
    assert tr.scene == tbsjax.Scene() and tr.scene.free_coordinates == (1, 2, 3)
    ind = {
        k: np.asarray(v) for k, v in independent(jnp.asarray(tr.t), jnp.asarray(tr.states), tr.params).items()
    }
    return tr, ind


#: relative to the signal where it is large: measured ≤ 1.2e-9 (rounding; docs/testing.md);
#: a 1 % scale error gives 1e-2, a sign error 2, a one-sample shift ≥ 2.2e-3 (α, the
#: slowest channel)
BOUND = 1e-7


@pytest.mark.parametrize("name", ["alpha", "y3_ddot", "Md", "Md0", "Fy", "F1y"])
def test_channel_matches_the_independent_mechanics(pinned, name):
    """α from the shaft axis through two station points; ÿ3 the second time derivative of
    the slider's mass-centre height along the trajectory, with u̇ from Lagrange's
    equations; M_d and F1y by Newton–Euler on the crank and on link + slider; Fy the
    contact law's y-forces; M_d0 as dE/dθ1 of the nominal mechanism."""
    tr, ind = pinned
    err = _rel_error(tr.observables[name], ind[name])
    assert err < BOUND, f"{name}: {err:.2e} of the signal where it is large"


@pytest.mark.parametrize("group", [1, 2, 3])
def test_group_contact_force_matches_the_contact_law(pinned, group):
    tr, ind = pinned
    err = _rel_error(tr.observables[f"Fa_{group}"], ind["Fa"][:, group - 1])
    assert err < BOUND, f"Fa_{group}: {err:.2e}"


def test_figures_of_merit_match_the_independent_mechanics(pinned):
    """δ_α = α_max − α_min and η_Md = max |M_d − M_d0| (eq. 20–21) of the independent
    channels; both are small differences of large signals (δ_α ≈ 0.5 % of α, η_Md ≈ 1.5 %
    of M_d), so a 1 % error in a channel moves them far more than 1 %."""
    tr, ind = pinned
    delta_alpha = np.ptp(ind["alpha"])
    eta = np.max(np.abs(ind["Md"] - ind["Md0"]))
    assert abs(tr.delta_alpha / delta_alpha - 1) < BOUND, (tr.delta_alpha, delta_alpha)
    assert abs(tr.eta_Md / eta - 1) < BOUND, (tr.eta_Md, eta)
    # η_Md is the deviation of either sign: here the negative one is larger
    dev = ind["Md"] - ind["Md0"]
    assert -dev.min() > 1.2 * dev.max()


def test_kane_accelerations_match_lagrange(pinned):
    """u̇ of tbsjax's vector field (Kane's equations) at the saved states against
    Lagrange's equations of the energies written here; the test's own M_d by Newton–Euler
    agrees with its Lagrange crank equation (a check of this file's mechanics)."""
    from tbsjax.model import vector_field

    tr, ind = pinned
    p, sc = tr.params, tr.scene
    f = np.asarray(jax.jit(jax.vmap(lambda t, y: vector_field(t, y, (p, sc))))(tr.t, tr.states))
    np.testing.assert_array_equal(f[:, :3], tr.states[:, 3:])  # q̇ = u
    for j in (0, 1):  # θ̈2, θ̈3
        err = _rel_error(f[:, 3 + j], ind["u_dot"][:, j])
        assert err < BOUND, f"u̇[{j + 1}]: {err:.2e}"
    # β̈ is zero by symmetry (groups 2 and 3 mirror each other): rounding only
    assert np.abs(f[:, 5] - ind["u_dot"][:, 2]).max() < BOUND * np.abs(ind["u_dot"][:, 1]).max()
    assert _rel_error(ind["Md_lagrange"], ind["Md"]) < 1e-12
