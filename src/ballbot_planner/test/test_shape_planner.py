"""The shape trajectory planner (4.2) on the four models (thesis and second-order shape
maps, the residual's node prediction against a fine-grid simulation), and the collocation
baseline."""
import numpy as np
import pytest
from scipy.optimize import minimize, minimize_scalar

from ballbot_dynamics import load_model, shape
from ballbot_planner import weights as wl
from ballbot_planner.collocation import CollocationPlanner
from ballbot_planner.shape_planner import ArmConstraint, PlanningError, ShapePlanner, double_integral
from ballbot_planner.trajectories import AccelerationBoundError, Nonic, sample, straight_line

_PLANNERS = {}


def planner(name):
    if name not in _PLANNERS:
        _PLANNERS[name] = ShapePlanner(load_model(name))
    return _PLANNERS[name]


def line(p, distance=2.0, duration=10.0):
    return straight_line(distance, duration, direction=(1.0,) if p.nx == 1 else (1.0, 0.0))


def test_constant_shape_map_gives_constant_acceleration():
    m = load_model("ballbot_3d")
    a = np.array([0.05, -0.03])  # rad/s^2 of ball angle
    qs = shape.K_qx(m) @ a
    assert np.allclose(shape.gamma_prime(m, qs), a, rtol=1e-3)


MODELS = ["cart_pole", "planar_ballbot", "ballbot_3d", "ballbot_3d_arms"]


def fifty_fifty(p):
    """Table 4.1's arms weights: body 0.5, each arm 0.25 (None: body only)."""
    if p.model.name == "ballbot_3d_arms":
        return wl.from_sets(p.model, {"body": 0.5, "arm_left": 0.25, "arm_right": 0.25})
    return None


@pytest.mark.parametrize("form", ["thesis", "second_order"])
@pytest.mark.parametrize("name", ["cart_pole", "planar_ballbot", "ballbot_3d"])
def test_plan_is_consistent_and_lm_improves(name, form):
    p = planner(name)
    plan = p.plan(line(p), tolerance=0.0, function_tolerance=0.0, shape_map=form)
    assert plan.shape_map == form
    assert plan.sse < plan.sse_initial
    assert plan.iterations >= 1
    # the predicted motion obeys the dynamic constraints (Phi = 0) along the plan
    m = p.model
    N = plan.t.size
    q, qd, qdd = (np.zeros((N, m.n)) for _ in range(3))
    for arr, x, s in ((q, plan.qx, plan.qs), (qd, plan.qxd, plan.qsd), (qdd, plan.qxdd, plan.qsdd)):
        arr[:, m.position_idx], arr[:, m.shape_idx] = x, s
    assert np.max(np.abs(shape.dynamic_constraint(m, q, qd, qdd))) < 1e-8
    # integration: the predicted position's derivative is the predicted velocity
    fd = np.gradient(plan.position, plan.t, axis=0)
    assert np.max(np.abs(fd - plan.velocity)[1:-1]) < 1e-4
    # the planned shape's rate is the derivative of the planned shape
    assert np.max(np.abs(np.gradient(plan.qs, plan.t, axis=0) - plan.qsd)[1:-1]) < 1e-5
    # starts on the desired position, ends near the goal, small shapes
    assert np.allclose(plan.position[0], plan.desired[0], atol=1e-12)
    assert plan.max_error < 0.05
    assert np.max(np.abs(plan.qs)) < 0.1
    if form == "thesis":
        assert np.all(plan.K2 == 0)


@pytest.mark.parametrize("name", MODELS)
def test_second_order_map_reaches_the_tolerance_on_all_models(name):
    """Table 4.1's motion (2 m in 10 s): SSE <= 1e-3 m^2 with the second-order map; the
    thesis map leaves 5e-3 .. 1.5e-2 m^2 on the single-shape-set models."""
    p = planner(name)
    W = fifty_fifty(p)
    so = p.plan(line(p), weights=W)                       # the default map
    assert so.shape_map == "second_order"
    assert so.tolerance_met and so.sse <= 1e-3, so.message
    assert so.max_error < 0.01
    if W is None:
        th = p.plan(line(p), shape_map="thesis")
        assert not th.tolerance_met and th.sse > 4e-3, th.message
        assert so.sse < 0.01 * th.sse
        # it is really the second-order term: the optimised K alone is far worse
        K_only = p.plan(line(p), initial=(so.K, np.zeros_like(so.K)), optimize=False)
        assert K_only.sse > 10 * so.sse


@pytest.mark.parametrize("name", ["cart_pole", "planar_ballbot", "ballbot_3d"])
def test_thesis_residual_is_the_linearised_non_minimum_phase_error(name):
    """q_s = K a leaves the ball-position error P_x E K a(t) (E = D2 + P_x^-1 P_s): the
    thesis map's SSE with K_qx equals that prediction; the second-order map's initial
    guess K2_0 = -K E K removes it, leaving a 4th-order remainder (x16 per doubled
    duration, against x8 for the thesis map's error)."""
    p = planner(name)
    sse = {}
    for T in (20.0, 40.0):
        d = line(p, duration=T)
        th = p.plan(d, optimize=False, shape_map="thesis")
        a = sample(d, p.sample_period).acceleration[th.eval_index] @ p.P_x_inv.T
        predicted = float(np.sum((a @ (p.P_x @ p.E @ p.K0).T) ** 2))
        assert th.sse == pytest.approx(predicted, rel=0.01)
        so = p.plan(d, optimize=False)
        assert np.allclose(so.K2_0, -p.K0 @ p.E @ p.K0)
        sse[T] = (th.sse, so.sse)
    assert sse[20.0][0] / sse[40.0][0] == pytest.approx(8.0, rel=0.05)
    assert sse[20.0][1] / sse[40.0][1] > 13.0
    assert sse[40.0][1] < 0.02 * sse[40.0][0]


def nx_of(p):
    return p.nx


def _reference_positions(p, plan, desired, dt=0.001):
    """Independent fine-grid simulation: the planned shape (from K, K2) at dt, the model's
    Gamma, trapezoidal / piecewise-linear double integration (error O(dt^2))."""
    S = sample(desired, dt)
    Pi = p.P_x_inv
    A = [x @ Pi.T for x in S.derivatives[2:]]
    W = wl.body_only(p.model) if fifty_fifty(p) is None else fifty_fifty(p)
    K, K2 = plan.K, plan.K2
    qs = (A[0] @ K.T + A[2] @ K2.T) @ W.T
    qsd = (A[1] @ K.T + A[3] @ K2.T) @ W.T
    qsdd = (A[2] @ K.T + A[4] @ K2.T) @ W.T
    G = shape.gamma(p.model, qs, qsd, qsdd)
    v, pos = double_integral(G, S.dt)
    qx0 = Pi @ (S.position[0] - p.P_s @ qs[0])
    qxd0 = Pi @ (S.velocity[0] - p.P_s @ qsd[0])
    qx = qx0 + S.t[:, None] * qxd0 + pos
    ball = qx @ p.P_x.T + qs @ p.P_s.T
    return S.t, ball


@pytest.mark.parametrize("form", ["thesis", "second_order"])
@pytest.mark.parametrize("name,duration", [("planar_ballbot", 10.0), ("ballbot_3d", 10.0),
                                           ("ballbot_3d", 3.0), ("ballbot_3d_arms", 10.0)])
def test_fast_path_prediction_equals_a_fine_grid_simulation(name, duration, form):
    """The residual evaluates Gamma only at the integration nodes (0.1 s apart for 10 s)
    and integrates to 4th order; a 1 ms simulation of the model driven by the planned
    shape agrees within 1e-5 m at the evaluation instants (and so does the plan's own
    sample-grid output)."""
    p = planner(name)
    distance = 2.0 if duration >= 10 else 0.3
    d = line(p, distance=distance, duration=duration)
    plan = p.plan(d, weights=fifty_fifty(p), shape_map=form)
    t, ref = _reference_positions(p, plan, d)
    k = np.searchsorted(t, plan.eval_t - 1e-9)
    assert np.allclose(t[k], plan.eval_t, atol=1e-9)
    assert np.max(np.abs(plan.eval_position - ref[k])) < 1e-5
    desired = d.evaluate(plan.eval_t)
    # | |r_plan| - |r_ref| | <= |r_plan - r_ref| <= sqrt(N_e) 1e-5 m
    ref_sse = float(np.sum((ref[k] - desired) ** 2))
    assert abs(np.sqrt(plan.sse) - np.sqrt(ref_sse)) <= np.sqrt(k.size * nx_of(p)) * 1e-5
    assert np.max(np.abs(plan.position[plan.eval_index] - ref[k])) < 1e-5
    if duration < 10:
        assert plan.node_index.size > plan.eval_index.size   # refined integration nodes


def _wave(duration=10.0):
    t = np.linspace(0.0, duration, 501)
    wave = 0.6 * np.sin(2 * np.pi * 0.4 * t) * np.sin(np.pi * t / duration) ** 2
    return ArmConstraint(["arm_left_1"], t, wave[:, None])


def _jacobian_cases(p):
    right = wl.from_sets(p.model, {"arm_right": 1.0})
    left = wl.from_sets(p.model, {"arm_left": 1.0})
    return {
        "fifty_fifty": dict(desired=line(p), weights=fifty_fifty(p)),
        "two_phases": dict(desired=Nonic(10.0, [0.0, 0.0], [0.0, 0.8]),
                           weights=wl.PhaseSchedule([right, left], [5.0], blend_time=0.5)),
        "arm_constraint": dict(desired=Nonic(10.0, [0.0, 0.0], [0.0, 0.0]),
                               arm_constraint=_wave()),
        "acceleration_objective": dict(desired=line(p), weights=fifty_fifty(p),
                                       objective="acceleration", shape_map="thesis"),
    }


@pytest.mark.parametrize("case", ["fifty_fifty", "two_phases", "arm_constraint",
                                  "acceleration_objective"])
def test_residual_jacobian_matches_finite_differences(case):
    """The chain rule (compiled d Gamma / d z times the numpy shape map) is the derivative
    of the residual, for constant and per-phase weights and with an arm constraint."""
    p = planner("ballbot_3d_arms")
    R, theta0 = p.residual(**_jacobian_cases(p)[case])
    plan_like = R.evaluate(theta0, True)
    theta = theta0 * 1.05          # off the initial guess: a generic point
    ev = R.evaluate(theta, True)
    acceleration = R.acceleration is not None

    def residual(th):
        e = R.evaluate(th, False)
        if not acceleration:
            return e.residual.ravel()
        return R._acceleration_residual(R.shape(th), R.gamma.value(R.shape(th)))

    base = residual(theta)
    assert np.allclose(ev.jacobian.T @ base, ev.g) and np.allclose(ev.H, ev.jacobian.T @ ev.jacobian)
    assert plan_like.sse == pytest.approx(R.evaluate(theta0, False).sse, rel=1e-12)
    for i in np.linspace(0, theta.size - 1, 5).astype(int):
        eps = 1e-6 * max(1e-3, abs(theta[i]))
        th = theta.copy()
        th[i] += eps
        fd = (residual(th) - base) / eps
        col = ev.jacobian[:, i]
        assert np.allclose(fd, col, rtol=1e-4, atol=1e-5 * np.max(np.abs(col)))


def test_lm_finds_the_optimal_gain_planar():
    """One K entry (thesis map): LM's optimum equals a brute-force scalar minimisation
    of the SSE; two entries (second-order map): equals a Nelder-Mead minimisation."""
    p = planner("planar_ballbot")
    d = line(p)
    plan = p.plan(d, tolerance=0.0, function_tolerance=0.0, shape_map="thesis")
    k0 = p.K0[0, 0]

    def sse(k):
        return p.plan(d, optimize=False, shape_map="thesis", initial=([[k]], None)).sse

    best = minimize_scalar(sse, bracket=(0.9 * k0, k0, 1.1 * k0), tol=1e-10)
    assert plan.K[0, 0] == pytest.approx(best.x, rel=1e-4)
    assert plan.sse == pytest.approx(best.fun, rel=1e-6)

    so = p.plan(d, tolerance=0.0, function_tolerance=0.0)
    x0 = np.array([so.K0[0, 0], so.K2_0[0, 0]])

    def sse2(x):
        return p.plan(d, optimize=False, initial=([[x[0] * x0[0]]], [[x[1] * x0[1]]])).sse

    nm = minimize(sse2, [1.0, 1.0], method="Nelder-Mead",
                  options={"xatol": 1e-9, "fatol": 1e-14, "maxiter": 2000})
    assert so.sse <= nm.fun * (1 + 1e-6)
    assert so.K[0, 0] == pytest.approx(nm.x[0] * x0[0], rel=1e-3)
    assert so.K2[0, 0] == pytest.approx(nm.x[1] * x0[1], rel=1e-3)


def test_3d_diagonal_motion_is_symmetric():
    p = planner("ballbot_3d")
    d = Nonic(10.0, [0.0, 0.0], [1.0, 1.0])
    plan = p.plan(d, tolerance=0.0)
    # nearly symmetric (I_xx differs from I_yy by 1 %, and roll follows pitch in R)
    assert np.allclose(plan.position[:, 0], plan.position[:, 1], atol=1e-3)
    # leaning towards +x is +pitch (phi_y), towards +y is -roll (phi_x)
    k = np.argmax(plan.desired[:, 0] > 0.1)
    assert plan.qs[k, 1] > 0 and plan.qs[k, 0] < 0


def test_arms_blend_reaches_tolerance_and_bounds_are_errors():
    p = planner("ballbot_3d_arms")
    W = wl.from_sets(p.model, {"body": 0.5, "arm_left": 0.25, "arm_right": 0.25})
    plan = p.plan(line(p), weights=W)
    assert plan.tolerance_met and plan.sse <= 1e-3 < plan.sse_initial
    assert np.max(np.abs(plan.qs[:, :4])) > 0.1   # the arms move
    arms_only = wl.from_sets(p.model, {"arm_left": 0.5, "arm_right": 0.5})
    with pytest.raises(AccelerationBoundError, match="acceleration_bound_arm") as err:
        p.plan(straight_line(2.0, 8.0), weights=arms_only)
    assert err.value.peak == pytest.approx(0.5 * 0.1874 * (10 / 8) ** 2, rel=1e-2)
    with pytest.raises(AccelerationBoundError, match="acceleration_bound_body.*2 m/s"):
        planner("planar_ballbot").plan(straight_line(2.0, 2.0, direction=(1.0,)))


def test_lateral_pure_arm_motion_with_two_phases():
    p = planner("ballbot_3d_arms")
    right = wl.from_sets(p.model, {"arm_right": 1.0})
    left = wl.from_sets(p.model, {"arm_left": 1.0})
    sched = wl.PhaseSchedule([right, left], [5.0], blend_time=0.5)
    plan = p.plan(Nonic(10.0, [0.0, 0.0], [0.0, 0.8]), weights=sched)
    names = plan.shape_names
    i_left, i_right = names.index("arm_left_2"), names.index("arm_right_2")
    early, late = plan.t < 4.7, plan.t > 5.3
    assert np.max(np.abs(plan.qs[early, i_left])) < 1e-12 < np.max(np.abs(plan.qs[early, i_right]))
    assert np.max(np.abs(plan.qs[late, i_right])) < 1e-12 < np.max(np.abs(plan.qs[late, i_left]))
    assert np.max(np.abs(np.diff(plan.qs, axis=0))) < 0.02      # continuous shape (no jump)
    assert abs(plan.position[-1, 1] - 0.8) < 0.05
    with pytest.raises(wl.WeightError, match="trim point"):
        p.plan(Nonic(10.0, [0.0, 0.0], [0.0, 0.8]), weights=wl.PhaseSchedule([right, left], [3.0]))


def test_arm_constraint_is_compensated_by_the_body():
    """Waving with the left arm while staying in place: the body cancels its effect."""
    p = planner("ballbot_3d_arms")
    t = np.linspace(0.0, 10.0, 501)
    wave = 0.6 * np.sin(2 * np.pi * 0.4 * t) * np.sin(np.pi * t / 10) ** 2
    c = ArmConstraint(["arm_left_1"], t, wave[:, None])
    stay = Nonic(10.0, [0.0, 0.0], [0.0, 0.0])
    planned = p.plan(stay, arm_constraint=c)
    assert np.allclose(planned.qs[:, planned.shape_names.index("arm_left_1")],
                       np.interp(planned.t, t, wave), atol=1e-9)
    assert np.max(np.abs(planned.position)) < 0.04        # thesis 4.3: within 0.04 m
    assert np.max(np.abs(planned.qs[:, -1])) > 1e-3  # the body (pitch) leans to compensate
    # without the body the arm alone would drive the ball much further
    qs = np.zeros_like(planned.qs)
    col = planned.shape_names.index("arm_left_1")
    tp = planned.t
    qs[:, col] = np.interp(tp, t, wave)
    qsd, qsdd = np.zeros_like(qs), np.zeros_like(qs)
    qsd[:, col] = np.gradient(qs[:, col], tp)
    qsdd[:, col] = np.gradient(qsd[:, col], tp)
    r = p.model.params["r"]
    _, drift = double_integral(shape.gamma(p.model, qs, qsd, qsdd), tp[1] - tp[0])
    assert np.max(np.abs(r * drift)) > 5 * np.max(np.abs(planned.position))
    with pytest.raises(PlanningError, match="unactuated"):
        p.plan(stay, arm_constraint=ArmConstraint(["phi_x"], t, wave[:, None]))
    with pytest.raises(PlanningError, match="cover"):
        p.plan(stay, arm_constraint=ArmConstraint(["arm_left_1"], t[:100], wave[:100, None]))


def test_collocation_baseline_reaches_tolerance_cart_pole():
    m = load_model("cart_pole")
    col = CollocationPlanner(m, 10.0, intervals=100)
    res = col.solve(straight_line(2.0, 10.0, direction=(1.0,)))
    assert res.success and res.sse <= 1e-3
    assert res.constraint_violation < 1e-5
    assert res.t.size == 101 and res.q.shape == (101, 2)
    p = planner("cart_pole")
    plan = p.plan(line(p))
    # the same evaluation instants: shape planner's SSE grid equals the collocation nodes
    assert np.allclose(plan.t[plan.eval_index], res.t)


def test_planner_and_service_defaults_come_from_the_yaml(monkeypatch):
    """No default is written in Python: a changed configuration reaches the library planner,
    its bounds and the service config."""
    from ballbot_planner import planning_service, shape_planner

    config = shape_planner.planner_config()
    changed = dict(config, default_sample_period=0.02, sse_period=0.2, sse_tolerance=5e-4,
                   max_iterations=7, function_tolerance=1e-7, shape_map="thesis",
                   integration_intervals=40, acceleration_bound_body=1.5,
                   acceleration_bound_arm=0.05, switch_acceleration_tolerance=0.001)
    monkeypatch.setattr(shape_planner, "planner_config", lambda: dict(changed))
    monkeypatch.setattr(planning_service, "planner_config", lambda: dict(changed))
    p = ShapePlanner(load_model("cart_pole"))
    assert (p.sample_period, p.sse_period, p.tolerance, p.max_iterations, p.function_tolerance,
            p.shape_map, p.integration_intervals) == (0.02, 0.2, 5e-4, 7, 1e-7, "thesis", 40)
    assert (p.bounds.body, p.bounds.arm, p.bounds.switch) == (1.5, 0.05, 0.001)
    service = planning_service.ServiceConfig.from_values()
    assert service.default_sample_period == 0.02 and service.shape_map == "thesis"
    assert service.integration_intervals == 40
    # the service's planner takes every planning parameter from its config
    sp = planning_service.PlanningService().planner("cart_pole", 0.02)
    assert (sp.tolerance, sp.integration_intervals, sp.bounds.arm) == (5e-4, 40, 0.05)
    assert CollocationPlanner(load_model("cart_pole"), 1.0, intervals=10).tolerance == 5e-4


def test_without_a_compiler_the_plan_is_the_same():
    """native=False evaluates Gamma in CasADi's virtual machine: slower, identical plan."""
    p = planner("planar_ballbot")
    vm = ShapePlanner(p.model, native=False)
    assert p.gamma.native and not vm.gamma.native
    d = line(p, duration=7.31)
    a, b = p.plan(d), vm.plan(d)
    assert b.sse == pytest.approx(a.sse, rel=1e-9) and np.allclose(b.K2, a.K2, rtol=1e-9)
    assert np.allclose(b.position, a.position, atol=1e-12)
