"""The input checks every node applies (ballbot_common.input_check), as pure functions."""
import math

import pytest
from ballbot_msgs.msg import BallbotState, ReferencePoint, ReferenceTrajectory
from ballbot_msgs.srv import ApplyDisturbance
from sensor_msgs.msg import JointState, LaserScan

from ballbot_common.input_check import (JOINT_STATE_MAX, MAX_ELEMENTS, SERVICES, TOPICS, Rules,
                                        check)


def _state(**fields):
    m = BallbotState(**{"mode": "balance", **fields})
    m.header.frame_id = "odom"
    return m


def test_a_valid_state_passes_and_each_bad_field_is_named():
    rules = TOPICS["ballbot_state"]
    assert check(_state(), rules) is None
    assert check(_state(vx=math.nan), rules) == "vx: not finite (nan)"
    assert check(_state(roll=-math.inf), rules) == "roll: not finite (-inf)"
    assert check(_state(x=1e12), rules).startswith("x: 1e+12 is beyond")
    m = _state()
    m.leg_position[2] = math.inf
    assert check(m, rules) == "leg_position[2]: not finite (inf)"
    assert check(_state(mode="flying"), rules).startswith("mode: 'flying' is not one of")
    m = _state()
    m.header.frame_id = "map"
    assert check(m, rules).startswith("header.frame_id: 'map'")


def test_stamps_before_the_clock_and_from_the_future():
    rules = TOPICS["ballbot_state"]
    m = _state()
    m.header.stamp.sec = -1
    assert check(m, rules) == "header.stamp: negative time (-1 s)"
    m.header.stamp.sec = 100
    assert check(m, rules, now_ns=99 * 10**9 + 1) is None            # within max_future
    assert check(m, rules, now_ns=10 * 10**9).startswith("header.stamp: 90.000 s in the future")
    assert check(m, rules, now_ns=0) is None                         # no clock yet: not judged


def test_sequences_durations_and_nested_messages():
    rules = TOPICS["reference_trajectory"]
    ref = ReferenceTrajectory()
    assert check(ref, rules) == "points: 0 elements, at least 1 needed"
    ref.points = [ReferencePoint() for _ in range(3)]
    assert check(ref, rules) is None
    ref.points[1].time_from_start.sec = -2
    assert check(ref, rules) == "points[1].time_from_start: negative duration (-2 s)"
    ref.points[1].time_from_start.sec = 0
    ref.points[2].body_angles[1] = math.nan
    assert check(ref, rules) == "points[2].body_angles[1]: not finite (nan)"
    js = JointState(position=[0.0] * (MAX_ELEMENTS + 1))
    assert check(js, Rules()) == (
        f"position: {MAX_ELEMENTS + 1} elements, at most {MAX_ELEMENTS} accepted")
    js = JointState(position=[0.0] * 100 + [math.nan])                # the vectorised path
    assert check(js, Rules()) == "position[100]: not finite (nan)"
    js = JointState(position=[0.0] * (JOINT_STATE_MAX + 1))           # a joint per entry
    assert check(js, TOPICS["joint_states"]) == (
        f"position: {JOINT_STATE_MAX + 1} elements, at most {JOINT_STATE_MAX} accepted")


def test_a_laser_may_report_infinite_ranges_but_nothing_else_non_finite():
    scan = LaserScan(ranges=[1.0, math.inf, -math.inf] * 200)
    scan.header.frame_id = "laser"
    assert check(scan, TOPICS["scan"]) is None
    scan.angle_increment = math.nan
    assert check(scan, TOPICS["scan"]) == "angle_increment: not finite (nan)"
    scan.angle_increment, scan.range_min = 0.01, -1.0
    assert check(scan, TOPICS["scan"]) == "range_min: negative (-1)"


@pytest.mark.parametrize("field,value,needle", [
    ("force_x", math.nan, "force_x: not finite"), ("duration", -0.1, "duration: negative"),
    ("height", 1e15, "height: 1e+15 is beyond")])
def test_service_requests(field, value, needle):
    req = ApplyDisturbance.Request(force_x=1.0, duration=0.2)
    setattr(req, field, value)
    assert needle in check(req, SERVICES["hw_sim/apply_disturbance"])


def test_rules_without_a_topic_still_refuse_non_finite_values():
    assert check(_state(vy=math.nan), Rules()) == "vy: not finite (nan)"
