"""The transform buffer, and the frame chain against the simulator's own kinematics."""
import math

import numpy as np
import pytest

from ballbot_dynamics.description import robot_geometry
from ballbot_dynamics.frames import body_tilt, footprint_in_odom
from ballbot_dynamics.transforms import Transform, quat_to_matrix
from ballbot_localization.tf_buffer import (ConnectivityError, ExtrapolationError, TransformBuffer)

S = 1_000_000_000


def robot_buffer():
    buf = TransformBuffer()
    buf.set("map", "odom", 0, Transform.planar(1.0, 2.0, math.pi / 2))
    buf.set("map", "odom", 10 * S, Transform.planar(1.0, 2.0, math.pi / 2))
    buf.set("odom", "base_footprint", 1 * S, Transform.planar(0.0, 0.0, 0.0))
    buf.set("odom", "base_footprint", 2 * S, Transform.planar(1.0, 0.0, 0.2))
    buf.set("base_footprint", "base_link", 1 * S, body_tilt(0.0, 0.1, 0.0, 0.1))
    buf.set("base_footprint", "base_link", 2 * S, body_tilt(0.0, 0.1, 0.0, 0.1))
    buf.set("base_link", "laser", 0, Transform((0.2, 0.0, 0.6)), static=True)
    return buf


def test_chain_through_the_common_ancestor():
    buf = robot_buffer()
    t = buf.lookup("map", "laser", 2 * S)
    expected = (Transform.planar(1.0, 2.0, math.pi / 2) * Transform.planar(1.0, 0.0, 0.2)
                * body_tilt(0.0, 0.1, 0.0, 0.1) * Transform((0.2, 0.0, 0.6)))
    assert t.close_to(expected, 1e-12, 1e-9)
    # the other way round, and between two leaves
    assert buf.lookup("laser", "map", 2 * S).close_to(expected.inverse(), 1e-12, 1e-9)
    fp_laser = buf.lookup("base_footprint", "laser", 2 * S)
    assert fp_laser.translation[0] == pytest.approx(0.2 * math.cos(0.1) + 0.6 * math.sin(0.1))
    assert buf.path_to_root("laser") == ["laser", "base_link", "base_footprint", "odom", "map"]


def test_interpolates_between_samples_and_refuses_to_extrapolate():
    buf = robot_buffer()
    mid = buf.lookup("odom", "base_footprint", int(1.5 * S))
    assert mid.translation[0] == pytest.approx(0.5) and mid.yaw == pytest.approx(0.1)
    with pytest.raises(ExtrapolationError):
        buf.lookup("odom", "base_footprint", 3 * S)
    assert buf.lookup("odom", "base_footprint", 3 * S, max_extrapolation_ns=S).translation[0] == 1.0
    assert buf.lookup("odom", "base_footprint").yaw == pytest.approx(0.2)       # newest
    assert not buf.can_transform("map", "nowhere", 2 * S)
    with pytest.raises(ConnectivityError):
        buf.lookup("map", "nowhere", 2 * S)


def test_time_going_back_restarts_a_series():
    buf = TransformBuffer(cache_s=5.0)
    buf.set("odom", "base_footprint", 100 * S, Transform.planar(5.0, 0, 0))
    buf.set("odom", "base_footprint", 1 * S, Transform.planar(1.0, 0, 0))     # a restart
    assert buf.lookup("odom", "base_footprint", 1 * S).translation[0] == 1.0
    assert buf.latest_stamp("base_footprint") == 1 * S


def test_frames_put_the_laser_and_imu_where_the_simulator_has_them():
    """map -> base_footprint -> base_link -> laser from the true state is the laser
    position the simulator ray-casts from, and base_link's orientation is the IMU's
    (R_wb = Rz(yaw0) Ry(pitch) Rx(roll) Rz(psi)), at a reset heading and a lean."""
    from ballbot_hw_sim.sensors import rot_z
    from ballbot_hw_sim.simulator import Simulator, default_config

    sim = Simulator(default_config({"imu.orientation_noise": 0.0, "imu.gyro_noise": 0.0,
                                    "imu.accel_noise": 0.0}), load_grid=False)
    sim.reset(1.2, 0.7, 0.9, roll=0.06, pitch=-0.09, legs_down=False)
    sim.X[sim.plant.i_psi] = 0.5            # the body turned on the drive unit
    kin = sim.kinematics()
    truth = sim.ground_truth(kin)
    geometry = robot_geometry("ballbot_3d")
    footprint = footprint_in_odom(truth["x"], truth["y"], truth["heading"])
    base_link = footprint * body_tilt(truth["roll"], truth["pitch"], truth["psi"], geometry.ball_radius)
    laser = base_link * Transform(geometry.laser_in_base_link)
    c, s = math.cos(sim.yaw0), math.sin(sim.yaw0)
    lx, ly, lz = kin["laser"]
    expected = (sim.x0 + c * lx - s * ly, sim.y0 + s * lx + c * ly, lz + geometry.ball_radius)
    np.testing.assert_allclose(laser.translation, expected, atol=1e-9)
    R_wb = rot_z(sim.yaw0) @ kin["R_db"]
    np.testing.assert_allclose(base_link.rotation_matrix, R_wb, atol=1e-9)
    assert base_link.translation[2] == pytest.approx(geometry.ball_radius)
    assert quat_to_matrix(footprint.rotation)[2, 2] == pytest.approx(1.0)
