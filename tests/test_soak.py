"""The 2-minute soak (bench/soak.py's ``measure``; the 30-minute one is
``./ballbot bench soak --minutes 30``): the full real-time graph with the recorder,
shape-planned motions and pushes keeps balancing, never trips the watchdog, grows no
process's memory by more than 5 % after the first minute, and loses no message of a
reliable stream except to a recorder that fell behind the writers' history (reported;
see docs/architecture.md, Reliability), and at most 1 % of the best-effort sensor
streams.
"""
import importlib.util
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MINUTES = float(os.environ.get("BALLBOT_SOAK_TEST_MIN", "2"))
pytestmark = [pytest.mark.graph, pytest.mark.slow]


def _bench():
    import sys
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        spec = importlib.util.spec_from_file_location("ballbot_bench_soak", ROOT / "bench" / "soak.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(ROOT / "bench"))


@pytest.mark.timeout(60 * MINUTES + 240)
def test_soak(tmp_path):
    soak = _bench()
    r = soak.measure(MINUTES, tmp_path)
    s = soak.summary(r)
    assert all(code == 0 for code in r["codes"].values()), r["codes"]
    assert s["falls"] == 0 and s["watchdogs"] == 0, (r["status"], r["modes"])
    assert r["motions"] >= 2 * MINUTES and r["pushes"] >= 2 * MINUTES, r["refused"]
    assert s["max_rss_growth_percent"] <= 5.0, s["rss_growth_percent"]
    assert s["best_effort_lost_fraction"] <= 0.01, s["best_effort_lost_by_topic"]
    published = sum(n for t, n in r["published"].items() if t not in soak.BEST_EFFORT)
    assert s["reliable_lost"] <= 1e-3 * published, s["reliable_lost_by_topic"]
    assert not r["extra"], r["extra"]
