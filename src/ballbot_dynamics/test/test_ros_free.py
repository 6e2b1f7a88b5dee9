import subprocess
import sys


def test_no_rclpy_import():
    code = ("import importlib, pkgutil, sys, ballbot_dynamics, ballbot_dynamics.models\n"
            "for pkg in (ballbot_dynamics, ballbot_dynamics.models):\n"
            "    for m in pkgutil.iter_modules(pkg.__path__):\n"
            "        importlib.import_module(pkg.__name__ + '.' + m.name)\n"
            "ballbot_dynamics.load_model('ballbot_3d')\n"
            "assert 'rclpy' not in sys.modules, 'rclpy imported'\n")
    subprocess.run([sys.executable, "-c", code], check=True, env=None)
