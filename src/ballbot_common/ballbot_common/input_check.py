"""What every node refuses on its inputs, defined once per topic and service (ROS-free).

Every message a node takes from DDS and every service request passes ``check(msg,
rules, now_ns)`` before the node sees it (``BallbotNode`` does it for each subscription
and service; messages handed over in-process by the nodes of one process are not
checked again). The first problem found is returned as ``"field: reason"`` with the
field's full path (``points[3].position[0]``, ``header.stamp``) and the message is
dropped; the node logs it and counts it in its diagnostics. Generic rules, for every
field of every message:

* floats must be finite (except the fields a topic allows: a laser's +-inf ranges) and
  at most ``MAX_ABS`` in magnitude (absurd in SI for this robot: a typed-in 1e12);
* unbounded sequences hold at most ``MAX_ELEMENTS`` numbers or ``MAX_MESSAGES``
  messages, unless a topic says otherwise;
* ``builtin_interfaces/Time`` is never negative, ``builtin_interfaces/Duration`` never
  negative; ``header.stamp`` is at most ``max_future`` s ahead of the node's clock
  (once the clock runs);

and per topic (``TOPICS``, ``SERVICES``): the accepted ``header.frame_id`` values (an
empty one means the stream's own frame on the internal streams, never on ``map``,
``scan`` and ``initialpose``; the goals may come in any frame /tf relates to ``map``,
which the navigator checks), the
accepted strings (modes, statuses), sequence sizes, fields that must not be negative.
The meaning of values within these bounds (a goal in an obstacle, a speed above a
limit) is the node's part to check.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

MAX_ABS = 1e9
MAX_ELEMENTS = 100_000
MAX_MESSAGES = 10_000
JOINT_STATE_MAX = 64            # entries of a JointState array

#: the modes a state or the mode topic may carry (ballbot_msgs/BallbotState.MODE_*, and
#: the teach-and-repeat modes the leg controller may own)
MODES = ("rest", "standing_up", "balance", "station_keep", "velocity", "navigate",
         "sitting_down", "fallen", "watchdog", "learn", "repeat")
#: a state's mode is empty until the leg controller has published one
STATE_MODES = ("",) + MODES
HW_STATUS = ("ok", "watchdog", "fallen")


@dataclass(frozen=True)
class Rules:
    """What one topic or service request accepts beyond the generic rules.

    Paths use ``[]`` for any index (``points[].time_from_start``)."""
    frames: tuple[str, ...] | None = None              # accepted header.frame_id (None: any)
    choices: dict = field(default_factory=dict)        # path -> accepted strings
    sizes: dict = field(default_factory=dict)          # path -> (min, max) elements
    non_negative: tuple[str, ...] = ()                 # paths that must be >= 0
    nonfinite_ok: tuple[str, ...] = ()                 # paths where +-inf and NaN are meaningful
    max_future: float = 1.0                            # s header.stamp may lead the clock


_INDEX = re.compile(r"\[\d+\]")


def _generic(path: str) -> str:
    return _INDEX.sub("[]", path)


class _Problem(Exception):
    pass


def check(msg, rules: Rules | None = None, now_ns: int = 0) -> str | None:
    """The first problem of ``msg`` (``"path: reason"``), or None when it is acceptable.

    ``now_ns``: the node's clock (ns); 0 while it has none (no future check then)."""
    rules = rules or Rules()
    try:
        _walk(msg, "", rules)
        _check_header(msg, rules, now_ns)
    except _Problem as exc:
        return str(exc)
    return None


def _check_header(msg, rules: Rules, now_ns: int) -> None:
    header = getattr(msg, "header", None)
    if header is None or not hasattr(header, "frame_id"):
        return
    if rules.frames is not None and header.frame_id not in rules.frames:
        accepted = ", ".join(repr(f) for f in rules.frames)
        raise _Problem(f"header.frame_id: {header.frame_id!r} is not one of {accepted}")
    stamp = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    if now_ns > 0 and stamp - now_ns > rules.max_future * 1e9:
        raise _Problem(f"header.stamp: {(stamp - now_ns) * 1e-9:.3f} s in the future "
                       f"(at most {rules.max_future:g} s ahead of the clock)")


_FLOATS = {"double", "float", "float32", "float64", "long double"}
_PLANS: dict = {}


def _category(kind: str) -> str:
    """How a field of ROS IDL type ``kind`` is checked."""
    base = kind
    if kind.startswith("sequence<"):
        base = kind[len("sequence<"):].rstrip(">").split(",")[0]
    elif kind.endswith("]"):
        base = kind[:kind.index("[")]
    if base.endswith("builtin_interfaces/Time"):
        cat = "time"
    elif base.endswith("builtin_interfaces/Duration"):
        cat = "duration"
    elif base in ("string", "wstring") or base.startswith("string<"):
        cat = "string"
    elif base in _FLOATS:
        cat = "float"
    elif "/" in base:
        cat = "message"
    else:
        cat = "other"                      # integers, booleans, octets: typed by rclpy
    if base is kind:
        return cat
    return ("seq_" if kind.startswith("sequence<") and "," not in kind else "arr_") + cat


def _plan(cls) -> list:
    plan = _PLANS.get(cls)
    if plan is None:
        plan = _PLANS[cls] = [(name, _category(kind))
                              for name, kind in cls.get_fields_and_field_types().items()]
    return plan


def _walk(msg, prefix: str, rules: Rules) -> None:
    for name, cat in _plan(type(msg)):
        path = f"{prefix}{name}"
        value = getattr(msg, name)
        if cat == "float":
            _number(path, value, rules)
        elif cat == "message":
            _walk(value, path + ".", rules)
        elif cat == "string":
            allowed = rules.choices.get(_generic(path))
            if allowed is not None and value not in allowed:
                raise _Problem(f"{path}: {value!r} is not one of {', '.join(allowed)}")
        elif cat in ("time", "duration"):
            if int(value.sec) < 0:
                raise _Problem(f"{path}: negative {cat} ({int(value.sec)} s)")
        elif cat != "other":
            _sequence(path, cat, value, rules)


def _number(path: str, value: float, rules: Rules, generic: str | None = None) -> None:
    """``generic``: the rules' name of the field (an array's, for its elements)."""
    if -MAX_ABS <= value <= MAX_ABS:             # the common case (False for NaN)
        if value < 0.0 and rules.non_negative and (generic or _generic(path)) in rules.non_negative:
            raise _Problem(f"{path}: negative ({value:g})")
        return
    if not math.isfinite(value):
        if (generic or _generic(path)) in rules.nonfinite_ok:
            return
        raise _Problem(f"{path}: not finite ({value})")
    raise _Problem(f"{path}: {value:g} is beyond any plausible value (|x| <= {MAX_ABS:g})")


def _sequence(path: str, cat: str, value, rules: Rules) -> None:
    n = len(value)
    generic = _generic(path)
    item = cat[4:]
    if cat.startswith("seq_") or generic in rules.sizes:
        low, high = rules.sizes.get(generic, (0, MAX_MESSAGES if item == "message" else MAX_ELEMENTS))
        if n < low:
            raise _Problem(f"{path}: {n} elements, at least {low} needed")
        if n > high:
            raise _Problem(f"{path}: {n} elements, at most {high} accepted")
    if item == "message":
        for i, element in enumerate(value):
            _walk(element, f"{path}[{i}].", rules)
    elif item == "string":
        allowed = rules.choices.get(generic)
        for i, text in enumerate(value if allowed is not None else ()):
            if text not in allowed:
                raise _Problem(f"{path}[{i}]: {text!r} is not one of {', '.join(allowed)}")
    elif item in ("time", "duration"):
        for i, element in enumerate(value):
            if int(element.sec) < 0:
                raise _Problem(f"{path}[{i}]: negative {item} ({int(element.sec)} s)")
    elif item == "float" and n:
        if n <= 32:
            for i, x in enumerate(value):
                _number(f"{path}[{i}]", float(x), rules, generic)
        else:
            _floats(path, value, rules)


def _floats(path: str, value, rules: Rules) -> None:
    import numpy as np
    arr = np.asarray(value, dtype=float)
    generic = _generic(path)
    finite = np.isfinite(arr)
    if not finite.all():
        if generic in rules.nonfinite_ok:
            arr = arr[finite]
        else:
            i = int(np.flatnonzero(~finite)[0])
            raise _Problem(f"{path}[{i}]: not finite ({arr[i]})")
    big = np.abs(arr) > MAX_ABS
    if big.any():
        i = int(np.flatnonzero(big)[0])
        raise _Problem(f"{path}[{i}]: {arr[i]:g} is beyond any plausible value (|x| <= {MAX_ABS:g})")
    if generic in rules.non_negative and (arr < 0).any():
        i = int(np.flatnonzero(arr < 0)[0])
        raise _Problem(f"{path}[{i}]: negative ({arr[i]:g})")


#: per topic (relative name) the rules beyond the generic ones; every subscribed topic
#: of the stack is listed (tests/test_bad_input.py checks it against docs/interfaces.md)
TOPICS: dict[str, Rules] = {
    "imu/data": Rules(frames=("imu_link", "")),
    # one entry per joint of the robot description (drive, yaw, legs, arms): a few dozen
    # at most; a sensor sample of 10^5 would not even cross best-effort DDS whole
    "joint_states": Rules(frames=("",), sizes={k: (0, JOINT_STATE_MAX) for k in
                                               ("name", "position", "velocity", "effort")}),
    "hoof_contacts": Rules(frames=("",)),
    "scan": Rules(frames=("laser",), nonfinite_ok=("ranges", "intensities"),
                  non_negative=("range_min", "range_max", "scan_time", "time_increment")),
    "ball_motor_cmd": Rules(frames=("drive_unit", "")),
    "yaw_cmd": Rules(frames=("",)),
    "leg_cmd": Rules(frames=("",)),
    "arm_cmd": Rules(frames=("",)),
    "ballbot_state": Rules(frames=("odom", ""), choices={"mode": STATE_MODES}),
    "body_angle_cmd": Rules(frames=("odom", "")),
    "mode": Rules(choices={"data": MODES}),
    "hw_sim/status": Rules(choices={"data": HW_STATUS}),
    "cmd_vel": Rules(),
    "heading_cmd": Rules(),
    "reference_trajectory": Rules(frames=("", "odom", "map"), sizes={"points": (1, MAX_MESSAGES)},
                                  max_future=3600.0),
    "arm_trajectory": Rules(frames=("",), sizes={"points": (1, MAX_MESSAGES)}, max_future=3600.0),
    "odom": Rules(frames=("odom", "")),
    "map": Rules(frames=("map",), max_future=math.inf, sizes={"data": (0, 10**8)},
                 non_negative=("info.resolution",)),
    "initialpose": Rules(frames=("map",), max_future=math.inf),
    "/tf": Rules(),
    "/tf_static": Rules(max_future=math.inf),
    # goals in any frame: the navigator moves them into map through /tf or refuses
    # them (an empty frame too) with the reason in navigator/status
    "goal_pose": Rules(max_future=math.inf),
    "surveillance_goals": Rules(max_future=math.inf),
}

#: per service (relative name) the rules for its request
SERVICES: dict[str, Rules] = {
    # a negative height is a kick at the ball (hw_sim checks it against the radius)
    "hw_sim/apply_disturbance": Rules(non_negative=("duration",)),
    "hw_sim/reset": Rules(),
    "hw_sim/set_obstacles": Rules(non_negative=("obstacles[].radius", "obstacles[].size_x",
                                                "obstacles[].size_y")),
    "set_mode": Rules(choices={"mode": MODES}),
    "shape_planner/plan": Rules(non_negative=("sample_period", "waypoint_times", "weights",
                                              "weight_switch_times", "phase_weights")),
    "localizer/global_localization": Rules(),
    "learned_path/save": Rules(),             # shape_planner refuses a path it cannot write
    "learned_path/load": Rules(),
}


def rules_for(name: str, table: dict[str, Rules]) -> Rules:
    """The rules of a topic or service by its resolved or relative name."""
    if name in table:
        return table[name]
    return table.get(name.lstrip("/"), Rules())
