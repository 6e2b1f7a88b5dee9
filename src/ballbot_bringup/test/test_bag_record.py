"""bag record: custom types round-trip (our reader and the independent mcap decoder) and
no message lost across processes at a high rate, with a SIGINT stop.

Run as a script this file is the publisher process of the cross-process test.
"""

import json
import os
import signal
import sys
import time

import pytest

HERE = os.path.abspath(__file__)


def _state(i):
    from ballbot_msgs.msg import BallbotState
    s = BallbotState()
    s.header.stamp.sec, s.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
    s.header.frame_id = "odom"
    s.x, s.vy, s.roll, s.pitch = 0.01 * i, -0.5 * i, 1e-3 * i, -2e-3 * i
    s.leg_position = [0.1, 0.2, 0.3 + i]
    s.hoof_contact = [i % 2 == 0, True, False]
    s.mode = "balance" if i % 3 else "station_keep"
    return s


def _reference(i):
    from ballbot_msgs.msg import ReferencePoint, ReferenceTrajectory
    r = ReferenceTrajectory()
    r.header.frame_id = "map"
    for k in range(5 + i):
        p = ReferencePoint()
        p.time_from_start.sec, p.time_from_start.nanosec = k, 10 * k
        p.position = [0.5 * k, -0.25 * k + i]
        p.body_angles = [0.01 * k, 0.02]
        p.arm_angles = [1.0, 2.0, 3.0, float(k)]
        r.points.append(p)
    r.has_arms = bool(i % 2)
    r.policy.id, r.policy.primitive, r.policy.heading = i, f"straight_{i}m", 1.5
    return r


def _motor(i):
    from ballbot_msgs.msg import BallMotorCommand
    m = BallMotorCommand()
    m.header.frame_id = "drive_unit"
    m.currents = [0.1 * i, -0.1 * i, 0.2, -0.3 * i]
    return m


def _odom(i):
    from nav_msgs.msg import Odometry
    o = Odometry()
    o.header.frame_id, o.child_frame_id = "map", "base_link"
    o.pose.pose.position.x = float(i)
    o.pose.pose.orientation.w = 1.0
    o.pose.covariance[0] = 0.5 * i
    o.twist.twist.linear.y = -float(i)
    return o


def _grid():
    from nav_msgs.msg import OccupancyGrid
    g = OccupancyGrid()
    g.header.frame_id = "map"
    g.info.width, g.info.height, g.info.resolution = 40, 30, 0.05
    g.data = [(k * 7) % 101 - 1 for k in range(40 * 30)]
    return g


def test_roundtrip_custom_types_to_both_readers(ros, tmp_path):
    """Published standard + custom messages come back identical through our reader and
    through mcap + mcap_ros2 (decoding from the definitions embedded in the file)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from nav_msgs.msg import OccupancyGrid, Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile

    from ballbot_bringup.bag import Recorder
    from ballbot_bringup.bagio import BagReader
    from ballbot_msgs.msg import BallbotState, BallMotorCommand, ReferenceTrajectory

    node = ros.node("roundtrip_pub")
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub_map = node.create_publisher(OccupancyGrid, "map", latched)
    pub_map.publish(_grid())  # before the recorder exists: must arrive through durability
    pubs = {"ballbot_state": (node.create_publisher(BallbotState, "ballbot_state", 50), _state),
            "reference_trajectory": (node.create_publisher(ReferenceTrajectory,
                                                           "reference_trajectory", 50), _reference),
            "ball_motor_cmd": (node.create_publisher(BallMotorCommand, "ball_motor_cmd", 50),
                               _motor),
            "ground_truth/odom": (node.create_publisher(Odometry, "ground_truth/odom", 50), _odom)}
    rec = Recorder(tmp_path / "bag", context=ros.context, log=lambda s: None).start()
    ros.wait_for(lambda: all(p.get_subscription_count() > 0 for p, _ in pubs.values())
                 and "/map" in rec.subscribed(), 10, "recorder subscriptions")
    n = 20
    for i in range(n):
        for pub, make in pubs.values():
            pub.publish(make(i))
    ros.wait_for(lambda: rec.received >= 4 * n + 1, 10, "all messages at the recorder")
    counts = rec.stop()
    assert counts == {"/map": 1, "/ballbot_state": n, "/reference_trajectory": n,
                      "/ball_motor_cmd": n, "/ground_truth/odom": n}

    # ours: decoded with the typestore
    with BagReader(tmp_path / "bag") as r:
        got = {}
        for topic, _t, msg in r.messages():
            got.setdefault(topic, []).append(msg)
    for i, s in enumerate(got["/ballbot_state"]):
        e = _state(i)
        assert (s.x, s.vy, s.roll, s.pitch, s.mode) == (e.x, e.vy, e.roll, e.pitch, e.mode)
        assert list(s.leg_position) == list(e.leg_position)
        assert list(s.hoof_contact) == list(e.hoof_contact)
        assert (s.header.stamp.sec, s.header.stamp.nanosec) == (e.header.stamp.sec,
                                                                 e.header.stamp.nanosec)
    for i, ref in enumerate(got["/reference_trajectory"]):
        e = _reference(i)
        assert len(ref.points) == len(e.points)
        assert [list(p.position) for p in ref.points] == [list(p.position) for p in e.points]
        assert [p.time_from_start.nanosec for p in ref.points] == [
            p.time_from_start.nanosec for p in e.points]
        assert (ref.policy.primitive, ref.has_arms) == (e.policy.primitive, e.has_arms)
    assert list(got["/map"][0].data) == list(_grid().data)

    # independent: mcap's reader with its ROS 2 decoder, from the embedded schemas only
    mcap_file = next((tmp_path / "bag").glob("*.mcap"))
    decoded = {}
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _msg, m in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg"
            decoded.setdefault(channel.topic, []).append(m)
    assert {k: len(v) for k, v in decoded.items()} == counts
    for i, ref in enumerate(decoded["/reference_trajectory"]):
        e = _reference(i)
        assert [list(p.arm_angles) for p in ref.points] == [list(p.arm_angles) for p in e.points]
        assert ref.policy.id == i and ref.policy.heading == 1.5
    for i, m in enumerate(decoded["/ball_motor_cmd"]):
        assert list(m.currents) == list(_motor(i).currents)
    for i, s in enumerate(decoded["/ballbot_state"]):
        assert s.mode == _state(i).mode and s.pitch == _state(i).pitch
    assert decoded["/ground_truth/odom"][7].pose.covariance[0] == 3.5
    assert list(decoded["/map"][0].data) == list(_grid().data)


@pytest.mark.graph
def test_no_message_lost_across_processes(graph, tmp_path):
    """A recorder process stopped with SIGINT holds exactly what the publisher sent:
    2 x 2500 messages at 1 kHz each plus a latched map published before it started."""
    from ballbot_bringup.bag import recorder_command
    from ballbot_bringup.bagio import bag_info

    bag = tmp_path / "bag"
    pub = graph.start_command("publisher", [sys.executable, HERE, "--n", "2500",
                                            "--rate", "1000"])
    _wait_output(graph, "publisher", "READY", 20)
    rec = graph.start_command("recorder", recorder_command(
        bag, extra_args=["--summary-json", str(tmp_path / "summary.json")]))
    line = _wait_output(graph, "publisher", "DONE ", 60)
    published = json.loads(line.split("DONE ", 1)[1])
    os.killpg(rec.popen.pid, signal.SIGINT)
    assert rec.popen.wait(timeout=20) == 0, graph.output("recorder")
    info = bag_info(bag)
    counts = {t.name: t.count for t in info.topics}
    assert published == {"/ballbot_state": 2500, "/imu/data": 2500, "/map": 1}
    assert counts == published, graph.output("recorder")
    assert json.loads((tmp_path / "summary.json").read_text())["counts"] == published
    assert "stopped on SIGINT" in graph.output("recorder")


def _wait_output(graph, name, marker, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for line in graph.output(name).splitlines():
            if marker in line:
                return line
        child = next(c for c in graph.group.children if c.name == name)
        if child.returncode is not None:
            raise RuntimeError(f"{name} exited ({child.returncode}):\n{graph.output(name)}")
        time.sleep(0.05)
    raise TimeoutError(f"no '{marker}' from {name}:\n{graph.output(name)}")


def _publisher_main(argv):
    """Publish --n messages on ballbot_state and imu/data at --rate Hz each once the
    recorder subscribes; print 'DONE {counts}' when every message is acknowledged."""
    import argparse

    import rclpy
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import Imu

    from ballbot_msgs.msg import BallbotState

    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=1000)
    p.add_argument("--rate", type=float, default=1000.0)
    args = p.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node("bag_test_publisher")
    grid = node.create_publisher(OccupancyGrid, "map", QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    grid.publish(_grid())
    state = node.create_publisher(BallbotState, "ballbot_state", 100)
    imu = node.create_publisher(Imu, "imu/data", 100)
    print("READY", flush=True)
    while state.get_subscription_count() == 0 or imu.get_subscription_count() == 0:
        time.sleep(0.01)
    time.sleep(0.2)  # the recorder's map subscription comes in the same discovery pass
    period = 1.0 / args.rate
    start = time.monotonic()
    m = Imu()
    for i in range(args.n):
        target = start + i * period
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        state.publish(_state(i))
        m.header.stamp.nanosec = i
        m.angular_velocity.x = float(i)
        imu.publish(m)
    for pub in (state, imu, grid):
        pub.wait_for_all_acked()
    counts = {"/ballbot_state": args.n, "/imu/data": args.n, "/map": 1}
    print(f"published in {time.monotonic() - start:.2f} s", flush=True)
    print("DONE " + json.dumps(counts), flush=True)
    try:
        while True:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    _publisher_main(sys.argv[1:])
