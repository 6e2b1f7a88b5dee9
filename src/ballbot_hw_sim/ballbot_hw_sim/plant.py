"""The simulated plant: one compiled RK4 step of the ballbot_dynamics model plus the
hardware the model leaves out. ROS-free; no equation of motion is written here.

State X = [q (n), qd (n), psi, psid, s (3)]: the model's coordinates and rates, the
body yaw psi relative to the drive unit and its rate, the three leg positions.
Constants K (hardware numbers, an input so that one compiled step serves every
configuration of a model): see ``Plant.constants``.
Input P = [u (m), Q_b (n), tau_yaw, v_leg (3), F (3), h (, contact slots)]:
  u      the model's actuated generalized forces (ball drive J^T tau, arm torques);
  Q_b    further generalized forces computed outside (the drive's body-row reaction);
  tau_yaw yaw motor torque (N m); v_leg leg screw speed commands (m/s);
  F, h   a disturbance force (N, drive-unit frame) at height h (m) on the body axis
         (h < 0: a kick at the ball, on its surface |h| below its centre);
  slots  with ``contacts``: ``contacts.SLOTS`` contact planes of ``contacts.SLOT_SIZE``
         numbers each (``contacts.py``), and the step's output ``contact`` gives each
         slot's force on the robot (N, drive-unit frame) and penetration (m).

Dynamics (all generalized forces enter through the model's own mass matrix):

    qdd   = model.forward_dynamics(q, qd, u, friction) + M(q)^-1 (Q_b + Q_c + Q_d + Q_lim + Q_g)
    I'zz psidd = tau_yaw + Q_c,psi - D_yv psid - D_yc tanh(psid / eps)
    s_dot = v_leg, zero while stalled or at a travel limit

* Q_d = J_p(q)^T F: the Jacobian of the body point p = c(q) + R(phi) (0, 0, h), with the
  ball centre c from ``model.f_position`` and R from ``ballbot_dynamics.kinematics``
  (the model's own convention), built with CasADi's ``jacobian``.
* Q_c = sum_i (d height_i / d q)^T N_i: the vertical hoof forces (``legs.py``), N_i a
  spring-damper on the hoof's penetration into the floor (the screw stalls when the
  spring force reaches the stall force while extending); through psi they also give a
  yaw torque. Ball casters: no horizontal hoof forces.
* Q_lim: joint-limit stops (spring-damper beyond a limit) on the arm joints.
* Q_o = sum_slots J_o^T F_o: obstacle contacts (the plant built with ``contacts``): per
  plane n . p = d0 (drive-unit frame) the robot's surface point p nearest it (the ball's
  p = c - r n, the body's p = a(h) - R n with a(h) the axis point at height h) penetrates
  by pen = d0 - (n . p); F_o = F_n n + F_t, F_n = max(0, k pen + c pen') while pen > 0,
  F_t = -mu F_n v_t / sqrt(|v_t|^2 + eps^2) with v_t the sliding velocity of p relative to
  the obstacle; J_o maps the rates to p's velocity: the ball's surface point rolls with
  the ball (w = (-y', x', 0) / r), the body's is a point of the body (with its yaw, so
  friction also turns the body).
* Q_g = J_m(q)^T dg: an inclined floor (``floor.py``): gravity in the drive-unit frame
  differs from the model's (0, 0, -g) by the uniform field dg; J_m is the Jacobian of
  the model's mass moment sum m_i p_i (``Model.f_mass_moment``). Zero on a flat floor.
* Yaw: the model has no yaw; the body yaw psi is integrated alongside with the body's
  yaw inertia I'zz (model parameter), the yaw motor torque and bearing friction. Its
  reaction on the drive unit is not modelled (the drive unit does not yaw).
The whole step (4 RK4 stages) is one CasADi Function compiled to C by
``ballbot_dynamics.compiled`` (falls back to the CasADi VM without a compiler).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ballbot_dynamics.compiled import compiled
from ballbot_dynamics.fastcall import FastFunction
from ballbot_dynamics.kinematics import body_rotation
from ballbot_dynamics.lagrange import spd_solve

from ballbot_dynamics.legs import LegGeometry, hoof_heights_expr

from .contacts import SLOT_SIZE, SLOTS

__all__ = ["PlantConfig", "Plant", "rz_sym"]


def rz_sym(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


@dataclass(frozen=True)
class PlantConfig:
    """The physical constants the compiled step integrates (from ``sim_config.SimConfig``)."""
    friction: bool                # the model's ball friction D_c, D_v
    yaw_viscous: float            # N m s/rad
    yaw_coulomb: float            # N m
    yaw_smoothing: float          # rad/s, tanh width of the yaw Coulomb term
    leg_stiffness: float          # N/m, hoof/floor contact spring
    leg_damping: float            # N s/m
    leg_stall_force: float        # N, an extending screw motor stalls at this hoof force
    arm_lower: tuple              # rad, joint limits (arms model)
    arm_upper: tuple
    arm_limit_stiffness: float    # N m/rad
    arm_limit_damping: float      # N m s/rad
    gravity_change: tuple = (0.0, 0.0, 0.0)   # m/s^2, drive-unit frame: the floor's incline
    contact_stiffness: float = 0.0    # N/m, obstacle contact spring (``contacts``)
    contact_damping: float = 0.0      # N s/m
    contact_friction: float = 0.0     # Coulomb coefficient
    contact_smoothing: float = 0.01   # m/s
    body_radius: float = 0.0          # m, the body cylinder's


class Plant:
    """Layout of X and P and the compiled step X_next, N, heights = step(X, P)."""

    def __init__(self, model, legs: LegGeometry, config: PlantConfig, dt: float,
                 contacts: bool = False):
        self.model = model
        self.contacts = bool(contacts)
        self.legs = legs
        self.config = config
        self.dt = float(dt)
        n, m = model.n, model.m
        self.n, self.m = n, m
        names = model.q_names
        self.i_phi_x, self.i_phi_y = names.index("phi_x"), names.index("phi_y")
        self.i_theta = [names.index("theta_x"), names.index("theta_y")]
        self.arm_idx = [i for i, nm in enumerate(names) if nm.startswith("arm_")]
        # X layout
        self.sl_q = slice(0, n)
        self.sl_qd = slice(n, 2 * n)
        self.i_psi, self.i_psid = 2 * n, 2 * n + 1
        self.sl_s = slice(2 * n + 2, 2 * n + 5)
        self.nx = 2 * n + 5
        # P layout
        self.sl_u = slice(0, m)
        self.sl_qb = slice(m, m + n)
        self.i_tau_yaw = m + n
        self.sl_vleg = slice(m + n + 1, m + n + 4)
        self.sl_force = slice(m + n + 4, m + n + 7)
        self.i_height = m + n + 7
        self.sl_slots = slice(m + n + 8, m + n + 8 + (SLOTS * SLOT_SIZE if contacts else 0))
        self.np_ = self.sl_slots.stop
        self.i_dg = 8 + 2 * max(len(self.arm_idx), 1)
        self.i_contact = self.i_dg + 3                 # k_c, c_c, mu, eps, R_body
        self.nk = self.i_contact + 5
        self.constants = self._constants()
        self.function = self._build()
        self._fast = FastFunction(self.function)
        # lean direct evaluation for the hot loop (the FastFunction checks every call)
        self._in = [np.zeros(self.nx), np.zeros(self.np_), self.constants.copy()]
        self._out = [np.zeros(self.nx), np.zeros(3), np.zeros(3)]
        if contacts:
            self._out.append(np.zeros(SLOTS * 4))
        self._buf, self._eval = self.function.buffer()
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))

    def _constants(self) -> np.ndarray:
        """K = [k_leg, c_leg, F_stall, D_yv, D_yc, eps_yaw, k_lim, c_lim, lower..., upper...,
        dg (3), k_c, c_c, mu, eps, R_body]."""
        c = self.config
        na = max(len(self.arm_idx), 1)
        lower = list(c.arm_lower)[:len(self.arm_idx)] or [0.0]
        upper = list(c.arm_upper)[:len(self.arm_idx)] or [0.0]
        if c.yaw_smoothing <= 0:
            raise ValueError("yaw smoothing must be > 0")
        K = [c.leg_stiffness, c.leg_damping, c.leg_stall_force, c.yaw_viscous, c.yaw_coulomb,
             c.yaw_smoothing, c.arm_limit_stiffness, c.arm_limit_damping, *lower, *upper,
             *c.gravity_change, c.contact_stiffness, c.contact_damping, c.contact_friction,
             c.contact_smoothing, c.body_radius]
        if self.contacts and c.contact_smoothing <= 0:
            raise ValueError("contact friction smoothing must be > 0")
        assert len(K) == self.nk
        return np.asarray(K, float)

    # ------------------------------------------------------------------------------
    def _forces(self, X, P, K):
        """Symbolic (qdd, psidd, sdot, N, heights) for state X, input P, constants K."""
        model, legs = self.model, self.legs
        k_leg, c_leg, f_stall, d_yv, d_yc, eps_yaw, k_lim, c_lim = (K[i] for i in range(8))
        na = len(self.arm_idx)
        n = self.n
        q, qd = X[self.sl_q], X[self.sl_qd]
        psi, psid = X[self.i_psi], X[self.i_psid]
        s = X[self.sl_s]
        u = P[self.sl_u]
        vleg = P[self.sl_vleg]
        R = body_rotation(q[self.i_phi_x], q[self.i_phi_y])
        Rb = ca.mtimes(R, rz_sym(psi))
        heights = hoof_heights_expr(legs, Rb, s)
        # Contact: hoof height h_i(q, psi, s); penetration rate from all rates
        Qs = ca.vertcat(q, psi, s)

        pen = -heights

        def contact(sdot):
            hdot = ca.jtimes(heights, Qs, ca.vertcat(qd, psid, sdot))
            N = k_leg * pen - c_leg * hdot
            return ca.if_else(pen > 0, ca.fmax(N, 0), 0)

        sdot = []
        for i in range(3):
            v = vleg[i]
            # the screw stalls when the quasi-static load (the contact spring force)
            # reaches the stall force while extending
            stalled = ca.logic_and(k_leg * pen[i] >= f_stall, v > 0)
            at_top = ca.logic_and(s[i] <= 0, v < 0)
            at_bottom = ca.logic_and(s[i] >= legs.max_length, v > 0)
            sdot.append(ca.if_else(ca.logic_or(ca.logic_or(stalled, at_top), at_bottom), 0, v))
        sdot = ca.vertcat(*sdot)
        N = contact(sdot)
        dh_dq = ca.jacobian(heights, ca.vertcat(q, psi))      # (3, n + 1)
        Qc = ca.mtimes(dh_dq.T, N)
        # Disturbance: at the body point on the axis at height h > 0; at h < 0 a kick at
        # the ball, on its surface facing the force, |h| below its centre (a point of the
        # rolling ball: its velocity is linear in qd, so dv/dqd^T F is the virtual work's)
        center = ca.vertcat(model.f_position(q), 0)
        force, h = P[self.sl_force], P[self.i_height]
        point = center + ca.mtimes(R, ca.vertcat(0, 0, h))
        Q_body = ca.mtimes(ca.jacobian(point, q).T, force)
        r = float(model.params["r"])
        vc = ca.jtimes(center, q, qd)
        w_ball = ca.vertcat(-vc[1] / r, vc[0] / r, 0)
        side = -force / (ca.norm_2(force) + 1e-12)
        arm = ca.sqrt(ca.fmax(r * r - h * h, 0)) * side + ca.vertcat(0, 0, h)
        v_kick = vc + ca.cross(w_ball, arm)
        Q_ball = ca.mtimes(ca.jacobian(v_kick, qd).T, force)
        Qd = ca.if_else(h < 0, Q_ball, Q_body)
        # Arm joint limits
        Qlim = ca.SX.zeros(n)
        for k, i in enumerate(self.arm_idx):
            lo, hi = K[8 + k], K[8 + na + k]
            a, ad = q[i], qd[i]
            over = ca.if_else(a > hi, -k_lim * (a - hi) - c_lim * ad, 0)
            under = ca.if_else(a < lo, -k_lim * (a - lo) - c_lim * ad, 0)
            Qlim[i] = over + under
        # An inclined floor: the uniform field dg on every mass
        dg = K[self.i_dg:self.i_dg + 3]
        Qg = ca.mtimes(ca.jacobian(model.f_mass_moment(q), q).T, dg)
        Qo, contact = self._obstacle_forces(X, P, K, center, R) if self.contacts else (
            ca.SX.zeros(n + 1), ca.SX.zeros(0))
        Qext = P[self.sl_qb] + Qc[:n] + Qd + Qlim + Qg + Qo[:n]
        fd = model.f_forward_dynamics_friction if self.config.friction else model.f_forward_dynamics
        qdd = fd(q, qd, u) + spd_solve(model.f_mass_matrix(q), Qext)
        izz = float(model.params["I_zz"])
        yaw_friction = d_yv * psid + d_yc * ca.tanh(psid / eps_yaw)
        psidd = (P[self.i_tau_yaw] + Qc[n] + Qo[n] - yaw_friction) / izz
        return qdd, psidd, sdot, N, heights, contact

    def _body_point_function(self) -> ca.Function:
        """(q, psi, o) -> (p, dp/d[q, psi]): the body point at o (body frame, from the
        ball centre); o is an input, so the Jacobian is that of a point of the body."""
        n = self.n
        q, psi, o = ca.SX.sym("q", n), ca.SX.sym("psi"), ca.SX.sym("o", 3)
        Rb = ca.mtimes(body_rotation(q[self.i_phi_x], q[self.i_phi_y]), rz_sym(psi))
        p = ca.vertcat(self.model.f_position(q), 0) + ca.mtimes(Rb, o)
        return ca.Function("body_point", [q, psi, o], [p, ca.jacobian(p, ca.vertcat(q, psi))])

    def _obstacle_forces(self, X, P, K, center, R):
        """(generalized forces on [q, psi] (n + 1), per slot [F (3), pen]) of the contact
        planes (module doc)."""
        n = self.n
        q, qd = X[self.sl_q], X[self.sl_qd]
        psi, psid = X[self.i_psi], X[self.i_psid]
        k_c, c_c, mu, eps, R_body = (K[self.i_contact + i] for i in range(5))
        r = float(self.model.params["r"])
        rates = ca.vertcat(qd, psid)
        # the ball's surface points roll with the ball: w = (-y', x', 0) / r
        vc = ca.jtimes(center, q, qd)
        w_ball = ca.vertcat(-vc[1] / r, vc[0] / r, 0)
        Rb = ca.mtimes(R, rz_sym(psi))
        body_point = self._body_point_function()
        Q = ca.SX.zeros(n + 1)
        out = []
        slots = P[self.sl_slots]
        for i in range(SLOTS):
            active, is_body, h, nx, ny, d0, vox, voy = (slots[i * SLOT_SIZE + j] for j in range(SLOT_SIZE))
            normal = ca.vertcat(nx, ny, 0)
            axis = center + ca.mtimes(R, ca.vertcat(0, 0, h))
            # body: a point of the body; ball: a point of the rolling ball
            p_body = axis - R_body * normal
            o = ca.mtimes(Rb.T, p_body - center)
            _, J_body = body_point(q, psi, o)
            v_body = ca.mtimes(J_body, rates)
            v_ball = vc + ca.cross(w_ball, -r * normal)
            J_ball = ca.horzcat(ca.jacobian(v_ball, qd), ca.SX.zeros(3, 1))
            point = ca.if_else(is_body > 0.5, p_body, center - r * normal)
            v = ca.if_else(is_body > 0.5, v_body, v_ball)
            J = ca.if_else(is_body > 0.5, J_body, J_ball)
            pen = d0 - ca.dot(normal, point)
            v_rel = v - ca.vertcat(vox, voy, 0)
            v_n = ca.dot(normal, v_rel)
            F_n = ca.if_else(ca.logic_and(active > 0.5, pen > 0), ca.fmax(0, k_c * pen - c_c * v_n), 0)
            v_t = v_rel - v_n * normal
            F = F_n * normal - mu * F_n * v_t / ca.sqrt(ca.dot(v_t, v_t) + eps * eps)
            Q = Q + ca.mtimes(J.T, F)
            out.append(ca.vertcat(F, ca.fmax(pen, 0) * (active > 0.5)))
        return Q, ca.vertcat(*out)

    def _rhs(self, X, P, K):
        qdd, psidd, sdot, _, _, _ = self._forces_fn(X, P, K)
        return ca.vertcat(X[self.sl_qd], qdd, X[self.i_psid], psidd, sdot)

    def _build(self) -> ca.Function:
        X = ca.SX.sym("X", self.nx)
        P = ca.SX.sym("P", self.np_)
        K = ca.SX.sym("K", self.nk)
        # Derivatives (jtimes/jacobian) need pure symbols: wrap the forces once, then
        # call the wrapper (inlined) at the RK4 stage points.
        self._forces_fn = ca.Function("plant_forces", [X, P, K], list(self._forces(X, P, K)))
        h = self.dt
        k1 = self._rhs(X, P, K)
        k2 = self._rhs(X + 0.5 * h * k1, P, K)
        k3 = self._rhs(X + 0.5 * h * k2, P, K)
        k4 = self._rhs(X + h * k3, P, K)
        Xn = X + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        s = ca.fmin(ca.fmax(Xn[self.sl_s], 0), self.legs.max_length)
        Xn = ca.vertcat(Xn[:self.sl_s.start], s)
        _, _, _, N, heights, contact = self._forces_fn(X, P, K)
        cse = getattr(ca, "cse", lambda e: e)
        tag = (f"{self.model.name}_plant_{int(round(h * 1e9))}ns_"
               f"{'fr' if self.config.friction else 'nofr'}{'_contacts' if self.contacts else ''}")
        outputs = [cse(ca.densify(Xn)), cse(ca.densify(N)), cse(ca.densify(heights))]
        names = ["X_next", "N", "heights"]
        if self.contacts:
            outputs.append(cse(ca.densify(contact)))
            names.append("contact")
        return compiled(ca.Function(tag, [X, P, K], outputs, ["X", "P", "K"], names))

    def set_gravity_change(self, dg) -> None:
        """The floor's uniform field dg (m/s^2, drive-unit frame) from the next step."""
        dg = np.asarray(dg, dtype=float).reshape(3)
        self.constants[self.i_dg:self.i_dg + 3] = dg
        self._in[2][self.i_dg:self.i_dg + 3] = dg

    @property
    def contact_output(self) -> np.ndarray:
        """(SLOTS, 4): each slot's force (N, drive-unit frame) and penetration (m) at the
        start of the last step (contact plant only)."""
        return self._out[3].reshape(-1, 4).copy()

    def step(self, X: np.ndarray, P: np.ndarray):
        """(X_next, N (3,), hoof heights (3,) at X); fresh arrays."""
        self._in[0][:] = X
        self._in[1][:] = P
        self._eval()
        return self._out[0].copy(), self._out[1].copy(), self._out[2].copy()
