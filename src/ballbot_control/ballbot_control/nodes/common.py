"""Shared helpers of the ballbot_control nodes (rclpy)."""
from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from ballbot_common import intra_process
from ballbot_common.node_params import declare_from_config
from ballbot_common.discovery import publisher_count_cache  # noqa: F401
from ballbot_common.node_main import run  # noqa: F401  (the nodes' main())
from ballbot_common.publication_counter import count_publications  # noqa: F401

from ..loopstats import LoopStats

PACKAGE = "ballbot_control"

#: control-loop topics: reliable, a few messages deep (lockstep must not lose one)
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: latched state topics (mode, hw_sim/status)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

BALANCING_MODES = ("standing_up", "balance", "station_keep", "velocity", "navigate",
                   "sitting_down")


def node_options(kwargs: dict) -> dict:
    """Node options of the control nodes. BALLBOT_PARAM_SERVICES=0 drops the parameter
    services (a smaller wait set per executor spin: faster lockstep, but no ros2 param)."""
    import os
    out = dict(kwargs)
    if os.environ.get("BALLBOT_PARAM_SERVICES", "1") == "0":
        out.setdefault("start_parameter_services", False)
    return out


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def declare(node, descriptions: dict, validators: dict | None = None) -> dict:
    return declare_from_config(node, PACKAGE, descriptions, validators)


def positive(v):
    return True if v > 0 else "must be > 0"


def non_negative(v):
    return True if v >= 0 else "must be >= 0"


def steady_timer(node, period: float, callback):
    """A wall-clock (steady) timer, independent of use_sim_time."""
    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


class Diagnostics:
    """Publishes one DiagnosticStatus per node on ``diagnostics`` every ``period`` wall s.

    While the node steps, it publishes after a step (``LoopStats.after_tick``), once
    ``period`` has passed, and in a composed process only after that control period's
    in-process deliveries (``intra_process.LocalBus.after_deliveries``): in the slack
    after the chain estimator -> balance controller -> hw_sim, not inside it. (At a
    timer's arbitrary moment it made 500 Hz periods late.) A wall timer publishes when
    the node does not step (no input: the fault must still be reported)."""

    def __init__(self, node, stats: LoopStats, period: float = 1.0, extra=None):
        self.node = node
        self.stats = stats
        self.extra = extra                 # callable -> dict of extra key/values
        self.period = float(period)
        self.last = time.monotonic()
        self.scheduled = False
        self.pub = node.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.timer = steady_timer(node, period, self._when_due)
        stats.after_tick = self._after_tick
        self.warnings: dict[str, str] = {}

    def _when_due(self) -> None:
        if time.monotonic() - self.last >= self.period:
            self.publish()

    def _after_tick(self) -> None:
        if self.scheduled or time.monotonic() - self.last < self.period:
            return
        bus = intra_process.bus_of(self.node.context)
        if bus is None:
            self.publish()
        else:
            self.scheduled = True
            bus.after_deliveries(self.publish)

    def publish(self) -> None:
        self.last = time.monotonic()
        self.scheduled = False
        s = self.stats.summary()
        extra = self.extra() if self.extra else {}
        status = DiagnosticStatus()
        status.name = self.node.get_fully_qualified_name().lstrip("/")
        status.hardware_id = "ballbot"
        if self.stats.faults:
            status.level = DiagnosticStatus.ERROR
            status.message = "; ".join(f"{k}: {v}" for k, v in sorted(self.stats.faults.items()))
        elif self.warnings:
            status.level = DiagnosticStatus.WARN
            status.message = "; ".join(f"{k}: {v}" for k, v in sorted(self.warnings.items()))
        else:
            status.level = DiagnosticStatus.OK
            status.message = "ok"
        values = {**s, **extra}
        for k, v in values.items():
            if isinstance(v, float):
                text = "nan" if math.isnan(v) else f"{v:.6g}"
            else:
                text = str(v)
            status.values.append(KeyValue(key=str(k), value=text))
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status.append(status)
        self.pub.publish(msg)
