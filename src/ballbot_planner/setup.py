"""ament_python package ballbot_planner; executables install to lib/ballbot_planner for ros2 run."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ballbot_planner"

#: Executables (node name = executable name), added as each node is implemented.
NODES = {
    "shape_planner": "ballbot_planner.nodes.shape_planner:main",
    "navigator": "ballbot_planner.nodes.navigator:main",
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
        ("share/" + PACKAGE + "/palettes", glob("palettes/*.npz")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ballbot developers",
    maintainer_email="dev@ballbot.example",
    description=__doc__,
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {target}" for exe, target in NODES.items()]},
)
