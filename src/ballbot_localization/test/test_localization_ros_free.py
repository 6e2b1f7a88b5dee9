"""The localization core imports no rclpy (the nodes in nodes/ are the only ROS layer)."""
import subprocess
import sys


def test_core_modules_import_without_rclpy():
    code = ("import importlib, pkgutil, sys, ballbot_localization\n"
            "for m in pkgutil.iter_modules(ballbot_localization.__path__):\n"
            "    if m.name != 'nodes':\n"
            "        importlib.import_module('ballbot_localization.' + m.name)\n"
            "import ballbot_dynamics.description, ballbot_dynamics.frames, ballbot_dynamics.urdf_kinematics\n"
            "assert 'rclpy' not in sys.modules, 'rclpy imported'\n")
    subprocess.run([sys.executable, "-c", code], check=True)
