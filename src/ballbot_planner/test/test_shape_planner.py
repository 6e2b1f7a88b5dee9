"""The shape trajectory planner (4.2) on the four models, and the collocation baseline."""
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from ballbot_dynamics import load_model, shape
from ballbot_planner import weights as wl
from ballbot_planner.collocation import CollocationPlanner
from ballbot_planner.shape_planner import ArmConstraint, PlanningError, ShapePlanner, double_integral
from ballbot_planner.trajectories import AccelerationBoundError, Nonic, straight_line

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


@pytest.mark.parametrize("name", ["cart_pole", "planar_ballbot", "ballbot_3d"])
def test_plan_is_consistent_and_lm_improves(name):
    p = planner(name)
    plan = p.plan(line(p), tolerance=0.0, function_tolerance=0.0)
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
    # starts on the desired position, ends near the goal, small shapes
    assert np.allclose(plan.position[0], plan.desired[0], atol=1e-12)
    assert plan.max_error < 0.05
    assert np.max(np.abs(plan.qs)) < 0.1


def test_lm_finds_the_optimal_gain_planar():
    """One K entry: LM's optimum equals a brute-force scalar minimisation of the SSE."""
    p = planner("planar_ballbot")
    d = line(p)
    plan = p.plan(d, tolerance=0.0, function_tolerance=0.0)
    k0 = p.K0[0, 0]

    def sse(k):
        return _sse_with_k(p, d, k)

    best = minimize_scalar(sse, bracket=(0.9 * k0, k0, 1.1 * k0), tol=1e-10)
    assert plan.K[0, 0] == pytest.approx(best.x, rel=1e-4)
    assert plan.sse == pytest.approx(best.fun, rel=1e-6)


def _sse_with_k(p, d, k):
    saved = p.K0.copy()
    try:
        p.K0 = np.array([[k]])
        return p.plan(d, optimize=False).sse
    finally:
        p.K0 = saved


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
