"""Segments: the pieces of the navigator's plan in the map frame, with their domains.
ROS-free.

A :class:`Segment` is one motion the supervisor runs, scheduled at ``start_ns``
(simulated ns): a placed motion policy (its reference sigma(t) and its domains D(t),
D'(t) from the library) or a connecting motion (``connecting``; its domain a tube about
the reference). Both answer the same questions: the reference at a time, and whether a
position state (x, y, x', y') lies inside D(t) (``inner``: the start set when t = 0) or
D'(t) (``outer``, the domain the supervisor requires the state to stay in).

Between samples the domain's centre is the linearly interpolated reference state and
its shape the one of the sample at or before. A rest trim runs as long as needed: past
its end its reference and domains stay those of its last sample, like the end of any
segment once the robot keeps station there.

:func:`join` concatenates the references of consecutive segments into the arrays of one
``ReferenceTrajectory`` (a sample shared by two segments appears once).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .policy import rotation, state_rotation

__all__ = ["Segment", "SegmentLabel", "policy_segment", "connect_segment", "join",
           "rotate_shape", "rotate_shape_by", "REFERENCE_FIELDS", "SEGMENT_KINDS"]

REFERENCE_FIELDS = ("position", "velocity", "acceleration", "body_angles", "body_rates",
                    "body_accels")
SEGMENT_KINDS = ("policy", "connect_start", "connect_goal")
NS = 1_000_000_000


def _turn_lean(roll_pitch: np.ndarray, R: np.ndarray) -> np.ndarray:
    lean = np.stack([roll_pitch[:, 1], -roll_pitch[:, 0]], 1) @ R.T
    return np.stack([-lean[:, 1], lean[:, 0]], 1)


def rotate_shape(roll_pitch: np.ndarray, quarter_turns: int) -> np.ndarray:
    """Planned [roll, pitch] (angles, rates or accelerations) of a motion turned by
    ``quarter_turns`` (exactly): the lean vector (pitch, -roll) turns with the motion
    (a positive pitch leans toward +x, a positive roll toward -y)."""
    return _turn_lean(np.asarray(roll_pitch, float), rotation(quarter_turns))


def rotate_shape_by(roll_pitch: np.ndarray, angle: float) -> np.ndarray:
    """As ``rotate_shape`` for any angle (rad): [roll, pitch] of a motion expressed in a
    frame turned by ``-angle`` (e.g. map -> odom)."""
    c, s = math.cos(angle), math.sin(angle)
    return _turn_lean(np.asarray(roll_pitch, float), np.array([[c, -s], [s, c]]))


@dataclass(frozen=True)
class SegmentLabel:
    """What the status and markers say about a segment (MotionPolicyId's fields)."""
    node: int                   # library node, -1 for a connecting motion
    palette_index: int          # -1 for a connecting motion
    primitive: str              # the policy's name, or "connect_start" / "connect_goal"
    x: float                    # m, map frame: where it starts
    y: float
    heading: float              # rad: the placement's quarter turns (0 for connecting motions)


@dataclass
class Segment:
    """One scheduled motion (module doc). Arrays over N samples, map frame."""
    kind: str
    label: SegmentLabel
    t: np.ndarray                        # (N,) s from the segment's start
    position: np.ndarray                 # (N, 2) m
    velocity: np.ndarray                 # (N, 2) m/s
    acceleration: np.ndarray             # (N, 2) m/s^2
    body_angles: np.ndarray              # (N, 2) rad [roll, pitch]
    body_rates: np.ndarray
    body_accels: np.ndarray
    start_ns: int = 0
    leg: int = 0                         # the tree (surveillance leg) it follows
    goal_id: int = 0                     # which goal it was planned for
    terminal: bool = False               # the last segment of its goal's plan
    # policy domains: P of D(t), D'(t) in the policy's own frame, and its rotation
    domain: np.ndarray | None = None     # (N, 4, 4)
    outer_domain: np.ndarray | None = None
    quarter_turns: int = 0
    # connecting motions: the tube's position radius per sample (m) and velocity radius (m/s)
    tube: np.ndarray | None = None
    tube_velocity: float = 0.0
    cost: float = 0.0                    # its cost in the tree's unit (s or m)
    meta: dict = field(default_factory=dict)

    @property
    def node(self) -> int:
        return self.label.node

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def duration_ns(self) -> int:
        return int(round(self.duration * NS))

    @property
    def end_ns(self) -> int:
        return self.start_ns + self.duration_ns

    def times_ns(self) -> np.ndarray:
        """Absolute sample times (ns)."""
        return self.start_ns + np.round(self.t * NS).astype(np.int64)

    def _index(self, tau: float) -> int:
        return int(np.clip(np.searchsorted(self.t, tau, side="right") - 1, 0, len(self.t) - 1))

    def reference(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) at ``tau`` s into the segment (held past
        either end), linear between samples as the outer loop samples it."""
        tau = min(max(float(tau), 0.0), self.duration)
        out = []
        for a in (self.position, self.velocity, self.acceleration):
            out.append(np.array([np.interp(tau, self.t, a[:, 0]), np.interp(tau, self.t, a[:, 1])]))
        return out[0], out[1], out[2]

    def state(self, tau: float) -> np.ndarray:
        p, v, _ = self.reference(tau)
        return np.concatenate([p, v])

    def level(self, tau: float, z, outer: bool = True) -> float:
        """The domain's level at the state ``z`` (<= 1: inside) ``tau`` s in."""
        e = np.asarray(z, dtype=float) - self.state(tau)
        if self.tube is not None:
            scale = 1.0 if outer else 0.5
            r = self.tube[self._index(min(max(tau, 0.0), self.duration))] * scale
            v = self.tube_velocity * scale
            return float(max(math.hypot(e[0], e[1]) / r, math.hypot(e[2], e[3]) / v) ** 2)
        P = (self.outer_domain if outer else self.domain)[self._index(min(max(tau, 0.0), self.duration))]
        el = state_rotation(self.quarter_turns).T @ e
        return float(el @ P @ el)

    def contains(self, tau: float, z, outer: bool = True) -> bool:
        return self.level(tau, z, outer) <= 1.0

    def outline_covariance(self, tau: float, outer: bool = True) -> np.ndarray:
        """(2, 2) S of the domain's (x, y) projection {p : p^T S^-1 p <= 1} at ``tau``."""
        if self.tube is not None:
            r = self.tube[self._index(min(max(tau, 0.0), self.duration))] * (1.0 if outer else 0.5)
            return np.eye(2) * r * r
        P = (self.outer_domain if outer else self.domain)[self._index(min(max(tau, 0.0), self.duration))]
        T = state_rotation(self.quarter_turns)
        return (T @ np.linalg.inv(P) @ T.T)[:2, :2]


def policy_segment(library, node: int, cost: float = 0.0) -> Segment:
    """The library's node placed in the map frame, as a segment."""
    pl = library.placement(int(node))
    p, r = pl.policy, pl.quarter_turns
    label = SegmentLabel(int(node), int(library.policy[node]), p.name, float(pl.origin[0]),
                         float(pl.origin[1]), r * math.pi / 2.0)
    return Segment("policy", label, p.t, pl.position(), pl.velocity(), pl.acceleration(),
                   rotate_shape(p.body_angles, r), rotate_shape(p.body_rates, r),
                   rotate_shape(p.body_accels, r), domain=p.domain, outer_domain=p.outer_domain,
                   quarter_turns=r, cost=float(cost), meta={"policy_kind": p.kind})


def connect_segment(motion, cost: float) -> Segment:
    """A ``connecting.ConnectingMotion`` as a segment with its tube domain."""
    label = SegmentLabel(-1, -1, motion.kind, float(motion.start[0]), float(motion.start[1]), 0.0)
    return Segment(motion.kind, label, motion.t, motion.position, motion.velocity,
                   motion.acceleration, motion.body_angles, motion.body_rates,
                   motion.body_accels, tube=np.asarray(motion.tube, float),
                   tube_velocity=float(motion.tube_velocity), cost=float(cost),
                   meta={"planner_sse": motion.planner_sse})


def join(segments: list[Segment], from_ns: int) -> tuple[int, np.ndarray, dict]:
    """One reference through ``segments`` (consecutive in time), starting at the sample
    of the first at or before ``from_ns``: (start stamp ns, times s from it, arrays)."""
    first = segments[0]
    k0 = first._index((from_ns - first.start_ns) / NS)
    stamps, parts = [], {f: [] for f in REFERENCE_FIELDS}
    last = None
    for i, seg in enumerate(segments):
        ts = seg.times_ns()
        keep = np.arange(k0 if i == 0 else 0, len(ts))
        if last is not None:
            keep = keep[ts[keep] > last]          # a shared junction sample appears once
        if keep.size == 0:
            continue
        stamps.append(ts[keep])
        for f in REFERENCE_FIELDS:
            parts[f].append(getattr(seg, f)[keep])
        last = ts[keep][-1]
    stamps = np.concatenate(stamps)
    start = int(stamps[0])
    return start, (stamps - start) / NS, {f: np.concatenate(v) for f, v in parts.items()}
