"""docs/interfaces.md is what the nodes declare (generated; regenerate after a change)."""
import difflib

from ballbot_bringup import interfaces


def test_interfaces_page_matches_the_nodes():
    expected = interfaces.render()
    actual = interfaces.DOC.read_text()
    if actual != expected:
        diff = "".join(difflib.unified_diff(actual.splitlines(True), expected.splitlines(True),
                                            "docs/interfaces.md", "the nodes", n=1))
        raise AssertionError("docs/interfaces.md is out of date; regenerate it with "
                             "./ballbot exec -- python -m ballbot_bringup.interfaces --write\n"
                             + diff[:6000])


def test_every_topic_and_service_of_the_contract_is_documented():
    text = interfaces.DOC.read_text()
    for name in ("clock", "imu/data", "joint_states", "scan", "ground_truth/odom",
                 "ground_truth/state", "odom", "ballbot_state", "ball_motor_cmd", "cmd_vel",
                 "map", "diagnostics", "/tf", "/tf_static", "robot_description", "initialpose",
                 "localization/pose", "particles", "set_mode", "hw_sim/apply_disturbance",
                 "hw_sim/reset"):
        assert f"`{name}`" in text, name
