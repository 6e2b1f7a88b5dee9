"""The launch descriptions, written once (ROS-free).

``./ballbot launch NAME`` (ballbot_bringup.launcher), the ``launch_ros`` files in
``launch/`` (``ros2 launch ballbot_bringup sim.launch.py`` on an apt install) and the
benches' harness (ballbot_bringup.graph_run.GraphRun, which adds its own overrides
with :func:`with_params`) all build their processes from :func:`describe`. A node's parameters come from its own
package's ``config/<executable>.yaml`` (the defaults it declares) plus the overrides
that the launch options imply here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable


@dataclass(frozen=True)
class NodeSpec:
    """One process of a launch description."""
    package: str
    executable: str
    params: dict[str, Any] = field(default_factory=dict)
    remaps: dict[str, str] = field(default_factory=dict)
    #: "" = the node runs as its own executable; else the process (the ``container``
    #: host) it shares with the other nodes of that name
    host: str = ""

    @property
    def name(self) -> str:
        return self.executable

    @property
    def params_file(self) -> tuple[str, str]:
        """(package, file) of the node's defaults, relative to the package share."""
        return self.package, f"config/{self.executable}.yaml"


@dataclass(frozen=True)
class Option:
    default: str
    help: str
    parse: Callable[[str], Any] = str


def _bool(text: str) -> bool:
    value = text.strip().lower()
    if value in ("true", "1", "yes", "on"):
        return True
    if value in ("false", "0", "no", "off"):
        return False
    raise ValueError(f"expected true or false, got {text!r}")


def _rate(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or not 10.0 <= value <= 2000.0:
        raise ValueError(f"control rate must be within 10..2000 Hz, got {text!r}")
    return value


def _non_negative(text: str, what: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"{what} must be a finite number >= 0, got {text!r}")
    return value


def _map_name(text: str) -> str:
    if not text.strip():
        raise ValueError("map must name a shipped map (lab, empty, corridor) or a YAML path")
    return text.strip()


def _compose(text: str) -> str:
    """compose:= all | true | false -> "all" | "control" | ""."""
    if text.strip().lower() == "all":
        return "all"
    try:
        return "control" if _bool(text) else ""
    except ValueError:
        raise ValueError(f"expected all, true or false, got {text!r}") from None


#: Launch options shared by every description: name -> Option.
OPTIONS: dict[str, Option] = {
    "map": Option("lab", "map name (lab, empty, corridor) or path to a Nav2 map YAML",
                  _map_name),
    "rate": Option("200", "control rate of the simulator's sensors and the controllers, Hz",
                   _rate),
    "lockstep": Option("false", "true: the simulation advances only when every controller "
                       "has answered the control period (deterministic)", _bool),
    "legs_down": Option("true", "start at rest on the legs (false: start balancing)", _bool),
    "record": Option("", "record every topic to this rosbag2 (MCAP) directory"),
    "compose": Option("all", "all (the default, the real-time layout): hw_sim and the "
                      "controllers in one process, as on the robot's real-time computer; "
                      "true: the controllers in one process, hw_sim in its own; false: one "
                      "process per node. The same nodes, topics and parameters in every "
                      "layout; nodes of one process hand each other their messages", _compose),
}

#: simulated s per wall s a recorded lockstep graph runs at most (hw_sim's
#: ``lockstep_max_rate``; real time): the recorder, another process, takes a few
#: thousand messages a wall second, what the graph publishes in real time; an
#: unbounded lockstep graph publishes several times more and the bag would lose some
RECORDED_LOCKSTEP_RATE = 1.0

#: (package, executable) of the host of composed nodes
CONTAINER = ("ballbot_bringup", "container")


CONTROLLERS = ("state_estimator", "balance_controller", "outer_loop", "yaw_controller",
               "leg_controller")


def parse_options(pairs: dict[str, str]) -> dict[str, Any]:
    """Launch arguments key:=value -> typed options; unknown keys are an error."""
    unknown = sorted(set(pairs) - set(OPTIONS))
    if unknown:
        raise ValueError(f"unknown launch option(s) {unknown}; known: {sorted(OPTIONS)}")
    out = {}
    for key, option in OPTIONS.items():
        text = pairs.get(key, option.default)
        try:
            out[key] = option.parse(text)
        except ValueError as exc:
            raise ValueError(f"launch option {key}:={text}: {exc}") from None
    return out


def _graph(model: str, arms: bool, options: dict[str, Any]) -> list[NodeSpec]:
    rate = options["rate"]
    compose = options["compose"]
    hosted = {"host": CONTAINER[1]} if compose else {}
    controllers = CONTROLLERS + (("arm_controller",) if arms else ())
    nodes = [NodeSpec("ballbot_hw_sim", "hw_sim", {
        "model": model, "map": options["map"], "lockstep": options["lockstep"],
        "control_rate": rate, "initial.legs_down": options["legs_down"],
        **({"lockstep_max_rate": RECORDED_LOCKSTEP_RATE} if options["record"] else {})},
        **(hosted if compose == "all" else {}))]
    nodes += [NodeSpec("ballbot_control", exe, {"control_rate": rate, "model": model}, **hosted)
              for exe in controllers]
    nodes += [NodeSpec("ballbot_hw_sim", "map_server", {"map": options["map"]}),
              NodeSpec("ballbot_planner", "shape_planner", {}),
              NodeSpec("ballbot_localization", "frame_publisher", {"model": model}),
              NodeSpec("ballbot_localization", "localizer", _initial_pose()),
              NodeSpec("ballbot_planner", "navigator", {})]
    return nodes


def _initial_pose() -> dict:
    """The localizer starts about the simulator's initial pose (hw_sim's config)."""
    from ballbot_dynamics.config import node_defaults
    hw = node_defaults("ballbot_hw_sim", "hw_sim")
    return {"initial_pose.set": True, "initial_pose.x": hw["initial.x"],
            "initial_pose.y": hw["initial.y"], "initial_pose.yaw": hw["initial.yaw"]}


#: name -> (one-line help, builder(options) -> nodes)
DESCRIPTIONS: dict[str, tuple[str, Callable[[dict[str, Any]], list[NodeSpec]]]] = {
    "sim": ("the full graph on the simulated 3D ballbot (no arms)",
            lambda o: _graph("ballbot_3d", False, o)),
    "sim_arms": ("the full graph on the simulated 3D ballbot with two 2-DOF arms",
                 lambda o: _graph("ballbot_3d_arms", True, o)),
}


def describe(name: str, pairs: dict[str, str] | None = None) -> tuple[list[NodeSpec], dict]:
    """The nodes of description ``name`` for launch arguments ``pairs`` (key -> text)."""
    if name not in DESCRIPTIONS:
        raise KeyError(f"unknown launch description '{name}'; known: {sorted(DESCRIPTIONS)}")
    options = parse_options(pairs or {})
    nodes = DESCRIPTIONS[name][1](options)
    for node in nodes:
        node.params.setdefault("use_sim_time", True)
        _coerce_to_declared(node)
    return nodes, options


def param_text(value) -> str:
    """A parameter value as ``-p name:=TEXT`` takes it (YAML: true/false, [a,b])."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(param_text(v) for v in value) + "]"
    return str(value)


def host_command(specs: list[NodeSpec]) -> tuple[str, str, list[str]]:
    """(package, executable, arguments before ``--ros-args``) of the process hosting
    ``specs`` (one host's nodes, ``processes``): the container is told which nodes."""
    return CONTAINER[0], CONTAINER[1], [s.name for s in specs]


def override_args(spec: NodeSpec, scoped: bool = False) -> list[str]:
    """``spec``'s overrides and remaps as ``--ros-args`` arguments (``-p key:=value``,
    ``-r src:=dst``); ``scoped``: addressed to the node by name (``-p node:key:=value``),
    for a process hosting several nodes."""
    prefix = f"{spec.name}:" if scoped else ""
    args = []
    for key, value in spec.params.items():
        args += ["-p", f"{prefix}{key}:={param_text(value)}"]
    for src, dst in spec.remaps.items():
        args += ["-r", f"{prefix}{src}:={dst}"]
    return args


def processes(nodes: list[NodeSpec]) -> list[tuple[str, list[NodeSpec]]]:
    """The processes of a description, in start order: (process name, its nodes). A node
    with a ``host`` shares one process (named after the host) with the other nodes of
    that host, placed where the first of them is."""
    out: list[tuple[str, list[NodeSpec]]] = []
    hosted: dict[str, list[NodeSpec]] = {}
    for node in nodes:
        if not node.host:
            out.append((node.name, [node]))
        elif node.host in hosted:
            hosted[node.host].append(node)
        else:
            hosted[node.host] = [node]
            out.append((node.host, hosted[node.host]))
    return out


def with_params(node: NodeSpec, params: dict[str, Any]) -> NodeSpec:
    """A copy of ``node`` with ``params`` added to its overrides, typed and checked as
    :func:`describe` does (an int for an int parameter, a float for a float one; a
    parameter the node does not declare is refused)."""
    spec = NodeSpec(node.package, node.executable, {**node.params, **params},
                    dict(node.remaps), node.host)
    _coerce_to_declared(spec)
    return spec


def _coerce_to_declared(node: NodeSpec) -> None:
    """Give each override the type the node declares (a rate of 200 for an int
    parameter, 200.0 for a float one): rclpy refuses a parameter of another type.
    Parameters the node does not declare are a bug in this file: refuse them."""
    from ballbot_dynamics.config import node_defaults
    try:
        declared = node_defaults(node.package, node.executable)
    except (FileNotFoundError, ValueError):
        return  # the node's package is not installed here; nothing to check against
    for key, value in list(node.params.items()):
        if key == "use_sim_time":
            continue
        if key not in declared:
            raise ValueError(f"{node.executable} declares no parameter '{key}'")
        default = declared[key]
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            continue
        if isinstance(default, int) and float(value).is_integer():
            node.params[key] = int(value)
        elif isinstance(default, float):
            node.params[key] = float(value)
