"""Soak: the full graph in real time for minutes (``./ballbot bench soak --minutes 30``).

``./ballbot launch sim legs_down:=false record:=DIR`` (the Launch class: hw_sim and the
controllers in one container, map_server, shape_planner, frame_publisher, localizer,
navigator as processes of their own, and the rosbag recorder) on the lab map, real
time at 200 Hz, with an outside client doing what a user does, every ``CYCLE`` s: a
goal on ``goal_pose`` (as RViz's 2D Goal Pose sends it), across the lab and back in
turn (``GOALS``), and, half way to the next goal, a push of ``PUSH_N`` N for 0.2 s in a
seeded random direction. Then the launch is stopped as Ctrl-C stops it. Measured:

* ``rss_growth_percent``: resident memory (``/proc/PID/status`` VmRSS) of every process
  sampled each minute; per process the growth from the sample at ``BASELINE_MIN`` min
  (5, or half the run when shorter) to the last, the largest over processes (target
  <= 5 %); every sample in the JSON;
* ``lost_messages``: messages published by the nodes (their own counts,
  ``BALLBOT_COUNTS_DIR``) and missing from the bag (target 0). While a recorder listens
  every stream is reliable, the sensor streams too, and every reliable volatile writer
  keeps 1000 messages of history (5 s at 200 Hz; ballbot_common.node), so nothing may be
  lost;
* ``falls`` and ``watchdogs``: hw_sim/status ever ``fallen`` or ``watchdog`` (target 0);
* ``goals``, ``goals_reached``: sent, and reported ``succeeded`` on ``navigator/status``
  before the next one; ``pushes``: accepted; ``missed_fraction``: control periods hw_sim
  integrated without their ball command or after their deadline (its own counters).

``quick``: 2 minutes (the test suite's ``tests/test_soak.py`` runs ``measure(2)``).
"""
from __future__ import annotations

import json
import math
import random
import tempfile
import threading
import time
from pathlib import Path

from recording import counts_and_bag

CYCLE = 40.0                  # s between goals (a lab crossing takes about 20 s; a push half way)
GOALS = ((2.0, 2.0), (0.5, 0.5))   # m, map frame: across the lab, and back to the start
PUSH_N = 40.0                 # N for 0.2 s
NOT_COMPARED = ("/rosout", "/parameter_events")
ROOT = Path(__file__).resolve().parent.parent


def rss_kb(pid: int) -> int | None:
    """Resident set size of a process (kB), None when it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


class _Client:
    """The outside user: status, mode, navigator status and diagnostics; goals, pushes."""

    def __init__(self):
        import rclpy
        from ballbot_msgs.msg import NavigatorStatus
        from ballbot_msgs.srv import ApplyDisturbance
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        n = self.node = rclpy.create_node("soak_client", context=self.context)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.status: list[tuple[float, str]] = []
        self.modes: list[tuple[float, str]] = []
        self.timing: dict[str, str] = {}
        self.navigator: dict[str, str] = {}
        self.nav: list[tuple[str, tuple[float, float]]] = []    # (state, goal x, y)
        n.create_subscription(String, "hw_sim/status",
                              lambda m: self.status.append((time.monotonic(), m.data)), latched)
        n.create_subscription(String, "mode",
                              lambda m: self.modes.append((time.monotonic(), m.data)), latched)

        def on_diag(m):
            for s in m.status:
                if s.name == "hw_sim: timing":
                    self.timing = {kv.key: kv.value for kv in s.values}
                elif s.name == "navigator":
                    self.navigator = {kv.key: kv.value for kv in s.values}
        n.create_subscription(DiagnosticArray, "diagnostics", on_diag, 50)
        n.create_subscription(NavigatorStatus, "navigator/status", lambda m: self.nav.append(
            (m.state, (m.goal.pose.position.x, m.goal.pose.position.y))),
            QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
        self.goal_pub = n.create_publisher(PoseStamped, "goal_pose", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self.push_cli = n.create_client(ApplyDisturbance, "hw_sim/apply_disturbance")
        self.types = PoseStamped, ApplyDisturbance
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            while not self._stop.is_set():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:
            pass

    def call(self, client, request, timeout: float = 60.0):
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"{client.srv_name} not available")
        fut = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not fut.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no answer from {client.srv_name}")
            time.sleep(0.005)
        return fut.result()

    def wait_navigator(self, timeout: float = 120.0) -> None:
        """Until the navigator has its policy library and listens on goal_pose."""
        deadline = time.monotonic() + timeout
        while not ("instances" in self.navigator and self.goal_pub.get_subscription_count()):
            if time.monotonic() > deadline:
                raise TimeoutError("the navigator built no policy library (see its diagnostics)")
            time.sleep(0.1)

    def goal(self, x: float, y: float) -> int:
        """Publish a goal (map frame); the index of the next navigator status."""
        msg = self.types[0]()
        msg.header.frame_id = "map"
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.w = 1.0
        seen = len(self.nav)
        self.goal_pub.publish(msg)
        return seen

    def outcome(self, goal: tuple[float, float], since: int) -> str | None:
        """``succeeded`` or ``failed`` once the navigator reported it for ``goal``."""
        return next((state for state, xy in self.nav[since:] if math.dist(xy, goal) < 1e-6
                     and state in ("succeeded", "failed")), None)

    def push(self, fx: float, fy: float):
        return self.call(self.push_cli, self.types[1].Request(force_x=fx, force_y=fy,
                                                               duration=0.2, height=0.0))

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def measure(minutes: float, workdir: Path, seed: int = 19) -> dict:
    """The soak for ``minutes`` of wall time (see the module doc); the raw figures."""
    from ballbot_bringup.launcher import Launch

    workdir = Path(workdir)
    bag, counts_dir = workdir / "bag", workdir / "counts"
    launch = Launch("sim", {"legs_down": "false", "record": str(bag)},
                    log_dir=workdir / "logs", echo=None, counts_dir=counts_dir)
    rng = random.Random(seed)
    samples: list[dict] = []
    goals = reached = pushes = 0
    refused: list[str] = []
    pending = None                       # (goal, index of the navigator status at its send)
    client = None
    try:
        launch.start()
        client = _Client()
        client.wait_navigator()
        t0 = time.monotonic()
        next_sample, next_cycle = t0, t0 + 2.0
        end = t0 + 60.0 * minutes
        while time.monotonic() < end:
            now = time.monotonic()
            launch.check_alive()
            if now >= next_sample:
                procs = launch.group.children + launch.recorder.children
                samples.append({"minute": (now - t0) / 60.0,
                                "rss_kb": {c.name: rss_kb(c.popen.pid) for c in procs}})
                next_sample += 60.0
            if now >= next_cycle:
                if pending is not None:
                    reached += _judge(client, *pending, refused)
                goal = GOALS[goals % len(GOALS)]
                pending = goal, client.goal(*goal)
                goals += 1
                time.sleep(CYCLE / 2)
                a = rng.uniform(0.0, 2.0 * math.pi)
                r = client.push(PUSH_N * math.cos(a), PUSH_N * math.sin(a))
                pushes += bool(r.success)
                if not r.success:
                    refused.append(f"push: {r.message}")
                next_cycle += CYCLE
            time.sleep(0.2)
        if pending is not None:
            time.sleep(max(0.0, next_cycle - time.monotonic()))
            reached += _judge(client, *pending, refused)
        procs = launch.group.children + launch.recorder.children
        samples.append({"minute": (time.monotonic() - t0) / 60.0,
                        "rss_kb": {c.name: rss_kb(c.popen.pid) for c in procs}})
        timing = dict(client.timing)
        status = [s for _, s in client.status]
        modes = [m for _, m in client.modes]
    finally:
        if client is not None:
            client.close()
        codes = launch.stop()
    published, recorded, by_node = counts_and_bag(launch, counts_dir, bag)
    gaps = stamp_gaps(bag, "/ball_motor_cmd") if "/ball_motor_cmd" in recorded else []
    compared = {t: n for t, n in published.items() if t not in NOT_COMPARED}
    lost = {t: n - recorded.get(t, 0) for t, n in compared.items() if recorded.get(t, 0) < n}
    extra = {t: recorded.get(t, 0) - n for t, n in compared.items() if recorded.get(t, 0) > n}
    return {"minutes": minutes, "samples": samples, "codes": codes, "published": published,
            "recorded": recorded, "lost": lost, "extra": extra, "goals": goals,
            "goals_reached": reached, "pushes": pushes, "refused": refused, "status": status, "modes": modes,
            "timing": timing, "ball_motor_cmd_gaps": gaps}


def _judge(client: _Client, goal, since: int, refused: list[str]) -> bool:
    """Whether ``goal`` was reported reached; a line in ``refused`` when not."""
    state = client.outcome(goal, since)
    if state != "succeeded":
        refused.append(f"goal {goal}: {state or 'still running'} after {CYCLE:g} s")
    return state == "succeeded"


def stamp_gaps(bag: Path, topic: str, period_ns: int = 5_000_000) -> list[tuple[float, int]]:
    """Where a per-period stream has holes in the bag: (simulated s, missing periods)."""
    from ballbot_bringup.bagio import BagReader
    from ballbot_common.stamps import stamp_ns
    with BagReader(bag) as reader:
        stamps = sorted(stamp_ns(m.header.stamp) for _, _, m in reader.messages([topic]))
    return [(a * 1e-9, (b - a) // period_ns - 1) for a, b in zip(stamps, stamps[1:])
            if b - a > period_ns]


def rss_growth(samples: list[dict], baseline_min: float) -> dict[str, float]:
    """Per process: % growth of RSS from the first sample at or after ``baseline_min``
    to the last sample."""
    base = next((s for s in samples if s["minute"] >= baseline_min - 1e-6), samples[0])
    last = samples[-1]
    out = {}
    for name, kb in last["rss_kb"].items():
        b = base["rss_kb"].get(name)
        if kb and b:
            out[name] = 100.0 * (kb - b) / b
    return out


def summary(r: dict) -> dict:
    """The soak's figures from ``measure``'s result."""
    baseline = min(5.0, r["minutes"] / 2.0)
    growth = rss_growth(r["samples"], baseline)
    t = r["timing"]
    periods = float(t.get("ball_cmd_periods", "nan"))
    missed = (float(t.get("ball_cmd_late", "nan")) + float(t.get("deadline_misses", "nan"))) / periods \
        if periods else math.nan
    return {"baseline_min": baseline, "rss_growth_percent": growth,
            "max_rss_growth_percent": max(growth.values()) if growth else math.nan,
            "lost": sum(r["lost"].values()), "lost_by_topic": dict(r["lost"]),
            "falls": r["status"].count("fallen"), "watchdogs": r["status"].count("watchdog")
            + r["modes"].count("watchdog"), "missed_fraction": missed}


def run(quick: bool = False, minutes: float | None = None) -> list[dict]:
    from ballbot_bringup.ros_domain import isolate
    isolate()
    minutes = minutes if minutes is not None else (2.0 if quick else 30.0)
    with tempfile.TemporaryDirectory(prefix="ballbot-soak-") as tmp:
        r = measure(minutes, Path(tmp))
    s = summary(r)
    tag = f"soak_{minutes:g}min"
    (ROOT / "bench" / "results" / f"{tag}.samples.json").write_text(json.dumps(
        {"rss_samples": r["samples"], "summary": s, "lost": r["lost"], "extra": r["extra"],
         "ball_motor_cmd_gaps": r["ball_motor_cmd_gaps"],
         "refused": r["refused"], "codes": r["codes"], "timing": r["timing"]}, indent=1) + "\n")
    growth = ", ".join(f"{k} {v:+.1f} %" for k, v in sorted(s["rss_growth_percent"].items()))
    return [
        {"metric": f"{tag}.max_rss_growth_percent", "value": s["max_rss_growth_percent"],
         "unit": "%", "target": 5.0, "better": "lower",
         "note": f"from minute {s['baseline_min']:g} to the end: {growth}"},
        {"metric": f"{tag}.lost_messages", "value": float(s["lost"]),
         "unit": "msgs", "target": 0.0, "better": "lower",
         "note": f"published by the nodes, missing from the bag: {s['lost_by_topic']}"},
        {"metric": f"{tag}.falls", "value": float(s["falls"]), "unit": "1", "target": 0.0,
         "better": "lower", "note": "hw_sim/status fallen"},
        {"metric": f"{tag}.watchdogs", "value": float(s["watchdogs"]), "unit": "1", "target": 0.0,
         "better": "lower", "note": "hw_sim/status or mode watchdog"},
        {"metric": f"{tag}.goals_reached", "value": float(r["goals_reached"]), "unit": "1",
         "target": float(r["goals"]), "better": "higher",
         "note": f"of {r['goals']} goals on goal_pose, {GOALS} in turn, {CYCLE:g} s apart; "
                 f"not reached or refused: {r['refused'][:3]}"},
        {"metric": f"{tag}.pushes", "value": float(r["pushes"]), "unit": "1", "target": None,
         "better": "higher", "note": f"{PUSH_N:g} N x 0.2 s, seeded directions"},
        {"metric": f"{tag}.missed_fraction", "value": s["missed_fraction"], "unit": "1",
         "target": 0.01, "better": "lower",
         "note": "control periods without their ball command or past their deadline (hw_sim)"},
    ]


if __name__ == "__main__":
    for rec in run(quick=True):
        print(rec)
