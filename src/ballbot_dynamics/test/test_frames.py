"""Rigid transforms and the ballbot's REP-105/120 frame chain (ballbot_dynamics.frames)."""
import math

import numpy as np
import pytest

from ballbot_dynamics.frames import (base_frames, body_tilt, lean_in_heading_frame, map_to_odom,
                                     planar_pose)
from ballbot_dynamics.transforms import (Transform, quat_from_rpy, quat_slerp, quat_to_matrix,
                                         rot_x, rot_y, rot_z, rpy_from_quat, yaw_from_quat)

RNG = np.random.default_rng(3)


def random_transform():
    return Transform(RNG.normal(size=3), quat_from_rpy(*RNG.uniform(-3, 3, size=3)))


def test_rpy_quaternion_is_fixed_axis_zyx():
    for _ in range(20):
        r, p, y = RNG.uniform(-1.4, 1.4, size=3)
        np.testing.assert_allclose(quat_to_matrix(quat_from_rpy(r, p, y)),
                                   rot_z(y) @ rot_y(p) @ rot_x(r), atol=1e-12)
        np.testing.assert_allclose(rpy_from_quat(quat_from_rpy(r, p, y)), (r, p, y), atol=1e-12)


def test_composition_inverse_and_matrices_agree():
    for _ in range(20):
        a, b = random_transform(), random_transform()
        np.testing.assert_allclose((a * b).matrix, a.matrix @ b.matrix, atol=1e-12)
        assert (a * a.inverse()).close_to(Transform(), 1e-12, 1e-7)
        pts = RNG.normal(size=(5, 3))
        np.testing.assert_allclose(a.apply(b.apply(pts)), (a * b).apply(pts), atol=1e-12)


def test_slerp_halves_the_angle_on_the_short_arc():
    a = quat_from_rpy(0, 0, 3.0)
    b = quat_from_rpy(0, 0, -3.0)            # 0.28 rad apart across +-pi
    mid = quat_slerp(a, b, 0.5)
    assert abs(abs(yaw_from_quat(mid)) - math.pi) < 1e-9
    assert Transform.planar(0, 0, 1.0).interpolate(Transform.planar(2, 0, 2.0), 0.25).close_to(
        Transform.planar(0.5, 0, 1.25), 1e-12, 1e-9)


def test_transform_refuses_non_finite_or_zero_rotation():
    with pytest.raises(ValueError):
        Transform((math.nan, 0, 0))
    with pytest.raises(ValueError):
        Transform(rotation=(0, 0, 0, 0))
    with pytest.raises(ValueError):
        body_tilt(0.0, math.inf, 0.0, 0.1)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, 4.0])
def test_footprint_then_tilt_is_the_body_orientation(yaw):
    """odom -> base_footprint -> base_link gives the model's body rotation
    Ry(pitch) Rx(roll) Rz(yaw) at the ball centre, whatever the heading."""
    roll, pitch, r = 0.05, -0.08, 0.106
    footprint, tilt = base_frames(1.0, -2.0, yaw, roll, pitch, r)
    body = footprint * tilt
    np.testing.assert_allclose(body.rotation_matrix, rot_y(pitch) @ rot_x(roll) @ rot_z(yaw), atol=1e-12)
    np.testing.assert_allclose(body.translation, (1.0, -2.0, r), atol=1e-12)
    # base_footprint keeps only the heading; the tilt lives in base_link
    assert footprint.rotation_matrix[2, 2] == pytest.approx(1.0)
    assert planar_pose(footprint) == pytest.approx((1.0, -2.0, math.atan2(math.sin(yaw), math.cos(yaw))))
    axis = tilt.rotation_matrix[:, 2]
    assert math.acos(axis[2]) == pytest.approx(math.acos(math.cos(roll) * math.cos(pitch)), abs=1e-12)


def test_drive_frame_lean_is_rotated_into_the_heading_frame():
    """A lean towards the drive unit's +x seen by a body facing +y is a lean to the
    body's right (-y): a positive roll, no pitch."""
    lean = 0.1
    roll_h, pitch_h = lean_in_heading_frame(0.0, lean, math.pi / 2)
    assert roll_h == pytest.approx(lean, abs=1e-12) and pitch_h == pytest.approx(0.0, abs=1e-12)
    # facing the drive's +x the lean is unchanged
    assert lean_in_heading_frame(0.03, 0.1, 0.0) == pytest.approx((0.03, 0.1), abs=1e-12)
    # a positive pitch tips the top of the body towards the heading's +x
    top = body_tilt(0.0, lean, 0.0, 0.0).apply([0.0, 0.0, 1.0])
    assert top[0] == pytest.approx(math.sin(lean))


def test_map_to_odom_chains_to_the_map_pose():
    pose_map, pose_odom = (2.0, 1.0, 0.5), (0.3, -0.4, -1.2)
    m2o = map_to_odom(pose_map, pose_odom)
    chained = m2o * Transform.planar(*pose_odom)
    assert chained.close_to(Transform.planar(*pose_map), 1e-12, 1e-9)
    assert m2o.translation[2] == 0.0
