"""Physical human-robot interaction (thesis 3.6), ``./ballbot bench phri``.

Every figure is measured on the simulator's ground truth in the one-process closed loop
(``ballbot_bringup.phri``; the node graph runs the same parts), IMU noise and friction
on, seed 0:

* ``learn_repeat.l_path.rms_deviation_m``: an L (1.2 m along x, 0.8 m along y) pushed
  in learn mode by steady 30 N pushes, then ``set_mode repeat``: the RMS distance of the
  repeated ball path (from the recorded start on) to the recorded one (target 5 cm);
  the coverage (the recorded path to the repeated one) and the largest deviation too.
* ``teleop.*``: a twist sequence at 20 Hz as teleop_twist_* publish it (0.4 m/s ahead
  for 4 s; 0.3 m/s to the left turning at 0.5 rad/s; 0.3 m/s ahead), the largest
  heading-frame velocity error from 2 s into each segment (target 10 %); after the last
  twist: when the stop starts (the mode leaves teleop, from the timeout), when the ball
  first runs slower than 0.05 m/s and when it stays so (target 0.5 s for the stop).
* ``ramp_4deg.*``: standing up on a 4 deg ramp and 60 s of station keeping (target:
  ball within 3 cm of the station point), the lean it needed (from the vertical, and from
  the floor's normal), against the analytic asin(M r sin(a) / (m_b l)); driving up,
  down and across it at 0.3 m/s (information).
* ``wall.V.*``: driving into a wall at 0.3, 0.5 and 1.0 m/s (teleoperated at the speed
  from a rolling start at it, so the impact is at that speed): recovered (1)
  or fell (0), never a NaN; the peak contact force and penetration.
* ``push.*``: shoves at the shoulder (1.3 m) and kicks at the ball (5 cm below its
  centre), soft and hard: whether intent detection moved the station point.
``quick``: shorter station keeping and only the 0.5 m/s wall.
"""
from __future__ import annotations

import math

from ballbot_bringup import phri


def _r(metric, value, unit, target=None, better="lower", note="") -> dict:
    return {"metric": metric, "value": float(value), "unit": unit, "target": target,
            "better": better, "note": note}


def _learn_repeat() -> list[dict]:
    r = phri.learn_repeat_l()
    note = (f"learned {r['learned_length_m']:.2f} m ({r['recorded_points']} points); repeat "
            f"{r['repeat_duration_s']:.1f} s in {r['legs']} legs, the way back first "
            f"({r['forward_start_s']:.1f} s); peak lean {r['peak_lean_deg']:.1f} deg")
    return [_r("learn_repeat.l_path.rms_deviation_m", r["rms_deviation_m"], "m", 0.05, note=note),
            _r("learn_repeat.l_path.max_deviation_m", r["max_deviation_m"], "m"),
            _r("learn_repeat.l_path.rms_coverage_m", r["rms_coverage_m"], "m", 0.05)]


def _teleop() -> list[dict]:
    r = phri.teleop()
    out = []
    for i, seg in enumerate(r["segments"]):
        vx, vy, wz = seg["command"]
        out.append(_r(f"teleop.segment_{i}.max_velocity_error", seg["max_velocity_error"], "1",
                      0.10, note=f"twist ({vx}, {vy}) m/s heading frame, {wz} rad/s; yaw rate "
                                 f"error at most {seg['max_yaw_rate_error']:.4f} rad/s"))
    note = (f"last twist at {r['last_cmd_vel_s']:.2f} s, {r['speed_at_timeout']:.2f} m/s at the "
            f"timeout ({r['timeout_s']} s later), peak {r['peak_speed_after_timeout']:.2f} m/s "
            f"while stopping (the ball runs ahead to tilt the body back)")
    out += [_r("teleop.stop_starts_after_timeout_s", r["teleop_end_after_timeout_s"], "s", 0.5,
               note="the mode leaves teleop and the stopping controller takes over"),
            _r("teleop.first_below_0.05mps_after_timeout_s", r["first_below_stop_speed_s"], "s",
               0.5, note=note),
            _r("teleop.stays_below_0.05mps_after_timeout_s", r["settled_below_stop_speed_s"], "s",
               None)]
    return out


def _ramp(seconds: float) -> list[dict]:
    r = phri.ramp_station(4.0, direction=0.8, seconds=seconds)
    note = (f"{seconds:g} s of station keeping after standing up on the ramp "
            f"(at {r['stood_up_s']:.1f} s); RMS {r['rms_station_error_m'] * 1e3:.1f} mm")
    drive = r["drive"]["max_velocity_errors"]
    return [_r("ramp_4deg.max_station_error_m", r["max_station_error_m"], "m", 0.03, note=note),
            _r("ramp_4deg.lean_from_vertical_deg", r["lean_from_vertical_deg"], "deg",
               note=f"analytic asin(M r sin a / (m_b l)) = {r['static_lean_deg']:.3f} deg; the "
                    f"outer loop's lean bias {r['lean_bias_deg']:.3f} deg"),
            _r("ramp_4deg.lean_from_floor_normal_deg", r["lean_from_floor_normal_deg"], "deg"),
            _r("ramp_4deg.drive_max_velocity_error", max(drive), "1", None,
               note="0.3 m/s up, down and across the ramp, from 2 s into each: "
                    + ", ".join(f"{e:.3f}" for e in drive)),
            _r("ramp_4deg.fallen", float(r["fallen"]), "1", 0.0)]


def _walls(speeds) -> list[dict]:
    out = []
    for v in speeds:
        r = phri.wall(v)
        name = f"wall.{v:g}mps"
        note = (f"{r['outcome']}{': ' + r['fall_reported'] if r['fall_reported'] else ''}; hit at "
                f"{r['impact_speed']:.2f} m/s, {r['contacts']} contacts, peak lean "
                f"{r['peak_lean_deg']:.1f} deg, the ball came to {r['closest_ball_to_wall_m']:.3f} m "
                f"of the wall; final mode {r['final_mode']}")
        out += [_r(f"{name}.recovered", float(r["outcome"] == "recovered"), "1", None,
                   better="higher", note=note),
                _r(f"{name}.finite", float(r["finite"]), "1", 1.0, better="higher"),
                _r(f"{name}.peak_contact_force_n", r["peak_contact_force_n"], "N"),
                _r(f"{name}.max_penetration_m", r["max_penetration_m"], "m")]
    return out


def _pushes() -> list[dict]:
    out = []
    for r in phri.shove_and_kick():
        name = "push." + r["push"].replace(" ", "_")
        expected = r["push"].startswith("hard")
        note = (f"{r['force_n']:g} N for {r['duration_s']:g} s at {r['height_m']:g} m: peak "
                f"{r['peak_speed']:.2f} m/s, lean {r['peak_lean_deg']:.1f} deg; station moved "
                f"{r['station_moved_m']:.3f} m, ends {r['final_distance_from_station_m']:.3f} m "
                f"from it")
        out.append(_r(f"{name}.read_as_intended", float(r["hard_push_detected"] == expected), "1",
                      1.0, better="higher", note=note))
    return out


def run(quick: bool = False) -> list[dict]:
    out = _learn_repeat() + _teleop() + _ramp(20.0 if quick else 60.0)
    out += _walls((0.5,) if quick else (0.3, 0.5, 1.0))
    out += _pushes()
    return out
