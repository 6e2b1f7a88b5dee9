"""Replay-based regression: a controller fed a replayed sensor stream reproduces the
commands recorded when it ran live.

Two controllers:

* the real ``balance_controller`` (ballbot_control): its input stream (``ballbot_state``,
  ``body_angle_cmd``) comes from a short lockstep run of the real graph
  (``Launch("sim", lockstep, legs_down:=false, record:=DIR)``), one message per topic
  and tick on a schedule with body_angle_cmd k-1 well before ballbot_state k and
  body_angle_cmd k well after. A fresh balance_controller runs on it live while the
  recorder records its inputs and its ``ball_motor_cmd``; the recorded inputs are then
  replayed (``Player``, as ``bag play``) to another fresh balance_controller, whose
  commands must repeat the recorded ones: same stamps in the same order, identical
  currents. Why not compare with the graph run's own commands: the controller pairs
  ballbot_state k with the *latest* body_angle_cmd once one of stamp >= k-1 is in, so
  during hw_sim's tick-0 re-sends (several copies of tick 0 and of the outer loop's
  answers, interleaved differently at the controller and at the recorder) which copy
  it paired with is a matter of arrival order, and its integrators carry the
  difference (measured: up to 0.6 A after 1.5 s). The same happens at any tick whose
  body_angle_cmd k arrives before ballbot_state k is processed, or whose k-1 comes
  later than ``sync_timeout``. Both controllers start alike (integrators at zero,
  reset while the mode is not a balancing one), so with an unambiguous order they
  compute the same numbers.
* a tiny deterministic balance law written here (run as a separate process from this
  file): it answers every ballbot_state with a ball_motor_cmd carrying the same stamp,
  from a PD term plus an integrator -- so a lost, duplicated or reordered sensor
  message changes every later command. It checks the record/replay path alone, without
  a graph.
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


LIVE_SIM_S = 1.5     # simulated s of input stream the test needs at least
#: simulated s the real graph runs recorded: on a loaded CI machine its bag held as
#: little as 0.8 s of paired ticks of a 1.5 s run (cause not found: see the note)
RUN_SIM_S = 2.5
TICK_WALL_S = 0.010  # replay schedule of the generated input stream: one tick per 10 ms
INPUTS = ["/ballbot_state", "/body_angle_cmd"]


def _stamp(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _inputs_from_graph_run(bag, out):
    """The balance controller's input stream of a real graph run, one message per topic
    and tick (the last of hw_sim's tick-0 re-sends), on a schedule that leaves no doubt
    about the pairing: body_angle_cmd k-1 3 ms before ballbot_state k, body_angle_cmd k
    7 ms after it."""
    from ballbot_bringup.bag import message_class
    from ballbot_bringup.bagio import BagReader, BagWriter
    from rclpy.serialization import deserialize_message

    last = {t: {} for t in INPUTS}
    with BagReader(bag) as r:
        info = r.info()
        for topic, msgtype, _t, data in r.raw_messages(INPUTS):
            msg = deserialize_message(bytes(data), message_class(msgtype))
            last[topic][_stamp(msg)] = bytes(data)
        qos = {t.name: t.qos for t in info.topics}
        types = {t.name: t.msgtype for t in info.topics}
    ticks = sorted(set(last["/ballbot_state"]) & set(last["/body_angle_cmd"]))
    t0 = info.start_ns
    step = int(TICK_WALL_S * 1e9)
    with BagWriter(out) as w:
        for topic in INPUTS:
            w.add_topic(topic, types[topic], qos[topic])
        for i, k in enumerate(ticks):
            w.write("/ballbot_state", t0 + i * step, last["/ballbot_state"][k])
            w.write("/body_angle_cmd", t0 + i * step + 7 * step // 10, last["/body_angle_cmd"][k])
    return ticks


def _play(ros, bag, publishers_ready, rate=1.0):
    """Replay the inputs of ``bag`` in this process once ``publishers_ready(player)``."""
    from ballbot_bringup.bag import Player
    player = Player(bag, INPUTS, context=ros.context, delay=0.2, rate=rate,
                    log=lambda text: None)
    try:
        ros.wait_for(lambda: publishers_ready(player), 20, "subscribers of the replay")
        return player.run()
    finally:
        player.close()


@pytest.mark.graph
def test_replayed_inputs_reproduce_real_balance_controller(graph, ros, tmp_path):
    from ballbot_bringup.bag import recorder_command
    from ballbot_bringup.bagio import BagReader
    from ballbot_bringup.launcher import Launch
    from ballbot_msgs.msg import BallMotorCommand
    from rosgraph_msgs.msg import Clock

    # 0. a real input stream: the real graph in lockstep, balancing, recorded
    graph_bag = tmp_path / "graph"
    clock = ros.node("replay_test_clock")
    now = [0.0]
    clock.create_subscription(Clock, "/clock", lambda m: now.__setitem__(
        0, m.clock.sec + m.clock.nanosec * 1e-9), 10)
    launch = Launch("sim", {"lockstep": "true", "legs_down": "false",
                            "record": str(graph_bag)}, log_dir=tmp_path / "graph_logs", echo=None)
    try:
        launch.start()
        deadline = time.monotonic() + 90
        while now[0] < RUN_SIM_S:
            launch.check_alive()
            assert time.monotonic() < deadline, f"simulated time stuck at {now[0]} s"
            time.sleep(0.05)
    finally:
        codes = launch.stop()
    assert all(c == 0 for c in codes.values()), codes
    inputs = tmp_path / "inputs"
    ticks = _inputs_from_graph_run(graph_bag, inputs)
    assert len(ticks) >= 200 * LIVE_SIM_S

    # 1. live: a balance_controller on that stream, its inputs and outputs recorded
    live_bag = tmp_path / "live"
    params = {"use_sim_time": True, "control_rate": 200.0, "model": "ballbot_3d"}
    rec = graph.start_command("recorder", recorder_command(
        live_bag, topics=INPUTS + ["/ball_motor_cmd"]))
    _wait_output(graph, "recorder", "bag record: writing", 20)
    ctl = graph.start("ballbot_control", "balance_controller", params=params)
    _wait_output(graph, "recorder", "recording /ball_motor_cmd", 30)
    # the controller's command writer must have discovered the recorder before the
    # first input, or DDS drops its first commands (seen on a loaded CI machine): wait
    # until this process sees both ends, then give the pair a moment to match
    probe = ros.node("replay_probe")
    ros.wait_for(lambda: any(i.node_name == "balance_controller" for i in
                             probe.get_publishers_info_by_topic("/ball_motor_cmd"))
                 and any(i.node_name == "ballbot_recorder" for i in
                         probe.get_subscriptions_info_by_topic("/ball_motor_cmd")),
                 30, "balance_controller's commands and the recorder on the graph")
    time.sleep(1.0)
    _play(ros, inputs, lambda p: all(pub.get_subscription_count() >= 2
                                     for pub in p.publishers.values()) and
          all(f"recording {t}" in graph.output("recorder") for t in INPUTS))
    time.sleep(0.5)   # the last commands reach the recorder
    for child in (ctl, rec):
        os.killpg(child.popen.pid, signal.SIGINT)
        assert child.popen.wait(timeout=20) == 0, graph.output(child.name)
    with BagReader(live_bag) as r:
        live = [(_stamp(m), np.array(m.currents)) for _, _, m in r.messages(["/ball_motor_cmd"])]
        n_in = {t: r.info().topic(t).count for t in INPUTS}
    assert n_in == {t: len(ticks) for t in INPUTS}
    assert [s for s, _ in live] == ticks         # one command per tick, stamped with it
    assert np.ptp(np.array([c for _, c in live])) > 0.1   # it was balancing

    # 2. replay the recorded inputs to a fresh balance_controller (sim time without a
    #    clock: its stale-state watchdog stays quiet, as in the live run)
    replayed = []
    lock = threading.Lock()

    def on_cmd(msg):
        with lock:
            replayed.append((_stamp(msg), np.array(msg.currents)))

    node = ros.node("replay_listener")
    node.create_subscription(BallMotorCommand, "ball_motor_cmd", on_cmd, 10000)
    ctl2 = graph.start("ballbot_control", "balance_controller", name="balance_controller2",
                       params=params)
    ros.wait_for(lambda: node.count_publishers("ball_motor_cmd") >= 1, 30, "balance_controller")
    # at half speed: this process plays and listens, and the controller's writer keeps
    # 10 commands (50 ms at 200 Hz) for a listener that falls behind on a loaded machine
    _play(ros, live_bag, lambda p: all(pub.get_subscription_count() >= 1
                                       for pub in p.publishers.values()), rate=0.5)
    ros.wait_for(lambda: len(replayed) >= len(live), 10,
                 f"{len(live)} replayed commands (got {len(replayed)})")
    time.sleep(0.2)   # nothing more may come
    assert ctl2.returncode is None, graph.output("balance_controller2")

    with lock:
        got = list(replayed)
    assert [s for s, _ in got] == [s for s, _ in live]   # same stamps, same order
    diff = np.array([float(np.max(np.abs(a - b))) for (_, a), (_, b) in zip(got, live)])
    bad = np.flatnonzero(diff > 1e-12)
    assert not len(bad), (f"replayed currents differ from the recorded ones by up to "
                          f"{diff.max():.3g} A at {len(bad)} of {len(diff)} ticks, first at "
                          f"#{bad[0]} (stamp {live[bad[0]][0] * 1e-9:.3f} s)")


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
