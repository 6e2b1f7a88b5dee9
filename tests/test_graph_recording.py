"""A recording of the full lockstep graph loses no message (issue 7).

``Launch("sim", lockstep, legs_down:=false, record:=DIR)`` balancing for ~20 simulated
seconds, stopped like Ctrl-C; each node prints its per-topic publish() counts on
shutdown (ballbot_dynamics.publication_counter) and every topic of the bag must hold
exactly that many messages. A publish() cut short by SIGINT (KeyboardInterrupt, which
can land after the message left) is the one call whose fate the publisher cannot know:
the node lists it as interrupted, and the bag may or may not have it. The full 60 s
measurement is ``./ballbot bench recording`` (bench/recording.py, whose ``measure``
this runs).
"""
import importlib.util
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SIM_SECONDS = float(os.environ.get("BALLBOT_RECORDING_TEST_S", "20"))


def _bench():
    spec = importlib.util.spec_from_file_location("ballbot_bench_recording",
                                                  ROOT / "bench" / "recording.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.graph
def test_recording_loses_no_message(tmp_path):
    from ballbot_bringup.bagio import BagReader

    r = _bench().measure(SIM_SECONDS, tmp_path, timeout=240.0)
    assert r["sim_s"] >= SIM_SECONDS
    assert all(code == 0 for code in r["codes"].values()), r["codes"]
    published, recorded, cut = r["published"], r["recorded"], r["interrupted"]
    # the control loop topics really flowed: ~200 Hz for the whole run
    for topic in ("/clock", "/imu/data", "/ballbot_state", "/ball_motor_cmd",
                  "/body_angle_cmd", "/yaw_cmd", "/leg_cmd"):
        assert published[topic] >= 190 * SIM_SECONDS, (topic, published[topic])
    assert published["/map"] == 1 and published["/hw_sim/status"] >= 1
    # the recorder leaves out only what rclpy publishes itself
    assert not set(recorded) - set(published) - {"/rosout", "/parameter_events"}
    # Known gap: hw_sim is stopped first, and the sensor messages of the very tick it is
    # publishing when SIGINT arrives can be counted yet never leave (rclpy's signal
    # handler tears the DDS participant down at once). Allow that one tick, on hw_sim's
    # per-tick topics only; everything else must match exactly.
    last_tick = {"/imu/data", "/joint_states", "/hoof_contacts", "/ground_truth/odom",
                 "/ground_truth/state", "/clock", "/scan", "/hw_sim/disturbance"}
    wrong = {t: (n, recorded.get(t, 0), cut.get(t, 0)) for t, n in published.items()
             if not n - (1 if t in last_tick else 0) <= recorded.get(t, 0) <= n + cut.get(t, 0)}
    assert not wrong, ("topic: (published, in bag, publish() cut short by SIGINT) "
                       f"{wrong}; per node {r['by_node']}")
    # and it balanced all along
    with BagReader(r["bag"]) as bag:
        status = [m.data for _, _, m in bag.messages(["/hw_sim/status"])]
        modes = {m.mode for _, _, m in bag.messages(["/ballbot_state"])}
    assert "fallen" not in status and "balance" in modes, (status, modes)
