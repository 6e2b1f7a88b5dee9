"""Controller design by LQR on the linearized ballbot (ROS-free, computed at start-up).

Per vertical plane (thesis 3.5: one controller per plane, roll and pitch decoupled):
the 3D model's linearization at the upright (``Model.linearize()``) restricted to one
plane gives the planar system, state ``[theta, phi, theta', phi']`` with ``phi`` the
lean toward +x (x plane: phi = phi_y) or toward +y (y plane: phi = -phi_x, because
y = r (theta_y - phi_x)), input the generalized ball force u on theta (N m).

Design (``design``): a full-state LQR on the plane in ball-position coordinates
``z = [x, phi, x', phi']`` (x = r (theta + phi)), Bryson weights (the largest acceptable
size of each state and of u, ``config/design.yaml``), u = -K z. It is split exactly into
the thesis's cascade (Fig. 4.1):

* balance_controller (inner, body-angle tracking):
  ``u = u_ff - k_angle (phi - phi_d) - k_rate (phi' - phi_d') - k_int int(phi - phi_d)``
  with k_angle = K_phi, k_rate = K_phi', integral action k_int = ki_rate * K_phi, and the
  model feedforward ``u_ff = (phi_d'' - a phi_d) / b`` (linearized lean dynamics
  phi'' = a phi + b u), which holds a commanded constant lean without error;
* outer_loop (station keeping, velocity, trajectory compensation):
  ``phi_d = kp (x_d - x) + kd (x_d' - x')`` with kp = K_x / K_phi, kd = K_x' / K_phi
  (saturated by the outer loop; the velocity controller is the same law as a PI on the
  velocity error).

Without saturation, integral and feedforward the cascade equals the LQR state feedback.
(Independent designs of the two loops are not safe here: the outer loop's velocity
feedback reaches the ball through the stiff inner loop, and unless the inner loop damps
the lean rate as strongly as the LQR does, that path is a fast positive feedback.)
``verify_cascade`` closes both loops as implemented (with integral and feedforward) on
the planar linearization sampled at the control period with a zero-order hold, and
``design`` raises ValueError when the spectral radius is not below 1.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ballbot_dynamics import load_model

__all__ = ["PlaneModel", "plane_models", "lqr", "InnerGains", "OuterGains", "cascade_matrices",
           "verify_cascade", "position_coordinates", "PlaneDesign", "plane_design", "design",
           "load_design", "DESIGN_KEYS"]


@dataclass(frozen=True)
class PlaneModel:
    """Planar linearization of one vertical plane, x = [theta, phi, theta', phi']."""
    axis: str           # "x" (pitch plane) or "y" (roll plane)
    A: np.ndarray       # (4, 4)
    B: np.ndarray       # (4, 1)
    r: float            # ball radius, m
    lean_sign: float    # phi_plane = lean_sign * (phi_y for x, phi_x for y)

    @property
    def a(self) -> float:
        """d phi'' / d phi (1/s^2): the body's gravity instability."""
        return float(self.A[3, 1])

    @property
    def b(self) -> float:
        """d phi'' / d u (1/(kg m^2)): negative (the reaction of the ball torque)."""
        return float(self.B[3, 0])

    @property
    def k_acc(self) -> float:
        """Ball acceleration per rad of constant lean held by the inner loop's feedforward."""
        A, B = self.A, self.B
        theta_dd = A[2, 1] - B[2, 0] * self.a / self.b
        return float(self.r * theta_dd)   # phi'' = 0 at a constant lean

    @property
    def k_jerk(self) -> float:
        """Ball acceleration per rad/s^2 of lean acceleration (the non-minimum-phase term)."""
        A, B = self.A, self.B
        return float(self.r * (B[2, 0] + B[3, 0]) / self.b)


def plane_models(model_name: str = "ballbot_3d", params: dict | None = None) -> dict[str, PlaneModel]:
    """The x- and y-plane models from ``load_model(model_name).linearize()``.

    Works for ballbot_3d and ballbot_3d_arms (arm coordinates held fixed: the arm
    controller keeps them on their trajectories).
    """
    model = load_model(model_name, params)
    A, B = model.linearize()
    n = model.n
    names = list(model.q_names)
    act = list(int(i) for i in model.actuated_idx)
    out = {}
    for axis, theta, phi, sign in (("x", "theta_x", "phi_y", 1.0), ("y", "theta_y", "phi_x", -1.0)):
        it, ip = names.index(theta), names.index(phi)
        idx = [it, ip, n + it, n + ip]
        T = np.diag([1.0, sign, 1.0, sign])
        Ap = T @ A[np.ix_(idx, idx)] @ T
        Bp = T @ B[idx][:, [act.index(it)]]
        out[axis] = PlaneModel(axis, Ap, Bp, float(model.params["r"]), sign)
    return out


def lqr(A, B, Q, R) -> np.ndarray:
    """Continuous-time LQR gain K (u = -K x) from the Riccati equation."""
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    Q, R = np.atleast_2d(Q), np.atleast_2d(R)
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


@dataclass(frozen=True)
class InnerGains:
    k_angle: float      # N m / rad on e = phi - phi_d (u_fb = -k e - ...)
    k_rate: float       # N m s / rad on e'
    k_int: float        # N m / (rad s) on int e
    ff_angle: float     # u_ff = ff_angle * phi_d + ff_accel * phi_d''
    ff_accel: float


@dataclass(frozen=True)
class OuterGains:
    kp: float           # rad / m: phi_d = kp (x_d - x) + kd (v_d - v)
    kd: float           # rad s / m


def cascade_matrices(plane: PlaneModel, inner: InnerGains, outer: OuterGains | None):
    """Continuous closed loop of plant + inner (+ outer) loop, z = [theta, phi, th', ph', int e]."""
    A, B = plane.A, plane.B[:, 0]
    r = plane.r
    # phi_d = -kp x - kd v with x = r (theta + phi), v = r (theta' + phi')
    L = np.zeros(5)   # phi_d = L z
    if outer is not None:
        L[:4] = -np.array([outer.kp * r, outer.kp * r, outer.kd * r, outer.kd * r])
    e = np.array([0.0, 1.0, 0.0, 0.0, 0.0]) - L        # e = phi - phi_d
    ed = np.array([0.0, 0.0, 0.0, 1.0, 0.0])           # phi_d' feedforward taken as 0
    ie = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    F = inner.ff_angle * L - inner.k_angle * e - inner.k_rate * ed - inner.k_int * ie  # u = F z
    Acl = np.zeros((5, 5))
    Acl[:4, :4] = A
    Acl[:4, :] += np.outer(B, F)
    Acl[4, :] = e
    return Acl, F, e


def verify_cascade(plane: PlaneModel, inner: InnerGains, outer: OuterGains | None,
                   dt: float, delay_periods: int = 0, outer_lag: bool = True) -> float:
    """Spectral radius of the sampled closed loop (ZOH plant, forward-Euler integral).

    ``outer_lag``: the inner loop uses the desired lean the outer loop computed one
    period earlier (the graph's timing, balance_controller ``outer_loop_lag``).
    ``delay_periods`` adds whole periods of input delay (real-time operation). Below 1
    means stable.
    """
    A, B = plane.A, plane.B
    n = 4
    r = plane.r
    L = np.zeros(n)                                       # phi_d = L x
    if outer is not None:
        L = -np.array([outer.kp * r, outer.kp * r, outer.kd * r, outer.kd * r])
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * dt)
    Ad, Bd = M[:n, :n], M[:n, n:][:, 0]
    d = int(delay_periods)
    # state: [x (4), int e, phi_d held (if lagged), queued inputs (d)]
    i_ie, i_pd = n, n + 1
    N = n + 2 + d
    # phi_d as a row over the state: the held value, or L x
    pd_row = np.zeros(N)
    if outer_lag:
        pd_row[i_pd] = 1.0
    else:
        pd_row[:n] = L
    phi_row = np.zeros(N); phi_row[1] = 1.0
    phid_row = np.zeros(N); phid_row[3] = 1.0
    ie_row = np.zeros(N); ie_row[i_ie] = 1.0
    e_row = phi_row - pd_row
    F = inner.ff_angle * pd_row - inner.k_angle * e_row - inner.k_rate * phid_row - inner.k_int * ie_row
    Phi = np.zeros((N, N))
    Phi[:n, :n] = Ad
    if d == 0:
        Phi[:n, :] += np.outer(Bd, F)
    else:
        Phi[:n, n + 2] += Bd                                # oldest queued input applies now
        for j in range(d - 1):
            Phi[n + 2 + j, n + 3 + j] = 1.0
        Phi[N - 1, :] = F
    Phi[i_ie, :] = ie_row + dt * e_row
    Phi[i_pd, :n] = L                                       # the outer loop's new output
    keep = list(range(N))
    if not outer_lag:
        keep.remove(i_pd)
    if inner.k_int == 0.0:
        keep.remove(i_ie)                                   # no integral action: drop its state
    Phi = Phi[np.ix_(keep, keep)]
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))


def position_coordinates(plane: PlaneModel):
    """(A_z, B_z) of the plane in z = [x, phi, x', phi'] (x = r (theta + phi))."""
    r = plane.r
    T = np.array([[1.0 / r, -1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0],
                  [0.0, 0.0, 1.0 / r, -1.0], [0.0, 0.0, 0.0, 1.0]])   # [theta..] = T z
    return np.linalg.solve(T, plane.A @ T), np.linalg.solve(T, plane.B)


@dataclass(frozen=True)
class PlaneDesign:
    plane: PlaneModel
    K: np.ndarray               # full-state LQR gain on z = [x, phi, x', phi']
    inner: InnerGains
    outer: OuterGains
    closed_loop_poles: np.ndarray
    spectral_radius: float      # of the sampled cascade as implemented


DESIGN_KEYS = ("max_position", "max_lean", "max_velocity", "max_lean_rate", "max_torque",
               "ki_rate")


def load_design(filename: str = "design.yaml") -> dict:
    """The LQR weights shared by balance_controller and outer_loop (config/design.yaml)."""
    from ballbot_dynamics.config import load_yaml
    data = load_yaml("ballbot_control", filename) or {}
    missing = [k for k in DESIGN_KEYS if k not in data]
    if missing:
        raise ValueError(f"{filename}: missing design weights {missing}")
    out = {}
    for k in DESIGN_KEYS:
        v = float(data[k])
        if not np.isfinite(v) or v < 0.0 or (v == 0.0 and k != "ki_rate"):
            raise ValueError(f"{filename}: weight {k} must be positive, got {data[k]!r}")
        out[k] = v
    return out


def plane_design(plane: PlaneModel, weights: dict, dt: float, outer_lag: bool = False) -> PlaneDesign:
    Az, Bz = position_coordinates(plane)
    Q = np.diag([1.0 / weights["max_position"] ** 2, 1.0 / weights["max_lean"] ** 2,
                 1.0 / weights["max_velocity"] ** 2, 1.0 / weights["max_lean_rate"] ** 2])
    R = np.array([[1.0 / weights["max_torque"] ** 2]])
    K = lqr(Az, Bz, Q, R)[0]
    inner = InnerGains(float(K[1]), float(K[3]), float(weights["ki_rate"] * K[1]),
                       -plane.a / plane.b, 1.0 / plane.b)
    outer = OuterGains(float(K[0] / K[1]), float(K[2] / K[1]))
    poles = np.linalg.eigvals(Az - Bz @ K[None, :])
    rho = verify_cascade(plane, inner, outer, dt, outer_lag=outer_lag)
    return PlaneDesign(plane, K, inner, outer, poles, rho)


def design(model_name: str = "ballbot_3d", weights: dict | None = None, dt: float = 0.005,
           params: dict | None = None, check: bool = True,
           outer_lag: bool = False) -> dict[str, PlaneDesign]:
    """Cascade gains for the x and y planes; ValueError if unstable at period ``dt``
    (``outer_lag``: with the outer loop's lean one period old, see verify_cascade)."""
    weights = load_design() if weights is None else weights
    out = {}
    for axis, plane in plane_models(model_name, params).items():
        d = plane_design(plane, weights, dt, outer_lag)
        if check and not d.spectral_radius < 1.0:
            raise ValueError(f"{axis}-plane cascade unstable at dt={dt} s: spectral radius "
                             f"{d.spectral_radius:.5f} (weights {weights})")
        out[axis] = d
    return out
