"""./ballbot demo end to end: it succeeds and leaves the summary, the plots and the bag."""

import json
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_demo_end_to_end(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run([str(ROOT / "ballbot"), "demo", "-o", str(out)], capture_output=True,
                          text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert "FAILED" not in (out / "summary.txt").read_text()
    # the product did what the demo claims, on physics that could have gone wrong
    assert summary["final_error_m"] < 0.1
    assert 1.0 < summary["peak_lean_deg"] < 15.0
    assert len(summary["policies"]) >= 3 and summary["plan"]["length_m"] > 2.0
    nav = summary["navigator"]
    assert int(nav["replans"]) >= 1                     # the dropped obstacle was seen
    assert int(nav["graceful_switches"]) >= 2 and float(nav["max_jump_acceleration"]) < 1e-6
    modes = [t["mode"] for t in summary["transitions"]]
    for expected in ("rest", "standing_up", "balance", "navigate", "sitting_down"):
        assert expected in modes
    assert modes[-1] == "rest" and "fallen" not in modes
    for name in ("xy_track.png", "body_angles.png", "velocity.png", "motor_currents.png"):
        png = out / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert (out / "bag" / "metadata.yaml").exists()
