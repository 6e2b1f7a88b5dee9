"""Shape-accelerated structure: properties (a)-(i), Gamma, K_qs, K_qx, physical numbers."""
import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

from ballbot_dynamics import Model, load_model, shape
from ballbot_dynamics.properties import check_shape_accelerated


def test_all_models_pass(model):
    report = check_shape_accelerated(model)
    assert report.ok, str(report)
    assert set(report.results) == set("abcdefghi")


def lateral_pendulum_cart():
    """A cart whose pendulum swings across the direction of travel: M_sux = 0."""
    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    m_c, m_p, l, g = 1.0, 0.1, 0.5, 9.8
    bob = ca.vertcat(q[0], l * ca.sin(q[1]), l * ca.cos(q[1]))
    v = ca.jtimes(bob, q, qd)
    T = 0.5 * m_c * qd[0] ** 2 + 0.5 * m_p * ca.dot(v, v)
    V = m_p * g * bob[2]
    return Model("broken_cart", ["x", "phi"], q, qd, T, V, actuated_idx=[0], position_idx=[0],
                 shape_sets=[[1]], friction_idx=[0], params={"D_c": 0.0, "D_v": 0.0})


def test_checker_rejects_singular_coupling():
    report = check_shape_accelerated(lateral_pendulum_cart())
    assert not report.ok
    assert not report["g"].passed and not report["e"].passed and not report["i"].passed
    assert report["a"].passed and report["c"].passed and report["h"].passed
    assert "FAIL" in str(report)


def test_checker_rejects_bad_shape_sets():
    m = load_model("ballbot_3d")
    broken = Model("bad_sets", m.q_names, m.q_sym, m.qd_sym, m.T_expr, m.V_expr,
                   actuated_idx=[0, 1], position_idx=[0, 1], shape_sets=[[2], [3]],
                   friction_idx=[0, 1], params=dict(m.params))
    report = check_shape_accelerated(broken)
    assert not report.ok and not report["b"].passed


def test_gamma_agrees_with_forward_dynamics(model, rng):
    """Along any motion, q_x'' = Gamma(q_s, q_s', q_s'') and Phi = 0 (eqs. 4.9, 4.32)."""
    xi, si = model.position_idx, model.shape_idx
    Q = rng.uniform(-0.4, 0.4, (20, model.n))
    QD = rng.uniform(-1, 1, (20, model.n))
    U = rng.uniform(-5, 5, (20, model.m))
    QDD = model.forward_dynamics_batch(Q, QD, U)
    G = shape.gamma(model, Q[:, si], QD[:, si], QDD[:, si])
    assert np.allclose(G, QDD[:, xi], atol=1e-9)
    assert np.allclose(shape.dynamic_constraint(model, Q, QD, QDD), 0.0, atol=1e-9)
    g1 = shape.gamma(model, Q[0, si], QD[0, si], QDD[0, si])
    assert g1.shape == (len(xi),) and np.allclose(g1, G[0])
    # the mapped CasADi Function and its Jacobian
    N = 20
    fmap = shape.gamma_map(model, N)
    out = np.asarray(fmap(Q[:, si].T, QD[:, si].T, QDD[:, si].T)).T
    assert np.allclose(out, G, atol=1e-9)
    d_qs, d_qsd, d_qsdd = model.f_gamma_jacobian(Q[0, si], QD[0, si], QDD[0, si])
    h = 1e-6
    e = np.zeros(len(si))
    e[0] = h
    fd = (shape.gamma(model, Q[0, si], QD[0, si], QDD[0, si] + e)
          - shape.gamma(model, Q[0, si], QD[0, si], QDD[0, si] - e)) / (2 * h)
    assert np.allclose(np.asarray(d_qsdd)[:, 0], fd, atol=1e-6)


def test_gamma_prime_and_k_qs(model):
    K = shape.K_qs(model)
    ns = len(model.shape_idx)
    assert K.shape == (len(model.position_idx), ns)
    h = 1e-6
    fd = np.column_stack([(shape.gamma_prime(model, h * e) - shape.gamma_prime(model, -h * e)) / (2 * h)
                          for e in np.eye(ns)])
    assert np.allclose(K, fd, rtol=1e-6, atol=1e-8)
    Kx = shape.K_qx(model)
    # each shape set alone reproduces the commanded acceleration to first order
    cols = {int(i): k for k, i in enumerate(model.shape_idx)}
    for s in model.shape_sets:
        pos = [cols[int(i)] for i in s]
        assert np.allclose(K[:, pos] @ Kx[pos], np.eye(len(model.position_idx)), atol=1e-10)


def test_planar_ballbot_unstable_eigenvalue():
    A, _ = load_model("planar_ballbot").linearize()
    lam = np.linalg.eigvals(A)
    assert abs(lam.real.max() - 4.95) < 0.01
    A3, _ = load_model("ballbot_3d").linearize()
    assert abs(np.linalg.eigvals(A3).real.max() - 4.955) < 0.01


@pytest.mark.parametrize("accel, lean_deg", [(2.0, 13.4), (1.0, 6.8)])
def test_constant_acceleration_lean(accel, lean_deg):
    model = load_model("planar_ballbot")
    r = model.params["r"]
    target = accel / r  # ball-angle acceleration: the centre accelerates r theta''
    phi = brentq(lambda p: shape.gamma_prime(model, [p])[0] - target, 0.0, 0.6)
    assert abs(np.degrees(phi) - lean_deg) < 0.1
    linear = shape.shape_for_acceleration(model, [target])[0]  # q_s = K_qx q_x'' (4.23)
    assert abs(np.degrees(linear) - lean_deg) < 0.3
    # the 3D model leans in pitch for x and in roll (negative) for y
    m3 = load_model("ballbot_3d")
    qs = shape.shape_for_acceleration(m3, [target, 0.0])
    assert np.isclose(qs[1], linear) and abs(qs[0]) < 1e-12
    qs = shape.shape_for_acceleration(m3, [0.0, target])
    assert np.isclose(qs[0], -linear)


def test_arms_decoupled_inverse():
    model = load_model("ballbot_3d_arms")
    Kx = shape.K_qx(model)
    assert Kx.shape == (6, 2)
    # pure arm motion: both arms forward for +x; same-sign joint 2 for +y
    W_arms = shape.weight_matrix(model, {1: 0.5, 2: 0.5})
    qs = shape.shape_for_acceleration(model, [0.1, 0.0], {1: 0.5, 2: 0.5})
    assert qs[0] > 0 and qs[2] > 0 and np.allclose(qs[4:], 0)
    K = shape.K_qs(model)
    assert np.allclose(K @ W_arms @ Kx, np.eye(2))  # blocks summing to I reproduce q_x''
    W_blend = shape.weight_matrix(model, {0: 0.5, 1: 0.25, 2: 0.25})
    assert np.allclose(K @ W_blend @ Kx, np.eye(2))
    # the pure body weight leans the body as in ballbot_3d
    qs = shape.shape_for_acceleration(model, [1.0, 0.0])
    assert np.allclose(qs[:4], 0) and qs[5] > 0
    # arm-only accelerations, Table A.1. Both arms straight forward: the body rows at
    # rest give r * 2 m_a g l_a / (beta + m_b l r + 2 m_a d_z r) (planar free-body check)
    p = model.params
    q = np.zeros(6)
    q[[0, 2]] = np.pi / 2
    beta = p["I_w"] + (p["m_w"] + p["m_b"] + 2 * p["m_a"]) * p["r"] ** 2
    expected = p["r"] * 2 * p["m_a"] * p["g"] * p["l_a"] / (beta + p["m_b"] * p["l"] * p["r"]
                                                            + 2 * p["m_a"] * p["d_z"] * p["r"])
    assert np.isclose(p["r"] * shape.gamma_prime(model, q)[0], expected, rtol=1e-9)
    # thesis 4.2.6: about 0.082 m/s^2 at the arm-angle bound (OCR: "?5 deg"; 35 deg here)
    q[[0, 2]] = np.radians(35.0)
    assert 0.075 < p["r"] * shape.gamma_prime(model, q)[0] < 0.095
