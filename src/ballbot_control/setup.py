"""ament_python package ballbot_control; executables install to lib/ballbot_control for ros2 run."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ballbot_control"

#: Executables (node name = executable name), added as each node is implemented.
NODES = {
    "state_estimator": "ballbot_control.nodes.state_estimator:main",
    "balance_controller": "ballbot_control.nodes.balance_controller:main",
    "outer_loop": "ballbot_control.nodes.outer_loop:main",
    "yaw_controller": "ballbot_control.nodes.yaw_controller:main",
    "leg_controller": "ballbot_control.nodes.leg_controller:main",
    "arm_controller": "ballbot_control.nodes.arm_controller:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ballbot developers",
    maintainer_email="dev@ballbot.example",
    description=__doc__,
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {target}" for exe, target in NODES.items()]},
)
