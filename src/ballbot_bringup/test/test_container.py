"""The container executable's command line (ballbot_bringup.container)."""
import subprocess

import pytest

from ballbot_bringup import container, graph
from ballbot_bringup.ament import find_executable


def test_node_names_come_before_ros_args():
    assert container.node_names(["hw_sim", "outer_loop", "--ros-args", "-p", "a:=1"]) == \
        ["hw_sim", "outer_loop"]
    for bad, match in ((["navigator"], "unknown node"), ([], "at least one"),
                       (["hw_sim", "hw_sim"], "named twice")):
        with pytest.raises(ValueError, match=match):
            container.node_names(bad)


def test_every_node_of_the_descriptions_can_be_hosted():
    for name in graph.DESCRIPTIONS:
        specs, _ = graph.describe(name, {"compose": "all"})
        hosted = [s.name for s in specs if s.host == graph.CONTAINER[1]]
        assert hosted and set(hosted) <= set(container.COMPONENTS)
        for factory in container.factories(hosted):
            assert factory.__name__.endswith("Node")


def test_an_unknown_node_is_a_usage_error():
    proc = subprocess.run([str(find_executable(*graph.CONTAINER)), "no_such_node"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "unknown node(s) ['no_such_node']" in proc.stderr
