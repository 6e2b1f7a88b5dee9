"""A recording of the full lockstep graph loses no message (issue 7).

``Launch("sim", lockstep, legs_down:=false, record:=DIR)`` balancing for ~20 simulated
seconds, stopped like Ctrl-C; each node prints its per-topic publish() counts on
shutdown (ballbot_common.node_main, BALLBOT_COUNTS_DIR) and every topic of the bag must hold
exactly that many messages: the nodes stop gracefully (ballbot_common.node_main: the
executor stops, every publisher waits until its messages are acknowledged, then the
counts are printed), so even what hw_sim published in the very tick the SIGINT came
is in the bag, and no publish() is ever cut short. The full 60 s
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
    from ballbot_dynamics.config import node_defaults

    r = _bench().measure(SIM_SECONDS, tmp_path, timeout=240.0)
    assert r["sim_s"] >= SIM_SECONDS
    assert all(code == 0 for code in r["codes"].values()), r["codes"]
    published, recorded = r["published"], r["recorded"]
    # the control loop topics really flowed: ~200 Hz for the whole run, the clock at
    # hw_sim's clock_rate (0: every control period)
    for topic in ("/imu/data", "/ballbot_state", "/ball_motor_cmd",
                  "/body_angle_cmd", "/yaw_cmd", "/leg_cmd"):
        assert published[topic] >= 190 * SIM_SECONDS, (topic, published[topic])
    clock_rate = node_defaults("ballbot_hw_sim", "hw_sim")["clock_rate"] or 200.0
    assert published["/clock"] >= 0.95 * clock_rate * SIM_SECONDS, published["/clock"]
    assert published["/map"] == 1 and published["/hw_sim/status"] >= 1
    # the recorder leaves out only what rclpy publishes itself
    assert not set(recorded) - set(published) - {"/rosout", "/parameter_events"}
    # strict: every counted publish() is in the bag, nothing more
    wrong = {t: (n, recorded.get(t, 0)) for t, n in published.items()
             if recorded.get(t, 0) != n}
    assert not wrong, ("topic: (published, in bag) "
                       f"{wrong}; per node {r['by_node']}")
    # and it balanced all along
    with BagReader(r["bag"]) as bag:
        status = [m.data for _, _, m in bag.messages(["/hw_sim/status"])]
        modes = {m.mode for _, _, m in bag.messages(["/ballbot_state"])}
    assert "fallen" not in status and "balance" in modes, (status, modes)
