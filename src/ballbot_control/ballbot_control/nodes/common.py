"""What the ballbot_control nodes share (rclpy): diagnostics, state conversions."""
from __future__ import annotations

import math
import time

from ballbot_msgs.msg import BallbotState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from ballbot_common.node import BallbotNode
from ballbot_common.node_main import run  # noqa: F401  (the nodes' main())
from ballbot_common.stamps import stamp_ns, to_stamp
from ballbot_dynamics.config import in_range, non_negative, positive  # noqa: F401

from ..estimator import EstimatedState
from ..loopstats import LoopStats

PACKAGE = "ballbot_control"

#: the control rate every controller declares (Hz, read-only)
CONTROL_RATE = in_range(10.0, 2000.0)
STATE_FIELDS = ("x", "y", "vx", "vy", "roll", "pitch", "roll_rate", "pitch_rate", "yaw",
                "yaw_rate", "theta_x", "theta_y", "theta_x_rate", "theta_y_rate")


def steady_clock() -> Clock:
    """The wall clock for a node's own timers (independent of use_sim_time)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def state_from_msg(st: BallbotState) -> EstimatedState:
    """The part's view of a ballbot_state message (odom frame)."""
    s = EstimatedState(stamp_ns=stamp_ns(st.header.stamp))
    for name in STATE_FIELDS:
        setattr(s, name, float(getattr(st, name)))
    s.leg_position = [float(v) for v in st.leg_position]
    s.hoof_contact = [bool(v) for v in st.hoof_contact]
    s.arm_position = [float(v) for v in st.arm_position]
    s.arm_velocity = [float(v) for v in st.arm_velocity]
    s.mode = st.mode
    s.odom_reset_ns = stamp_ns(st.odom_reset_stamp)
    return s


def state_to_msg(s: EstimatedState) -> BallbotState:
    m = BallbotState()
    m.header.stamp = to_stamp(s.stamp_ns)
    m.header.frame_id = "odom"
    for name in STATE_FIELDS:
        setattr(m, name, float(getattr(s, name)))
    m.leg_position = [float(v) for v in s.leg_position]
    m.hoof_contact = [bool(v) for v in s.hoof_contact]
    m.arm_position = [float(v) for v in s.arm_position]
    m.arm_velocity = [float(v) for v in s.arm_velocity]
    m.mode = s.mode
    m.odom_reset_stamp = to_stamp(s.odom_reset_ns)
    return m


class ControllerNode(BallbotNode):
    """A controller node: its part's faults and loop statistics on ``diagnostics``
    every ``diagnostics_period`` wall seconds (a steady timer: reported even when no
    input arrives), and the part's events as log lines."""

    def __init__(self, name: str, descriptions: dict, validators: dict, dynamic=None, **kwargs):
        """``dynamic``: parameter name -> function applying a new value (the others are
        read-only)."""
        super().__init__(name, **kwargs)
        self.p = self.declare_config(PACKAGE, descriptions, validators, dynamic)
        self.period = 1.0 / self.p["control_rate"]
        self.stats = LoopStats(self.period)
        self.warnings: dict[str, str] = {}
        self._recent_faults: dict[str, str] = {}   # part faults since the last diagnostics
        self.part = None                       # set by the node: its faults are reported
        self._diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_timer(self.p["diagnostics_period"], self._publish_diagnostics,
                          clock=steady_clock())

    def extra_diagnostics(self) -> dict:
        return {}

    def log_events(self, events) -> None:
        for e in events:
            self.get_logger().info(e)

    def _publish_diagnostics(self) -> None:
        # a fault that came and went between two messages is reported too (a stalled
        # input of a few hundred ms must not go unseen)
        faults = {**self._recent_faults, **self.stats.faults,
                  **(self.part.faults if self.part is not None else {})}
        self._recent_faults = {}
        status = DiagnosticStatus(name=self.get_fully_qualified_name().lstrip("/"),
                                  hardware_id="ballbot")
        if faults:
            status.level = DiagnosticStatus.ERROR
            status.message = "; ".join(f"{k}: {v}" for k, v in sorted(faults.items()))
        elif self.warnings or self.input_rejections:
            status.level = DiagnosticStatus.WARN
            warnings = {**self.warnings}
            if self.input_rejections:
                warnings["inputs rejected"] = self.rejection_summary()
            status.message = "; ".join(f"{k}: {v}" for k, v in sorted(warnings.items()))
        else:
            status.level, status.message = DiagnosticStatus.OK, "ok"
        for k, v in {**self.stats.summary(), **self.extra_diagnostics()}.items():
            text = ("nan" if math.isnan(v) else f"{v:.6g}") if isinstance(v, float) else str(v)
            status.values.append(KeyValue(key=str(k), value=text))
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status.append(status)
        self._diag.publish(msg)

    def tick_done(self, k: int, started: float) -> None:
        self.stats.tick(k, time.perf_counter() - started)
        if self.part is not None and self.part.faults:
            self._recent_faults.update(self.part.faults)
