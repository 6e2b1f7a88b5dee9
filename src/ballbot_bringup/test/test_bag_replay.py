"""Replay-based regression: a controller fed a replayed sensor stream reproduces the
commands recorded when it ran live.

The controller is a tiny deterministic balance law written here (run as a separate
process from this file): it answers every ballbot_state with a ball_motor_cmd carrying
the same stamp, from a PD term plus an integrator -- so a lost, duplicated or reordered
sensor message changes every later command. The live run is recorded by the recorder
process; the sensor topic alone is then replayed to a fresh controller process.
"""

import os
import signal
import sys
import threading
import time

import numpy as np
import pytest

HERE = os.path.abspath(__file__)
N = 400            # sensor messages, 200 Hz
PERIOD_NS = 5_000_000


def _wait_output(graph, name, marker, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if marker in graph.output(name):
            return
        child = next(c for c in graph.group.children if c.name == name)
        if child.returncode is not None:
            raise RuntimeError(f"{name} exited ({child.returncode}):\n{graph.output(name)}")
        time.sleep(0.05)
    raise TimeoutError(f"no '{marker}' from {name}:\n{graph.output(name)}")


@pytest.mark.graph
def test_replayed_sensors_reproduce_recorded_commands(graph, ros, tmp_path):
    from ballbot_bringup.bag import recorder_command
    from ballbot_bringup.bagio import BagReader
    from ballbot_msgs.msg import BallMotorCommand

    bag = tmp_path / "live"
    # 1. live run: sensors -> controller, both topics recorded
    rec = graph.start_command("recorder", recorder_command(
        bag, topics=["ballbot_state", "ball_motor_cmd"]))
    _wait_output(graph, "recorder", "bag record: writing", 20)
    ctl = graph.start_command("controller", [sys.executable, HERE, "controller"])
    _wait_output(graph, "controller", "READY", 20)
    _wait_output(graph, "recorder", "recording /ball_motor_cmd", 20)
    sensors = graph.start_command("sensors", [sys.executable, HERE, "sensors"])
    _wait_output(graph, "sensors", "DONE", 60)
    _wait_output(graph, "controller", f"answered {N}", 20)
    time.sleep(0.3)  # the last commands reach the recorder
    os.killpg(rec.popen.pid, signal.SIGINT)
    assert rec.popen.wait(timeout=20) == 0, graph.output("recorder")
    for child in (ctl, sensors):
        os.killpg(child.popen.pid, signal.SIGINT)
        child.popen.wait(timeout=10)

    with BagReader(bag) as r:
        live = {}
        for topic, _t, msg in r.messages():
            live.setdefault(topic, []).append(msg)
    assert len(live["/ballbot_state"]) == N and len(live["/ball_motor_cmd"]) == N
    recorded = {(m.header.stamp.sec, m.header.stamp.nanosec): np.array(m.currents)
                for m in live["/ball_motor_cmd"]}
    assert np.ptp(np.array(list(recorded.values()))) > 0.1  # the law did something

    # 2. replay the sensor stream alone to a fresh controller
    replayed = []
    lock = threading.Lock()

    def on_cmd(msg):
        with lock:
            replayed.append(((msg.header.stamp.sec, msg.header.stamp.nanosec),
                             np.array(msg.currents)))

    node = ros.node("replay_listener")
    node.create_subscription(BallMotorCommand, "ball_motor_cmd", on_cmd, 1000)
    ctl2 = graph.start_command("controller2", [sys.executable, HERE, "controller"])
    _wait_output(graph, "controller2", "READY", 20)
    ros.wait_for(lambda: node.count_publishers("ball_motor_cmd") >= 1, 10, "controller2")
    player = graph.start_command("player", [sys.executable, "-m", "ballbot_bringup.bag",
                                            "play", str(bag), "--topics", "ballbot_state",
                                            "--wait-for-subscribers", "10"])
    ros.wait_for(lambda: len(replayed) >= N, 30, f"{N} replayed commands")
    player.popen.wait(timeout=20)
    assert player.popen.returncode == 0, graph.output("player")
    assert ctl2.returncode is None

    assert [s for s, _ in replayed] == list(recorded)  # same stamps, same order
    worst = max(float(np.max(np.abs(c - recorded[s]))) for s, c in replayed)
    assert worst == 0.0, f"replayed commands differ from the recorded ones by {worst} A"


# ------------------------------------------------------------- helper processes
GAINS = (40.0, 6.0, 15.0)   # A/rad, A s/rad, A/(rad s)


def _sensor(i):
    from ballbot_msgs.msg import BallbotState
    s = BallbotState()
    s.header.stamp.sec, s.header.stamp.nanosec = divmod(i * PERIOD_NS, 1_000_000_000)
    s.header.frame_id = "odom"
    t = i * PERIOD_NS / 1e9
    s.roll = 0.05 * np.sin(2 * np.pi * 0.7 * t) + 0.002 * ((i * 7919) % 13 - 6)
    s.pitch = 0.04 * np.cos(2 * np.pi * 1.1 * t) + 0.002 * ((i * 104729) % 11 - 5)
    s.roll_rate = 0.05 * 2 * np.pi * 0.7 * np.cos(2 * np.pi * 0.7 * t)
    s.pitch_rate = -0.04 * 2 * np.pi * 1.1 * np.sin(2 * np.pi * 1.1 * t)
    s.mode = "balance"
    return s


def _controller_main():
    import rclpy

    from ballbot_msgs.msg import BallbotState, BallMotorCommand

    rclpy.init()
    node = rclpy.create_node("tiny_balance_controller")
    pub = node.create_publisher(BallMotorCommand, "ball_motor_cmd", 1000)
    kp, kd, ki = GAINS
    state = {"ix": 0.0, "iy": 0.0, "n": 0}
    dt = PERIOD_NS / 1e9

    def on_state(s):
        state["ix"] += s.pitch * dt
        state["iy"] += s.roll * dt
        ux = kp * s.pitch + kd * s.pitch_rate + ki * state["ix"]
        uy = -(kp * s.roll + kd * s.roll_rate + ki * state["iy"])
        cmd = BallMotorCommand()
        cmd.header.stamp = s.header.stamp
        cmd.header.frame_id = "drive_unit"
        cmd.currents = [ux, -ux, uy, -uy]
        pub.publish(cmd)
        state["n"] += 1
        if state["n"] % 100 == 0:
            print(f"answered {state['n']}", flush=True)

    node.create_subscription(BallbotState, "ballbot_state", on_state, 1000)
    print("READY", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass


def _sensors_main():
    import rclpy

    from ballbot_msgs.msg import BallbotState

    rclpy.init()
    node = rclpy.create_node("tiny_sensors")
    pub = node.create_publisher(BallbotState, "ballbot_state", 1000)
    while pub.get_subscription_count() < 2:  # controller and recorder
        time.sleep(0.01)
    time.sleep(0.2)
    start = time.monotonic()
    for i in range(N):
        delay = start + i * PERIOD_NS / 1e9 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        pub.publish(_sensor(i))
    pub.wait_for_all_acked()
    print("DONE", flush=True)
    try:
        while True:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    {"controller": _controller_main, "sensors": _sensors_main}[sys.argv[1]]()
