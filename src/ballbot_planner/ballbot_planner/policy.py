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

Ellipsoid containment (the "G1 inside S2" test of gracefully prepares, 5.2.3) is exact:
:func:`containment` maximises the outer ellipsoid's quadratic form over the inner one,
a trust-region subproblem solved through its secular equation (the S-lemma's
multiplier comes with it, and the maximiser is the witness when containment fails).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Ellipsoid", "Policy", "Reference", "Placement", "Containment", "containment", "rotation",
           "state_rotation", "heading_of", "KINDS"]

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

    def contains_ellipsoid(self, inner: "Ellipsoid", tol: float = 1e-9) -> bool:
        """Whether ``inner`` lies inside this ellipsoid (exact, :func:`containment`)."""
        return containment(inner, self).level <= 1.0 + tol


@dataclass(frozen=True)
class Containment:
    """The exact answer to "is ``inner`` inside ``outer``".

    ``level``: max over z in ``inner`` of ``outer.level(z)`` (inside iff <= 1);
    ``witness``: a maximiser z (4,) (a point of ``inner`` outside ``outer`` when
    level > 1); ``multiplier``: the S-lemma multiplier lambda >= 0 with
    ``q_outer(z) - 1 <= lambda (q_inner(z) - 1)`` for all z when level <= 1.
    """
    level: float
    witness: np.ndarray
    multiplier: float

    @property
    def inside(self) -> bool:
        return self.level <= 1.0 + 1e-9


def containment(inner: Ellipsoid, outer: Ellipsoid) -> Containment:
    """Maximise ``outer.level`` over ``inner``: exact (no sampling), any centres.

    With ``inner = {c1 + L u : |u| <= 1}`` (L L^T = P1^-1) the outer form is
    ``q(u) = u^T M u + 2 g^T u + c`` (M = L^T P2 L, g = L^T P2 (c1 - c2)). q is convex,
    so its maximum over the ball is on the sphere, where the optimality conditions of
    the trust-region subproblem are ``(mu I - M) u = g``, ``mu >= lambda_max(M)``,
    ``|u| = 1``. In M's eigenbasis that is the secular equation
    ``sum g_i^2 / (mu - m_i)^2 = 1``, monotone for mu > lambda_max (solved by Brent's
    method); when g has no component along the top eigenvector and the equation has
    no root there (the "hard case", e.g. concentric ellipsoids) mu = lambda_max and u
    completes along that eigenvector. The maximum is ``mu + g^T u + c``; ``mu`` is the
    S-lemma multiplier: ``[[mu I - M, -g], [-g^T, 1 - c - mu]] >= 0`` iff level <= 1.
    """
    from scipy.optimize import brentq

    P1, P2 = np.asarray(inner.shape, float), np.asarray(outer.shape, float)
    C = np.linalg.cholesky(P1)                 # P1 = C C^T, so z - c1 = C^-T u
    L = np.linalg.solve(C.T, np.eye(len(P1)))
    delta = np.asarray(inner.center, float) - np.asarray(outer.center, float)
    M = L.T @ P2 @ L
    M = 0.5 * (M + M.T)
    g = L.T @ (P2 @ delta)
    c = float(delta @ P2 @ delta)
    m, Q = np.linalg.eigh(M)                   # ascending
    gq = Q.T @ g
    m_top = m[-1]
    scale = max(abs(m_top), 1e-300)
    gaps = m_top - m                           # >= 0; t + gaps keeps t when t << m_top
    top = gaps <= 1e-12 * scale
    gap = gaps[~top]
    g2 = gq * gq
    g_norm = float(np.sqrt(g2.sum()))

    def secular(t):                            # t = mu - m_top > 0
        return float(np.sum(g2 / (t + gaps) ** 2)) - 1.0

    hard = np.sum(g2[top]) <= 1e-30 * max(1.0, g_norm ** 2) and \
        float(np.sum(g2[~top] / gap ** 2)) <= 1.0
    if not hard:
        lo = g_norm * 1e-14 + 1e-300
        if secular(lo) <= 0.0:                 # numerically the hard case
            hard = True
    if hard:
        mu = m_top
        uq = np.zeros_like(gq)
        uq[~top] = gq[~top] / gap
        rest = 1.0 - float(np.sum(uq ** 2))
        first_top = int(np.flatnonzero(top)[0])
        uq[first_top] = math.sqrt(max(rest, 0.0))
    else:
        t = brentq(secular, lo, max(g_norm, 2.0 * lo), xtol=1e-15 * max(1.0, g_norm),
                   rtol=1e-15, maxiter=500)
        mu = m_top + t
        uq = gq / (t + gaps)
    u = Q @ uq
    level = float(u @ M @ u + 2.0 * g @ u + c)
    return Containment(level, np.asarray(inner.center, float) + L @ u, float(mu))


class Reference:
    """What a policy and a primitive share: a sampled reference in its own frame
    (``t``, ``position``, ``velocity``, ... arrays over N samples, see Policy)."""

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def displacement(self) -> np.ndarray:
        """End position relative to the start (m)."""
        return self.position[-1] - self.position[0]

    @property
    def start_velocity(self) -> np.ndarray:
        """The start trim's velocity (m/s, own frame): along +x, or zero for rest."""
        return self.velocity[0].copy()

    @property
    def end_velocity(self) -> np.ndarray:
        """The end trim's velocity (m/s, own frame), along a grid axis or zero."""
        return self.velocity[-1].copy()

    @property
    def is_trim(self) -> bool:
        return self.kind in ("rest", "cruise")

    @property
    def path_length(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.position, axis=0), axis=1)))


@dataclass
class Policy(Reference):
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
    spec: dict = field(default_factory=dict)   # the primitive's design (palette.yaml entry, planner fit)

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
        return self._rotate_shape(self.policy.body_angles)

    def body_rates(self) -> np.ndarray:
        """Planned [roll, pitch] rates (rad/s) in the map frame (as ``body_angles``)."""
        return self._rotate_shape(self.policy.body_rates)

    def body_accels(self) -> np.ndarray:
        """Planned [roll, pitch] accelerations (rad/s^2) in the map frame."""
        return self._rotate_shape(self.policy.body_accels)

    def _rotate_shape(self, roll_pitch: np.ndarray) -> np.ndarray:
        lean = np.stack([roll_pitch[:, 1], -roll_pitch[:, 0]], 1) @ self.R.T
        return np.stack([-lean[:, 1], lean[:, 0]], 1)

    def placed(self) -> Policy:
        """The policy expressed in the map frame (references and domains moved), e.g. to
        join the references of a chain of placements."""
        T = state_rotation(self.quarter_turns)
        p = self.policy
        return Policy(p.name, p.kind, p.t, self.position(), self.velocity(),
                      self.acceleration(), self.body_angles(), self.body_rates(),
                      self.body_accels(), T @ p.domain @ T.T, T @ p.outer_domain @ T.T,
                      dict(p.verification), dict(p.spec))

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
