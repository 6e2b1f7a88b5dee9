"""Soak: the full graph in real time for minutes (``./ballbot bench soak --minutes 30``).

``./ballbot launch sim legs_down:=false record:=DIR`` (the Launch class: hw_sim and the
controllers in one container, map_server, shape_planner, frame_publisher, localizer as
processes of their own, and the rosbag recorder), real time at 200 Hz, with an outside
client doing what a user does, every ``CYCLE`` s: a shape-planned motion of 0.5 m out
and back (``shape_planner/plan`` with ``publish``, tracked in ``navigate`` mode) and,
between motions, a push of ``PUSH_N`` N for 0.2 s in a seeded random direction. Then
the launch is stopped as Ctrl-C stops it. Measured:

* ``rss_growth_percent``: resident memory (``/proc/PID/status`` VmRSS) of every process
  sampled each minute; per process the growth from the sample at ``BASELINE_MIN`` min
  (5, or half the run when shorter) to the last, the largest over processes (target
  <= 5 %); every sample in the JSON;
* ``reliable_lost_messages``: messages of reliable topics published by the nodes (their
  own counts, ``BALLBOT_COUNTS_DIR``) and missing from the bag (target 0);
* ``best_effort_lost_fraction``: the same for the best-effort sensor streams
  (``imu/data``, ``joint_states``, ``hoof_contacts``, ``scan``). In real time these are
  best effort by design (docs/interfaces.md): a sample the recorder's subscription did
  not get while it was busy is gone for it as for any subscriber, and nothing waits for
  it. So they are counted and reported, with a target of at most 1 % lost, instead of the
  strict zero of the reliable streams (which lockstep gives for every stream:
  ``./ballbot bench recording``);
* ``falls`` and ``watchdogs``: hw_sim/status ever ``fallen`` or ``watchdog`` (target 0);
* ``motions``, ``pushes``: done and accepted; ``missed_fraction``: control periods hw_sim
  integrated without their ball command or after their deadline (its own counters).

``quick``: 2 minutes (the test suite's ``tests/test_soak.py`` runs ``measure(2)``).
"""
from __future__ import annotations

import json
import math
import os
import random
import tempfile
import threading
import time
from pathlib import Path

from recording import counts_and_bag

CYCLE = 20.0                  # s between motions (a push half way)
MOTION_M = 0.5                # m out, then back
MOTION_S = 4.0                # s per motion
PUSH_N = 40.0                 # N for 0.2 s
BEST_EFFORT = ("/imu/data", "/joint_states", "/hoof_contacts", "/scan")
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
    """The outside user: status, mode and timing diagnostics; set_mode, pushes, plans."""

    def __init__(self):
        import rclpy
        from ballbot_msgs.srv import ApplyDisturbance, PlanShapeTrajectory, SetMode
        from diagnostic_msgs.msg import DiagnosticArray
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
        n.create_subscription(String, "hw_sim/status",
                              lambda m: self.status.append((time.monotonic(), m.data)), latched)
        n.create_subscription(String, "mode",
                              lambda m: self.modes.append((time.monotonic(), m.data)), latched)

        def on_diag(m):
            for s in m.status:
                if s.name == "hw_sim: timing":
                    self.timing = {kv.key: kv.value for kv in s.values}
        n.create_subscription(DiagnosticArray, "diagnostics", on_diag, 50)
        self.set_mode_cli = n.create_client(SetMode, "set_mode")
        self.push_cli = n.create_client(ApplyDisturbance, "hw_sim/apply_disturbance")
        self.plan_cli = n.create_client(PlanShapeTrajectory, "shape_planner/plan")
        self.types = SetMode, ApplyDisturbance, PlanShapeTrajectory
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

    def set_mode(self, mode: str):
        return self.call(self.set_mode_cli, self.types[0].Request(mode=mode))

    def push(self, fx: float, fy: float):
        return self.call(self.push_cli, self.types[1].Request(force_x=fx, force_y=fy,
                                                               duration=0.2, height=0.0))

    def motion(self, x0: float, x1: float):
        """Plan and publish a 0 -> MOTION_S s spline from (x0, 0) to (x1, 0) (odom)."""
        req = self.types[2].Request(model="ballbot_3d", trajectory_type="spline",
                                    waypoint_times=[0.0, MOTION_S], waypoints=[x0, 0.0, x1, 0.0],
                                    sample_period=0.01, optimize=False, publish=True,
                                    frame_id="odom")
        return self.call(self.plan_cli, req, timeout=120.0)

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
    motions = pushes = 0
    refused: list[str] = []
    client = None
    try:
        launch.start()
        client = _Client()
        r = client.set_mode("navigate")
        if not r.success:
            raise RuntimeError(f"set_mode navigate refused: {r.message}")
        t0 = time.monotonic()
        next_sample, next_cycle, out = t0, t0 + 2.0, True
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
                r = client.motion(0.0, MOTION_M) if out else client.motion(MOTION_M, 0.0)
                motions += bool(r.success)
                if not r.success:
                    refused.append(f"plan: {r.message}")
                out = not out
                time.sleep(CYCLE / 2)
                a = rng.uniform(0.0, 2.0 * math.pi)
                r = client.push(PUSH_N * math.cos(a), PUSH_N * math.sin(a))
                pushes += bool(r.success)
                if not r.success:
                    refused.append(f"push: {r.message}")
                next_cycle += CYCLE
            time.sleep(0.2)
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
            "recorded": recorded, "lost": lost, "extra": extra, "motions": motions,
            "pushes": pushes, "refused": refused, "status": status, "modes": modes,
            "timing": timing, "ball_motor_cmd_gaps": gaps}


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
    best = {t: n for t, n in r["published"].items() if t in BEST_EFFORT}
    reliable_lost = sum(n for t, n in r["lost"].items() if t not in BEST_EFFORT)
    best_lost = sum(n for t, n in r["lost"].items() if t in BEST_EFFORT)
    t = r["timing"]
    periods = float(t.get("ball_cmd_periods", "nan"))
    missed = (float(t.get("ball_cmd_late", "nan")) + float(t.get("deadline_misses", "nan"))) / periods \
        if periods else math.nan
    return {"baseline_min": baseline, "rss_growth_percent": growth,
            "max_rss_growth_percent": max(growth.values()) if growth else math.nan,
            "reliable_lost": reliable_lost,
            "reliable_lost_by_topic": {k: v for k, v in r["lost"].items() if k not in BEST_EFFORT},
            "best_effort_lost_fraction": best_lost / sum(best.values()) if best else math.nan,
            "best_effort_lost_by_topic": {k: v for k, v in r["lost"].items() if k in BEST_EFFORT},
            "falls": r["status"].count("fallen"), "watchdogs": r["status"].count("watchdog")
            + r["modes"].count("watchdog"), "missed_fraction": missed}


def run(quick: bool = False, minutes: float | None = None) -> list[dict]:
    if "ROS_DOMAIN_ID" not in os.environ:
        from ballbot_bringup.testing import reserve_domain_id
        os.environ["ROS_DOMAIN_ID"] = str(reserve_domain_id(101, 200))
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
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
        {"metric": f"{tag}.reliable_lost_messages", "value": float(s["reliable_lost"]),
         "unit": "msgs", "target": 0.0, "better": "lower",
         "note": f"published by the nodes, missing from the bag: {s['reliable_lost_by_topic']}"},
        {"metric": f"{tag}.best_effort_lost_fraction", "value": s["best_effort_lost_fraction"],
         "unit": "1", "target": 0.01, "better": "lower",
         "note": f"best-effort sensor streams in real time: {s['best_effort_lost_by_topic']}"},
        {"metric": f"{tag}.falls", "value": float(s["falls"]), "unit": "1", "target": 0.0,
         "better": "lower", "note": "hw_sim/status fallen"},
        {"metric": f"{tag}.watchdogs", "value": float(s["watchdogs"]), "unit": "1", "target": 0.0,
         "better": "lower", "note": "hw_sim/status or mode watchdog"},
        {"metric": f"{tag}.motions", "value": float(r["motions"]), "unit": "1", "target": None,
         "better": "higher", "note": f"shape-planned 0.5 m motions; refused: {r['refused'][:3]}"},
        {"metric": f"{tag}.pushes", "value": float(r["pushes"]), "unit": "1", "target": None,
         "better": "higher", "note": f"{PUSH_N:g} N x 0.2 s, seeded directions"},
        {"metric": f"{tag}.missed_fraction", "value": s["missed_fraction"], "unit": "1",
         "target": 0.01, "better": "lower",
         "note": "control periods without their ball command or past their deadline (hw_sim)"},
    ]


if __name__ == "__main__":
    for rec in run(quick=True):
        print(rec)
