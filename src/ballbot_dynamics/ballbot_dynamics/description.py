"""The robot description: geometry of the ballbot and its URDF, generated (ROS-free).

One source of truth: the URDF is built from the model parameters (``load_params``:
ball radius, masses, inertias, body CoM height, arm geometry), the hardware numbers
(legs, sensor mounts, joint limits; ``hardware_parameters``) and the shell shape of
``config/robot_description.yaml``. Nothing here is typed twice.

Links and joints (REP-120; the joint names are those of ``joint_states``):

* ``base_link``: the body, origin at the ball centre, z along the body axis, x the
  body's front. The root of the URDF: ``base_footprint -> base_link`` is the body tilt,
  a state and not a joint, published from the state estimate
  (``ballbot_dynamics.frames.body_tilt``).
* ``imu_link`` (fixed, ``imu.height`` up the body axis) and ``laser`` (fixed,
  ``laser.forward`` ahead, ``laser.height`` above the floor when upright), oriented as
  the body.
* ``yaw`` (continuous): ``base_link -> drive_unit``, axis -z: the drive unit is the body
  turned back by psi (the yaw encoder measures the body relative to the drive unit).
* ``ball_x`` (continuous about the drive unit's y) and ``ball_y`` (about its -x):
  ``drive_unit -> ball_x_link -> ball``, the ball angles relative to the body
  (ball centre x = r (theta_x + phi_y), y = r (theta_y - phi_x)). Two successive
  rotations only draw the ball's spin; it is a sphere either way.
* ``leg_i_mount`` (fixed) places the screw frame ``leg_i_screw`` at the attachment
  point a_i with z up the screw (-d_i, see ballbot_hw_sim.legs); ``leg_i`` (prismatic
  along -z, 0 = retracted .. ``max_length``) moves ``leg_i_hoof``, the hoof, to
  a_i + s_i d_i.
* with arms (``ballbot_3d_arms``): ``arm_<side>_1`` (revolute about -y at the shoulder
  (0, +-d_y, d_z)) and ``arm_<side>_2`` (about the swung x) give the arm frame
  A = Ry(-a1) Rx(a2) of the model; the arm points along -z of ``arm_<side>_link`` to
  ``arm_<side>_hand`` (fixed, l_a down), the end mass.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

from .config import load_yaml
from .params import load_params

__all__ = ["LegMounts", "RobotGeometry", "hardware_parameters", "robot_geometry", "urdf",
           "DESCRIBED_MODELS", "BASE_LINK", "BASE_FOOTPRINT", "IMU_LINK", "LASER_LINK",
           "JOINT_NAMES", "ARM_JOINT_NAMES"]

DESCRIBED_MODELS = ("ballbot_3d", "ballbot_3d_arms")
BASE_LINK, BASE_FOOTPRINT, IMU_LINK, LASER_LINK = "base_link", "base_footprint", "imu_link", "laser"
JOINT_NAMES = ("ball_x", "ball_y", "yaw", "leg_1", "leg_2", "leg_3")
ARM_JOINT_NAMES = ("arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2")

#: hardware parameter keys the description reads (``hardware_parameters``)
HARDWARE_KEYS = ("legs.azimuths", "legs.attach_radius", "legs.attach_height", "legs.splay",
                 "legs.max_length", "legs.max_speed", "legs.stall_force", "imu.height",
                 "laser.forward", "laser.height", "arms.lower", "arms.upper", "arms.max_torque",
                 "yaw.max_torque")


def _flatten(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def hardware_parameters() -> dict:
    """The hardware numbers of the description that are not model parameters (legs,
    sensor mounts, joint limits): ``HARDWARE_KEYS`` -> value.

    They are read from ballbot_hw_sim's ``config/hw_sim.yaml`` (``legs.*``, ``imu.*``,
    ``laser.*``, ``arms.*``) until they move into this package; this function is the one
    place that knows where they live.
    """
    doc = load_yaml("ballbot_hw_sim", "hw_sim.yaml")
    flat = _flatten(doc["hw_sim"]["ros__parameters"])
    missing = [k for k in HARDWARE_KEYS if k not in flat]
    if missing:
        raise KeyError(f"hardware parameters missing from hw_sim.yaml: {missing}")
    return {k: flat[k] for k in HARDWARE_KEYS}


@dataclass(frozen=True)
class LegMounts:
    """The three screw legs (body frame, see ballbot_hw_sim.legs)."""
    azimuths: tuple[float, float, float]  # rad
    attach_radius: float                  # m
    attach_height: float                  # m above the ball centre along the body axis
    splay: float                          # rad, screw axis outwards from the body axis
    max_length: float                     # m
    max_speed: float                      # m/s
    stall_force: float                    # N

    def attach(self, i: int) -> tuple[float, float, float]:
        a = self.azimuths[i]
        return (self.attach_radius * math.cos(a), self.attach_radius * math.sin(a),
                self.attach_height)


@dataclass(frozen=True)
class RobotGeometry:
    """Everything the URDF is made of (SI units, body frame at the ball centre)."""
    model: str
    params: dict
    legs: LegMounts
    imu_height: float          # m above the ball centre, along the body axis
    laser_forward: float       # m ahead of the body axis
    laser_height: float        # m above the floor (upright body)
    arm_lower: tuple           # rad, joint limits in ARM_JOINT_NAMES order
    arm_upper: tuple
    arm_max_torque: float      # N m
    yaw_max_torque: float      # N m
    shape: dict = field(default_factory=dict)

    @property
    def has_arms(self) -> bool:
        return self.model == "ballbot_3d_arms"

    @property
    def ball_radius(self) -> float:
        return float(self.params["r"])

    @property
    def imu_in_base_link(self) -> tuple[float, float, float]:
        return (0.0, 0.0, self.imu_height)

    @property
    def laser_in_base_link(self) -> tuple[float, float, float]:
        return (self.laser_forward, 0.0, self.laser_height - self.ball_radius)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES + (ARM_JOINT_NAMES if self.has_arms else ())


def robot_geometry(model: str = "ballbot_3d") -> RobotGeometry:
    """The description numbers of ``model`` (``DESCRIBED_MODELS``)."""
    if model not in DESCRIBED_MODELS:
        raise ValueError(f"no robot description for model {model!r}; expected one of "
                         f"{list(DESCRIBED_MODELS)}")
    hw = hardware_parameters()
    legs = LegMounts(tuple(float(a) for a in hw["legs.azimuths"]), float(hw["legs.attach_radius"]),
                     float(hw["legs.attach_height"]), float(hw["legs.splay"]),
                     float(hw["legs.max_length"]), float(hw["legs.max_speed"]),
                     float(hw["legs.stall_force"]))
    if len(legs.azimuths) != 3:
        raise ValueError(f"legs.azimuths: three legs expected, got {legs.azimuths}")
    return RobotGeometry(model, dict(load_params(model)), legs, float(hw["imu.height"]),
                         float(hw["laser.forward"]), float(hw["laser.height"]),
                         tuple(float(v) for v in hw["arms.lower"]),
                         tuple(float(v) for v in hw["arms.upper"]),
                         float(hw["arms.max_torque"]), float(hw["yaw.max_torque"]),
                         load_yaml("ballbot_dynamics", "robot_description.yaml"))


# ------------------------------------------------------------------------------- URDF
def _num(v: float) -> str:
    return f"{float(v):.9g}" if abs(v) > 1e-15 else "0"


def _vec(*values) -> str:
    return " ".join(_num(v) for v in values)


class _Urdf:
    def __init__(self, name: str):
        self.root = ET.Element("robot", name=name)
        for color, rgba in (("body", "0.85 0.85 0.9 1"), ("ball", "0.15 0.15 0.15 1"),
                            ("metal", "0.6 0.6 0.65 1"), ("sensor", "0.1 0.3 0.8 1")):
            mat = ET.SubElement(self.root, "material", name=color)
            ET.SubElement(mat, "color", rgba=rgba)

    def link(self, name, visuals=(), inertial=None, collision=False):
        """A link; ``visuals``: ((kind, attrs), xyz, material) each; ``collision``: the
        first visual is also the collision shape."""
        link = ET.SubElement(self.root, "link", name=name)
        if inertial is not None:
            mass, com, (ixx, iyy, izz) = inertial
            el = ET.SubElement(link, "inertial")
            ET.SubElement(el, "origin", xyz=_vec(*com), rpy="0 0 0")
            ET.SubElement(el, "mass", value=_num(mass))
            ET.SubElement(el, "inertia", ixx=_num(ixx), ixy="0", ixz="0", iyy=_num(iyy),
                          iyz="0", izz=_num(izz))
        for k, (geometry, xyz, material) in enumerate(visuals):
            for tag in ("visual", "collision") if collision and k == 0 else ("visual",):
                el = ET.SubElement(link, tag)
                ET.SubElement(el, "origin", xyz=_vec(*xyz), rpy="0 0 0")
                kind, attrs = geometry
                ET.SubElement(ET.SubElement(el, "geometry"), kind,
                              **{a: (_vec(*v) if isinstance(v, tuple) else _num(v))
                                 for a, v in attrs.items()})
                if tag == "visual":
                    ET.SubElement(el, "material", name=material)
        return link

    def joint(self, name, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None,
              limit=None):
        j = ET.SubElement(self.root, "joint", name=name, type=kind)
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=child)
        ET.SubElement(j, "origin", xyz=_vec(*xyz), rpy=_vec(*rpy))
        if axis is not None:
            ET.SubElement(j, "axis", xyz=_vec(*axis))
        if limit is not None:
            ET.SubElement(j, "limit", **{k: _num(v) for k, v in limit.items()})
        return j

    def text(self) -> str:
        ET.indent(self.root, space="  ")
        return '<?xml version="1.0"?>\n' + ET.tostring(self.root, encoding="unicode") + "\n"


def urdf(model: str = "ballbot_3d", geometry: RobotGeometry | None = None) -> str:
    """The URDF (XML text) of ``model``, generated from its description numbers."""
    g = geometry or robot_geometry(model)
    p, s, r = g.params, g.shape, g.ball_radius
    u = _Urdf("ballbot_arms" if g.has_arms else "ballbot")
    body_r, top, bottom = float(s["body"]["radius"]), float(s["body"]["top"]), float(s["body"]["bottom"])
    body_len = top - r - bottom
    if body_len <= 0:
        raise ValueError("robot_description.yaml: body top must be above the ball and its bottom")
    u.link(BASE_LINK, [(("cylinder", {"radius": body_r, "length": body_len}),
                        (0, 0, bottom + 0.5 * body_len), "body")],
           inertial=(p["m_b"], (0, 0, p["l"]), (p["I_xx"], p["I_yy"], p["I_zz"])), collision=True)
    u.link(IMU_LINK)
    u.joint("imu_joint", "fixed", BASE_LINK, IMU_LINK, xyz=g.imu_in_base_link)
    u.link(LASER_LINK, [(("box", {"size": tuple(float(v) for v in s["laser"]["size"])}),
                         (0, 0, 0), "sensor")])
    u.joint("laser_joint", "fixed", BASE_LINK, LASER_LINK, xyz=g.laser_in_base_link)
    u.link("drive_unit")
    u.joint("yaw", "continuous", BASE_LINK, "drive_unit", axis=(0, 0, -1),
            limit={"effort": g.yaw_max_torque, "velocity": 10.0})
    u.link("ball_x_link")
    u.joint("ball_x", "continuous", "drive_unit", "ball_x_link", axis=(0, 1, 0))
    u.link("ball", [(("sphere", {"radius": r}), (0, 0, 0), "ball")],
           inertial=(p["m_w"], (0, 0, 0), (p["I_w"],) * 3), collision=True)
    u.joint("ball_y", "continuous", "ball_x_link", "ball", axis=(-1, 0, 0))
    _legs(u, g)
    if g.has_arms:
        _arms(u, g)
    return u.text()


def _legs(u: _Urdf, g: RobotGeometry) -> None:
    legs, s = g.legs, g.shape["legs"]
    screw_r, hoof_r = float(s["radius"]), float(s["hoof_radius"])
    for i in range(3):
        n = i + 1
        screw, hoof = f"leg_{n}_screw", f"leg_{n}_hoof"
        u.link(screw)
        # z up the screw (-d_i): Rz(alpha) Ry(-splay) maps e_z to -d_i
        u.joint(f"leg_{n}_mount", "fixed", BASE_LINK, screw, xyz=legs.attach(i),
                rpy=(0.0, -legs.splay, legs.azimuths[i]))
        # the screw rod above the hoof, and the ball caster at it
        u.link(hoof, [(("cylinder", {"radius": screw_r, "length": legs.max_length}),
                       (0, 0, 0.5 * legs.max_length), "metal"),
                      (("sphere", {"radius": hoof_r}), (0, 0, 0), "ball")])
        u.joint(f"leg_{n}", "prismatic", screw, hoof, axis=(0, 0, -1),
                limit={"lower": 0.0, "upper": legs.max_length, "effort": legs.stall_force,
                       "velocity": legs.max_speed})


def _arms(u: _Urdf, g: RobotGeometry) -> None:
    p, s = g.params, g.shape["arms"]
    l_a = float(p["l_a"])
    for k, (side, sign) in enumerate((("left", 1.0), ("right", -1.0))):
        shoulder, link, hand = f"arm_{side}_shoulder", f"arm_{side}_link", f"arm_{side}_hand"
        lim = [{"lower": g.arm_lower[2 * k + j], "upper": g.arm_upper[2 * k + j],
                "effort": g.arm_max_torque, "velocity": 5.0} for j in (0, 1)]
        u.link(shoulder)
        u.joint(f"arm_{side}_1", "revolute", BASE_LINK, shoulder, xyz=(0, sign * p["d_y"], p["d_z"]),
                axis=(0, -1, 0), limit=lim[0])
        u.link(link, [(("cylinder", {"radius": float(s["radius"]), "length": l_a}),
                       (0, 0, -0.5 * l_a), "metal")])
        u.joint(f"arm_{side}_2", "revolute", shoulder, link, axis=(1, 0, 0), limit=lim[1])
        u.link(hand, [(("sphere", {"radius": float(s["hand_radius"])}), (0, 0, 0), "metal")],
               inertial=(p["m_a"], (0, 0, 0), (p["I_a_xx"], p["I_a_yy"], p["I_a_zz"])))
        u.joint(f"arm_{side}_hand_joint", "fixed", link, hand, xyz=(0, 0, -l_a))


def main(argv=None) -> int:
    """``python -m ballbot_dynamics.description [MODEL]``: print the URDF."""
    import sys
    args = sys.argv[1:] if argv is None else argv
    print(urdf(args[0] if args else "ballbot_3d"), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
