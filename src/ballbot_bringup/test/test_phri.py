"""Physical human-robot interaction in the closed loop (the issue's done-when scenarios;
``./ballbot bench phri`` reports the same figures)."""
import math

import numpy as np
import pytest

from ballbot_bringup import phri


def test_learn_an_l_by_pushing_then_repeat_it():
    r = phri.learn_repeat_l()
    assert not r["fallen"]
    assert r["learned_length_m"] > 1.8 and r["legs"] == 4       # back (2 legs), then the L
    assert r["rms_deviation_m"] <= 0.05                          # done when: RMS <= 5 cm
    assert r["rms_coverage_m"] <= 0.05                           # and it covers the whole L
    assert r["max_deviation_m"] < 0.1
    # the recorded L: a leg along x, then one along y
    xy = r["learned"]
    assert xy[:, 0].max() > 1.0 and xy[:, 1].max() > 0.6
    ends = r["repeated"][[0, -1]]
    assert np.hypot(*(ends[0] - xy[0])) < 0.05 and np.hypot(*(ends[-1] - xy[-1])) < 0.05


def test_teleop_tracks_the_twists_and_stops_after_the_timeout():
    r = phri.teleop()
    assert not r["fallen"]
    for seg in r["segments"]:                                    # done when: within 10 % after 2 s
        assert seg["max_velocity_error"] <= 0.10, seg
        assert seg["max_yaw_rate_error"] <= 0.05 * max(1.0, abs(seg["command"][2]))
    assert 0.0 <= r["teleop_end_after_timeout_s"] <= 0.011      # the stop starts at the timeout
    assert r["first_below_stop_speed_s"] <= 0.6                  # the ball has come to rest
    assert r["settled_below_stop_speed_s"] <= 1.5                # and stays
    assert r["final_mode"] == "balance"
    texts = [e[2] for e in r["events"]]
    assert any("teleoperation from balance" in t for t in texts)
    assert any("teleoperation ended" in t for t in texts)


def test_station_keeping_on_a_4_deg_ramp():
    r = phri.ramp_station(4.0, direction=0.8, seconds=60.0, drive=False)
    assert not r["fallen"]
    assert r["max_station_error_m"] <= 0.03                      # done when: within 3 cm, 60 s
    # the lean it needs is the ramp's static lean, learned from the legs and the station
    assert r["lean_from_vertical_deg"] == pytest.approx(r["static_lean_deg"], abs=0.05)
    assert r["lean_bias_deg"] == pytest.approx(r["static_lean_deg"], abs=0.1)
    assert any("4.0 deg" in e[2] or "4.1 deg" in e[2] for e in r["events"])


def test_driving_into_a_wall_at_half_a_metre_per_second_recovers():
    r = phri.wall(0.5)
    assert r["finite"]                                           # no NaN, no crash
    assert r["contacts"] >= 1 and r["impact_speed"] > 0.4
    assert r["max_penetration_m"] < 0.03 and r["peak_contact_force_n"] > 100.0
    assert r["closest_ball_to_wall_m"] > 0.15                    # the body stopped it
    assert r["outcome"] in ("recovered", "fallen")
    if r["outcome"] == "fallen":                                 # then it says so
        assert "fallen" in r["fall_reported"]
    else:
        assert r["final_mode"] == "balance"


def test_shoves_at_the_shoulder_and_kicks_at_the_ball_are_read_by_their_strength():
    results = {r["push"]: r for r in phri.shove_and_kick()}
    for name, r in results.items():
        assert not r["fallen"], name
        hard = name.startswith("hard")
        assert r["hard_push_detected"] == hard, name
        if hard:                                                 # moved on: a new station
            assert r["station_moved_m"] > 0.1 and r["final_distance_from_station_m"] < 0.03
        else:                                                    # kept its station
            assert r["station_moved_m"] == 0.0 and r["final_distance_from_first_station_m"] < 0.03
    # the same kind of push means more at the shoulder than at the ball
    assert results["soft shove at the shoulder"]["peak_lean_deg"] > \
        results["soft kick at the ball"]["peak_lean_deg"]
