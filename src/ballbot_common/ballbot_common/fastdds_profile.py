"""The Fast DDS profile every ballbot process starts with, unless the user set up DDS (ROS-free).

Why: when a participant joins the graph (a restarted node, ``ros2 topic echo``, RViz),
every process that opens the newcomer's shared-memory port runs Fast DDS's port health
check, and until it ends every publish of that process through shared memory waits: a
third of ``healthy_check_timeout_ms``, 333 ms with Fast DDS's default of 1000 ms
(eProsima/Fast-DDS#6535). In the one-process-per-node layout at 200 Hz, hw_sim, the state
estimator and the balance controller each publish on the balance loop's path; 333 ms
there is 66 periods without a ball command, and hw_sim's 50 ms watchdog cuts the motors.
``config/fastdds.xml`` keeps Fast DDS's default transports (shared memory, then UDPv4)
with that timeout at 50 ms: the wait is then 17 ms for a port whose listener answers,
50 ms at most (``./ballbot bench faults``; docs/architecture.md, "DDS: the Fast DDS
profile", has the figures and what a shorter timeout costs).

``apply()`` points ``FASTRTPS_DEFAULT_PROFILES_FILE`` at that file (``node_main.run``,
every ballbot node's main, calls it before ``rclpy.init``), unless the user chose a DDS
setup of their own: that variable, ``FASTDDS_DEFAULT_PROFILES_FILE`` or
``FASTDDS_BUILTIN_TRANSPORTS`` is set, or ``RMW_IMPLEMENTATION`` names a middleware other
than Fast DDS. With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps appends its
own shared-memory and UDP transports to the profile's; the 333 ms waits were measured
gone in that setting too, so the profile's shared-memory transport is the one that
opens the ports.
"""
from __future__ import annotations

import os
from typing import MutableMapping

__all__ = ["PROFILE_ENV", "USER_SETTINGS", "FASTDDS_RMWS", "profile_path", "wanted", "apply"]

PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
#: variables that mean the user configured Fast DDS: their setup is left alone
USER_SETTINGS = (PROFILE_ENV, "FASTDDS_DEFAULT_PROFILES_FILE", "FASTDDS_BUILTIN_TRANSPORTS")
#: RMW_IMPLEMENTATION values that are Fast DDS ("" = Jazzy's default, rmw_fastrtps_cpp)
FASTDDS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
PROFILE_FILE = "fastdds.xml"


def profile_path() -> str:
    """The profile's path (``ballbot_common``'s ``config/``, source tree or share)."""
    from ballbot_dynamics.config import package_config_path
    return str(package_config_path("ballbot_common", PROFILE_FILE))


def wanted(environ: MutableMapping[str, str]) -> bool:
    """Whether ``environ`` leaves the DDS setup to us: Fast DDS, and none of
    ``USER_SETTINGS`` set (to anything, even empty)."""
    if environ.get("RMW_IMPLEMENTATION", "") not in FASTDDS_RMWS:
        return False
    return not any(name in environ for name in USER_SETTINGS)


def apply(environ: MutableMapping[str, str] | None = None) -> str | None:
    """Set ``PROFILE_ENV`` in ``environ`` (``os.environ``: before the process's first
    participant, i.e. before ``rclpy.init``) when ``wanted``; the path set, or None."""
    environ = os.environ if environ is None else environ
    if not wanted(environ):
        return None
    path = profile_path()
    environ[PROFILE_ENV] = path
    return path
