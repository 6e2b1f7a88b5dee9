"""Motion policies as data (thesis 5.2.2), ROS-free: what the palette, the policy graph
and the navigator share.

A motion policy Phi = (sigma(t), phi(t), D(t)) on t in [0, t_f]:

* ``sigma(t)``, the motion primitive: a feasible ball motion and its planned shape,
  sampled at times ``t`` (s, from 0): ``position`` (m), ``velocity`` (m/s),
  ``acceleration`` (m/s^2), ``body_angles`` ([roll, pitch], rad), ``body_rates``,
  ``body_accels``. In the policy's own frame it starts at the origin.
* ``phi(t)``, the feedback law: the control stack's outer-loop tracking law (planned
  shape plus saturated PD compensation on the error to sigma(t)); nothing of it is
  stored here because every policy uses the same law, so two policies' laws agree at
  a junction exactly when their references do.
* ``D(t)`` and ``D'(t)``, hyper-ellipsoids in the position state space
  z = (x, y, x', y') centred on sigma(t): ``{z : (z - c)^T P (z - c) <= 1}`` with
  ``P = domain[k]`` (and ``outer_domain[k]`` for D'), SPD (4, 4), in m and m/s.
  S = D(0) is the start set and G = D(t_f) the goal set.

A *trim* policy (constant position or constant velocity, zero shape) can run for any
duration; it is stored with its nominal duration (a whole number of grid steps).

Instantiation (5.3.1) places a policy at a grid point and one of four headings:
positions and velocities rotate by ``k * 90 deg``, domains by ``T P T^T`` with
``T = blockdiag(R, R)``. :class:`Placement` does that for any point of a policy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Ellipsoid", "Policy", "Placement", "rotation", "state_rotation", "KINDS"]

#: "rest": constant position trim; "cruise": constant velocity trim; "maneuver"
KINDS = ("rest", "cruise", "maneuver")


def rotation(quarter_turns: int) -> np.ndarray:
    """The exact 2x2 rotation by ``quarter_turns`` x 90 deg (no rounding error)."""
    c, s = ((1, 0), (0, 1), (-1, 0), (0, -1))[int(quarter_turns) % 4]
    return np.array([[c, -s], [s, c]], dtype=float)


def state_rotation(quarter_turns: int) -> np.ndarray:
    """blockdiag(R, R): rotates a position state (x, y, x', y')."""
    R = rotation(quarter_turns)
    T = np.zeros((4, 4))
    T[:2, :2] = R
    T[2:, 2:] = R
    return T


@dataclass(frozen=True)
class Ellipsoid:
    """``{z : (z - center)^T shape (z - center) <= 1}`` in (x, y, x', y')."""
    center: np.ndarray          # (4,)
    shape: np.ndarray           # (4, 4) SPD

    def contains(self, z) -> np.ndarray | bool:
        """Whether state(s) ``z`` (4,) or (M, 4) lie inside (boundary included)."""
        return self.level(z) <= 1.0

    def level(self, z) -> np.ndarray | float:
        """(z - c)^T P (z - c): 1 on the boundary."""
        d = np.asarray(z, dtype=float) - self.center
        if d.ndim == 1:
            return float(d @ self.shape @ d)
        return np.einsum("ni,ij,nj->n", d, self.shape, d)

    def transformed(self, T: np.ndarray, offset) -> "Ellipsoid":
        """The image under z -> T z + offset (T orthogonal)."""
        return Ellipsoid(T @ self.center + np.asarray(offset, dtype=float), T @ self.shape @ T.T)

    def half_axes_xy(self) -> np.ndarray:
        """Half-widths (m) of the ellipsoid's projection on the x and y axes: the
        position extent a collision check needs (sqrt of the diagonal of P^-1)."""
        cov = np.linalg.inv(self.shape)
        return np.sqrt(np.diag(cov)[:2])


@dataclass
class Policy:
    """One palette policy in its own frame (module doc). Arrays over N samples."""
    name: str
    kind: str                       # one of KINDS
    t: np.ndarray                   # (N,) s, t[0] = 0
    position: np.ndarray            # (N, 2) m, position[0] = (0, 0)
    velocity: np.ndarray            # (N, 2) m/s
    acceleration: np.ndarray        # (N, 2) m/s^2
    body_angles: np.ndarray         # (N, 2) rad [roll, pitch] planned shape
    body_rates: np.ndarray          # (N, 2) rad/s
    body_accels: np.ndarray         # (N, 2) rad/s^2
    domain: np.ndarray              # (N, 4, 4) P of D(t)
    outer_domain: np.ndarray        # (N, 4, 4) P of D'(t), D(t) inside D'(t)
    verification: dict = field(default_factory=dict)   # samples, accepted, worst margin ...

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"policy {self.name}: kind must be one of {KINDS}, got {self.kind!r}")
        n = len(self.t)
        for name in ("position", "velocity", "acceleration", "body_angles", "body_rates",
                     "body_accels"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n, 2) or not np.all(np.isfinite(a)):
                raise ValueError(f"policy {self.name}: {name} must be finite, shape ({n}, 2)")
            setattr(self, name, a)
        for name in ("domain", "outer_domain"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n, 4, 4):
                raise ValueError(f"policy {self.name}: {name} must have shape ({n}, 4, 4)")
            setattr(self, name, a)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def displacement(self) -> np.ndarray:
        """End position relative to the start (m)."""
        return self.position[-1] - self.position[0]

    @property
    def path_length(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.position, axis=0), axis=1)))

    def state(self, k: int) -> np.ndarray:
        """sigma's position state (x, y, x', y') at sample k."""
        return np.concatenate([self.position[k], self.velocity[k]])

    def D(self, k: int) -> Ellipsoid:
        return Ellipsoid(self.state(k), self.domain[k])

    def D_outer(self, k: int) -> Ellipsoid:
        return Ellipsoid(self.state(k), self.outer_domain[k])

    @property
    def start_set(self) -> Ellipsoid:
        return self.D(0)

    @property
    def goal_set(self) -> Ellipsoid:
        return self.D(len(self.t) - 1)


@dataclass(frozen=True)
class Placement:
    """A policy instantiated at ``origin`` (m, map frame) and heading ``quarter_turns``."""
    policy: Policy
    origin: tuple[float, float]
    quarter_turns: int

    @property
    def R(self) -> np.ndarray:
        return rotation(self.quarter_turns)

    def position(self) -> np.ndarray:
        return self.policy.position @ self.R.T + np.asarray(self.origin, dtype=float)

    def velocity(self) -> np.ndarray:
        return self.policy.velocity @ self.R.T

    def acceleration(self) -> np.ndarray:
        return self.policy.acceleration @ self.R.T

    def body_angles(self) -> np.ndarray:
        """Planned [roll, pitch] in the map frame: the lean vector (pitch, -roll) rotates
        with the motion (a positive pitch leans toward +x, a positive roll toward -y)."""
        lean = np.stack([self.policy.body_angles[:, 1], -self.policy.body_angles[:, 0]], 1)
        lean = lean @ self.R.T
        return np.stack([-lean[:, 1], lean[:, 0]], 1)

    def D(self, k: int) -> Ellipsoid:
        return self.policy.D(k).transformed(state_rotation(self.quarter_turns),
                                           [*self.origin, 0.0, 0.0])

    def D_outer(self, k: int) -> Ellipsoid:
        return self.policy.D_outer(k).transformed(state_rotation(self.quarter_turns),
                                                 [*self.origin, 0.0, 0.0])


def heading_of(velocity) -> float:
    """Direction (rad) of a velocity; 0 for rest."""
    v = np.asarray(velocity, dtype=float)
    return 0.0 if float(np.hypot(*v)) < 1e-12 else math.atan2(v[1], v[0])
