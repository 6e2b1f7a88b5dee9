"""ament_python package ballbot_common: the rclpy plumbing every ballbot node shares
(parameters from YAML, the node main loop, the lean executor, QoS profiles, publication
counting, the Fast DDS profile). No executables."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ballbot_common"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ballbot developers",
    maintainer_email="dev@ballbot.example",
    description=__doc__,
    license="Apache-2.0",
)
