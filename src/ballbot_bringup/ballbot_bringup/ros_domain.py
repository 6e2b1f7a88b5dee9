"""A private ROS domain for a harness that starts a graph of its own.

Two graphs on one ROS domain see each other's topics: a benchmark's hw_sim would take
another run's ball commands. A test run (``ballbot_bringup.testing``) and every
``GraphRun`` outside one therefore reserve a domain id that no other ballbot run on
this machine holds (a lock file per id in ``/tmp``, held until the process exits) and
keep DDS discovery on localhost.
"""
from __future__ import annotations

import fcntl
import os
import random

#: the domain a pytest run reserved for itself (its processes inherit it)
TEST_DOMAIN_ENV = "BALLBOT_TEST_DOMAIN_ID"

_LOCKS: list = []          # the held lock files (released when the process exits)


def reserve_domain_id(low: int = 1, high: int = 100) -> int:
    """Reserve a ROS domain id in [low, high] no other run on this machine holds."""
    ids = list(range(low, high + 1))
    random.Random(os.getpid()).shuffle(ids)
    for domain in ids:
        f = open(f"/tmp/ballbot-ros-domain-{domain}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _LOCKS.append((domain, f))
        return domain
    raise RuntimeError(f"all ROS domain ids {low}..{high} are held by other ballbot runs")


def isolate(low: int = 101, high: int = 200) -> int:
    """Put this process, and the processes it starts, on a private domain (the test
    run's inside pytest, else one reserved once per process); discovery on localhost.
    Call before the first rclpy context is initialised. Returns the domain id."""
    if os.environ.get(TEST_DOMAIN_ENV):
        domain = int(os.environ[TEST_DOMAIN_ENV])
    elif _LOCKS:
        domain = _LOCKS[0][0]
    else:
        domain = reserve_domain_id(low, high)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return domain
