"""Fault injection on the running graph (one process per node, real time).

Used by ``tests/test_faults.py`` and ``bench/faults.py``; each function drives a
``GraphRun(compose="false", lockstep=False)`` and returns what it measured (simulated
s, from hw_sim's clock and ground truth):

* ``kill_and_restart(g, name)``: SIGKILL one node while balancing, watch what the robot
  does, start the node again with its command line and bring the robot back to
  balancing through the public interfaces (``hw_sim/reset`` when it fell, ``set_mode``);
* ``stall(g, name)``: SIGSTOP one node for 1 s, then SIGCONT; what diagnostics reported
  meanwhile (hw_sim's status and "hw_sim: commands", the controllers' faults);
* ``start_order(order)``: start the processes in ``order`` and check the graph comes up;
* ``participant_joins(g)``: a participant from outside the stack (a bare rclpy node, as
  ``ros2 topic echo`` or RViz would be) joins the balancing graph and leaves, several
  times: the watchdog trips and falls it caused.

The balance loop is hw_sim -> state_estimator -> balance_controller -> hw_sim: without
either controller no ball command arrives and hw_sim's watchdog (``safety.
watchdog_timeout``, 50 ms) cuts the motors and deploys the legs. The others are not
critical for staying up: without the outer loop the balance controller balances
upright in place (its lean command is stale), without the yaw or leg controller hw_sim
stops that actuator after ``safety.command_timeout``; the shape planner is only asked
for plans. (In the default layout hw_sim and the controllers share one ``container``
process: SIGKILL of it is the loss of the robot's computer with its hardware
interface; no software of the stack outlives it to act, as on the real robot, where
the motor drivers' own command timeout must stop the motors.)
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np

#: the estimator's IMU timeout above what a loaded 2-core machine delays one DDS
#: delivery between processes by (4 periods by default, 20 ms, is for the composed
#: layout, where the IMU is handed over in-process)
NODE_PARAMS = {"state_estimator": {"imu_timeout_periods": 60}}
CRITICAL = ("state_estimator", "balance_controller")
NON_CRITICAL = ("outer_loop", "yaw_controller", "leg_controller", "shape_planner")
#: simulated s the observer's view of a status change may lag (clock at 100 Hz, DDS)
OBSERVER_LAG = 0.03


def graph(log_dir=None, record_states: bool = True, real_time_factor: float = 1.0, **kwargs):
    """The graph faults are injected into: one process per node, 200 Hz, balancing,
    hw_sim's watchdog as configured (50 ms of simulated time), real time unless
    ``real_time_factor`` (simulated s per wall s) says slower, every process on the
    per-process layout's Fast DDS profile (``ballbot_common.fastdds_profile``, unless
    you set up DDS yourself). ``record_states=False`` when only statuses and
    diagnostics are watched (the observer then costs the graph less); ``kwargs`` go to
    ``GraphRun``."""
    from ballbot_common import fastdds_profile

    from .graph_run import GraphRun
    return GraphRun(rate=200.0, lockstep=False, legs_down=False, compose="false",
                    log_dir=log_dir, record_states=record_states, node_params=NODE_PARAMS,
                    hw_params={"real_time_factor": float(real_time_factor)},
                    extra_env=fastdds_profile.environment(), **kwargs)


def _lean_deg(a) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.cos(a["roll"]) * np.cos(a["pitch"]), -1, 1)))


def _wait(pred, timeout: float, poll: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(poll)
    return pred()


def _rejoined(g, name: str, since: int, timeout: float = 90.0) -> bool:
    """Whether the restarted ``name`` is back in the graph: a diagnostics message of its
    own after the restart (the graph's node list still names a killed node for a
    while, so it proves nothing)."""
    return _wait(lambda: any(name in source for _, source, _, _ in g.rec.diagnostic_log[since:]),
                 timeout, poll=0.2)


def _reset(g, legs_down: bool):
    from ballbot_msgs.srv import ResetSimulation
    cli = getattr(g, "_reset_cli", None) or g.node.create_client(ResetSimulation, "hw_sim/reset")
    g._reset_cli = cli
    return g._call(cli, ResetSimulation.Request(x=0.0, y=0.0, yaw=0.0, roll=0.0, pitch=0.0,
                                                legs_down=legs_down))


def back_to_balancing(g, timeout: float = 60.0) -> str:
    """Through the public interfaces, as a user would: reset when fallen, then request
    balance whenever the robot rests with hw_sim ok (again if a stand-up was cut short,
    e.g. by a watchdog while the graph settles after the reset). "" once balancing for
    2 s without a fall, else the step that failed."""
    if g.latest_status == "fallen" or g.latest_mode in ("watchdog", "fallen"):
        r = _reset(g, legs_down=True)
        if not r.success:
            return f"reset refused: {r.message}"
        # a reset with the legs down ends at rest; until the leg controller says so, a
        # "balance" heard before it is stale (with the estimator dead the leg controller
        # hears nothing, and its mode stays "balance" while the robot falls)
        if not _wait(lambda: g.latest_mode != "balance", 10.0):
            return "mode still balance 10 wall s after a reset with the legs down"
    deadline = time.monotonic() + timeout
    answer, requests = "", 0
    while not (g.latest_mode == "balance" and g.latest_status == "ok"):
        if time.monotonic() > deadline:
            return (f"balance not reached: mode {g.latest_mode}, status {g.latest_status} "
                    f"after {requests} request(s) ({answer})")
        if g.latest_mode == "rest" and g.latest_status == "ok":
            ok, answer = g.set_mode("balance")
            requests += 1
            time.sleep(1.0 if ok else 0.5)      # a stand-up takes its time to leave rest
        else:
            time.sleep(0.05)
    g.advance(g.now() + 2.0)
    if g.latest_status != "ok" or g.latest_mode != "balance":
        return f"balance lost: mode {g.latest_mode}, status {g.latest_status}"
    return ""


def kill_and_restart(g, name: str, watch: float = 2.0) -> dict:
    """SIGKILL ``name`` while balancing; the reaction, the restart and the recovery.
    ``balancing_again``: for a node the robot balances without, still balancing 1 s after
    the restart with no help (else ``lost_after_restart`` says what was found); for the
    balance loop's nodes, balancing again through the public interfaces. Either way the
    robot ends balancing for the next fault (``recovery_failure``: the step that failed,
    "" when none)."""
    t_kill = g.now()
    n_status = len(g.rec.status)
    g.kill(name, signal.SIGKILL)
    out = {"node": name, "critical": name in CRITICAL, "t_kill": t_kill}
    if name in CRITICAL:
        tripped = _wait(lambda: any(s == "watchdog" for _, s in g.rec.status[n_status:]), 20.0)
        t_trip = next((t for t, s in g.rec.status[n_status:] if s == "watchdog"), math.nan)
        out.update(watchdog=tripped, watchdog_after_s=t_trip - t_kill)
        g.advance(g.now() + watch)
        truth = g.rec.truth[-1]
        out.update(legs_deploying_m=float(min(truth.legs)), hoofs_down=int(sum(truth.hoofs)),
                   status_after=g.latest_status, mode_after=g.latest_mode)
    else:
        g.advance(t_kill + watch)
        a = g.rec.arrays(t_kill, t_kill + watch)
        out.update(status_after=g.latest_status, mode_after=g.latest_mode,
                   peak_lean_deg=float(_lean_deg(a).max()) if len(a["t"]) else math.nan,
                   stayed_up=g.latest_status == "ok")
    w0 = time.monotonic()
    since = len(g.rec.diagnostic_log)
    g.restart(name)
    out["rejoined"] = _rejoined(g, name, since)
    out["rejoin_wall_s"] = time.monotonic() - w0
    if name not in CRITICAL:
        # the robot balanced on without the node: it must still, with the node back
        g.advance(g.now() + 1.0)
        if g.latest_status == "ok" and g.latest_mode == "balance":
            out["balancing_again"] = True
            return out
        out["lost_after_restart"] = f"status {g.latest_status}, mode {g.latest_mode}"
    # the next fault must start from balancing, whatever this one did
    out["recovery_failure"] = back_to_balancing(g)
    out["balancing_again"] = not out["recovery_failure"] and "lost_after_restart" not in out
    return out


def stall(g, name: str, seconds: float = 1.0) -> dict:
    """SIGSTOP ``name`` for ``seconds`` wall s, then SIGCONT; what was reported, whether
    the robot stayed up (``stayed_up``), and, when it did not, its way back to
    balancing (``recovery_failure``, "" when it balances again), so the next stall
    starts from balancing."""
    n_diag, n_status = len(g.rec.diagnostic_log), len(g.rec.status)
    t0 = g.now()
    pid = g.pid(name)
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(pid, signal.SIGCONT)

    def result():
        reports = [(t, n, lvl, msg) for t, n, lvl, msg in g.rec.diagnostic_log[n_diag:]
                   if lvl >= 1]
        status = [s for _, s in g.rec.status[n_status:]]
        return {"node": name, "t_stop": t0, "reports": reports, "status": status,
                "status_after": g.latest_status}

    # the next diagnostics of every node (1 s periods), later on a loaded machine
    w0 = time.monotonic()
    _wait(lambda: time.monotonic() - w0 > 2.5 and detected(result()) is not None, 8.0, 0.1)
    out = result()
    out["stayed_up"] = "fallen" not in out["status"] and g.latest_status == "ok"
    if g.latest_status != "ok" or g.latest_mode != "balance":
        out["recovery_failure"] = back_to_balancing(g)
    return out


def detected(result: dict) -> str | None:
    """The report that names the stalled node's missing output, or None."""
    name = result["node"]
    expected = {"outer_loop": ("balance_controller", "body_angle_cmd"),
                "yaw_controller": ("hw_sim: commands", "yaw_cmd silent"),
                "leg_controller": ("hw_sim: commands", "leg_cmd silent"),
                "state_estimator": ("hw_sim: safety", "watchdog"),
                "balance_controller": ("hw_sim: safety", "watchdog")}[name]
    for _, source, _, message in result["reports"]:
        if source == expected[0] and expected[1] in message:
            return f"{source}: {message}"
    return None


def start_order(order: list[str], gap: float = 0.3, log_dir=None,
                real_time_factor: float = 1.0) -> dict:
    """Start the per-process graph in ``order`` (``gap`` s apart): does it come up and
    balance?"""
    w0 = time.monotonic()
    with graph(log_dir, record_states=False, real_time_factor=real_time_factor,
               start_order=order, start_gap=gap) as g:
        try:
            g.wait_started(timeout=90.0)
        except TimeoutError as exc:
            return {"order": order, "up": False, "error": str(exc)}
        up_s = time.monotonic() - w0
        g.advance(g.now() + 2.0)
        return {"order": order, "up": True, "up_wall_s": up_s, "status": g.latest_status,
                "mode": g.latest_mode}


#: a participant from outside the stack: a bare rclpy node that stays argv[1] wall s
VISITOR = ("import sys, time, rclpy\n"
           "rclpy.init()\n"
           "node = rclpy.create_node('visitor')\n"
           "time.sleep(float(sys.argv[1]))\n")


def participant_joins(g, count: int = 8, stay: float = 2.0) -> dict:
    """``count`` times in turn, ``VISITOR`` joins the balancing graph for ``stay`` wall s
    and leaves (Fast DDS's default setup: it is no ballbot node). hw_sim's watchdog trips
    (``watchdogs``) and falls (``falls``) meanwhile, from its status; after each, the
    robot is brought back to balancing, so each join starts from balancing
    (``recovery_failures``: the steps that failed)."""
    out = {"joins": count, "watchdogs": 0, "falls": 0, "recovery_failures": []}
    for _ in range(count):
        n_status = len(g.rec.status)
        subprocess.run([sys.executable, "-c", VISITOR, str(stay)], check=True, timeout=60.0,
                       stdout=subprocess.DEVNULL)
        g.advance(g.now() + 1.0)        # what the leaving participant may still cause
        seen = [s for _, s in g.rec.status[n_status:]]
        out["watchdogs"] += "watchdog" in seen
        out["falls"] += "fallen" in seen
        if g.latest_status != "ok" or g.latest_mode != "balance":
            failure = back_to_balancing(g)
            if failure:
                out["recovery_failures"].append(failure)
    return out


def process_names() -> list[str]:
    """The processes of the per-process layout (hw_sim and the controllers)."""
    from .graph_run import graph_run_processes
    return [name for name, _ in graph_run_processes(lockstep=False, compose="false")]
