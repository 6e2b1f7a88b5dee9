"""The QoS profile of each kind of stream, defined once (rclpy types; docs/interfaces.md).

* ``SENSOR``: sensor streams in real time (``imu/data``, ``joint_states``,
  ``hoof_contacts``, ``scan``): best effort, keep last 5, as ROS's sensor-data profile.
  A late sample is worth less than the next one, and a reliable stream would make the
  driver wait for slow readers. A subscription with this profile matches a reliable
  publisher too.
* ``SENSOR_LOCKSTEP``: the same streams in lockstep, reliable: the simulation waits for
  the controllers' answer to every tick, so no tick may be lost.
* ``CONTROL``: states and commands (``ballbot_state``, ``odom``, ``*_cmd``, ``cmd_vel``,
  references, ground truth): reliable, keep last 10.
* ``LATCHED``: state that late joiners need (``mode``, ``hw_sim/status``, ``map``,
  ``robot_description``): reliable, transient local, keep last 1.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["SENSOR", "SENSOR_LOCKSTEP", "CONTROL", "LATCHED", "sensor_profile"]

SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
SENSOR_LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def sensor_profile(lockstep: bool) -> QoSProfile:
    """The profile a sensor publisher offers: reliable only in lockstep."""
    return SENSOR_LOCKSTEP if lockstep else SENSOR
