"""The installed executables as processes (``graph`` fixture): map_server and hw_sim."""
import time

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from nav_msgs.msg import OccupancyGrid
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

pytestmark = pytest.mark.graph


def wait_exit(child, timeout):
    deadline = time.monotonic() + timeout
    while child.returncode is None and time.monotonic() < deadline:
        time.sleep(0.05)
    return child.returncode


def test_map_server_and_hw_sim_processes(graph, ros, tmp_path):
    # a malformed map: the process stops with a clear error naming the file
    bad = tmp_path / "broken.yaml"
    bad.write_text("image: broken.pgm\nresolution: 0.05\norigin: [0, 0]\nnegate: 0\n"
                   "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    child = graph.start("ballbot_hw_sim", "map_server", name="bad_map", params={"map": str(bad)})
    assert wait_exit(child, 20.0) == 1
    text = graph.output("bad_map")
    assert "broken.yaml" in text and "origin" in text

    servers = [graph.start("ballbot_hw_sim", "map_server", params={"map": "corridor"}),
               graph.start("ballbot_hw_sim", "hw_sim", params={"map": "corridor", "real_time_factor": 1.0})]
    probe = ros.node("probe")
    maps, clocks, status = [], [], []
    probe.create_subscription(OccupancyGrid, "map", maps.append, LATCHED)
    probe.create_subscription(Clock, "clock", clocks.append, 10)
    probe.create_subscription(String, "hw_sim/status", status.append, LATCHED)
    ros.wait_for(lambda: maps, 30.0, "the map (transient-local)")
    m = maps[-1]
    assert (m.info.width, m.info.height) == (404, 52) and m.info.resolution == pytest.approx(0.05)
    assert m.header.frame_id == "map"
    assert m.info.origin.position.x == pytest.approx(-0.1)
    ros.wait_for(lambda: len(clocks) > 20, 30.0, "hw_sim clock")
    ros.wait_for(lambda: status and status[-1].data == "watchdog", 10.0, "watchdog without controller")
    assert all(c.returncode is None for c in servers)
