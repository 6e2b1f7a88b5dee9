"""bagio: message definitions, writing and reading rosbag2/MCAP without a ROS graph."""

import subprocess
import sys

import pytest
import yaml
from rclpy.serialization import serialize_message

from ballbot_bringup import bagio
from ballbot_bringup.bagio import SEPARATOR, BagError, BagReader, BagWriter


def test_definition_concatenates_nested_types_once():
    text = bagio.message_definition("ballbot_msgs/ReferenceTrajectory")
    blocks = text.split(SEPARATOR + "\n")
    assert blocks[0].startswith("# A planned motion")  # the .msg file itself comes first
    names = [b.splitlines()[0] for b in blocks[1:]]
    assert names == sorted(set(names), key=names.index)  # each dependency once
    assert set(names) == {"MSG: std_msgs/msg/Header", "MSG: builtin_interfaces/msg/Time",
                          "MSG: ballbot_msgs/msg/ReferencePoint",
                          "MSG: builtin_interfaces/msg/Duration",
                          "MSG: ballbot_msgs/msg/MotionPolicyId"}
    # the definition parses back into the same field layout rosbags registers
    store = bagio.make_typestore()
    assert "ballbot_msgs/msg/BallbotState" in store.fielddefs
    fields = [f[0] for f in store.fielddefs["ballbot_msgs/msg/ReferenceTrajectory"][1]]
    assert fields == ["header", "points", "has_arms", "policy"]


def test_type_hash_is_the_installed_one():
    h = bagio.type_hash("std_msgs/msg/Header")
    assert h == bagio.make_typestore().hash_rihs01("std_msgs/msg/Header")
    assert bagio.type_hash("ballbot_msgs/msg/BallMotorCommand").startswith("RIHS01_")


def test_unknown_type_is_a_clear_error():
    with pytest.raises(bagio.InterfaceNotFound, match="no_such_msgs"):
        bagio.message_definition("no_such_msgs/msg/Thing")


def test_write_read_and_metadata(tmp_path):
    from ballbot_msgs.msg import BallMotorCommand
    path = tmp_path / "bag"
    with BagWriter(path) as w:
        w.add_topic("ball_motor_cmd", "ballbot_msgs/msg/BallMotorCommand",
                    [bagio.make_qos(depth=5)])
        for i in range(10):
            m = BallMotorCommand()
            m.header.stamp.nanosec = i
            m.currents = [float(i), -float(i), 0.5 * i, 0.0]
            w.write("ball_motor_cmd", 1_000_000_000 + i * 5_000_000, serialize_message(m))
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] in (8, 9) and meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "jazzy"
    assert (path / meta["relative_file_paths"][0]).suffix == ".mcap"
    with BagReader(path) as r:
        info = r.info()
        assert info.message_count == 10 and info.topic("ball_motor_cmd").count == 10
        assert abs(info.duration_s - 0.045) < 1e-9
        msgs = list(r.messages())
    assert [m.currents[0] for _, _, m in msgs] == [float(i) for i in range(10)]
    assert [t for _, t, _ in msgs] == sorted(t for _, t, _ in msgs)


def test_existing_output_and_missing_bag_are_refused(tmp_path):
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "exists")
    with pytest.raises(BagError, match="no bag"):
        BagReader(tmp_path / "nothing")
    with pytest.raises(BagError, match="metadata.yaml"):
        BagReader(tmp_path / "exists")


def test_info_cli(tmp_path):
    from std_msgs.msg import String
    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/chatter", "std_msgs/msg/String")
        for i in range(3):
            w.write("/chatter", 10**9 + i * 10**8, serialize_message(String(data=str(i))))
    out = subprocess.run([sys.executable, "-m", "ballbot_bringup.bag", "info",
                          str(tmp_path / "b")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "/chatter" in out.stdout and "std_msgs/msg/String" in out.stdout
    assert "Duration:      0.200 s" in out.stdout and "Messages:      3" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "ballbot_bringup.bag", "record", "-o",
                          str(tmp_path / "b")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and "exists already" in bad.stderr
