"""State estimation core: IMU + encoders -> ball position/velocity, body lean, yaw (ROS-free).

* Body lean (thesis 3.2.3): the IMU is fixed to the body, so its roll/pitch are in the
  body's heading frame and are rotated by the yaw encoder psi into the drive-unit frame:
  with the IMU orientation R_wb = Rz(yaw0) Ry(phi_y) Rx(phi_x) Rz(psi), the ZYX roll and
  pitch of R_wb Rz(-psi) are the model's phi_x, phi_y (exact, not small-angle).
* Lean rates: the gyro rates (body frame) rotated by psi (see ``lean_from_imu``).
* Ball (thesis 3.3.1): x = r (theta_x + phi_y), y = r (theta_y - phi_x) in the drive-unit
  (= odom) frame, relative to the value at the first sample (odom starts at the drive
  unit's pose), velocities from the encoder rates (the JointState velocity when given,
  else a finite difference, then an optional first-order low-pass).
* Yaw: the body's heading in odom is psi (continuous, not wrapped, so multi-turn
  commands are meaningful); its rate from the gyros (or the yaw joint's rate).
* Re-anchoring (``reset_ns`` of ``update``, from hw_sim's ``hoof_contacts.reset_stamp``): the
  stamp of the first tick after the latest simulator reset. The update of that tick
  (or, if its marker came late, of the first tick that sees it) starts from scratch,
  as at start-up: odom's origin moves to the drive unit's new pose, the rate filters
  restart. Each reset stamp is applied once; time going back forgets them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .pid import LowPass

__all__ = ["lean_from_imu", "EstimatedState", "StateEstimator"]


def lean_from_imu(quat_xyzw, gyro_body, psi: float):
    """(phi_x, phi_y, phi_x', phi_y', psi') in the drive-unit frame from the IMU and psi.

    The IMU orientation is R_wb = Rz(yaw0) Ry(phi_y) Rx(phi_x) Rz(psi), so the ZYX roll
    and pitch of R_wb Rz(-psi) are the drive-unit lean. The gyros read
    w_b = Rz(psi)^T (phi_x', cos(phi_x) phi_y', -sin(phi_x) phi_y') + psi' e_z, hence the
    lean rates from Rz(psi) (w_bx, w_by), and psi' = w_bz + sin(phi_x) phi_y'.
    (Only the third row of R_wb is needed; it is computed with scalars, every period.)
    """
    x, y, z, w = (float(v) for v in quat_xyzw)
    n = x * x + y * y + z * z + w * w
    if n < 1e-24:
        x, y, z, w, n = 0.0, 0.0, 0.0, 1.0, 1.0
    k = 2.0 / n
    r20, r21, r22 = k * (x * z - y * w), k * (y * z + x * w), 1.0 - k * (x * x + y * y)
    c, s = math.cos(psi), math.sin(psi)
    # third row of R_wb Rz(-psi): [r20 c - r21 s, r20 s + r21 c, r22]
    d20, d21 = r20 * c - r21 * s, r20 * s + r21 * c
    phi_y = math.asin(max(-1.0, min(1.0, -d20)))
    phi_x = math.atan2(d21, r22)
    wx, wy, wz = (float(v) for v in gyro_body)
    a = c * wx - s * wy
    b = s * wx + c * wy
    cx = math.cos(phi_x)
    phi_y_rate = b / cx if abs(cx) > 1e-6 else 0.0
    return phi_x, phi_y, a, phi_y_rate, wz + math.sin(phi_x) * phi_y_rate


@dataclass
class EstimatedState:
    stamp_ns: int = 0
    x: float = 0.0
    y: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    yaw: float = 0.0
    yaw_rate: float = 0.0
    theta_x: float = 0.0
    theta_y: float = 0.0
    theta_x_rate: float = 0.0
    theta_y_rate: float = 0.0
    leg_position: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    hoof_contact: list = field(default_factory=lambda: [False, False, False])
    arm_position: list = field(default_factory=lambda: [0.0] * 4)
    arm_velocity: list = field(default_factory=lambda: [0.0] * 4)
    mode: str = ""                 # the mode the controllers act in (parts.EstimatorPart)
    odom_reset_ns: int = 0         # stamp at which odom was last re-anchored (0: never)


ARM_NAMES = ("arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2")
LEG_NAMES = ("leg_1", "leg_2", "leg_3")


class _Rate:
    """Rate of one joint: the measured velocity if present, else a finite difference."""

    def __init__(self, tau: float):
        self.filter = LowPass(tau)
        self.prev: tuple[float, float] | None = None

    def update(self, t: float, pos: float, vel: float | None) -> float:
        if self.prev is not None and t > self.prev[0]:
            dt = t - self.prev[0]
            raw = vel if vel is not None else (pos - self.prev[1]) / dt
            out = self.filter.step(raw, dt)
        elif self.prev is None:
            out = self.filter.step(vel if vel is not None else 0.0, 0.0)
        else:
            out = self.filter.y if self.filter.y is not None else 0.0
        self.prev = (t, pos)
        return float(out)

    def reset(self):
        self.filter.reset()
        self.prev = None


class StateEstimator:
    """Call ``update`` once per control period with the latest IMU, joints and hoofs."""

    def __init__(self, ball_radius: float, velocity_filter_tau: float = 0.0,
                 rate_filter_tau: float = 0.0, yaw_rate_from_gyro: bool = True):
        self.yaw_rate_from_gyro = bool(yaw_rate_from_gyro)
        self.r = float(ball_radius)
        self.vtau = float(velocity_filter_tau)
        self.rtau = float(rate_filter_tau)
        self.reset()
        self.anchor_reset_ns: int | None = None      # the reset stamp applied last

    def reset(self) -> None:
        self.origin: tuple[float, float] | None = None
        self.rates = {name: _Rate(self.vtau) for name in ("ball_x", "ball_y", "yaw")}
        self.rates.update({name: _Rate(0.0) for name in LEG_NAMES + ARM_NAMES})
        self.lean_filters = [LowPass(self.rtau), LowPass(self.rtau)]
        self.last_t: float | None = None
        self.state = EstimatedState()

    def reanchor_due(self, stamp_ns: int, reset_ns: int | None) -> bool:
        """Whether the update of ``stamp_ns`` must restart odom for ``reset_ns``: a
        reset (stamp > 0) at or before this tick that has not been applied yet."""
        if reset_ns is None or reset_ns <= 0 or reset_ns > stamp_ns:
            return False
        return self.anchor_reset_ns is None or reset_ns > self.anchor_reset_ns

    def update(self, stamp_ns: int, quat_xyzw, gyro_body, joints: dict,
               hoofs=None, reset_ns: int | None = None) -> EstimatedState:
        """``joints``: name -> (position, velocity or None); ``reset_ns``: the stamp of the
        first tick after the latest simulator reset (None or 0: none). Returns the new
        estimate."""
        t = stamp_ns * 1e-9
        if self.last_t is not None and t < self.last_t:
            self.reset()                              # time went back: a simulator restart
            self.anchor_reset_ns = None
        if self.reanchor_due(stamp_ns, reset_ns):
            self.reset()                              # hw_sim/reset: odom restarts here
            self.anchor_reset_ns = int(reset_ns)
        dt = 0.0 if self.last_t is None else t - self.last_t
        self.last_t = t
        psi, psi_vel = joints.get("yaw", (0.0, None))
        phi_x, phi_y, phx_rate, phy_rate, gyro_yaw_rate = lean_from_imu(quat_xyzw, gyro_body, psi)
        if dt > 0:
            phx_rate = self.lean_filters[0].step(phx_rate, dt)
            phy_rate = self.lean_filters[1].step(phy_rate, dt)
        th_x, thx_vel = joints.get("ball_x", (0.0, None))
        th_y, thy_vel = joints.get("ball_y", (0.0, None))
        thx_rate = self.rates["ball_x"].update(t, th_x, thx_vel)
        thy_rate = self.rates["ball_y"].update(t, th_y, thy_vel)
        yaw_rate = self.rates["yaw"].update(t, psi, psi_vel)
        if self.yaw_rate_from_gyro:
            yaw_rate = gyro_yaw_rate
        x_abs = self.r * (th_x + phi_y)
        y_abs = self.r * (th_y - phi_x)
        if self.origin is None:
            self.origin = (x_abs, y_abs)
        s = EstimatedState(
            stamp_ns=int(stamp_ns), x=x_abs - self.origin[0], y=y_abs - self.origin[1],
            vx=self.r * (thx_rate + phy_rate), vy=self.r * (thy_rate - phx_rate),
            roll=phi_x, pitch=phi_y, roll_rate=phx_rate, pitch_rate=phy_rate,
            yaw=psi, yaw_rate=yaw_rate, theta_x=th_x, theta_y=th_y,
            theta_x_rate=thx_rate, theta_y_rate=thy_rate)
        s.leg_position = [float(joints.get(n, (0.0, None))[0]) for n in LEG_NAMES]
        if ARM_NAMES[0] in joints:        # an arms model: arm angles and rates
            s.arm_position = [float(joints[n][0]) for n in ARM_NAMES]
            s.arm_velocity = [self.rates[n].update(t, *joints[n]) for n in ARM_NAMES]
        s.hoof_contact = [bool(h) for h in (hoofs if hoofs is not None else self.state.hoof_contact)]
        self.state = s
        return s
