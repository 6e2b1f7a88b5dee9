"""Balancing controller core: desired body angles -> four roller currents (ROS-free).

One controller per vertical plane (thesis 3.5), gains from ``lqr.design`` (LQR on the
linearized model, split into the cascade; see lqr.py):

    u = u_ff - k_angle e - k_rate e' - k_int int(e) + u_friction,   e = phi - phi_d

per plane, u the generalized ball force (N m) on theta_x / theta_y. The x plane uses
phi = pitch (phi_y), the y plane phi = -roll (-phi_x) (y = r (theta_y - phi_x)). The two
generalized forces become the four currents through ``ballbot_dynamics.drive``
(J(phi)^T inverse and K_t; never re-typed here), then each current is clipped to
``max_current``. The integral is frozen while the output saturates and clamped to
``integral_limit`` (N m). Friction compensation adds the model's viscous drive friction
at the measured ball rate and its Coulomb friction D_c tanh(theta'/eps_v + u/eps_u):
in the direction of motion, or, while the ball sticks to the body, in the direction the
feedback pushes, so stiction leaves no torque dead zone (without it the 3.82 N m of
D_c cause a stick-slip limit cycle of about 0.1 deg and 1 cm).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ballbot_dynamics import drive

from .lqr import PlaneDesign
from .pid import clamp

__all__ = ["BodyState", "AngleCommand", "BalanceController"]


@dataclass
class BodyState:
    roll: float = 0.0
    pitch: float = 0.0
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    theta_x_rate: float = 0.0
    theta_y_rate: float = 0.0


@dataclass
class AngleCommand:
    roll: float = 0.0
    pitch: float = 0.0
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    roll_accel: float = 0.0
    pitch_accel: float = 0.0


class BalanceController:
    """Stateful (integrators) per-plane body-angle tracker; ``step`` once per period."""

    def __init__(self, designs: dict[str, PlaneDesign], model_params, max_current: float,
                 integral_limit: float, friction_viscous: float = 0.0,
                 friction_coulomb: float = 0.0, friction_smoothing: float = 0.05,
                 use_feedforward: bool = True, friction_torque_smoothing: float = 1.0):
        self.designs = designs
        self.params = dict(model_params)
        self.max_current = float(max_current)
        self.integral_limit = float(integral_limit)
        self.fv = float(friction_viscous) * float(self.params.get("D_v", 0.0))
        self.fc = float(friction_coulomb) * float(self.params.get("D_c", 0.0))
        self.eps = max(float(friction_smoothing), 1e-6)
        self.torque_eps = max(float(friction_torque_smoothing), 1e-6)
        self.use_feedforward = bool(use_feedforward)
        self.integral = {"x": 0.0, "y": 0.0}
        self.saturated = False
        self.last_torques = np.zeros(2)

    def reset(self) -> None:
        self.integral = {"x": 0.0, "y": 0.0}
        self.saturated = False
        self.last_torques = np.zeros(2)

    def _plane(self, axis: str, phi, phid, phi_d, phid_d, phidd_d, ball_rate, dt, frozen):
        g = self.designs[axis].inner
        e = phi - phi_d
        ed = phid - phid_d
        u = -g.k_angle * e - g.k_rate * ed
        if self.use_feedforward:
            u += g.ff_angle * phi_d + g.ff_accel * phidd_d
        u += self.fv * ball_rate
        if self.fc:
            # Coulomb compensation in the direction of motion, or (ball stuck to the body)
            # in the direction the feedback pushes, so that stiction leaves no dead zone
            u += self.fc * math.tanh(ball_rate / self.eps + u / self.torque_eps)
        if g.k_int != 0.0:
            if not frozen:
                lim = self.integral_limit / abs(g.k_int)
                self.integral[axis] = clamp(self.integral[axis] + e * dt, lim)
            u -= g.k_int * self.integral[axis]
        return u

    def step(self, s: BodyState, cmd: AngleCommand, dt: float) -> np.ndarray:
        """Currents [i_px, i_mx, i_py, i_my] (A) for this period."""
        frozen = self.saturated
        ux = self._plane("x", s.pitch, s.pitch_rate, cmd.pitch, cmd.pitch_rate,
                         cmd.pitch_accel, s.theta_x_rate, dt, frozen)
        uy = self._plane("y", -s.roll, -s.roll_rate, -cmd.roll, -cmd.roll_rate,
                         -cmd.roll_accel, s.theta_y_rate, dt, frozen)
        self.last_torques = np.array([ux, uy])
        currents = drive.generalized_forces_to_currents(self.last_torques, s.roll, s.pitch,
                                                        self.params)
        peak = float(np.max(np.abs(currents)))
        self.saturated = peak > self.max_current
        return np.clip(currents, -self.max_current, self.max_current)
