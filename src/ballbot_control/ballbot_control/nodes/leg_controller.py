"""leg_controller: legs, the rest/balance transitions (Fig. 3.20) and the ``set_mode`` service.

Computes on ``ballbot_state`` of tick k: publishes ``mode`` (transient-local, on change)
and then ``leg_cmd`` stamped k (every tick); a repeated ``ballbot_state`` of the last
tick re-publishes that ``leg_cmd`` without stepping the transitions. ``set_mode`` requests are checked against
the current state and refused with the reason when unsafe (see legs.py). The leg
geometry (K_leg, c_leg of the legs-adjust relation) is the robot's, read from
ballbot_hw_sim's hardware description (``legs.*`` of its hw_sim.yaml) through
ballbot_hw_sim.legs.
"""
from __future__ import annotations

import math
import time

from ballbot_msgs.msg import BallbotState, LegCommand
from ballbot_msgs.srv import SetMode
from rclpy.node import Node
from std_msgs.msg import String

from ballbot_dynamics import load_params

from ..legs import LegController, LegInputs, LegParams
from ..loopstats import LoopStats
from ..sync import OutputCache
from .common import (count_publications, node_options, CONTROL_QOS, LATCHED_QOS, Diagnostics, declare, non_negative, positive,
                     run, stamp_ns)

FIELDS = ("max_speed", "up_speed", "down_speed", "down_overtravel", "down_kp", "vel_kp",
          "vel_ki", "stall_speed", "stall_time", "retracted_tolerance", "adjust_enabled",
          "adjust_kp", "adjust_ki", "adjust_kd", "adjust_tolerance", "adjust_settle_time",
          "adjust_timeout", "adjust_contact_speed", "max_stand_tilt", "max_rest_speed",
          "max_rest_tilt", "sit_timeout", "initial_mode")

DESCRIPTIONS = {
    "control_rate": "Hz, control rate",
    "model": "ballbot_dynamics model (ball radius for the leg geometry)",
    "max_speed": "m/s, leg speed command limit",
    "up_speed": "m/s, legs-up retraction speed (PI velocity control until stall)",
    "down_speed": "m/s, legs-down speed limit of the position loop",
    "down_overtravel": "m, legs-down position target beyond the zero-tilt touch length c_leg",
    "down_kp": "1/s, legs-down outer position gain",
    "vel_kp": "legs inner velocity loop proportional gain (dimensionless)",
    "vel_ki": "1/s, legs inner velocity loop integral gain",
    "stall_speed": "m/s, a retracting leg slower than this is stalled",
    "stall_time": "s, stalled this long: leg up",
    "retracted_tolerance": "m, a leg this close to 0 is up",
    "adjust_enabled": "run legs-adjust (level the body on the legs) before balance on",
    "adjust_kp": "1/s, legs-adjust PID proportional gain (tilt rate per tilt error)",
    "adjust_ki": "1/s^2, legs-adjust PID integral gain",
    "adjust_kd": "legs-adjust PID derivative gain (dimensionless)",
    "adjust_tolerance": "rad, legs-adjust done when both tilt errors are below this",
    "adjust_settle_time": "s, ... for this long",
    "adjust_timeout": "s, legs-adjust gives up (and stands up anyway, reporting a fault)",
    "adjust_contact_speed": "m/s, a leg that lost hoof contact during legs-adjust extends at this speed",
    "max_stand_tilt": "rad, standing up is refused above this body tilt",
    "max_rest_speed": "m/s, rest is refused above this ball speed",
    "max_rest_tilt": "rad, rest is refused above this body lean",
    "sit_timeout": "s, legs down without all hoof contacts is reported as a fault after this",
    "initial_mode": "auto (rest if a hoof touches at start, else balance) | rest | balance",
    "diagnostics_period": "wall s between diagnostics messages",
}


def leg_geometry_linearization(model: str):
    """(K_leg, c_leg, max_length) from ballbot_hw_sim's leg geometry and the ball radius."""
    from ballbot_common.node_params import node_defaults
    from ballbot_hw_sim.legs import LegGeometry, leg_linearization
    hw = node_defaults("ballbot_hw_sim", "hw_sim")
    geom = LegGeometry(tuple(hw["legs.azimuths"]), hw["legs.attach_radius"],
                       hw["legs.attach_height"], hw["legs.splay"], hw["legs.max_length"],
                       load_params(model)["r"])
    K, c = leg_linearization(geom)
    return K, c, geom.max_length


class LegControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("leg_controller", **node_options(kwargs))
        count_publications(self)  # before any publisher: counts every publish()
        p = declare(self, DESCRIPTIONS, {
            **{k: positive for k in ("control_rate", "max_speed", "up_speed", "down_speed",
                                     "down_kp", "stall_speed", "adjust_tolerance",
                                     "adjust_timeout", "max_stand_tilt", "max_rest_speed",
                                     "max_rest_tilt", "sit_timeout", "diagnostics_period")},
            **{k: non_negative for k in ("down_overtravel", "vel_kp", "vel_ki", "stall_time",
                                         "retracted_tolerance", "adjust_kp", "adjust_ki",
                                         "adjust_kd", "adjust_settle_time", "adjust_contact_speed")},
            "initial_mode": lambda v: True if v in ("auto", "rest", "balance") else
            "must be auto, rest or balance"})
        self.p = p
        self.period = 1.0 / p["control_rate"]
        K, c, max_length = leg_geometry_linearization(p["model"])
        lp = LegParams(K_leg=K, c_leg=c, max_length=max_length, **{f: p[f] for f in FIELDS})
        self.ctrl = LegController(lp)
        self.stats = LoopStats(self.period)
        self.hw_status = "ok"
        self.published_mode: str | None = None
        self.pub_mode = self.create_publisher(String, "mode", LATCHED_QOS)
        self.pub = self.create_publisher(LegCommand, "leg_cmd", CONTROL_QOS)
        self.cache = OutputCache()
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, CONTROL_QOS)
        self.create_subscription(String, "hw_sim/status", self._on_status, LATCHED_QOS)
        self.srv = self.create_service(SetMode, "set_mode", self._on_set_mode)
        self.last_request = ""
        self.diag = Diagnostics(self, self.stats, p["diagnostics_period"], lambda: {
            "mode": self.ctrl.mode, "phase": self.ctrl.phase, "target_mode": self.ctrl.target_mode,
            "last_request": self.last_request, "fault": self.ctrl.fault or "none"})

    def _on_status(self, msg):
        self.hw_status = msg.data

    def _inputs(self, st: BallbotState) -> LegInputs:
        c, s = math.cos(st.yaw), math.sin(st.yaw)
        tilt = (c * st.roll + s * st.pitch, -s * st.roll + c * st.pitch)      # heading frame
        rate = (c * st.roll_rate + s * st.pitch_rate, -s * st.roll_rate + c * st.pitch_rate)
        status = self.hw_status if self.hw_status in ("fallen", "watchdog") else (
            st.mode if st.mode in ("fallen", "watchdog") else "ok")
        return LegInputs(stamp_ns(st.header.stamp) * 1e-9, tilt, rate, tuple(st.leg_position),
                         tuple(bool(h) for h in st.hoof_contact), math.hypot(st.vx, st.vy), status)

    def _on_set_mode(self, request, response):
        ok, message = self.ctrl.request(request.mode.strip())
        response.success = bool(ok)
        response.message = message
        self.last_request = f"{request.mode}: {'ok' if ok else 'refused'}: {message}"
        if ok:
            self.get_logger().info(f"set_mode {request.mode!r}: {message}")
        else:
            self.get_logger().warning(f"set_mode {request.mode!r} refused: {message}")
        self._publish_mode()
        return response

    def _publish_mode(self):
        mode = self.ctrl.mode
        if mode != self.published_mode:
            self.pub_mode.publish(String(data=mode))
            self.published_mode = mode

    def _on_state(self, st: BallbotState):
        # the last tick again (hw_sim's tick-0 re-sends): the same answer, not a new step
        if self.cache.replay(stamp_ns(st.header.stamp), self.pub.publish):
            return
        t0 = time.perf_counter()
        inp = self._inputs(st)
        speeds = self.ctrl.step(inp)
        for e in self.ctrl.events:
            self.get_logger().info(e)
        self.stats.set_fault("legs", self.ctrl.fault or None)
        self._publish_mode()                    # before leg_cmd: the next tick sees the mode
        m = LegCommand()
        m.header.stamp = st.header.stamp
        m.velocity = [float(v) for v in speeds]
        self.pub.publish(m)
        self.cache.store(stamp_ns(st.header.stamp), m)
        self.stats.tick(stamp_ns(st.header.stamp), time.perf_counter() - t0)


def main(args=None):
    run(LegControllerNode, args)


if __name__ == "__main__":
    main()
