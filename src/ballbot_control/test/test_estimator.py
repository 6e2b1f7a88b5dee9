import math

import numpy as np
import pytest

from ballbot_control.estimator import StateEstimator, lean_from_imu


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def lean(px, py):
    cx, sx, cy, sy = math.cos(px), math.sin(px), math.cos(py), math.sin(py)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return Ry @ Rx


def quat(R):
    w = math.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    if w > 1e-6:
        return ((R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w)
    raise ValueError


@pytest.mark.parametrize("psi", [0.0, 0.7, 2.5, -3.0, 7.0])
def test_imu_lean_is_rotated_into_the_drive_frame(psi):
    """R_wb = Rz(yaw0) Ry(phi_y) Rx(phi_x) Rz(psi): the estimate is the drive-frame lean."""
    yaw0, px, py = 0.4, 0.05, -0.08
    R = rot_z(yaw0) @ lean(px, py) @ rot_z(psi)
    # body angular velocity for lean rates (a, b) and yaw-joint rate r, body frame
    a, b, r = 0.1, -0.2, 0.5
    w_lean = lean(px, py).T @ (np.array([a * math.cos(py), b, -a * math.sin(py)]))
    w_body = rot_z(psi).T @ w_lean + np.array([0, 0, r])
    got = lean_from_imu(quat(R), w_body, psi)
    assert got[0] == pytest.approx(px, abs=1e-9)
    assert got[1] == pytest.approx(py, abs=1e-9)
    assert got[2] == pytest.approx(a, abs=1e-9)
    assert got[3] == pytest.approx(b, abs=1e-9)
    assert got[4] == pytest.approx(r, abs=1e-9)


def test_ball_position_and_velocity_from_encoders_and_lean():
    r = 0.106
    est = StateEstimator(r)
    R = lean(0.0, 0.0)
    est.update(0, quat(R), (0, 0, 0), {"ball_x": (1.0, None), "ball_y": (-2.0, None), "yaw": (0.3, None)})
    px, py = 0.02, 0.03
    s = est.update(5_000_000, quat(lean(px, py) @ rot_z(0.3)), (0, 0, 0),
                   {"ball_x": (1.5, 2.0), "ball_y": (-2.0, 0.0), "yaw": (0.3, 0.0)})
    # x = r (theta_x + phi_y), y = r (theta_y - phi_x), relative to the first sample
    assert s.x == pytest.approx(r * (0.5 + py))
    assert s.y == pytest.approx(r * (0.0 - px))
    assert s.vx == pytest.approx(r * 2.0)
    assert s.yaw == pytest.approx(0.3)
    assert s.pitch == pytest.approx(py) and s.roll == pytest.approx(px)


def test_finite_difference_rates_and_reset_on_time_going_back():
    est = StateEstimator(0.1)
    q = (0, 0, 0, 1)
    est.update(0, q, (0, 0, 0), {"ball_x": (0.0, None)})
    s = est.update(10_000_000, q, (0, 0, 0), {"ball_x": (0.01, None)})
    assert s.theta_x_rate == pytest.approx(1.0)
    s = est.update(5_000_000, q, (0, 0, 0), {"ball_x": (3.0, None)})   # reset
    assert s.x == pytest.approx(0.0) and s.theta_x_rate == 0.0


def _joints(th_x, th_y=0.0, psi=0.0):
    return {"ball_x": (th_x, None), "ball_y": (th_y, None), "yaw": (psi, None)}


def test_reset_marker_re_anchors_odom_at_exactly_its_tick_once():
    """hoof_contacts.reset_stamp (the reset marker): the update of the marked tick restarts odom at the new pose;
    later ticks carrying the same marker track from there; a future or absent marker
    changes nothing."""
    r, P = 0.1, 5_000_000
    est = StateEstimator(r, velocity_filter_tau=0.02)
    q = (0, 0, 0, 1)
    for k in range(10):                                   # rolling +x at 1 rad/s
        s = est.update(k * P, q, (0, 0, 0), _joints(0.005 * k), reset_ns=0)
    assert s.x == pytest.approx(r * 0.045) and s.vx > 0
    # the marker of a reset at tick 12 is not due at tick 10 and 11
    s = est.update(10 * P, q, (0, 0, 0), _joints(0.05), reset_ns=12 * P)
    s = est.update(11 * P, q, (0, 0, 0), _joints(0.055), reset_ns=12 * P)
    assert s.x == pytest.approx(r * 0.055)
    # tick 12: teleported (encoders anywhere, robot at rest): odom restarts here
    s = est.update(12 * P, q, (0, 0, 0), _joints(7.0, -3.0, 0.0), reset_ns=12 * P)
    assert (s.x, s.y, s.vx, s.vy) == (0.0, 0.0, 0.0, 0.0)
    s = est.update(13 * P, q, (0, 0, 0), _joints(7.01, -3.0), reset_ns=12 * P)
    assert s.x == pytest.approx(r * 0.01) and s.y == pytest.approx(0.0)   # applied once
    s = est.update(14 * P, q, (0, 0, 0), _joints(7.02, -3.0), reset_ns=None)
    assert s.x == pytest.approx(r * 0.02)


def test_a_late_reset_marker_applies_at_the_first_tick_that_carries_it():
    est = StateEstimator(0.1)
    q = (0, 0, 0, 1)
    est.update(0, q, (0, 0, 0), _joints(0.0), reset_ns=0)
    est.update(5, q, (0, 0, 0), _joints(1.0), reset_ns=0)   # its marker came late (stale)
    s = est.update(10, q, (0, 0, 0), _joints(1.5), reset_ns=5)
    assert s.x == 0.0
    s = est.update(15, q, (0, 0, 0), _joints(1.6), reset_ns=5)
    assert s.x == pytest.approx(0.01)
    # time going back (a restarted simulator) forgets the applied reset stamps
    s = est.update(0, q, (0, 0, 0), _joints(4.0), reset_ns=0)
    s = est.update(5, q, (0, 0, 0), _joints(4.1), reset_ns=5)
    assert s.x == 0.0
