"""Motion-policy domains (thesis 5.2.2): hyper-ellipsoids about the reference. ROS-free.

States are z = (x, y, x', y') (m, m/s); a domain at time t is
``D(t) = {z : (z - sigma(t))^T P(t) (z - sigma(t)) <= 1}``. The palette's domains are
a fixed *unit shape* U scaled in time:

* ``P(t) = U / rho(t)^2`` with ``rho`` falling geometrically from the start scale s
  (S = D(0)) to the goal scale g (G = D(t_f)): ``rho(t) = s (g / s)^(t / t_f)``;
* ``P'(t) = U' / rho(t)^2`` for the outer domain D'(t), with the outer unit shape U'
  = U stretched by ``outer_position_factor`` in x, y and ``outer_velocity_factor`` in
  x', y' (both > 1, so D(t) lies inside D'(t)). The velocity factor is the larger one:
  a robot that starts with a velocity error must first lean the other way, and to lean
  back its ball first speeds up (the non-minimum-phase response), by about 0.15 m/s
  whatever the size of the error.

U is isotropic in the plane: per axis the 2x2 form of an ellipse with half-widths
``position_radius`` (m) and ``velocity_radius`` (m/s) and a position-velocity
``correlation``, the same for x and y, so a quarter-turn placement leaves it unchanged.
Every goal set uses the same g and no start scale shrinks below g, so the goal set of a
policy lies inside the start set of every policy that starts where it ends
(concentric there, since the references are equal at a junction).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .policy import Policy

__all__ = ["DomainDesign", "unit_shape", "scale_schedule", "scaled_shapes", "make_policy",
           "sample_offsets", "domain_scales"]


def unit_shape(position_radius: float, velocity_radius: float, correlation: float = 0.0) -> np.ndarray:
    """U (4, 4) for (x, y, x', y'): per axis the inverse of the covariance-like matrix
    [[rp^2, c rp rv], [c rp rv, rv^2]] (so the ellipse's projections have half-widths
    rp and rv), identical in x and y."""
    rp, rv, c = float(position_radius), float(velocity_radius), float(correlation)
    if not (rp > 0 and rv > 0 and math.isfinite(rp) and math.isfinite(rv)):
        raise ValueError(f"domain radii must be positive and finite, got {rp!r}, {rv!r}")
    if not -1.0 < c < 1.0:
        raise ValueError(f"domain correlation must be in (-1, 1), got {c!r}")
    cov = np.array([[rp * rp, c * rp * rv], [c * rp * rv, rv * rv]])
    return np.kron(np.linalg.inv(cov), np.eye(2))


@dataclass(frozen=True)
class DomainDesign:
    """The palette's domain parameters (``palette.yaml`` ``domains``)."""
    unit: np.ndarray            # (4, 4) U
    start_scale: float          # s before shrinking
    goal_scale: float           # g of every goal set
    outer_unit: np.ndarray      # (4, 4) U' of D'

    def __post_init__(self):
        if not 0 < self.goal_scale <= self.start_scale:
            raise ValueError(f"need 0 < goal_scale <= start_scale, got {self.goal_scale}, "
                             f"{self.start_scale}")
        for name in ("unit", "outer_unit"):
            if np.any(np.linalg.eigvalsh(getattr(self, name)) <= 0):
                raise ValueError(f"the domain shape {name} must be positive definite")
        from .policy import Ellipsoid, containment
        inner, outer = Ellipsoid(np.zeros(4), self.unit), Ellipsoid(np.zeros(4), self.outer_unit)
        if containment(inner, outer).level > 1.0 + 1e-12:
            raise ValueError("the outer domain D' must contain D")

    @classmethod
    def from_config(cls, cfg: dict) -> "DomainDesign":
        rp, rv = float(cfg["position_radius"]), float(cfg["velocity_radius"])
        c = float(cfg.get("correlation", 0.0))
        kp, kv = float(cfg["outer_position_factor"]), float(cfg["outer_velocity_factor"])
        if not (kp >= 1.0 and kv >= 1.0):
            raise ValueError(f"outer factors must be >= 1 (D inside D'), got {kp}, {kv}")
        stretch = np.diag([1 / kp, 1 / kp, 1 / kv, 1 / kv])
        U = unit_shape(rp, rv, c)
        return cls(U, float(cfg["start_scale"]), float(cfg["goal_scale"]), stretch @ U @ stretch)


def scale_schedule(t: np.ndarray, start_scale: float, goal_scale: float) -> np.ndarray:
    """rho(t): geometric from ``start_scale`` at t[0] = 0 to ``goal_scale`` at t[-1]."""
    t = np.asarray(t, dtype=float)
    frac = t / t[-1] if t[-1] > 0 else np.zeros_like(t)
    return start_scale * (goal_scale / start_scale) ** frac


def make_policy(primitive, design: DomainDesign, start_scale: float | None = None,
                verification: dict | None = None) -> Policy:
    """The policy of a primitive with the design's domains at ``start_scale`` (default
    the design's)."""
    s = design.start_scale if start_scale is None else float(start_scale)
    if not design.goal_scale <= s:
        raise ValueError(f"{primitive.name}: start scale {s} below the goal scale "
                         f"{design.goal_scale}")
    rho = scale_schedule(primitive.t, s, design.goal_scale)
    P, P_outer = scaled_shapes(design.unit, rho), scaled_shapes(design.outer_unit, rho)
    spec = dict(primitive.spec)
    spec["domain"] = {"unit": design.unit.tolist(), "outer_unit": design.outer_unit.tolist(),
                      "start_scale": s, "goal_scale": design.goal_scale}
    return Policy(primitive.name, primitive.kind, primitive.t, primitive.position,
                  primitive.velocity, primitive.acceleration, primitive.body_angles,
                  primitive.body_rates, primitive.body_accels, P, P_outer,
                  dict(verification or {}), spec)


def scaled_shapes(unit: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """(N, 4, 4) ``U / rho_k^2``: the one formula for the domains of scaled shapes."""
    return np.asarray(unit)[None] / (np.asarray(rho, dtype=float) ** 2)[:, None, None]


def domain_scales(policy: Policy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U, U', rho) with ``domain[k] = U / rho[k]^2`` and ``outer_domain[k] =
    U' / rho[k]^2`` (``scaled_shapes``). Exact for a policy of :func:`make_policy`
    (from its ``spec["domain"]``); otherwise U and U' are the first domains and rho is
    recovered to rounding. ValueError when the domains are not two fixed shapes scaled
    alike in time."""
    params = policy.spec.get("domain", {})
    if {"unit", "outer_unit", "start_scale", "goal_scale"} <= set(params):
        U, Uo = (np.asarray(params[k], dtype=float) for k in ("unit", "outer_unit"))
        rho = scale_schedule(policy.t, params["start_scale"], params["goal_scale"])
        if np.array_equal(scaled_shapes(U, rho), policy.domain) and \
                np.array_equal(scaled_shapes(Uo, rho), policy.outer_domain):
            return U, Uo, rho
    U, Uo = policy.domain[0], policy.outer_domain[0]
    r2 = np.einsum("ij,kij->k", U, policy.domain) / np.einsum("ij,ij->", U, U)
    rho = 1.0 / np.sqrt(r2)
    tol = {"rtol": 1e-9, "atol": 1e-12 * np.abs(U).max()}
    if np.any(r2 <= 0) or not (np.allclose(policy.domain, scaled_shapes(U, rho), **tol) and
                               np.allclose(policy.outer_domain, scaled_shapes(Uo, rho), **tol)):
        raise ValueError(f"policy {policy.name}: its domains are not fixed shapes scaled in time")
    return U, Uo, rho


def sample_offsets(shape: np.ndarray, n: int, rng: np.random.Generator,
                   boundary_fraction: float = 0.0, axes_first: bool = False) -> np.ndarray:
    """``n`` offsets (n, 4) from the centre of ``{e : e^T shape e <= 1}``.

    With ``axes_first`` the first ones are the 8 ends of the principal axes (+- each);
    of the remaining random ones, ``boundary_fraction`` lie on the boundary and the rest
    uniformly in the volume (radius u^(1/4) for a uniform density in 4D).
    """
    if n < 0:
        raise ValueError(f"sample count must be >= 0, got {n}")
    if not 0.0 <= boundary_fraction <= 1.0:
        raise ValueError(f"boundary_fraction must be in [0, 1], got {boundary_fraction}")
    dim = shape.shape[0]
    w, V = np.linalg.eigh(shape)
    A = V / np.sqrt(w)                     # e = A u maps the unit ball onto the ellipsoid
    rows = []
    if axes_first:
        axes = np.vstack([np.eye(dim), -np.eye(dim)])[: min(n, 2 * dim)]
        rows.append(axes)
    m = n - (len(rows[0]) if rows else 0)
    if m > 0:
        u = rng.standard_normal((m, dim))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        n_boundary = int(round(boundary_fraction * m))
        radius = np.ones(m)
        radius[n_boundary:] = rng.random(m - n_boundary) ** (1.0 / dim)
        rows.append(u * radius[:, None])
    if not rows:
        return np.zeros((0, dim))
    return np.vstack(rows) @ A.T
