"""ament_python package ballbot_localization; executables install to lib/ballbot_localization for ros2 run."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ballbot_localization"

#: Executables (node name = executable name).
NODES = {
    "localizer": "ballbot_localization.nodes.localizer:main",
    "frame_publisher": "ballbot_localization.nodes.frame_publisher:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ballbot developers",
    maintainer_email="dev@ballbot.example",
    description=__doc__,
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {target}" for exe, target in NODES.items()]},
)
