"""map_server: loads a Nav2 map (YAML + PGM) and publishes it on ``map`` (transient-local).

Parameter ``map``: a map name resolved in ballbot_hw_sim/maps (``lab``, ``empty``,
``corridor``) or a path to a map YAML. A missing or malformed map stops the node with
an error naming the file and the problem (exit code 1). Also publishes a diagnostics
status (map name, size) once a second (wall clock).
"""
from __future__ import annotations


from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid
from rclpy.clock import Clock, ClockType

from ballbot_common import qos
from ballbot_common.node import BallbotNode
from ballbot_common.node_main import run

from ..maps import MapError, OccupancyMap, load_map
from ..sensors import quaternion_from_euler

PACKAGE = "ballbot_hw_sim"
DESCRIPTIONS = {
    "map": "map name in ballbot_hw_sim/maps (lab, empty, corridor) or a Nav2 map YAML path",
    "frame_id": "frame of the published occupancy grid",
}
VALIDATORS = {
    "map": lambda v: True if v.strip() else "must name a map",
    "frame_id": lambda v: True if v.strip() else "must not be empty",
}


def grid_message(grid: OccupancyMap, frame_id: str, stamp) -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info.map_load_time = stamp
    msg.info.resolution = float(grid.resolution)
    msg.info.width, msg.info.height = grid.width, grid.height
    ox, oy, yaw = grid.origin
    msg.info.origin.position.x, msg.info.origin.position.y = float(ox), float(oy)
    qx, qy, qz, qw = quaternion_from_euler(0.0, 0.0, float(yaw))
    o = msg.info.origin.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    msg.data = grid.data.astype("int8").ravel().tolist()
    return msg


class MapServerNode(BallbotNode):
    def __init__(self, **kwargs):
        super().__init__("map_server", **kwargs)
        p = self.declare_config(PACKAGE, DESCRIPTIONS, VALIDATORS)
        self.grid = load_map(p["map"])            # MapError on a bad map: the node stops
        self.pub = self.create_publisher(OccupancyGrid, "map", qos.LATCHED)
        self.pub.publish(grid_message(self.grid, p["frame_id"], self.get_clock().now().to_msg()))
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.map_name = p["map"]
        self.timer = self.create_timer(1.0, self._diagnostics,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        w, h = self.grid.size
        self.get_logger().info(f"map_server: serving {self.grid.source} ({self.grid.width} x "
                               f"{self.grid.height} cells of {self.grid.resolution} m, {w:.2f} x {h:.2f} m)")

    def _diagnostics(self) -> None:
        status = DiagnosticStatus(name="map_server", hardware_id="ballbot", level=DiagnosticStatus.OK,
                                  message=f"serving {self.map_name}")
        w, h = self.grid.size
        status.values = [KeyValue(key="source", value=self.grid.source),
                         KeyValue(key="size_m", value=f"{w:.3f} x {h:.3f}"),
                         KeyValue(key="resolution", value=f"{self.grid.resolution:g}")]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self.pub_diag.publish(msg)


def main(args=None) -> None:
    run(MapServerNode, args, user_errors=(MapError, ValueError))


if __name__ == "__main__":
    main()
