"""Helpers of the localization tests: the simulator's laser on the lab map, pose errors, paths."""
import math

from ballbot_localization.grid import Grid
from ballbot_localization.likelihood_field import Scan

#: the laser in base_footprint when the body is upright (hw_sim.yaml laser.forward)
LASER_FORWARD = 0.2


def load_lab():
    """(OccupancyMap, Grid) of the shipped lab map (3.5 m x 3.5 m, two boxes)."""
    from ballbot_hw_sim.maps import load_map
    m = load_map("lab")
    return m, Grid(m.data, m.resolution, m.origin)


class LabLaser:
    """The simulator's ray-cast laser on a map, as the robot at a pose would see it."""

    def __init__(self, occupancy_map, noise=0.01, seed=1):
        from ballbot_hw_sim.laser import Laser, LaserConfig
        self.config = LaserConfig(noise=noise)
        self.laser = Laser(self.config, occupancy_map, seed=seed)

    def scan(self, pose, forward=LASER_FORWARD) -> Scan:
        x, y, yaw = pose
        r = self.laser.scan(x + forward * math.cos(yaw), y + forward * math.sin(yaw), yaw)
        c = self.config
        return Scan(r, c.angle_min, c.angle_increment, c.range_min, c.range_max)


def pose_error(estimate, truth):
    """(position error m, heading error rad) of an (x, y, yaw) estimate."""
    d = math.hypot(estimate[0] - truth[0], estimate[1] - truth[1])
    a = abs((estimate[2] - truth[2] + math.pi) % (2 * math.pi) - math.pi)
    return d, a


def lab_twin(pose):
    """The lab map is point-symmetric about its centre (1.75, 1.75): this pose sees
    exactly the same scan as ``pose``."""
    return 3.5 - pose[0], 3.5 - pose[1], pose[2] + math.pi


def lab_circle(n, start_angle=0.0, step=0.02, radius=1.3):
    """Poses every ``step`` m along a circle about the lab's centre that clears the walls
    and the boxes, the heading swinging about the tangent (the robot is holonomic)."""
    out = []
    for k in range(n):
        a = start_angle + k * step / radius
        x, y = 1.75 + radius * math.cos(a), 1.75 + radius * math.sin(a)
        out.append((x, y, a + math.pi / 2 + 0.6 * math.sin(0.05 * k)))
    return out
