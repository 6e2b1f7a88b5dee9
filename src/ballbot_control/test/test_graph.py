"""Whole loop through processes: hw_sim (lockstep, noise on) + the control nodes."""
import math

import pytest
from ballbot_msgs.msg import BallbotState
from rclpy.qos import QoSProfile, ReliabilityPolicy

pytestmark = [pytest.mark.graph, pytest.mark.slow]

CONTROLLERS = ("state_estimator", "balance_controller", "outer_loop", "yaw_controller",
               "leg_controller")


def test_balances_in_lockstep_through_the_graph(graph, ros):
    for exe in CONTROLLERS:
        graph.start("ballbot_control", exe, params={"use_sim_time": True})
    graph.start("ballbot_hw_sim", "hw_sim", params={
        "lockstep": True, "initial.legs_down": False, "initial.x": 0.0, "initial.y": 0.0,
        "initial.pitch": 0.02, "seed": 3})
    obs = ros.node("observer")
    truth = []
    obs.create_subscription(BallbotState, "ground_truth/state", truth.append,
                            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def sim_time():
        return truth[-1].header.stamp.sec + truth[-1].header.stamp.nanosec * 1e-9 if truth else 0.0

    def check():
        graph.check_alive()
        return sim_time() >= 4.0

    ros.wait_for(check, 150.0, "4 simulated seconds")
    late = [m for m in truth if m.header.stamp.sec >= 3]
    assert late, "no samples after 3 s"
    assert all(m.mode != "fallen" for m in truth)
    # started leaning 1.1 deg: upright and in place after the transient
    assert max(math.degrees(math.hypot(m.roll, m.pitch)) for m in late) < 0.2
    # the recovery from the initial lean carries the ball out and back: by 3 s it is
    # within 8 cm and at 4 s within 5 cm of where it started (station keeping)
    assert max(math.hypot(m.x, m.y) for m in late) < 0.08
    assert math.hypot(late[-1].x, late[-1].y) < 0.05
