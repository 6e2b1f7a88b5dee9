"""Malformed map and parameter files stop a node at start, naming the file and the field.

Each case starts the installed executable as ``ros2 run`` would, with a broken
``--params-file`` or ``map:=`` file: the process must exit non-zero within seconds with
a message naming the file and the offending field (no traceback to decode).
"""
from __future__ import annotations

import os
import subprocess

import pytest

pytestmark = [pytest.mark.graph]

PARAMS = {
    "wrong_type": ("hw_sim", "hw_sim:\n  ros__parameters:\n    control_rate: fast\n", "control_rate"),
    "nan": ("hw_sim", "hw_sim:\n  ros__parameters:\n    safety:\n      watchdog_timeout: .nan\n",
            "safety.watchdog_timeout"),
    "out_of_range": ("outer_loop", "outer_loop:\n  ros__parameters:\n    max_velocity: 50.0\n",
                     "max_velocity"),
    "negative": ("balance_controller",
                 "balance_controller:\n  ros__parameters:\n    stale_periods: -3\n", "stale_periods"),
}


def _run(package: str, executable: str, *ros_args: str) -> subprocess.CompletedProcess:
    from ballbot_bringup.ament import find_executable
    return subprocess.run([str(find_executable(package, executable)), "--ros-args", *ros_args],
                          capture_output=True, text=True, timeout=90, env=os.environ)


@pytest.mark.parametrize("case", sorted(PARAMS))
def test_a_bad_parameter_file_names_the_file_and_the_parameter(tmp_path, case):
    node, text, field = PARAMS[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    package = "ballbot_hw_sim" if node == "hw_sim" else "ballbot_control"
    out = _run(package, node, "--params-file", str(path))
    message = out.stdout + out.stderr
    assert out.returncode != 0, message[-2000:]
    assert str(path) in message and field in message, message[-2000:]
    assert "Traceback" not in message, message[-3000:]


def test_a_params_file_that_is_not_yaml_names_the_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("hw_sim:\n  ros__parameters: [control_rate: {\n")
    out = _run("ballbot_hw_sim", "hw_sim", "--params-file", str(path))
    message = out.stdout + out.stderr
    assert out.returncode != 0 and str(path) in message, message[-2000:]
    assert "Traceback" not in message, message[-3000:]


MAPS = {
    "negative_resolution": ("image: m.pgm\nresolution: -0.05\norigin: [0.0, 0.0, 0.0]\n"
                            "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n", "resolution"),
    "nan_origin": ("image: m.pgm\nresolution: 0.05\norigin: [.nan, 0.0, 0.0]\n"
                   "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n", "origin"),
    "missing_image": ("image: none.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
                      "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n", "none.pgm"),
    "thresholds": ("image: m.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
                   "occupied_thresh: 0.1\nfree_thresh: 0.5\nnegate: 0\n", "free_thresh"),
    "truncated_pgm": ("image: short.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
                      "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n", "short.pgm"),
}


@pytest.mark.parametrize("node,case", [("map_server", c) for c in sorted(MAPS)]
                         + [("hw_sim", "negative_resolution")])    # the same loader
def test_a_bad_map_file_names_the_file_and_the_field(tmp_path, node, case):
    text, field = MAPS[case]
    (tmp_path / "m.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes([0, 255, 255, 0]))
    (tmp_path / "short.pgm").write_bytes(b"P5\n20 20\n255\n" + bytes(7))
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    out = _run("ballbot_hw_sim", node, "-p", f"map:={path}")
    message = out.stdout + out.stderr
    assert out.returncode != 0, message[-2000:]
    # the file at fault: the YAML, or the image it names (field is then the image's name)
    assert field in message and (path.name in message or field.endswith(".pgm")), message[-2000:]
    assert "Traceback" not in message, message[-3000:]
