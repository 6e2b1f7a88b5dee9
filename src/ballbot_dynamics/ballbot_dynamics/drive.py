"""Ball drive: four roller motor currents -> ball torques -> generalized forces.

Geometry (inverse mouse-ball drive, thesis 3.2.1): four rollers on the drive unit,
which rolls and pitches with the body (yaw is not modelled). The rollers on the +x and
-x sides of the ball have their axes along the body y axis and drive the ball about
body +y, i.e. the coordinate theta_x (ball centre x = r (theta_x + phi_y)); the +y/-y
pair drives the ball about body -x, i.e. theta_y (y = r (theta_y - phi_x)).

``currents4`` = [i_px, i_mx, i_py, i_my] (A): the motors at the +x, -x, +y, -y sides,
each signed so that a positive current gives a positive torque on its pair's ball
angle (the opposite rotation sense of the two rollers of a pair is wiring).

K_t (Table 3.1, 2.128 N m/A) is PER DRIVE DIRECTION, i.e. per motor pair, with both
motors of the pair carrying the commanded current. Reason: thesis 3.4.2 identifies the
friction by giving "a ramp current input ... to the ball drive motors", a current
vector per drive direction at 5 degree intervals; "the breakaway current, multiplied by
the torque constant K_t of the drive unit, gives the Coulomb friction torque D_c", and
eq. 3.18 writes the ball's equation as I_ball thdd = K_t m t - D_v thd - D_c with one
current. So one direction current i fed to a pair produces K_t i on the ball: each motor
contributes K_t / 2 per ampere, tau = K_t (i_a + i_b) / 2, and the equal split of a
torque is i_a = i_b = tau / K_t.

Motor torques to generalized forces (eq. 3.7) by virtual work. A motor acts between
the drive unit (the body) and the ball, about a body-fixed axis a, so its power is
tau a . (w_ball - w_body). With R = R_y(phi_y) R_x(phi_x), rolling
w_ball = (phi_x_d - theta_y_d, theta_x_d + phi_y_d, 0) and
w_body = (phi_x_d cos phi_y, phi_y_d, -phi_x_d sin phi_y) (world frame), the two pair
rates (a = body y for pair x, a = -body x for pair y) are

    w_x = cos(phi_x) thd_x - sin(phi_x) sin(phi_y) thd_y + sin(phi_x) sin(phi_y) phd_x
    w_y =                    cos(phi_y)           thd_y + (1 - cos(phi_y))      phd_x

i.e. w = J(phi) thd + J_phi(phi) phd, and the generalized forces are
Q_theta = J^T tau, Q_phi = J_phi^T tau. ``drive_jacobian`` is J, the body-angle
dependent Jacobian of eq. 3.7. The Models' u is Q_theta (the public API: u = generalized forces,
body rows unactuated), so compose u = J^T tau_motor. The body-row reaction J_phi^T tau
is second order in the body angles (|J_phi| <= 0.5 phi^2 for the y pair and
|phi_x phi_y| for the x pair: under 0.5 % of the motor torque for angles below 0.1 rad)
and is neglected there, as in the thesis's model, which keeps the body unactuated;
``drive_jacobian_full`` returns [J, J_phi] for a simulator that wants it.
The planar ballbot has J = 1.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

__all__ = ["currents_to_ball_torques", "ball_torques_to_currents", "drive_jacobian",
           "drive_jacobian_full", "motor_torques_to_generalized_forces",
           "generalized_forces_to_motor_torques", "currents_to_generalized_forces",
           "generalized_forces_to_currents"]


def _kt(params: Mapping[str, float]) -> float:
    return float(params["K_t"])


def currents_to_ball_torques(currents4, params: Mapping[str, float]):
    """(tau_x, tau_y) (N m) on theta_x, theta_y from the four motor currents (A), (..., 4)."""
    i = np.asarray(currents4, dtype=float)
    if i.shape[-1] != 4:
        raise ValueError(f"expected four motor currents, got shape {i.shape}")
    kt = _kt(params)
    return 0.5 * kt * (i[..., 0] + i[..., 1]), 0.5 * kt * (i[..., 2] + i[..., 3])


def ball_torques_to_currents(tau, params: Mapping[str, float]) -> np.ndarray:
    """Motor currents (..., 4) (A) for ball torques tau = (..., 2), split equally per pair."""
    tau = np.asarray(tau, dtype=float)
    if tau.shape[-1] != 2:
        raise ValueError(f"expected (tau_x, tau_y), got shape {tau.shape}")
    ix = tau[..., 0] / _kt(params)
    iy = tau[..., 1] / _kt(params)
    return np.stack([ix, ix, iy, iy], axis=-1)


def drive_jacobian(phi_x, phi_y) -> np.ndarray:
    """J(phi) (2, 2): pair rates = J (thd_x, thd_y) + ...; Q_theta = J^T tau (eq. 3.7).

    Vectorized: array body angles give (..., 2, 2).
    """
    phi_x = np.asarray(phi_x, dtype=float)
    phi_y = np.asarray(phi_y, dtype=float)
    cx, sx, cy, sy = np.cos(phi_x), np.sin(phi_x), np.cos(phi_y), np.sin(phi_y)
    J = np.empty(np.broadcast(phi_x, phi_y).shape + (2, 2))
    J[..., 0, 0] = cx
    J[..., 0, 1] = -sx * sy
    J[..., 1, 0] = 0.0
    J[..., 1, 1] = cy
    return J


def drive_jacobian_full(phi_x, phi_y) -> np.ndarray:
    """[J, J_phi] (2, 4): pair rates as a function of qd = [thd_x, thd_y, phd_x, phd_y]."""
    phi_x = np.asarray(phi_x, dtype=float)
    phi_y = np.asarray(phi_y, dtype=float)
    sx, cy, sy = np.sin(phi_x), np.cos(phi_y), np.sin(phi_y)
    J = np.zeros(np.broadcast(phi_x, phi_y).shape + (2, 4))
    J[..., :2] = drive_jacobian(phi_x, phi_y)
    J[..., 0, 2] = sx * sy
    J[..., 1, 2] = 1.0 - cy
    return J


def motor_torques_to_generalized_forces(tau_motor, phi_x, phi_y) -> np.ndarray:
    """u = J^T tau (N m) on (theta_x, theta_y) for pair torques tau (..., 2)."""
    J = drive_jacobian(phi_x, phi_y)
    return np.einsum("...ji,...j->...i", J, np.asarray(tau_motor, dtype=float))


def generalized_forces_to_motor_torques(u, phi_x, phi_y) -> np.ndarray:
    """Pair torques tau with J^T tau = u (the inverse of the map above)."""
    J = drive_jacobian(phi_x, phi_y)
    u = np.asarray(u, dtype=float)
    return np.linalg.solve(np.swapaxes(J, -1, -2), u[..., None])[..., 0]


def currents_to_generalized_forces(currents4, phi_x, phi_y, params) -> np.ndarray:
    """u (..., 2) on (theta_x, theta_y) from the four motor currents at body angles phi."""
    tx, ty = currents_to_ball_torques(currents4, params)
    return motor_torques_to_generalized_forces(np.stack([tx, ty], axis=-1), phi_x, phi_y)


def generalized_forces_to_currents(u, phi_x, phi_y, params) -> np.ndarray:
    """Motor currents (..., 4) realizing generalized forces u on (theta_x, theta_y)."""
    if np.ndim(phi_x) == 0 and np.ndim(phi_y) == 0 and np.shape(u) == (2,):
        # one body state (every control period): J^T is lower triangular, solved by
        # hand -- numpy's batched solve costs more than the rest of the controller
        cx, cy = math.cos(phi_x), math.cos(phi_y)
        tau_x = float(u[0]) / cx
        tau_y = (float(u[1]) + math.sin(phi_x) * math.sin(phi_y) * tau_x) / cy
        kt = _kt(params)
        ix, iy = tau_x / kt, tau_y / kt
        return np.array([ix, ix, iy, iy])
    return ball_torques_to_currents(generalized_forces_to_motor_torques(u, phi_x, phi_y), params)
