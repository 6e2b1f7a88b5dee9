"""The generated URDF (ballbot_dynamics.description) and the URDF kinematic tree."""
import math

import numpy as np
import pytest

from ballbot_dynamics import load_params
from ballbot_dynamics.description import (ARM_JOINT_NAMES, JOINT_NAMES, robot_geometry, urdf)
from ballbot_dynamics.transforms import rot_x, rot_y
from ballbot_dynamics.urdf_kinematics import KinematicTree, UrdfError


@pytest.fixture(scope="module", params=["ballbot_3d", "ballbot_3d_arms"])
def described(request):
    geometry = robot_geometry(request.param)
    return geometry, KinematicTree(urdf(request.param, geometry))


def test_tree_rooted_at_base_link_with_the_joint_state_names(described):
    geometry, tree = described
    assert tree.root == "base_link"
    expected = set(JOINT_NAMES) | (set(ARM_JOINT_NAMES) if geometry.has_arms else set())
    assert {j.name for j in tree.moving_joints} == expected
    assert {"imu_link", "laser"} <= set(tree.links)
    assert tree.unpublished_joints == []


def test_sensor_mounts_are_the_hardware_numbers(described):
    geometry, tree = described
    r = load_params(geometry.model)["r"]
    laser = tree.link_pose("laser", {})
    np.testing.assert_allclose(laser.translation, (geometry.laser_forward, 0.0,
                                                   geometry.laser_height - r), atol=1e-12)
    np.testing.assert_allclose(tree.link_pose("imu_link", {}).translation, (0, 0, geometry.imu_height))


def test_hoofs_move_along_the_splayed_screws(described):
    """Hoof i at a_i + s d_i, d_i = (sin b cos a_i, sin b sin a_i, -cos b) (down and out)."""
    geometry, tree = described
    legs = geometry.legs
    for i in range(3):
        s = 0.13
        a = np.array(legs.attach(i))
        alpha, beta = legs.azimuths[i], legs.splay
        d = np.array([math.sin(beta) * math.cos(alpha), math.sin(beta) * math.sin(alpha), -math.cos(beta)])
        hoof = tree.link_pose(f"leg_{i + 1}_hoof", {f"leg_{i + 1}": s}).translation
        np.testing.assert_allclose(hoof, a + s * d, atol=1e-12)
        joint = tree.joints[f"leg_{i + 1}"]
        assert (joint.lower, joint.upper) == (0.0, legs.max_length)


def test_ball_joints_roll_the_ball_like_the_model(described):
    """theta_x turns the ball about +y (its top moves to +x), theta_y about -x (to +y),
    and the yaw joint turns the drive unit back by psi."""
    _, tree = described
    r = load_params("ballbot_3d")["r"]
    th = 0.3
    top_x = tree.link_pose("ball", {"ball_x": th}).apply([0, 0, r])
    np.testing.assert_allclose(top_x, (r * math.sin(th), 0, r * math.cos(th)), atol=1e-12)
    top_y = tree.link_pose("ball", {"ball_y": th}).apply([0, 0, r])
    np.testing.assert_allclose(top_y, (0, r * math.sin(th), r * math.cos(th)), atol=1e-12)
    drive = tree.link_pose("drive_unit", {"yaw": 0.4})
    assert drive.yaw == pytest.approx(-0.4)


def test_arm_ends_where_the_model_puts_the_end_mass():
    geometry = robot_geometry("ballbot_3d_arms")
    tree = KinematicTree(urdf("ballbot_3d_arms", geometry))
    p = geometry.params
    for side, sign in (("left", 1.0), ("right", -1.0)):
        a1, a2 = 0.7, -0.2
        hand = tree.link_pose(f"arm_{side}_hand", {f"arm_{side}_1": a1, f"arm_{side}_2": a2})
        shoulder = np.array([0.0, sign * p["d_y"], p["d_z"]])
        A = rot_y(-a1) @ rot_x(a2)               # the model's arm frame (ballbot_3d_arms)
        np.testing.assert_allclose(hand.translation, shoulder + A @ [0, 0, -p["l_a"]], atol=1e-12)
    forward = tree.link_pose("arm_left_hand", {"arm_left_1": math.pi / 2}).translation
    assert forward[0] == pytest.approx(p["l_a"]) and forward[2] == pytest.approx(p["d_z"])


def test_masses_are_the_model_parameters(described):
    import xml.etree.ElementTree as ET
    geometry, _ = described
    p = geometry.params
    root = ET.fromstring(urdf(geometry.model, geometry))
    total = sum(float(m.get("value")) for m in root.iter("mass"))
    expected = p["m_b"] + p["m_w"] + (2 * p["m_a"] if geometry.has_arms else 0.0)
    assert total == pytest.approx(expected)


def test_unknown_model_is_refused():
    with pytest.raises(ValueError, match="no robot description"):
        robot_geometry("cart_pole")


@pytest.mark.parametrize("text, match", [
    ("<robot><link name='a'/>", "not valid XML"),
    ("<robot><link name='a'/><link name='b'/></robot>", "exactly one root"),
    ("<robot><link name='a'/><joint name='j' type='fixed'><parent link='a'/>"
     "<child link='z'/></joint></robot>", "unknown link"),
    ("<robot><link name='a'/><link name='b'/><joint name='j' type='fixed'><parent link='a'/>"
     "<child link='b'/><origin xyz='0 nan 0'/></joint></robot>", "finite"),
    ("<robot><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/>"
     "<child link='b'/></joint></robot>", "needs <limit>"),
    ("<robot><link name='a'/><link name='b'/><link name='c'/>"
     "<joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint>"
     "<joint name='k' type='fixed'><parent link='c'/><child link='b'/></joint></robot>", "two parent"),
])
def test_malformed_urdf_is_refused(text, match):
    with pytest.raises(UrdfError, match=match):
        KinematicTree(text)
