"""The Fast DDS profile for the one-process-per-node layout, and when to use it (ROS-free).

Why: when a participant joins the graph (a restarted node, ``ros2 topic echo``, RViz),
every process that opens the newcomer's shared-memory port runs Fast DDS's port health
check, and until it ends every publish of that process through shared memory waits: a
third of ``healthy_check_timeout_ms``, 333 ms with Fast DDS's default of 1000 ms
(eProsima/Fast-DDS#6535). With one process per node at 200 Hz, hw_sim, the state
estimator and the balance controller each publish on the balance loop's path; 333 ms
there is 66 periods without a ball command, and hw_sim's 50 ms watchdog cuts the motors.
``config/fastdds.xml`` keeps Fast DDS's default transports (shared memory, then UDPv4)
with that timeout at 50 ms: the wait is then 17 ms for a port whose listener answers,
50 ms at most. The cost: a listener that does not answer within 50 ms has its port
recreated, losing what was in flight. So the profile is for the per-process layout,
where the fault procedures run (``ballbot_bringup.faults`` starts its graphs with
``environment()``), not a default: the default layout runs the balance loop in one
process and never waits on DDS. docs/architecture.md, "DDS: the Fast DDS profile", has
the figures.

To use it yourself: ``export FASTRTPS_DEFAULT_PROFILES_FILE=`` the path
``profile_path()`` gives (``share/ballbot_common/config/fastdds.xml``).
"""
from __future__ import annotations

import os
from typing import Mapping

__all__ = ["PROFILE_ENV", "USER_SETTINGS", "FASTDDS_RMWS", "profile_path", "wanted",
           "environment"]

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


def wanted(environ: Mapping[str, str]) -> bool:
    """Whether ``environ`` leaves the DDS setup to us: Fast DDS, and none of
    ``USER_SETTINGS`` set (to anything, even empty)."""
    if environ.get("RMW_IMPLEMENTATION", "") not in FASTDDS_RMWS:
        return False
    return not any(name in environ for name in USER_SETTINGS)


def environment(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The variables to add to ``environ`` (``os.environ``) for processes to start with
    the profile: ``{PROFILE_ENV: profile_path()}`` when ``wanted``, else none."""
    environ = os.environ if environ is None else environ
    return {PROFILE_ENV: profile_path()} if wanted(environ) else {}
