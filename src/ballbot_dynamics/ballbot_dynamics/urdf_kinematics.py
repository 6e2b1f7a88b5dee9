"""The kinematic tree of a URDF and its joint transforms (ROS-free).

What robot_state_publisher computes, for any URDF: each joint is a transform from
its parent link to its child link, ``origin * motion(q)``, where ``origin`` is the
joint's ``<origin xyz rpy>`` and the motion is a rotation by q about ``<axis>``
(revolute, continuous) or a translation by q along it (prismatic); fixed joints have
none. Floating and planar joints carry no joint state: they are reported and left
to whoever publishes that transform.

Malformed URDF (not XML, no robot, a joint naming an unknown link, a link with two
parents, a cycle, a bad number) raises ``UrdfError`` naming the problem.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from .transforms import Transform, quat_from_axis_angle

__all__ = ["UrdfError", "Joint", "KinematicTree", "MOVING_TYPES"]

MOVING_TYPES = ("revolute", "continuous", "prismatic")
_KNOWN_TYPES = MOVING_TYPES + ("fixed", "floating", "planar")


class UrdfError(ValueError):
    """The URDF text is malformed; the message says where."""


@dataclass(frozen=True)
class Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: Transform
    axis: tuple[float, float, float]
    lower: float = -math.inf
    upper: float = math.inf

    def transform(self, position: float = 0.0) -> Transform:
        """parent link -> child link at joint position ``position`` (rad or m)."""
        if self.type in ("revolute", "continuous"):
            return self.origin * Transform(rotation=quat_from_axis_angle(self.axis, position))
        if self.type == "prismatic":
            return self.origin * Transform(translation=np.asarray(self.axis) * position)
        return self.origin


def _floats(text: str | None, n: int, where: str, default: tuple) -> tuple:
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        raise UrdfError(f"{where}: not numbers: {text!r}") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise UrdfError(f"{where}: expected {n} finite numbers, got {text!r}")
    return values


class KinematicTree:
    """Links and joints of a URDF, checked to form one tree."""

    def __init__(self, urdf_text: str):
        try:
            root = ET.fromstring(urdf_text)
        except ET.ParseError as exc:
            raise UrdfError(f"URDF is not valid XML: {exc}") from None
        if root.tag != "robot":
            raise UrdfError(f"URDF root element must be <robot>, got <{root.tag}>")
        self.name = root.get("name", "")
        self.links = [link.get("name") for link in root.findall("link")]
        if not self.links or any(not n for n in self.links):
            raise UrdfError("URDF has no links, or a link without a name")
        if len(set(self.links)) != len(self.links):
            raise UrdfError("URDF names a link twice")
        self.joints: dict[str, Joint] = {}
        for el in root.findall("joint"):
            joint = self._joint(el)
            if joint.name in self.joints:
                raise UrdfError(f"URDF names joint {joint.name!r} twice")
            self.joints[joint.name] = joint
        self._check_tree()

    def _joint(self, el) -> Joint:
        name, kind = el.get("name"), el.get("type")
        where = f"joint {name!r}"
        if not name or kind not in _KNOWN_TYPES:
            raise UrdfError(f"{where}: missing name or unknown type {kind!r}")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise UrdfError(f"{where}: needs <parent link> and <child link>")
        p, c = parent.get("link"), child.get("link")
        for link in (p, c):
            if link not in self.links:
                raise UrdfError(f"{where}: unknown link {link!r}")
        origin = el.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, 3, f"{where} origin xyz", (0.0,) * 3)
        rpy = _floats(origin.get("rpy") if origin is not None else None, 3, f"{where} origin rpy", (0.0,) * 3)
        axis_el = el.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, f"{where} axis", (1.0, 0.0, 0.0))
        n = math.sqrt(sum(a * a for a in axis))
        if kind in MOVING_TYPES and n < 1e-12:
            raise UrdfError(f"{where}: zero axis")
        axis = tuple(a / n for a in axis) if n > 0 else axis
        lower, upper = -math.inf, math.inf
        limit = el.find("limit")
        if kind in ("revolute", "prismatic"):
            if limit is None:
                raise UrdfError(f"{where}: a {kind} joint needs <limit>")
            lower = _floats(limit.get("lower"), 1, f"{where} limit lower", (0.0,))[0]
            upper = _floats(limit.get("upper"), 1, f"{where} limit upper", (0.0,))[0]
        return Joint(name, kind, p, c, Transform.from_rpy(xyz, rpy), axis, lower, upper)

    def _check_tree(self) -> None:
        parent_of: dict[str, str] = {}
        for j in self.joints.values():
            if j.child in parent_of:
                raise UrdfError(f"link {j.child!r} has two parent joints")
            parent_of[j.child] = j.name
        roots = [link for link in self.links if link not in parent_of]
        if len(roots) != 1:
            raise UrdfError(f"URDF must have exactly one root link, got {roots}")
        self.root = roots[0]
        for link in self.links:                       # every link reaches the root
            seen, cur = set(), link
            while cur in parent_of:
                if cur in seen:
                    raise UrdfError(f"URDF joints form a cycle through {cur!r}")
                seen.add(cur)
                cur = self.joints[parent_of[cur]].parent
        self.parent_joint = parent_of

    @property
    def moving_joints(self) -> list[Joint]:
        return [j for j in self.joints.values() if j.type in MOVING_TYPES]

    @property
    def fixed_joints(self) -> list[Joint]:
        return [j for j in self.joints.values() if j.type == "fixed"]

    @property
    def unpublished_joints(self) -> list[Joint]:
        """Floating and planar joints: no joint state gives their transform."""
        return [j for j in self.joints.values() if j.type in ("floating", "planar")]

    def fixed_transforms(self) -> list[tuple[Joint, Transform]]:
        """(joint, parent -> child) of every fixed joint (for /tf_static)."""
        return [(j, j.transform()) for j in self.fixed_joints]

    def joint_transforms(self, positions: dict[str, float]) -> list[tuple[Joint, Transform]]:
        """(joint, parent -> child) of the moving joints named in ``positions``
        (name -> rad or m); others are left out (no state, no transform)."""
        out = []
        for j in self.moving_joints:
            q = positions.get(j.name)
            if q is None or not math.isfinite(q):
                continue
            out.append((j, j.transform(q)))
        return out

    def link_pose(self, link: str, positions: dict[str, float]) -> Transform:
        """root -> ``link`` for joint ``positions`` (joints missing there at 0)."""
        if link not in self.links:
            raise KeyError(f"unknown link {link!r}")
        chain = Transform()
        cur = link
        while cur in self.parent_joint:
            j = self.joints[self.parent_joint[cur]]
            chain = j.transform(positions.get(j.name, 0.0)) * chain
            cur = j.parent
        return chain
