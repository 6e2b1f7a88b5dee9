"""Bad input on every public topic and service, generated from docs/interfaces.md.

The tables of docs/interfaces.md (what the nodes declare; tests/test_interfaces_doc.py
keeps them equal to the code) give every subscription and service of the stack;
``ballbot_bringup.bad_input`` makes one bad message or request per field and kind (NaN,
+-inf, 1e12, negative values and durations, empty and oversized arrays, wrong frames,
unknown modes, stamps from the future and before the clock started). A process of its
own publishes them beside the full real-time graph with the arms (``sim_arms``: every
node of the table runs). Each topic case must be logged as rejected, naming the topic
and the field, by every node that subscribes it; each service case answered
``success=False`` naming the field; no node may die and the robot must keep balancing.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "interfaces.md"
pytestmark = [pytest.mark.graph]
ROUNDS = 5


def test_the_table_and_the_rules_cover_every_node_and_input():
    from ballbot_bringup import bad_input, interfaces
    from ballbot_common import input_check

    entries = bad_input.inputs(DOC.read_text())
    documented = {e["node"] for e in entries} | set(re.findall(r"^## `([^`]+)`", DOC.read_text(), re.M))
    importable = set()
    for name, (module, _) in interfaces.NODES.items():
        try:
            __import__(module)
            importable.add(name)
        except ModuleNotFoundError:
            pass
    assert documented == importable
    topics = {e["name"] for e in entries if e["kind"] == "topic"}
    services = {e["name"] for e in entries if e["kind"] == "service"}
    assert topics <= set(input_check.TOPICS), topics - set(input_check.TOPICS)
    assert services <= set(input_check.SERVICES), services - set(input_check.SERVICES)
    cases = bad_input.cases(entries)
    assert {c["name"] for c in cases} >= topics - {"localizer/global_localization"}
    kinds = {c["bad"] for c in cases}
    assert kinds >= {"nan", "inf", "-inf", "huge", "negative", "empty", "oversized",
                     "unknown", "wrong_frame", "past", "future", "negative_duration"}
    # every case really fails the check (and the valid message it derives from passes)
    for c in cases:
        msg = bad_input.build(c, 10**9)
        table = input_check.TOPICS if c["kind"] == "topic" else input_check.SERVICES
        problem = input_check.check(msg, input_check.rules_for(c["name"], table), 10**9)
        assert problem is not None and problem.startswith(c["path"].split("[")[0]), (c, problem)


def _rejections(log_dir: Path) -> dict[tuple[str, str], list[str]]:
    """(node, topic) -> the rejection lines of every process log."""
    out: dict[tuple[str, str], list[str]] = {}
    pattern = re.compile(r"\[([a-z_]+)\]: (\S+): rejected \(\d+ so far\): (.*)")
    for path in log_dir.glob("*.log"):
        for line in path.read_text(errors="replace").splitlines():
            m = pattern.search(line)
            if m:
                out.setdefault((m.group(1), m.group(2)), []).append(m.group(3))
    return out


def _missing(case: dict, seen: dict) -> list[str]:
    """The subscribing nodes that have not logged this case's rejection."""
    return [n for n in case["nodes"]
            if not any(line.startswith(f"{case['path']}: ") for line in seen.get((n, case["name"]), []))]


@pytest.mark.slow
def test_every_bad_input_gets_a_clear_error_and_no_node_dies(tmp_path):
    import rclpy
    from ballbot_bringup import bad_input
    from ballbot_bringup.launcher import Launch
    from ballbot_msgs.msg import BallbotState  # noqa: F401  (the graph's types import)
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    cases = bad_input.cases(bad_input.inputs(DOC.read_text()))
    (tmp_path / "cases.json").write_text(json.dumps(cases))
    logs = tmp_path / "logs"
    launch = Launch("sim_arms", {"legs_down": "false"}, log_dir=logs, echo=None)
    context = rclpy.Context()
    rclpy.init(context=context)
    status = []
    try:
        launch.start()
        node = rclpy.create_node("bad_input_observer", context=context)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(String, "hw_sim/status", lambda m: status.append(m.data), latched)
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=context)
        ex.add_node(node)
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        answers, todo, rounds = [], cases, 0
        while todo and rounds < ROUNDS:
            # a node stalled for a few hundred ms by the loaded machine can drop messages
            # of its keep-last queues: the cases not seen yet are sent again
            rounds += 1
            (tmp_path / "todo.json").write_text(json.dumps(todo))
            out = subprocess.run([sys.executable, "-m", "ballbot_bringup.bad_input",
                                  str(tmp_path / "todo.json"), str(tmp_path / "answers.json")],
                                 capture_output=True, text=True, timeout=600, env=os.environ)
            assert out.returncode == 0, out.stderr[-3000:]
            answers += json.loads((tmp_path / "answers.json").read_text())
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.05)
            todo = [c for c in cases if c["kind"] == "topic" and _missing(c, _rejections(logs))]
        launch.check_alive()                     # no node died
    finally:
        codes = launch.stop()
        context.try_shutdown()
    assert all(code == 0 for code in codes.values()), codes
    seen = _rejections(logs)
    failed = [(n, c["name"], c["path"], c["bad"]) for c in cases if c["kind"] == "topic"
              for n in _missing(c, seen)]
    for a in answers:
        if not (a["answered"] and a["success"] is False and a["path"] in a["message"]):
            failed.append((a["name"], a["path"], a["bad"], a.get("message")))
    topic_checks = sum(len(c["nodes"]) for c in cases if c["kind"] == "topic")
    print(f"bad input: {len(cases)} cases ({topic_checks} node-topic checks, {len(answers)} "
          f"service calls) in {rounds} rounds, {len(failed)} failed")
    (tmp_path / "failed.json").write_text(json.dumps(failed))
    assert not failed, f"{len(failed)} failed, e.g. {failed[:30]}"
    assert "fallen" not in status and "watchdog" not in status, status
