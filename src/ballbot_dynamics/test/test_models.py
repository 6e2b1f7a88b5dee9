"""Model correctness: SPD mass matrix, consistency of the numeric and symbolic paths,
linearization, closed forms and reductions between models."""
import casadi as ca
import numpy as np

from ballbot_dynamics import load_model, load_params
from ballbot_dynamics.models import ballbot_3d_arms


def random_state(model, rng, spread=0.5):
    return (rng.uniform(-spread, spread, model.n), rng.uniform(-1.0, 1.0, model.n),
            rng.uniform(-5.0, 5.0, model.m))


def test_dimensions(model):
    expected = {"cart_pole": (2, 1), "planar_ballbot": (2, 1), "ballbot_3d": (4, 2),
                "ballbot_3d_arms": (8, 6)}[model.name]
    assert (model.n, model.m) == expected == model.B.shape
    assert len(model.q_names) == model.n
    assert np.array_equal(model.B[model.actuated_idx], np.eye(model.m))
    assert not model.B[model.unactuated_idx].any()


def test_mass_matrix_spd(model, rng):
    for _ in range(30):
        q = rng.uniform(-1.2, 1.2, model.n)
        M = model.mass_matrix(q)
        assert np.allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 1e-6


def test_forward_dynamics_satisfies_equations(model, rng):
    for friction in (False, True):
        for _ in range(10):
            q, qd, u = random_state(model, rng)
            qdd = model.forward_dynamics(q, qd, u, friction=friction)
            lhs = model.mass_matrix(q) @ qdd + model.bias(q, qd)
            if friction:
                lhs = lhs + model.friction(qd)
            assert np.allclose(lhs, model.B @ u, atol=1e-9)
    q, qd, u = random_state(model, rng)
    assert np.allclose(model.bias(q, qd), model.coriolis(q, qd) + model.gravity(q), atol=1e-12)


def test_friction_on_ball_coordinates_only(model):
    qd = np.linspace(-1.0, 1.0, model.n) + 0.05
    D = model.friction(qd)
    other = np.setdiff1d(np.arange(model.n), model.friction_idx)
    assert not D[other].any()
    Dc, Dv = model.params["D_c"], model.params["D_v"]
    assert np.allclose(D[model.friction_idx],
                       Dc * np.sign(qd[model.friction_idx]) + Dv * qd[model.friction_idx])


def test_coriolis_matrix_skew(model, rng):
    q, qd, _ = random_state(model, rng)
    C = model.coriolis_matrix(q, qd)
    assert np.allclose(C @ qd, model.coriolis(q, qd), atol=1e-10)
    eps = 1e-6
    Mdot = (model.mass_matrix(q + eps * qd) - model.mass_matrix(q - eps * qd)) / (2 * eps)
    S = Mdot - 2 * C
    assert np.allclose(S, -S.T, atol=1e-6)


def test_linearization_matches_finite_differences(model, rng):
    for q0, qd0, u0 in [(np.zeros(model.n), np.zeros(model.n), np.zeros(model.m)),
                        random_state(model, rng, 0.3)]:
        A, B = model.linearize(q0, qd0, u0)
        n, h = model.n, 1e-6
        x0 = np.concatenate([q0, qd0])

        def f(x, u):
            return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], u)])

        A_fd = np.column_stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h)
                                for e in np.eye(2 * n)])
        B_fd = np.column_stack([(f(x0, u0 + h * e) - f(x0, u0 - h * e)) / (2 * h)
                                for e in np.eye(model.m)])
        assert np.allclose(A, A_fd, rtol=1e-5, atol=1e-5)
        assert np.allclose(B, B_fd, rtol=1e-5, atol=1e-6)


def test_batch_and_symbolic_paths_agree(model, rng):
    N = 1000
    Q = rng.uniform(-0.5, 0.5, (N, model.n))
    QD = rng.uniform(-1, 1, (N, model.n))
    U = rng.uniform(-5, 5, (N, model.m))
    for friction in (False, True):
        batch = model.forward_dynamics_batch(Q, QD, U, friction=friction)
        assert batch.shape == (N, model.n)
        for k in (0, 17, 4095 % N, N - 1):
            assert np.allclose(batch[k], model.forward_dynamics(Q[k], QD[k], U[k], friction=friction),
                               atol=1e-12)
    q, qd, u = (ca.MX.sym("q", model.n), ca.MX.sym("qd", model.n), ca.MX.sym("u", model.m))
    f = ca.Function("f", [q, qd, u], [model.symbolic_forward_dynamics(q, qd, u)])
    assert np.allclose(np.asarray(f(Q[3], QD[3], U[3])).ravel(),
                       model.forward_dynamics(Q[3], QD[3], U[3]), atol=1e-12)
    qs = ca.SX.sym("q", model.n)
    expr = model.symbolic_forward_dynamics(qs, ca.SX.zeros(model.n), ca.SX.zeros(model.m))
    assert isinstance(expr, ca.SX) and ca.jacobian(expr, qs).shape == (model.n, model.n)


def test_rk4_step(model, rng):
    from scipy.integrate import solve_ivp
    dt, n = 1e-3, model.n
    for friction in (False, True):
        step = model.rk4_step_function(dt, friction=friction)
        assert step is model.rk4_step_function(dt, friction=friction)
        q, qd, u = random_state(model, rng, 0.2)
        x = np.concatenate([q, qd])
        x1 = np.asarray(step(x, u)).ravel()
        assert x1.shape == (2 * n,)

        def f(xx):
            return np.concatenate([xx[n:], model.forward_dynamics(xx[:n], xx[n:], u, friction=friction)])

        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        assert np.allclose(x1, x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), atol=1e-12)
        if not friction:
            ref = solve_ivp(lambda _t, xx: f(xx), (0, dt), x, rtol=1e-12, atol=1e-12).y[:, -1]
            assert np.allclose(x1, ref, atol=1e-9)


def test_planar_ballbot_closed_form(rng):
    model = load_model("planar_ballbot")
    p = model.params
    g1 = p["I_w"] + (p["m_b"] + p["m_w"]) * p["r"] ** 2
    g2 = p["m_b"] * p["l"] * p["r"]
    for _ in range(10):
        q, qd = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
        c, s = np.cos(q[1]), np.sin(q[1])
        M = np.array([[g1, g1 + g2 * c], [g1 + g2 * c, g1 + 2 * g2 * c + p["m_b"] * p["l"] ** 2 + p["I_yy"]]])
        Cqd = np.array([-g2 * s * qd[1] ** 2, -g2 * s * qd[1] ** 2])
        G = np.array([0.0, -p["m_b"] * p["g"] * p["l"] * s])
        assert np.allclose(model.mass_matrix(q), M, atol=1e-12)
        assert np.allclose(model.coriolis(q, qd), Cqd, atol=1e-12)
        assert np.allclose(model.gravity(q), G, atol=1e-12)
        assert np.allclose(model.position(q), [p["r"] * (q[0] + q[1])])


def test_3d_unactuated_rows_match_thesis_structure(rng):
    """Eqs. 3.8/3.9 (inertia and gravity parts), with I'zz in M_44 (see docstring)."""
    model = load_model("ballbot_3d")
    p = model.params
    g1 = p["I_w"] + (p["m_b"] + p["m_w"]) * p["r"] ** 2
    g2 = p["m_b"] * p["l"] * p["r"]
    g3 = p["m_b"] * p["l"] ** 2 + p["I_yy"] - p["I_zz"]
    mgl = p["m_b"] * p["g"] * p["l"]
    for _ in range(10):
        q = rng.uniform(-0.8, 0.8, 4)
        Sx, Cx, Sy, Cy = np.sin(q[2]), np.cos(q[2]), np.sin(q[3]), np.cos(q[3])
        M = model.mass_matrix(q)
        # OCR eq. 3.3 prints I'yy in M_44; at phi_x = 0 that would count I'yy twice
        # (g3 already holds it), contradicting the planar model: I'zz is the consistent term.
        row_x = [-g2 * Sx * Sy, -(g1 + g2 * Cx), p["I_xx"] + g1 + p["m_b"] * p["l"] ** 2 + 2 * g2 * Cx,
                 -g2 * Sx * Sy]
        row_y = [g1 + g2 * Cx * Cy, -g2 * Sx * Sy, -g2 * Sx * Sy,
                 p["I_zz"] + g1 + g3 * Cx ** 2 + 2 * g2 * Cx * Cy]
        # which of the OCR's "-g2 S S" entries survive is checked by the derivation;
        # compare the entries the restatement fixes unambiguously:
        assert np.allclose(M[2, [1, 2]], [row_x[1], row_x[2]], atol=1e-10)
        assert np.allclose(M[3, [0, 3]], [row_y[0], row_y[3]], atol=1e-10)
        assert np.isclose(M[2, 3], M[3, 2])
        G = model.gravity(q)
        assert np.allclose(G, [0, 0, -mgl * Sx * Cy, -mgl * Cx * Sy], atol=1e-10)
        x, y = model.position(q)
        assert np.isclose(x, p["r"] * (q[0] + q[3])) and np.isclose(y, p["r"] * (q[1] - q[2]))


def test_3d_pitch_plane_equals_planar(rng):
    m3, m2 = load_model("ballbot_3d"), load_model("planar_ballbot")
    for _ in range(10):
        th, ph = rng.uniform(-1, 1, 2)
        thd, phd = rng.uniform(-2, 2, 2)
        tau = rng.uniform(-10, 10)
        q3, qd3 = np.array([th, 0, 0, ph]), np.array([thd, 0, 0, phd])
        qdd3 = m3.forward_dynamics(q3, qd3, [tau, 0.0])
        qdd2 = m2.forward_dynamics([th, ph], [thd, phd], [tau])
        assert np.allclose(qdd3[[0, 3]], qdd2, atol=1e-10)
        assert np.allclose(qdd3[[1, 2]], 0.0, atol=1e-10)
        M3 = m3.mass_matrix(q3)
        assert np.allclose(M3[np.ix_([0, 3], [0, 3])], m2.mass_matrix([th, ph]), atol=1e-12)
        E3, E2 = m3.energy(q3, qd3), m2.energy([th, ph], [thd, phd])
        assert np.allclose(E3, E2, atol=1e-10)
    # the roll plane is the same system (ball angle theta_y, lean -phi_x)
    qdd = m3.forward_dynamics([0, 0.1, -0.2, 0], [0, 0.3, -0.5, 0], [0, 2.0])
    qdd2 = m2.forward_dynamics([0.1, 0.2], [0.3, 0.5], [2.0])
    p = m3.params
    if np.isclose(p["I_xx"], p["I_yy"]):
        assert np.allclose(qdd[[1, 2]], [qdd2[0], -qdd2[1]])


def test_arms_with_zero_arm_mass_equal_3d(rng):
    p = load_params("ballbot_arms")
    p.update(m_a=0.0, I_a_xx=0.0, I_a_yy=0.0, I_a_zz=0.0)  # builder bypasses m_a > 0 validation
    arms = ballbot_3d_arms.build(p)
    body = load_model("ballbot_3d", {k: p[k] for k in ("m_b", "l", "I_xx", "I_yy", "I_zz")})
    core = [0, 1, 6, 7]
    for _ in range(10):
        q8, qd8 = rng.uniform(-1, 1, 8), rng.uniform(-2, 2, 8)
        q4, qd4 = q8[core], qd8[core]
        M8 = arms.mass_matrix(q8)
        assert np.allclose(M8[np.ix_(core, core)], body.mass_matrix(q4), atol=1e-10)
        assert np.allclose(M8[2:6], 0.0, atol=1e-12)  # massless arms couple to nothing
        assert np.allclose(arms.bias(q8, qd8)[core], body.bias(q4, qd4), atol=1e-10)
        assert np.allclose(arms.energy(q8, qd8), body.energy(q4, qd4), atol=1e-10)


def test_arm_geometry():
    model = load_model("ballbot_3d_arms")
    p = model.params
    # at the origin, V = body + two arm masses at d_z - l_a above the ball centre
    T, V = model.energy(np.zeros(8), np.zeros(8))
    assert T == 0.0
    assert np.isclose(V, p["g"] * (p["m_b"] * p["l"] + 2 * p["m_a"] * (p["d_z"] - p["l_a"])))
    # left arm forward at +90 deg raises its mass by l_a and moves the CoM to +x:
    q = np.zeros(8)
    q[2] = np.pi / 2
    _, V1 = model.energy(q, np.zeros(8))
    assert np.isclose(V1 - V, p["m_a"] * p["g"] * p["l_a"])
    assert model.gravity(q)[7] < 0  # torque on pitch: the arm mass pulls the body forward
    q = np.zeros(8)
    q[3] = 0.3  # joint 2 swings the mass toward +y: a roll torque
    G = model.gravity(q)
    assert np.isclose(G[6], p["m_a"] * p["g"] * p["l_a"] * np.sin(0.3))


def test_rk4_step_numeric(model, rng):
    q, qd, u = random_state(model, rng, 0.2)
    x = np.concatenate([q, qd])
    step = model.rk4_step_function(2e-3)
    assert np.allclose(model.rk4_step(x, u, 2e-3), np.asarray(step(x, u)).ravel(), atol=1e-14)


def test_mass_moment_is_the_potential_and_its_centre_of_mass(rng):
    """g times the z of sum m_i p_i is V (so its Jacobian gives G, and the Jacobian
    applied to any uniform gravity vector is that field's generalized force); over the
    total mass it is the centre of mass: above the ball centre upright."""
    for name in ("ballbot_3d", "ballbot_3d_arms"):
        model = load_model(name)
        p = model.params
        q = model.q_sym
        J = ca.jacobian(model.f_mass_moment(q), q)
        G = ca.Function("g_from_moment", [q], [p["g"] * J[2, :].T])
        total = p["m_w"] + p["m_b"] + (2 * p["m_a"] if "m_a" in p else 0.0)
        for _ in range(5):
            qv = rng.uniform(-0.4, 0.4, model.n)
            np.testing.assert_allclose(np.asarray(G(qv)).ravel(), model.gravity(qv), atol=1e-9)
        com = np.asarray(model.f_mass_moment(np.zeros(model.n))).ravel() / total
        assert abs(com[0]) < 1e-12 and abs(com[1]) < 1e-9 and com[2] > 0.5
    assert load_model("planar_ballbot").f_mass_moment is None
