"""Bad input for every public topic and service, generated from docs/interfaces.md.

``inputs(text)`` reads the tables of docs/interfaces.md (every node's subscriptions
and services with their types and QoS); ``cases(inputs)`` makes, for each input, a
valid message by its type and ``ballbot_common.input_check``'s rules, then one bad
variant per field and kind:

* every float (and the first element of every float array): NaN, +inf, -inf, 1e12, and
  a negative value where the rules want none;
* every unbounded sequence: empty where at least one element is needed, one element
  more than accepted;
* every ``header.frame_id`` a topic constrains: a wrong frame; every ``header.stamp``:
  an hour beyond what may lead the clock; every Time: before the clock started
  (negative); every Duration: negative;
* every string with a fixed set of values (modes, statuses): an unknown one.

``python -m ballbot_bringup.bad_input CASES.json RESULTS.json`` (a process of its own,
as a user's publisher would be) publishes each topic case with the topic's QoS and calls
each service case, writing the services' answers. ``tests/test_bad_input.py`` runs it
beside the full graph and checks every case got its error and no node died.
"""
from __future__ import annotations

import json
import math
import re
import sys
import time

from ballbot_common import input_check as ic

HUGE = 1e12
FUTURE_MARGIN = 3600.0                 # s beyond what a topic lets a stamp lead the clock
PAST_SEC = -5                          # a stamp before the clock started
#: s a node needs to notice an outside publisher (ballbot_common.node.FOREIGN_CHECK_PERIOD)
FOREIGN_NOTICE = 1.5
BEST_EFFORT_REPEATS = 3


# ------------------------------------------------------------------ docs/interfaces.md
def inputs(text: str) -> list[dict]:
    """Every subscription and service of docs/interfaces.md: {node, kind, name, type, qos}."""
    out, node, section = [], None, None
    for line in text.splitlines():
        m = re.match(r"## `([^`]+)` \(", line)
        if m:
            node, section = m.group(1), None
            continue
        if line.rstrip(":") in ("Subscribes", "Services", "Actions", "Publishes", "Parameters"):
            section = line.rstrip(":")
            continue
        if node is None or section not in ("Subscribes", "Services") or not line.startswith("| `"):
            continue
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        entry = {"node": node, "kind": "topic" if section == "Subscribes" else "service",
                 "name": cells[0].strip("`"), "type": cells[1]}
        if section == "Subscribes":
            entry["qos"] = cells[2]
        out.append(entry)
    return out


def message_class(type_name: str):
    """``pkg/msg/Type`` or ``pkg/srv/Type`` -> the class (the request's for a service)."""
    import importlib
    pkg, kind, name = type_name.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    return cls.Request if kind == "srv" else cls


# ------------------------------------------------------------------ valid messages
def valid_message(cls, rules: ic.Rules, prefix: str = ""):
    """An instance of ``cls`` that passes ``rules``: one element in each unbounded
    sequence, the first accepted frame and string, zero elsewhere."""
    msg = cls()
    for name, cat in ic._plan(cls):
        path = prefix + name
        generic = ic._generic(path)
        if cat == "message":
            setattr(msg, name, valid_message(type(getattr(msg, name)), rules, path + "."))
        elif cat == "string" and generic in rules.choices:
            setattr(msg, name, rules.choices[generic][0])
        elif cat.startswith("seq_"):
            setattr(msg, name, _one_element(msg, name, cat, rules, path))
    header = getattr(msg, "header", None)
    if not prefix and header is not None and rules.frames:
        header.frame_id = rules.frames[0]
    return msg


def _element_class(msg, name: str):
    import importlib
    kind = msg.get_fields_and_field_types()[name]
    inner = kind[len("sequence<"):].rstrip(">").split(",")[0]
    pkg, type_name = inner.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), type_name)


def _one_element(msg, name: str, cat: str, rules: ic.Rules, path: str):
    item = cat[4:]
    if item == "message":
        return [valid_message(_element_class(msg, name), rules, path + "[0].")]
    if item == "string":
        return [rules.choices.get(ic._generic(path), ("x",))[0]]
    if item == "float":
        return [0.0]
    if item == "other":
        return list(getattr(msg, name)) or []
    return []


# ------------------------------------------------------------------ cases
def _leaves(msg, prefix: str = ""):
    """(path, category, parent, field) of every field, recursing into the first element
    of message sequences."""
    for name, cat in ic._plan(type(msg)):
        path = prefix + name
        value = getattr(msg, name)
        yield path, cat, msg, name
        if cat == "message":
            yield from _leaves(value, path + ".")
        elif cat == "seq_message" and len(value):
            yield from _leaves(value[0], path + "[0].")


def _variants(path: str, cat: str, rules: ic.Rules) -> list[tuple[str, str]]:
    """(path to set, kind of bad value) for one field."""
    generic = ic._generic(path)
    out = []
    if cat in ("float", "arr_float", "seq_float"):
        target = path if cat == "float" else f"{path}[0]"
        if generic not in rules.nonfinite_ok:
            out += [(target, "nan"), (target, "inf"), (target, "-inf")]
        out.append((target, "huge"))
        if generic in rules.non_negative:
            out.append((target, "negative"))
    if cat.startswith("seq_"):
        messages = cat == "seq_message"
        low, high = rules.sizes.get(generic, (0, ic.MAX_MESSAGES if messages else ic.MAX_ELEMENTS))
        if low >= 1:
            out.append((path, "empty"))
        if high < 10**6:
            out.append((path, "oversized"))
    if cat == "string" and generic in rules.choices:
        out.append((path, "unknown"))
    if cat == "time":
        out.append((path, "past"))
        if path == "header.stamp" and math.isfinite(rules.max_future):
            out.append((path, "future"))
    if cat == "duration":
        out.append((path, "negative_duration"))
    if path == "header.frame_id" and rules.frames is not None:
        out.append((path, "wrong_frame"))
    return out


def cases(entries: list[dict]) -> list[dict]:
    """Every bad-input case for ``entries`` (from ``inputs``), one per (input, field,
    kind); an input subscribed by several nodes is one input (all of them must reject)."""
    seen, out = {}, []
    for e in entries:
        key = (e["kind"], e["name"])
        if key in seen:
            seen[key]["nodes"].append(e["node"])
            continue
        seen[key] = e = {**e, "nodes": [e["node"]]}
        table = ic.TOPICS if e["kind"] == "topic" else ic.SERVICES
        rules = ic.rules_for(e["name"], table)
        base = valid_message(message_class(e["type"]), rules)
        problem = ic.check(base, rules)
        if problem is not None:
            raise AssertionError(f"the valid {e['type']} for {e['name']} fails: {problem}")
        for path, cat, _, _ in _leaves(base):
            for target, kind in _variants(path, cat, rules):
                out.append({"kind": e["kind"], "name": e["name"], "type": e["type"],
                            "qos": e.get("qos", ""), "nodes": e["nodes"], "path": target,
                            "bad": kind})
    return out


def _set(msg, path: str, value_of) -> None:
    """Set the field at ``path`` (``a.b[0].c``, ``x[0]``) to ``value_of(current)``."""
    parts = re.findall(r"([A-Za-z_0-9]+)(?:\[(\d+)\])?", path)
    obj = msg
    for i, (name, index) in enumerate(parts):
        last = i == len(parts) - 1
        if last and index == "":
            setattr(obj, name, value_of(getattr(obj, name)))
            return
        value = getattr(obj, name)
        if last:
            value[int(index)] = value_of(value[int(index)])
            return
        obj = value[int(index)] if index != "" else value


def build(case: dict, now_ns: int):
    """The message or request of one case, with the header stamped ``now_ns``."""
    table = ic.TOPICS if case["kind"] == "topic" else ic.SERVICES
    rules = ic.rules_for(case["name"], table)
    cls = message_class(case["type"])
    msg = valid_message(cls, rules)
    header = getattr(msg, "header", None)
    if header is not None and hasattr(header, "stamp"):
        header.stamp.sec, header.stamp.nanosec = now_ns // 10**9, now_ns % 10**9
    bad = case["bad"]
    if bad in ("nan", "inf", "-inf", "huge", "negative"):
        value = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "huge": HUGE,
                 "negative": -1.0}[bad]
        _set(msg, case["path"], lambda _: value)
    elif bad == "empty":
        _set(msg, case["path"], lambda _: [])
    elif bad == "oversized":
        _set(msg, case["path"], lambda old: _oversized(msg, case["path"], old, rules))
    elif bad == "unknown":
        _set(msg, case["path"], lambda _: "no_such_mode")
    elif bad == "wrong_frame":
        _set(msg, case["path"], lambda _: "wrong_frame")
    elif bad == "past":
        _set(msg, case["path"], lambda t: type(t)(sec=PAST_SEC, nanosec=0))
    elif bad == "future":
        ahead = int(now_ns + (rules.max_future + FUTURE_MARGIN) * 1e9)
        _set(msg, case["path"], lambda t: type(t)(sec=ahead // 10**9, nanosec=ahead % 10**9))
    elif bad == "negative_duration":
        _set(msg, case["path"], lambda d: type(d)(sec=-1, nanosec=0))
    else:
        raise ValueError(f"unknown kind of bad input {bad!r}")
    return msg


def _oversized(msg, path: str, old, rules: ic.Rules):
    """One element more than the rules accept (copies of the valid first element)."""
    messages = len(old) > 0 and hasattr(old[0], "get_fields_and_field_types")
    _, high = rules.sizes.get(ic._generic(path),
                              (0, ic.MAX_MESSAGES if messages else ic.MAX_ELEMENTS))
    return [old[0]] * (high + 1)


# ------------------------------------------------------------------ the publisher process
def _qos(text: str):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    depth = int(re.search(r"depth (\d+)", text).group(1)) if "depth" in text else 10
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if "best effort" in text else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if "transient local" in text else DurabilityPolicy.VOLATILE)


def publish_all(todo: list[dict], gap: float = 0.03, match_timeout: float = 10.0) -> list[dict]:
    """Publish / call every case; the service answers (success, message) per case."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    rclpy.init()
    node = rclpy.create_node("ballbot_bad_input")
    now = [0]
    node.create_subscription(Clock, "/clock", lambda m: now.__setitem__(
        0, m.clock.sec * 10**9 + m.clock.nanosec), 10)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + match_timeout
    while now[0] == 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    answers = []
    by_input: dict[tuple, list[dict]] = {}
    for c in todo:
        by_input.setdefault((c["kind"], c["name"], c["type"], c["qos"]), []).append(c)
    for (kind, name, type_name, qos), group in by_input.items():
        if kind == "topic":
            cls = message_class(type_name)
            pub = node.create_publisher(cls, name, _qos(qos))
            deadline = time.monotonic() + match_timeout
            while (pub.get_subscription_count() < len(group[0]["nodes"])
                   and time.monotonic() < deadline):
                ex.spin_once(timeout_sec=0.05)
            # the subscribers' side of the match, and the nodes' notice that the topic
            # has a publisher outside their process (ballbot_common.node: until then a
            # process that publishes the topic itself takes DDS copies for its own)
            settle = time.monotonic() + FOREIGN_NOTICE
            while time.monotonic() < settle:
                ex.spin_once(timeout_sec=0.05)
            reliable = "best effort" not in qos
            slow_reader = "depth 1 " in qos + " "          # one-deep queue: one at a time
            for c in group:
                msg = build(c, now[0])
                # best effort may lose a sample (a large one most of all): sent thrice,
                # the node logs one rejection of each kind per REJECTION_LOG_PERIOD
                for _ in range(1 if reliable else BEST_EFFORT_REPEATS):
                    ex.spin_once(timeout_sec=0.0)
                    pub.publish(msg)
                    # spaced: a burst would overrun the readers' keep-last queues
                    time.sleep(0.1 if slow_reader else gap)
            node.destroy_publisher(pub)
        else:
            import importlib
            pkg, _, srv_name = type_name.split("/")
            srv = getattr(importlib.import_module(f"{pkg}.srv"), srv_name)
            client = node.create_client(srv, name)
            if not client.wait_for_service(timeout_sec=match_timeout):
                answers += [{**c, "answered": False} for c in group]
                continue
            for c in group:
                fut = client.call_async(build(c, now[0]))
                ex.spin_until_future_complete(fut, timeout_sec=10.0)
                r = fut.result()
                answers.append({**c, "answered": r is not None,
                                "success": getattr(r, "success", None),
                                "message": getattr(r, "message", "")})
            node.destroy_client(client)
    node.destroy_node()
    rclpy.shutdown()
    return answers


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    todo = json.loads(open(argv[0]).read())
    answers = publish_all(todo)
    with open(argv[1], "w") as f:
        json.dump(answers, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
