"""plot: figures from a synthetic bag; partial bags; a clear failure on a missing bag."""

import math
import struct
import subprocess
import sys

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from ballbot_bringup import plots
from ballbot_bringup.bagio import BagError, BagWriter, make_qos

T0 = 1_700_000_000_000_000_000
DT = 10_000_000  # 100 Hz


def _stamp(header, ns):
    header.stamp.sec, header.stamp.nanosec = divmod(ns, 1_000_000_000)


def synthetic_bag(path, seconds=6.0, topics=None):
    """A run: map with a wall, circular ground-truth track, estimate in an odom frame
    rotated by 90 deg, plan, reference, lean commands, currents, modes, one push."""
    from ballbot_msgs.msg import BallbotState, BallMotorCommand, BodyAngleCommand, \
        ReferencePoint, ReferenceTrajectory
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import OccupancyGrid, Odometry, Path
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    types = {"/map": "nav_msgs/msg/OccupancyGrid", "/ground_truth/odom": "nav_msgs/msg/Odometry",
             "/odom": "nav_msgs/msg/Odometry", "/ballbot_state": "ballbot_msgs/msg/BallbotState",
             "/body_angle_cmd": "ballbot_msgs/msg/BodyAngleCommand",
             "/ball_motor_cmd": "ballbot_msgs/msg/BallMotorCommand",
             "/plan": "nav_msgs/msg/Path", "/reference_trajectory":
                 "ballbot_msgs/msg/ReferenceTrajectory", "/mode": "std_msgs/msg/String",
             "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
             "/clock": "rosgraph_msgs/msg/Clock"}
    if topics is not None:
        types = {k: v for k, v in types.items() if k in topics}
    w = BagWriter(path)
    for topic, msgtype in types.items():
        w.add_topic(topic, msgtype, [make_qos(transient_local=topic in ("/map", "/mode"))])

    def put(topic, t, msg):
        if topic in types:
            w.write(topic, t, serialize_message(msg))

    g = OccupancyGrid()
    g.header.frame_id = "map"
    g.info.width, g.info.height, g.info.resolution = 100, 80, 0.05
    g.info.origin.position.x, g.info.origin.position.y = -2.5, -2.0
    cells = np.zeros((80, 100), dtype=np.int8)
    cells[:, 90:] = 100
    cells[0:5, :] = -1
    g.data = cells.ravel().tolist()
    put("/map", T0, g)
    put("/mode", T0, String(data="rest"))
    path_msg = Path()
    path_msg.header.frame_id = "map"
    for k in range(30):
        p = PoseStamped()
        a = k / 29 * math.pi
        p.pose.position.x, p.pose.position.y = math.cos(a), math.sin(a)
        path_msg.poses.append(p)
    put("/plan", T0 + 5 * DT, path_msg)
    ref = ReferenceTrajectory()
    ref.header.frame_id = "map"
    for k in range(30):
        rp = ReferencePoint()
        rp.position = [math.cos(k / 29 * math.pi) * 1.05, math.sin(k / 29 * math.pi) * 1.05]
        ref.points.append(rp)
    put("/reference_trajectory", T0 + 6 * DT, ref)
    n = int(seconds * 1e9 / DT)
    for i in range(n):
        t = T0 + i * DT
        s = i * DT / 1e9
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(int(s * 1e9) + 5 * 10**9, 10**9)
        put("/clock", t + 1000, c)
        ang = math.pi * s / seconds
        gt = Odometry()
        _stamp(gt.header, i * DT)
        gt.header.frame_id = "map"
        gt.pose.pose.position.x, gt.pose.pose.position.y = math.cos(ang), math.sin(ang)
        gt.pose.pose.orientation.w = 1.0
        gt.twist.twist.linear.x = -math.sin(ang) * math.pi / seconds
        gt.twist.twist.linear.y = math.cos(ang) * math.pi / seconds
        put("/ground_truth/odom", t + 2000, gt)
        od = Odometry()
        od.header.frame_id = "odom"
        # odom frame: rotated by +90 deg and shifted (the estimator started at (1, 0))
        ox, oy = gt.pose.pose.position.x - 1.0, gt.pose.pose.position.y
        od.pose.pose.position.x, od.pose.pose.position.y = oy, -ox
        od.pose.pose.orientation.z, od.pose.pose.orientation.w = -math.sin(math.pi / 4), \
            math.cos(math.pi / 4)
        put("/odom", t + 3000, od)
        st = BallbotState()
        _stamp(st.header, i * DT)
        st.x, st.y = od.pose.pose.position.x, od.pose.pose.position.y
        st.vx, st.vy = gt.twist.twist.linear.y, -gt.twist.twist.linear.x
        st.roll, st.pitch = 0.02 * math.sin(3 * s), 0.03 * math.cos(2 * s)
        st.mode = "rest" if s < 1 else ("balance" if s < 3 else "navigate")
        put("/ballbot_state", t + 4000, st)
        cmd = BodyAngleCommand()
        cmd.roll, cmd.pitch = 0.02 * math.sin(3 * s + 0.2), 0.03 * math.cos(2 * s + 0.2)
        put("/body_angle_cmd", t + 5000, cmd)
        m = BallMotorCommand()
        m.currents = [2 * math.sin(s), -2 * math.sin(s), math.cos(s), -math.cos(s)]
        put("/ball_motor_cmd", t + 6000, m)
        if i in (int(1 / (DT / 1e9)), int(3 / (DT / 1e9))):
            put("/mode", t, String(data="balance" if s < 2 else "navigate"))
        if i == int(4 / (DT / 1e9)):
            d = DiagnosticArray()
            st_ = DiagnosticStatus(name="hw_sim: disturbance", message="push applied")
            st_.values = [KeyValue(key="force_x", value="30"), KeyValue(key="force_y", value="0"),
                          KeyValue(key="duration", value="0.3")]
            d.status = [st_]
            put("/diagnostics", t, d)
    w.close()
    return path


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def test_full_bag_makes_all_figures(tmp_path):
    bag = synthetic_bag(tmp_path / "bag")
    paths = plots.make_plots(bag, tmp_path / "plots")
    assert [p.name for p in paths] == list(plots.FIGURES)
    for p in paths:
        w, h = _png_size(p)
        assert w >= 600 and h >= 400 and p.stat().st_size > 20_000, p
    data = plots.load(bag)
    assert data.time_label == "sim time [s]"
    modes = plots.mode_changes(data)
    assert [m for _, m in modes] == ["rest", "balance", "navigate"]
    assert modes[1][0] == pytest.approx(6.0, abs=0.02)  # sim time = clock (starts at 5 s)
    pushes = plots.disturbances(data)
    assert len(pushes) == 1 and pushes[0][1] - pushes[0][0] == pytest.approx(0.3)
    assert "30" in pushes[0][2]
    # the estimate, aligned to the map at the start, lies on the ground truth
    T = plots._odom_to_map(data.get("ground_truth/odom"), data.get("odom"))
    _, xo, yo, _ = plots._pose_track(data.get("odom"))
    _, xg, yg, _ = plots._pose_track(data.get("ground_truth/odom"))
    xa, ya = plots._apply(T, xo, yo)
    assert np.max(np.hypot(xa - xg, ya - yg)) < 1e-9


def test_partial_bag_still_plots_and_names_the_missing(tmp_path):
    bag = synthetic_bag(tmp_path / "bag", seconds=2.0, topics={"/ballbot_state"})
    paths = plots.make_plots(bag, tmp_path / "plots")
    assert len(paths) == 4 and all(_png_size(p)[0] > 0 for p in paths)
    data = plots.load(bag)
    assert data.time_label == "time since bag start [s]"
    assert [m for _, m in plots.mode_changes(data)] == ["rest", "balance"]  # from the state
    assert plots.disturbances(data) == []


def test_cli_and_missing_bag(tmp_path):
    bag = synthetic_bag(tmp_path / "bag", seconds=1.0)
    ok = subprocess.run([sys.executable, "-m", "ballbot_bringup.cli", "plot", str(bag), "-o",
                         str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == sorted(plots.FIGURES)
    bad = subprocess.run([sys.executable, "-m", "ballbot_bringup.cli", "plot",
                          str(tmp_path / "nope"), "-o", str(tmp_path / "out2")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and "no bag at" in bad.stderr
    assert not (tmp_path / "out2").exists()
    with pytest.raises(BagError):
        plots.make_plots(tmp_path / "nope", tmp_path / "out3")


def test_a_closed_loop_run_draws_like_a_bag(tmp_path):
    """closed_loop.simulate's Log goes through the same figures (ground truth, estimate,
    lean command, currents, modes, the push)."""
    from ballbot_bringup.closed_loop import Push, simulate
    log = simulate(1.5, events=[(0.5, Push(40.0, 0.0, 0.2))])
    data = plots.log_data(log)
    assert len(data.get("ground_truth/odom")) == len(log.t)
    assert [m for _, m in plots.mode_changes(data)] == ["rest", "balance"]
    pushes = plots.disturbances(data)
    assert len(pushes) == 1 and abs(pushes[0][0] - 0.5) < 0.01
    paths = plots.make_plots(log, tmp_path)
    assert [p.name for p in paths] == list(plots.FIGURES) and all(p.stat().st_size > 10_000 for p in paths)
