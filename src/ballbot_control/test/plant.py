"""Closed-loop test bench of the ROS-free cores on the nonlinear ballbot_dynamics model.

``Plant`` integrates ``ballbot_3d`` (or ``ballbot_3d_arms``) with friction: the
compiled RK4 step when no external force acts, a Python RK4 on M, bias and friction
while a horizontal force pushes the body's centre of mass (F enters as J_com^T F).
The ball currents are clipped like the simulator's amplifiers.
"""
from __future__ import annotations

import numpy as np

from ballbot_dynamics import drive, load_model, load_params

from ballbot_control import lqr
from ballbot_control.balance import BalanceController, BodyState
from ballbot_control.outer_loop import OuterLimits, OuterLoop


class Plant:
    def __init__(self, model_name="ballbot_3d", dt=0.005, substeps=5, max_current=20.0,
                 coulomb_smoothing=0.01):
        # hw_sim's default tanh width of the Coulomb friction
        self.model = load_model(model_name, {"coulomb_smoothing": coulomb_smoothing})
        self.params = load_params(model_name)
        self.names = list(self.model.q_names)
        self.n = self.model.n
        self.dt = dt
        self.substeps = substeps
        self.f = self.model.rk4_step_function(dt / substeps, friction=True)
        self.x = np.zeros(2 * self.n)
        self.max_current = max_current
        self.i = {n: self.names.index(n) for n in self.names}

    def q(self, name):
        return self.x[self.i[name]]

    def qd(self, name):
        return self.x[self.n + self.i[name]]

    @property
    def position(self):
        r = self.params["r"]
        return np.array([r * (self.q("theta_x") + self.q("phi_y")), r * (self.q("theta_y") - self.q("phi_x"))])

    @property
    def velocity(self):
        r = self.params["r"]
        return np.array([r * (self.qd("theta_x") + self.qd("phi_y")), r * (self.qd("theta_y") - self.qd("phi_x"))])

    def body(self) -> BodyState:
        return BodyState(self.q("phi_x"), self.q("phi_y"), self.qd("phi_x"), self.qd("phi_y"),
                         self.qd("theta_x"), self.qd("theta_y"))

    def _com(self, q):
        r, l = self.params["r"], self.params["l"]
        tx, ty = q[self.i["theta_x"]], q[self.i["theta_y"]]
        px, py = q[self.i["phi_x"]], q[self.i["phi_y"]]
        return np.array([r * (tx + py) + l * np.sin(py) * np.cos(px), r * (ty - px) - l * np.sin(px)])

    def step(self, currents, other_u=None, force=None):
        """One control period with the currents (and arm torques ``other_u``) held."""
        currents = np.clip(np.asarray(currents, float), -self.max_current, self.max_current)
        q = self.x[:self.n]
        u2 = drive.currents_to_generalized_forces(currents, self.q("phi_x"), self.q("phi_y"), self.params)
        u = np.zeros(self.model.m)
        u[:2] = u2
        if other_u is not None:
            u[2:] = other_u
        if force is None:
            for _ in range(self.substeps):
                self.x = np.asarray(self.f(self.x, u)).ravel()
            return
        h = self.dt / self.substeps
        F = np.asarray(force, float)

        def rhs(x):
            q, qd = x[:self.n], x[self.n:]
            eps = 1e-6
            J = np.zeros((2, self.n))
            c0 = self._com(q)
            for j in range(self.n):
                dq = q.copy()
                dq[j] += eps
                J[:, j] = (self._com(dq) - c0) / eps
            Q = self.model.B @ u + J.T @ F - self.model.bias(q, qd) - self.model.friction(qd)
            return np.concatenate([qd, np.linalg.solve(self.model.mass_matrix(q), Q)])

        for _ in range(self.substeps):
            k1 = rhs(self.x)
            k2 = rhs(self.x + 0.5 * h * k1)
            k3 = rhs(self.x + 0.5 * h * k2)
            k4 = rhs(self.x + h * k3)
            self.x = self.x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def make_cascade(model_name="ballbot_3d", dt=0.005, intent=None, weights=None,
                 friction=(1.0, 1.0), **limits):
    """The cores with the nodes' settings (config/*.yaml), outer limits overridden."""
    from ballbot_control.parts import node_values
    from ballbot_dynamics.config import build
    design = lqr.design(model_name, weights, dt=dt)
    params = load_params(model_name)
    bal = BalanceController(design, params, 20.0, 10.0, *friction)
    outer = OuterLoop(design, build(OuterLimits, node_values("outer_loop", limits)), intent)
    return design, bal, outer
