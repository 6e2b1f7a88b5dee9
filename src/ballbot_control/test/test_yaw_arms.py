"""Yaw controller on the yaw axis, arm controller with balancing on the arms model."""
import math

import numpy as np
import pytest

from ballbot_dynamics import load_model, load_params
from ballbot_control.parts import node_values
from ballbot_dynamics.config import build
from ballbot_control.arms import ArmController, ArmGains, JointTrajectorySampler
from ballbot_control.yaw import YawController, YawGains
from ballbot_control.outer_loop import ArmCompensation
from plant import Plant, make_cascade


def test_full_turn_with_saturated_rate():
    izz = load_params("ballbot")["I_zz"]
    g = YawGains.from_bandwidths(izz, 20.0, 2.0, 0.1, 1.0, 10.0)
    ctrl = YawController(g)
    psi, rate, dt = 0.0, 0.0, 0.005
    rates, cmds = [], []
    for _ in range(int(10 / dt)):
        tau = ctrl.step(psi, rate, 2 * math.pi, dt)
        friction = 0.2 * rate + 0.1 * math.tanh(rate / 0.01)     # hw_sim's bearing (assumed)
        rate += (tau - friction) / izz * dt
        psi += rate * dt
        rates.append(rate)
        cmds.append(ctrl.rate_cmd)
    assert psi == pytest.approx(2 * math.pi, abs=math.radians(0.5))
    assert max(cmds) == pytest.approx(1.0)                          # rate command saturated
    assert max(rates) < 1.15


def test_sampler_hermite_and_start_point():
    s = JointTrajectorySampler(["arm_left_1"], [1.0, 2.0], [[1.0], [0.0]], start=np.zeros(4))
    q, qd, qdd = s.sample(0.0)
    assert q[0] == 0.0
    q, qd, _ = s.sample(1.0)
    assert q[0] == pytest.approx(1.0)
    q, _, _ = s.sample(5.0)
    assert q[0] == pytest.approx(0.0) and q[1] == 0.0
    with pytest.raises(ValueError):
        JointTrajectorySampler(["elbow"], [1.0], [[0.0]])


def _min_jerk(t, T):
    s = np.clip(t / T, 0, 1)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def test_arm_motion_tracked_while_balancing():
    """0 -> 90 deg forward and back in 2 s on both arms: within 2 deg, ball within 5 cm."""
    dt = 0.005
    plant = Plant("ballbot_3d_arms", dt=dt)
    _, bal, outer = make_cascade("ballbot_3d_arms", dt=dt)
    outer.keep_station([0.0, 0.0])
    arms = ArmController(load_model("ballbot_3d_arms"), build(ArmGains, node_values("arm_controller")))
    comp = ArmCompensation(load_model("ballbot_3d_arms"))
    times = np.arange(0, 2.0001, 0.02)
    qdes = np.where(times <= 1.0, _min_jerk(times, 1.0), 1 - _min_jerk(times - 1.0, 1.0)) * math.pi / 2
    sampler = JointTrajectorySampler(["arm_left_1", "arm_right_1"], times,
                                     np.stack([qdes, qdes], 1), start=np.zeros(4))
    err, dist = [], []
    for k in range(int(5.0 / dt)):
        t = k * dt
        cmd = outer.step(t, plant.position, plant.velocity, dt, comp.lean(plant.x[2:6]))
        i = bal.step(plant.body(), cmd, dt)
        q_d, qd_d, qdd_d = sampler.sample(t)
        tau = arms.step(plant.x[:8], plant.x[8:], q_d, qd_d, qdd_d, dt)
        plant.step(i, other_u=tau)
        err.append(np.abs(plant.x[[2, 4]] - sampler.sample(t + dt)[0][[0, 2]]).max())
        dist.append(np.hypot(*plant.position))
    assert np.degrees(max(err)) < 2.0
    assert max(dist) < 0.05
    assert max(dist) > 0.001          # the arms did disturb the balance


def test_arm_compensation_cancels_the_static_arm_effect():
    model = load_model("ballbot_3d_arms")
    comp = ArmCompensation(model)
    lean = comp.lean([math.pi / 2, 0.0, math.pi / 2, 0.0])     # both arms forward
    assert lean[0] < -0.005                                      # the body leans back
    assert abs(lean[1]) < 1e-9
    qs = np.array([math.pi / 2, 0, math.pi / 2, 0, -lean[1], lean[0]])
    assert np.allclose(np.asarray(model.f_gamma_prime(qs)).ravel(), 0.0, atol=1e-9)
