"""leg_controller: legs, the rest/balance transitions (Fig. 3.20) and ``set_mode``.

Computes on ``ballbot_state`` k through ``parts.LegPart``: publishes ``mode``
(transient-local, on change) and then ``leg_cmd`` stamped k (every tick). ``set_mode``
requests are checked against the current state and refused with the reason when
unsafe; a watchdog trip latches the mode ``watchdog`` (see legs.py). A ``cmd_vel``
(geometry_msgs/Twist) while balancing or keeping station switches the mode to
``teleop`` until none has come for ``teleop_timeout``; refused ones are logged with the
reason (once per burst). The legs-adjust map comes from the robot description
(ballbot_dynamics).
"""
from __future__ import annotations

import time

from ballbot_msgs.msg import BallbotState, LegCommand
from ballbot_msgs.srv import SetMode
from geometry_msgs.msg import Twist
from std_msgs.msg import String

from ballbot_common import qos
from ballbot_dynamics.config import one_of

from ..legs import TARGET_MODES
from ..parts import LegPart
from .common import CONTROL_RATE, ControllerNode, non_negative, positive, run, state_from_msg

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
    "watchdog_recovery_time": "s of hw_sim status ok with every hoof down before a latched watchdog ends (at rest)",
    "teleop_timeout": "s without cmd_vel before teleoperation ends: the robot stops and keeps station (the mode it came from)",
    "initial_mode": "auto (rest if a hoof touches at start, else balance) | rest | balance | "
                    "station_keep | velocity | navigate | learn | repeat (balancing in that mode from the start)",
    "diagnostics_period": "wall s between diagnostics messages",
}
VALIDATORS = {
    "control_rate": CONTROL_RATE,
    **{k: positive for k in ("max_speed", "up_speed", "down_speed", "down_kp", "stall_speed",
                             "adjust_tolerance", "adjust_timeout", "max_stand_tilt",
                             "max_rest_speed", "max_rest_tilt", "sit_timeout", "teleop_timeout",
                             "diagnostics_period")},
    **{k: non_negative for k in ("down_overtravel", "vel_kp", "vel_ki", "stall_time",
                                 "retracted_tolerance", "adjust_kp", "adjust_ki", "adjust_kd",
                                 "adjust_settle_time", "adjust_contact_speed",
                                 "watchdog_recovery_time")},
    "initial_mode": one_of("auto", "rest", *TARGET_MODES)}


class LegControllerNode(ControllerNode):
    def __init__(self, **kwargs):
        super().__init__("leg_controller", DESCRIPTIONS, VALIDATORS, **kwargs)
        self.part = self.legs = LegPart.from_values(self.p)
        self.hw_status = "ok"
        self.published_mode: str | None = None
        self.last_request = ""
        self.pub_mode = self.create_publisher(String, "mode", qos.LATCHED)
        self.pub = self.create_publisher(LegCommand, "leg_cmd", qos.CONTROL)
        self.create_subscription(String, "hw_sim/status", self._on_status, qos.LATCHED)
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, qos.CONTROL)
        self.create_subscription(Twist, "cmd_vel", lambda _msg: self.legs.cmd_vel(), 10)
        self.create_service(SetMode, "set_mode", self._on_set_mode)

    def extra_diagnostics(self) -> dict:
        c = self.legs.core
        return {"mode": c.mode, "phase": c.phase, "target_mode": c.target_mode,
                "last_request": self.last_request, "fault": c.fault or "none"}

    def _on_status(self, msg):
        self.hw_status = msg.data

    def _on_set_mode(self, request, response):
        ok, message = self.legs.request(request.mode)
        response.success, response.message = bool(ok), message
        self.last_request = f"{request.mode}: {'ok' if ok else 'refused'}: {message}"
        if ok:
            self.get_logger().info(f"set_mode {request.mode!r}: {message}")
        else:
            self.get_logger().warning(f"set_mode {request.mode!r} refused: {message}")
        self.log_events(self.legs.core.events)
        self._publish_mode()
        return response

    def _publish_mode(self):
        mode = self.legs.mode
        if mode != self.published_mode:
            self.pub_mode.publish(String(data=mode))
            self.published_mode = mode

    def _on_state(self, st: BallbotState):
        started = time.perf_counter()
        state = state_from_msg(st)
        speeds = self.legs.step(state, self.hw_status)
        for event in self.legs.events:
            if event.startswith("cmd_vel ignored"):
                self.get_logger().warning(event)
            else:
                self.get_logger().info(event)
        self._publish_mode()                    # before leg_cmd: the next tick sees the mode
        m = LegCommand()
        m.header.stamp = st.header.stamp
        m.velocity = [float(v) for v in speeds]
        self.pub.publish(m)
        self.tick_done(state.stamp_ns, started)


def main(args=None):
    run(LegControllerNode, args)


if __name__ == "__main__":
    main()
