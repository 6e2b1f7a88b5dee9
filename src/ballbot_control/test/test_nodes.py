"""In-process node tests (ros fixture): stamps, safe states, set_mode refusals."""
import math
import time

import pytest
from ballbot_msgs.msg import BallbotState, BallMotorCommand, BodyAngleCommand, LegCommand
from ballbot_msgs.srv import SetMode
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from ballbot_common.qos import CONTROL as CONTROL_QOS, LATCHED as LATCHED_QOS
from ballbot_common.stamps import to_stamp as ns_to_stamp
from ballbot_control.nodes.balance_controller import BalanceControllerNode
from ballbot_control.nodes.leg_controller import LegControllerNode
from ballbot_control.nodes.outer_loop import OuterLoopNode
from ballbot_control.nodes.state_estimator import StateEstimatorNode


def _collector(node, msg_type, topic, qos=CONTROL_QOS):
    got = []
    node.create_subscription(msg_type, topic, got.append, qos)
    return got


def _state(k_ns, mode="balance", **fields):
    m = BallbotState()
    m.header.stamp = ns_to_stamp(k_ns)
    m.mode = mode
    for key, v in fields.items():
        setattr(m, key, v)
    return m


def test_balance_controller_answers_with_the_stamp_and_the_right_sign(ros):
    ros.add(BalanceControllerNode(context=ros.context))
    helper = ros.node("helper")
    got = _collector(helper, BallMotorCommand, "ball_motor_cmd")
    pub = helper.create_publisher(BallbotState, "ballbot_state", CONTROL_QOS)
    ros.wait_for(lambda: pub.get_subscription_count() > 0, 10, "subscriber")
    k = 1_234_000_000
    pub.publish(_state(k, pitch=0.01))                 # leaning toward +x
    ros.wait_for(lambda: any(m.header.stamp.sec == 1 and m.header.stamp.nanosec == 234_000_000
                             for m in got), 10, "stamped command")
    cmd = [m for m in got if m.header.stamp.nanosec == 234_000_000][0]
    assert cmd.currents[0] > 0 and cmd.currents[1] > 0      # drive the ball under the body (+x)
    assert abs(cmd.currents[2]) < abs(cmd.currents[0])
    assert max(abs(c) for c in cmd.currents) <= 20.0
    pub.publish(_state(k + 5_000_000, mode="rest", pitch=0.01))
    ros.wait_for(lambda: any(m.header.stamp.nanosec == 239_000_000 for m in got), 10, "rest command")
    rest = [m for m in got if m.header.stamp.nanosec == 239_000_000][0]
    assert list(rest.currents) == [0.0] * 4
    pub.publish(_state(k + 10_000_000, mode="watchdog", pitch=0.01))
    ros.wait_for(lambda: any(m.header.stamp.nanosec == 244_000_000 for m in got), 10, "watchdog")
    assert list(got[-1].currents) == [0.0] * 4


def test_balance_controller_pairs_the_outer_command(ros):
    ros.add(BalanceControllerNode(context=ros.context))
    helper = ros.node("helper")
    got = _collector(helper, BallMotorCommand, "ball_motor_cmd")
    pub = helper.create_publisher(BallbotState, "ballbot_state", CONTROL_QOS)
    cmd_pub = helper.create_publisher(BodyAngleCommand, "body_angle_cmd", CONTROL_QOS)
    ros.wait_for(lambda: pub.get_subscription_count() > 0 and cmd_pub.get_subscription_count() > 0, 10)
    period = 5_000_000
    c = BodyAngleCommand()
    c.header.stamp = ns_to_stamp(10 * period)
    c.pitch = 0.02                                     # desired lean +x; state upright
    cmd_pub.publish(c)
    pub.publish(_state(11 * period))
    mine = lambda: [m for m in got if m.header.stamp.sec == 0 and m.header.stamp.nanosec == 11 * period]
    ros.wait_for(lambda: mine(), 10, "command")
    # upright body, desired lean toward +x: first push the ball back (-x) to tip the body
    assert mine()[0].currents[0] < 0


def test_estimator_stamps_and_goes_watchdog_without_imu(ros):
    ros.add(StateEstimatorNode(context=ros.context))
    helper = ros.node("helper")
    got = _collector(helper, BallbotState, "ballbot_state")
    js_pub = helper.create_publisher(JointState, "joint_states", CONTROL_QOS)
    imu_pub = helper.create_publisher(Imu, "imu/data", CONTROL_QOS)
    mode_pub = helper.create_publisher(String, "mode", LATCHED_QOS)
    ros.wait_for(lambda: js_pub.get_subscription_count() > 0 and imu_pub.get_subscription_count() > 0, 10)
    mode_pub.publish(String(data="balance"))
    period = 5_000_000
    for k in range(1, 4):
        imu = Imu()
        imu.header.stamp = ns_to_stamp(k * period)
        imu.orientation.y = math.sin(0.01 / 2)
        imu.orientation.w = math.cos(0.01 / 2)
        imu_pub.publish(imu)
        if k == 1:
            time.sleep(0.2)      # two topics have no order: odom anchors on the lean of tick 1
        js = JointState()
        js.header.stamp = ns_to_stamp(k * period)
        js.name = ["ball_x", "ball_y", "yaw"]
        js.position = [0.1 * k, 0.0, 0.0]
        js_pub.publish(js)
        ros.wait_for(lambda: any(m.header.stamp.nanosec == k * period for m in got), 10, f"state {k}")
    s = got[-1]
    assert s.pitch == pytest.approx(0.01, abs=1e-9) and s.mode == "balance"
    assert s.x == pytest.approx(0.106 * 0.2, abs=1e-9)
    for k in range(4, 12):                             # IMU gone
        js = JointState()
        js.header.stamp = ns_to_stamp(k * period)
        js.name = ["ball_x", "ball_y", "yaw"]
        js.position = [0.3, 0.0, 0.0]
        js_pub.publish(js)
        ros.wait_for(lambda: any(m.header.stamp.nanosec == k * period for m in got), 10, f"state {k}")
    assert got[-1].mode == "watchdog"


def test_outer_loop_answers_each_state(ros):
    ros.add(OuterLoopNode(context=ros.context))
    helper = ros.node("helper")
    got = _collector(helper, BodyAngleCommand, "body_angle_cmd")
    pub = helper.create_publisher(BallbotState, "ballbot_state", CONTROL_QOS)
    ros.wait_for(lambda: pub.get_subscription_count() > 0, 10)
    pub.publish(_state(5_000_000, mode="balance", x=0.0))
    pub.publish(_state(10_000_000, mode="balance", x=0.1))      # pushed to +x
    ros.wait_for(lambda: len(got) >= 2, 10, "commands")
    assert got[-1].header.stamp.nanosec == 10_000_000
    assert got[-1].pitch < 0                                    # lean back toward the station
    assert math.hypot(got[-1].roll, got[-1].pitch) <= 0.12 + 1e-12


def test_set_mode_refusals_and_accepts(ros):
    ros.add(LegControllerNode(context=ros.context))
    helper = ros.node("helper")
    legs = _collector(helper, LegCommand, "leg_cmd")
    modes = _collector(helper, String, "mode", LATCHED_QOS)
    pub = helper.create_publisher(BallbotState, "ballbot_state", CONTROL_QOS)
    cli = helper.create_client(SetMode, "set_mode")
    assert cli.wait_for_service(timeout_sec=10)
    ros.wait_for(lambda: pub.get_subscription_count() > 0, 10)

    def call(mode):
        fut = cli.call_async(SetMode.Request(mode=mode))
        ros.wait_for(fut.done, 10, "set_mode answer")
        return fut.result()

    # balancing on the ball (no hoof down), moving fast
    pub.publish(_state(5_000_000, mode="", vx=0.5))
    ros.wait_for(lambda: legs and modes and modes[-1].data == "balance", 10, "auto balance")
    r = call("rest")
    assert not r.success and "too fast" in r.message
    r = call("dance")
    assert not r.success and "mode: 'dance' is not one of" in r.message   # the input check
    assert call("velocity").success
    ros.wait_for(lambda: modes[-1].data == "velocity", 10, "mode velocity")
    pub.publish(_state(10_000_000, mode="velocity", vx=0.01))
    ros.wait_for(lambda: len(legs) >= 2, 10)
    r = call("rest")
    assert r.success, r.message
    ros.wait_for(lambda: modes[-1].data == "sitting_down", 10, "sitting down")
    # fallen: balance refused with the reason
    pub.publish(_state(15_000_000, mode="fallen"))
    ros.wait_for(lambda: len(legs) >= 3, 10)
    r = call("balance")
    assert not r.success and "fallen" in r.message


def test_a_watchdog_trip_latches_the_mode(ros):
    """hw_sim's watchdog: the leg controller latches 'watchdog' (published once) and
    refuses to stand up, whatever the status does next (issue: no flapping)."""
    ros.add(LegControllerNode(context=ros.context))
    helper = ros.node("helper")
    modes = _collector(helper, String, "mode", LATCHED_QOS)
    legs = _collector(helper, LegCommand, "leg_cmd")
    pub = helper.create_publisher(BallbotState, "ballbot_state", CONTROL_QOS)
    status = helper.create_publisher(String, "hw_sim/status", LATCHED_QOS)
    ros.wait_for(lambda: pub.get_subscription_count() > 0 and status.get_subscription_count() > 0, 10)
    period = 5_000_000
    pub.publish(_state(period, mode=""))
    ros.wait_for(lambda: modes and modes[-1].data == "balance", 10, "auto balance")
    status.publish(String(data="watchdog"))
    for k in range(2, 30):
        if k == 10:
            status.publish(String(data="ok"))          # motors answering again, hoofs up
        pub.publish(_state(k * period, mode="watchdog" if k < 10 else ""))
        ros.wait_for(lambda: len(legs) >= k, 10, f"leg_cmd {k}")
    assert [m.data for m in modes] == ["balance", "watchdog"]
    assert max(legs[-1].velocity) > 0                  # the legs go down
