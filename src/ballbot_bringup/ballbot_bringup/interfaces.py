"""docs/interfaces.md, generated from what the nodes really declare.

``python -m ballbot_bringup.interfaces [--write]`` creates every node of the stack
in-process (no spinning), reads its publishers, subscriptions, services, actions and
parameters (type, default, read-only, range, description) and renders them with the
notes below (frames and units of each topic and service). The test
``tests/test_interfaces_doc.py`` fails when docs/interfaces.md differs from what this
renders, so the page cannot drift from the code; every topic and service needs a note.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from .container import COMPONENTS

ROOT = Path(__file__).resolve().parents[3]
DOC = ROOT / "docs" / "interfaces.md"

#: every executable of the stack: (module, class) of its node
NODES: dict[str, tuple[str, str]] = {
    **COMPONENTS,
    "shape_planner": ("ballbot_planner.nodes.shape_planner", "ShapePlannerNode"),
    "navigator": ("ballbot_planner.nodes.navigator", "NavigatorNode"),
    "localizer": ("ballbot_localization.nodes.localizer", "LocalizerNode"),
    "frame_publisher": ("ballbot_localization.nodes.frame_publisher", "FramePublisherNode"),
}
PACKAGES = {"hw_sim": "ballbot_hw_sim", "map_server": "ballbot_hw_sim",
            "shape_planner": "ballbot_planner", "navigator": "ballbot_planner",
            "localizer": "ballbot_localization", "frame_publisher": "ballbot_localization"}

#: topic or service (relative name) -> frames, units, meaning
NOTES: dict[str, str] = {
    "clock": "simulated time (rosgraph_msgs/Clock), at hw_sim's clock_rate",
    "imu/data": "frame imu_link; body orientation (quaternion, map heading), rates (rad/s, body), specific force (m/s^2); noisy",
    "joint_states": "ball_x, ball_y (drive encoder angles, rad), yaw (body on drive unit, rad), leg_1..3 (m, 0 = retracted), arm joints (rad) with the arms model",
    "hoof_contacts": "the three hoof switches; reset_stamp = first tick after the latest hw_sim/reset (0: none)",
    "scan": "frame laser; 10 Hz, 180 deg, 0.36 deg steps, ranges in m",
    "ground_truth/odom": "true state, frame map, child base_footprint (ball centre on the floor, body heading); evaluation only",
    "ground_truth/state": "true full state (BallbotState), frame map; evaluation only",
    "hw_sim/status": "ok | watchdog | fallen (latched)",
    "hw_sim/disturbance": "the push being applied (N, frame map); a zero wrench when it ends",
    "hw_sim/contacts": "the body's and ball's contacts with the map's walls and dynamic obstacles (ballbot_msgs/Contacts, frame map: point m, normal, penetration m, force N); every period while touching, one empty message when it ends",
    "ball_motor_cmd": "four roller currents (A), stamp = the sensor tick it answers, frame drive_unit",
    "yaw_cmd": "yaw drive torque (N m), stamp = the tick it answers",
    "leg_cmd": "leg screw speeds (m/s, positive extends), stamp = the tick it answers",
    "arm_cmd": "arm joint torques (N m) by joint name",
    "ballbot_state": "estimated full state, frame odom (m, m/s, rad, rad/s), with the mode the controllers act in",
    "odom": "frame odom, child base_footprint (REP-105): pose in odom, twist in the child frame",
    "mode": "the current mode (BallbotState.MODE_*), latched; owned by leg_controller",
    "body_angle_cmd": "desired body lean [roll, pitch] (rad) with rate and acceleration feedforward, frame odom",
    "cmd_vel": "geometry_msgs/Twist; in balance or station_keep it starts teleop: linear.x, linear.y (m/s) in the body's heading frame, angular.z (rad/s) the yaw rate (teleop_twist_* conventions), ended by leg_controller's teleop_timeout (stop, keep station); in velocity mode linear.x, linear.y in the odom frame, zero after cmd_vel_timeout; refused with the reason at rest, navigating, learning, repeating",
    "reference_trajectory": "planned position and shape to track in navigate and repeat modes, frame odom; stamp = start (0: next tick)",
    "learned_path": "nav_msgs/Path of the ball centre recorded in learn mode, frame odom, latched; twice a second while learning, once when it ends or a path is loaded (shape_planner subscribes to ballbot_state in learn and repeat only)",
    "arm_trajectory": "arm joint trajectory (trajectory_msgs/JointTrajectory); stamp = start (0: on receipt)",
    "heading_cmd": "desired heading (rad, odom frame, continuous: +2 pi is a full turn)",
    "diagnostics": "diagnostic_msgs/DiagnosticArray: health, rates, faults",
    "map": "nav_msgs/OccupancyGrid, frame map, latched",
    "goal_pose": "geometry_msgs/PoseStamped goal, frame map (RViz 2D Goal Pose)",
    "surveillance_goals": "geometry_msgs/PoseArray: cyclic goals, frame map",
    "navigator/status": "state (idle | planning | executing | recovering | succeeded | failed), goal, active policy, cost to goal, last error; >= 2 Hz",
    "plan": "nav_msgs/Path of the reference motion to the goal, frame map",
    "policy_markers": "visualization_msgs/MarkerArray: policy domains, the active policy, the tree near the robot",
    "/tf": "tf2_msgs/TFMessage (REP-105/120)",
    "/tf_static": "tf2_msgs/TFMessage: fixed links (imu_link, laser, leg mounts), latched",
    "robot_description": "the URDF generated from the parameters (std_msgs/String), latched",
    "initialpose": "geometry_msgs/PoseWithCovarianceStamped, frame map (RViz 2D Pose Estimate)",
    "localization/pose": "geometry_msgs/PoseWithCovarianceStamped, frame map (amcl_pose style)",
    "particles": "geometry_msgs/PoseArray of the filter's particles, frame map",
    "shape_planner/plan": "plan a shape trajectory for a desired motion (ballbot_msgs/PlanShapeTrajectory)",
    "set_mode": "rest | balance | station_keep | velocity | navigate | learn (compliant, records the path) | repeat (tracks the learned path); refused with the reason when unsafe",
    "hw_sim/apply_disturbance": "push: force (N, map frame) for a duration (s) at a height (m above the ball centre on the body axis; 0: the CoM; below 0 down to -r: a kick at the ball)",
    "learned_path/save": "write the learned path to a YAML file (ballbot_msgs/PathFile: path)",
    "learned_path/load": "read a learned path from a YAML file; it is published on learned_path and repeated next",
    "hw_sim/reset": "teleport: x, y (m, map), yaw, roll, pitch (rad), legs_down",
    "hw_sim/set_obstacles": "replace the dynamic obstacles (circles and boxes, m, m/s): the laser sees them and the robot collides with them",
    "localizer/global_localization": "forget the pose and localize globally (std_srvs/Empty)",
    "navigate_to_pose": "the goal as an action with feedback, cancel and preemption",
}

HEADER = """# Interfaces

Every node of the stack with its topics, services, actions and parameters, as the nodes
declare them (generated by `./ballbot exec -- python -m ballbot_bringup.interfaces
--write`; a test checks that this page matches the code). Names are relative: a
namespace or a remap moves them. SI units; frames follow REP-103/105/120 (`map`,
`odom`, `base_footprint`, `base_link`, `imu_link`, `laser`). All nodes accept
`use_sim_time`; the launch descriptions set it and hw_sim publishes `clock`.

## Quality of service

| streams | profile | why |
| --- | --- | --- |
| sensors in real time: `imu/data`, `joint_states`, `hoof_contacts`, `scan` | best effort, keep last 5 (ROS's sensor-data profile) | a late sample is worth less than the next one, and a reliable stream makes the driver wait for slow readers. Subscribers take this profile too, which matches a reliable publisher as well |
| the same sensors in lockstep | reliable, keep last 10 | the simulation waits for the controllers' answer to every tick: no tick may be lost |
| states and commands: `ballbot_state`, `odom`, `*_cmd`, `cmd_vel`, references, ground truth | reliable, keep last 10 | every period's command counts; a lost one is a missed period |
| `mode`, `hw_sim/status`, `map`, `robot_description`, `/tf_static`, `localization/pose` | reliable, transient local, keep last 1 | late joiners need the current value |
| `/tf` | reliable, keep last 100 | as tf2_ros's broadcasters and listeners |

A recording of a real-time run records the sensor streams as best effort: a message
lost on the way is lost to the bag too (none is in lockstep).
"""


def _qos(profile) -> str:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    rel = "reliable" if profile.reliability == ReliabilityPolicy.RELIABLE else "best effort"
    dur = ", transient local" if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL else ""
    return f"{rel}{dur}, depth {profile.depth}"


def _type(cls) -> str:
    module = cls.__module__.split(".")
    return f"{module[0]}/{module[1]}/{cls.__name__}" if len(module) > 1 else cls.__name__


def _relative(name: str, node_name: str) -> str:
    """The name as the contract writes it (relative, except the absolute /tf ones)."""
    return name if name in ("/tf", "/tf_static") else name.lstrip("/")


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v) if isinstance(v, str) else str(v)


def describe_node(name: str) -> dict:
    """What node ``name`` declares: publishers, subscriptions, services, actions,
    parameters (created in a private context, destroyed again)."""
    import rclpy
    module, cls = NODES[name]
    node_cls = getattr(importlib.import_module(module), cls)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = node_cls(context=context)
        try:
            return _declared(node, name)
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


def _declared(node, name: str) -> dict:
    internal = {"/rosout", "/parameter_events"}
    pubs = sorted({(_relative(p.topic_name, name), _type(p.msg_type), _qos(p.qos_profile))
                   for p in node.publishers if p.topic_name not in internal})
    subs = sorted({(_relative(s.topic_name, name), _type(s.msg_type), _qos(s.qos_profile))
                   for s in node.subscriptions if s.topic_name not in internal | {"/clock"}})
    param_services = ("describe_parameters", "get_parameter_types", "get_parameters",
                      "list_parameters", "set_parameters", "set_parameters_atomically",
                      "get_type_description")
    services = sorted({(_relative(node.resolve_service_name(s.srv_name), name), _type(s.srv_type))
                       for s in node.services
                       if s.srv_name.rsplit("/", 1)[-1] not in param_services})
    from rclpy.action.graph import get_action_server_names_and_types_by_node
    actions = sorted({(_relative(action, name), kind)
                      for action, kinds in get_action_server_names_and_types_by_node(
                          node, node.get_name(), node.get_namespace())
                      for kind in kinds})
    params = []
    names = sorted(node._parameters)
    for pname, descriptor in zip(names, node.describe_parameters(names)):
        value = node.get_parameter(pname).value
        bounds = ""
        if descriptor.floating_point_range:
            r = descriptor.floating_point_range[0]
            bounds = f"[{r.from_value:g}, {r.to_value:g}]"
        elif descriptor.integer_range:
            r = descriptor.integer_range[0]
            bounds = f"[{r.from_value}, {r.to_value}]"
        access = "read-only" if descriptor.read_only else "settable"
        params.append((pname, type(value).__name__, _value(value),
                       f"{access} {bounds}".strip(), descriptor.description))
    doc = (sys.modules[node.__class__.__module__].__doc__ or "").strip().split("\n")[0]
    return {"summary": doc, "publishes": pubs, "subscribes": subs, "services": services,
            "actions": actions, "parameters": params}


def _table(header: list[str], rows) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    for row in rows:
        out.append("| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |")
    return out


def render(names=None) -> str:
    """The page for the nodes ``names`` (default: every node that imports here)."""
    lines = [HEADER.rstrip(), ""]
    missing_notes = []
    for name in names or NODES:
        try:
            d = describe_node(name)
        except ModuleNotFoundError:
            continue                      # a node not in this build (yet)
        pkg = PACKAGES.get(name, "ballbot_control")
        lines += [f"## `{name}` ({pkg})", "", d["summary"], ""]
        for key, title in (("publishes", "Publishes"), ("subscribes", "Subscribes")):
            if d[key]:
                rows = []
                for topic, kind, qos in d[key]:
                    note = NOTES.get(topic)
                    if note is None:
                        missing_notes.append(topic)
                    rows.append((f"`{topic}`", kind, qos, note or ""))
                lines += [f"{title}:", ""] + _table(["topic", "type", "QoS", "notes"], rows) + [""]
        for key, title in (("services", "Services"), ("actions", "Actions")):
            if d[key]:
                rows = []
                for srv, kind in d[key]:
                    note = NOTES.get(srv)
                    if note is None:
                        missing_notes.append(srv)
                    rows.append((f"`{srv}`", kind, note or ""))
                lines += [f"{title}:", ""] + _table(["name", "type", "notes"], rows) + [""]
        lines += ["Parameters:", ""] + _table(
            ["name", "type", "default", "access", "description (units)"],
            [(f"`{p}`", t, f"`{v}`", a, desc) for p, t, v, a, desc in d["parameters"]]) + [""]
    if missing_notes:
        raise ValueError(f"interfaces without a note (frames, units): {sorted(set(missing_notes))}")
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write", action="store_true", help=f"write {DOC}")
    args = ap.parse_args(argv)
    text = render()
    if args.write:
        DOC.write_text(text)
        print(f"wrote {DOC}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
