"""Sensor models: the IMU (seeded noise and bias) and encoder quantization. ROS-free.

IMU (thesis 3.2: fibre-optic gyros + MEMS accelerometers with an on-board Kalman
filter). It is fixed to the body, so it reports
* orientation: the body's orientation R_wb relative to the world (map frame, z up) as
  ZYX Euler roll, pitch, yaw (each with bias + Gaussian noise) packed as a quaternion.
  With R_wb = Rz(yaw0) Ry(phi_y) Rx(phi_x) Rz(psi) (drive unit heading yaw0, body lean
  phi in the drive-unit frame, body yaw psi relative to the drive unit), the drive-unit
  lean is recovered exactly as the ZYX roll/pitch of R_wb Rz(-psi);
* angular_velocity: the body's angular velocity in the body frame (gyros) + bias + noise;
* linear_acceleration: the specific force (a - g) at the IMU in the body frame (reads
  +9.81 on z at rest upright) + bias + noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["ImuConfig", "ImuModel", "quantize", "quantize_each", "euler_zyx", "quaternion_from_euler",
           "rotation_from_euler", "rot_z"]


def quantize(value, resolution: float):
    """Encoder reading: value rounded to a multiple of ``resolution`` (0: exact)."""
    if resolution <= 0.0:
        return np.asarray(value, float)
    return np.round(np.asarray(value, float) / resolution) * resolution


def quantize_each(values: np.ndarray, resolutions: np.ndarray) -> np.ndarray:
    """Elementwise ``quantize`` with one resolution per value (0: exact)."""
    res = np.where(resolutions > 0, resolutions, 1.0)
    return np.where(resolutions > 0, np.round(values / res) * res, values)


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def rotation_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return rot_z(yaw) @ Ry @ Rx


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


@dataclass(frozen=True)
class ImuConfig:
    """The IMU's errors (hw_sim.yaml ``imu``)."""
    orientation_noise: float                # rad, std of the filtered roll/pitch/yaw
    orientation_bias: tuple                 # rad, roll, pitch, yaw
    gyro_noise: float                       # rad/s, std
    gyro_bias: tuple                        # rad/s, body x, y, z
    accel_noise: float                      # m/s^2, std
    accel_bias: tuple                       # m/s^2, body x, y, z


@dataclass
class ImuReading:
    orientation: tuple[float, float, float, float]   # quaternion x, y, z, w
    roll: float
    pitch: float
    yaw: float
    angular_velocity: np.ndarray                      # rad/s, body frame
    linear_acceleration: np.ndarray                   # m/s^2, body frame


class ImuModel:
    """Adds bias and seeded Gaussian noise to the true IMU quantities."""

    def __init__(self, config: ImuConfig, seed: int = 0):
        self.config = config
        self.rng = np.random.default_rng(seed)

    def measure(self, R_wb: np.ndarray, omega_body, specific_force_body) -> ImuReading:
        c = self.config
        noise = self.rng.standard_normal(9)  # always 9 draws: the stream is usage-independent
        roll, pitch, yaw = euler_zyx(R_wb)
        ob = np.asarray(c.orientation_bias, float)
        roll += ob[0] + c.orientation_noise * noise[0]
        pitch += ob[1] + c.orientation_noise * noise[1]
        yaw += ob[2] + c.orientation_noise * noise[2]
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        gyro = np.asarray(omega_body, float) + np.asarray(c.gyro_bias, float) + c.gyro_noise * noise[3:6]
        acc = (np.asarray(specific_force_body, float) + np.asarray(c.accel_bias, float)
               + c.accel_noise * noise[6:9])
        return ImuReading(quaternion_from_euler(roll, pitch, yaw), roll, pitch, yaw, gyro, acc)
