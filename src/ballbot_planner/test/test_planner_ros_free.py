"""The planner's core imports neither rclpy nor the simulator (only nodes/ is ROS, and
ballbot_planner sits below ballbot_hw_sim's siblings in the package layering)."""
import subprocess
import sys


def test_core_modules_import_without_rclpy_or_hw_sim():
    code = ("import importlib, pkgutil, sys, ballbot_planner\n"
            "for m in pkgutil.iter_modules(ballbot_planner.__path__):\n"
            "    if m.name != 'nodes':\n"
            "        importlib.import_module('ballbot_planner.' + m.name)\n"
            "from ballbot_planner.instantiation import LibraryConfig\n"
            "LibraryConfig.from_config()\n"
            "assert 'rclpy' not in sys.modules, 'rclpy imported'\n"
            "assert not any(k.startswith('ballbot_hw_sim') for k in sys.modules), 'hw_sim imported'\n"
            "assert not any(k.startswith('ballbot_control') for k in sys.modules), 'control imported'\n")
    subprocess.run([sys.executable, "-c", code], check=True)
