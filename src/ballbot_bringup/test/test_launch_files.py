"""The launch_ros files build the same graph as ./ballbot launch.

`launch` and `launch_ros` are not on PyPI, so this test runs the launch files against
minimal stand-ins that record what they are asked to build; on an apt-installed
ROS 2 the real packages take their place (ros2 launch ballbot_bringup sim.launch.py).
"""

import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

from ballbot_bringup import graph

LAUNCH_DIR = Path(__file__).resolve().parent.parent / "launch"


class Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


@pytest.fixture
def fake_launch(monkeypatch):
    class LaunchConfiguration(Recorded):
        def perform(self, context):
            return context[self.args[0]]

    launch = types.ModuleType("launch")
    launch.LaunchDescription = Recorded
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = Recorded
    actions.ExecuteProcess = Recorded
    actions.OpaqueFunction = Recorded
    subs = types.ModuleType("launch.substitutions")
    subs.LaunchConfiguration = LaunchConfiguration
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = Recorded
    for name, mod in {"launch": launch, "launch.actions": actions,
                      "launch.substitutions": subs, "launch_ros": launch_ros,
                      "launch_ros.actions": ros_actions}.items():
        monkeypatch.setitem(sys.modules, name, mod)


def load(name):
    spec = importlib.util.spec_from_file_location(name, LAUNCH_DIR / f"{name}.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


@pytest.mark.parametrize("name", ["sim", "sim_arms"])
def test_launch_file_matches_description(fake_launch, name):
    description = load(name)
    entities = description.args[0]
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities
                if "default_value" in e.kwargs}
    assert declared == {k: o.default for k, o in graph.OPTIONS.items()}
    opaque = entities[-1]
    context = dict(declared, map="corridor", record="/tmp/bag", compose="false")
    nodes = opaque.kwargs["function"](context)
    launched = [n.kwargs["executable"] for n in nodes if "executable" in n.kwargs]
    specs, _ = graph.describe(name, context)
    assert launched == [s.executable for s in specs]
    hw_sim = next(n for n in nodes if n.kwargs.get("executable") == "hw_sim")
    assert hw_sim.kwargs["parameters"][-1]["map"] == "corridor"
    recorder = [n for n in nodes if "cmd" in n.kwargs]
    assert recorder and recorder[0].kwargs["cmd"][-1] == "/tmp/bag"
    assert recorder[0].kwargs["name"] == "recorder"


def _hosts(context, name="sim"):
    description = load(name)
    entities = description.args[0]
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities if "default_value" in e.kwargs}
    nodes = entities[-1].kwargs["function"](dict(declared, **context))
    return nodes, [n for n in nodes if n.kwargs.get("executable") == graph.CONTAINER[1]]


def test_the_default_layout_runs_hw_sim_and_the_controllers_in_one_container(fake_launch):
    """compose:=all (the default): one launch_ros Node runs ballbot_bringup's container,
    told its nodes (hw_sim first) as arguments; its parameters are every hosted node's
    defaults file and then one file of the launch overrides keyed by node name (the
    overrides must come after the defaults: ros_arguments would come before them);
    map_server and the planner stay processes of their own."""
    nodes, hosts = _hosts({"rate": "500", "lockstep": "true", "map": "empty"}, "sim_arms")
    assert len(hosts) == 1 and hosts[0].kwargs["package"] == graph.CONTAINER[0]
    hosted = ["hw_sim", *graph.CONTROLLERS, "arm_controller"]
    assert hosts[0].kwargs["arguments"] == hosted
    files = hosts[0].kwargs["parameters"]
    assert [Path(f).name for f in files[:-1]] == [f"{n}.yaml" for n in hosted]
    overrides = yaml.safe_load(Path(files[-1]).read_text())
    assert overrides["hw_sim"]["ros__parameters"]["map"] == "empty"
    assert overrides["hw_sim"]["ros__parameters"]["lockstep"] is True
    assert overrides["hw_sim"]["ros__parameters"]["control_rate"] == 500.0
    for c in hosted[1:]:
        assert overrides[c]["ros__parameters"]["control_rate"] == 500.0
    others = [n.kwargs.get("executable") for n in nodes if n is not hosts[0] and "executable" in n.kwargs]
    assert others == ["map_server", "shape_planner", "frame_publisher", "localizer", "navigator"]


def test_compose_true_hosts_only_the_controllers(fake_launch):
    nodes, hosts = _hosts({"compose": "true"})
    assert hosts[0].kwargs["arguments"] == list(graph.CONTROLLERS)
    assert "hw_sim" in [n.kwargs.get("executable") for n in nodes]


def test_compose_option_values():
    assert graph.parse_options({"compose": "all"})["compose"] == "all"
    assert graph.parse_options({"compose": "true"})["compose"] == "control"
    assert graph.parse_options({"compose": "false"})["compose"] == ""
    assert graph.parse_options({})["compose"] == "all"            # the real-time default
    with pytest.raises(ValueError, match="compose:=some"):
        graph.parse_options({"compose": "some"})


def test_processes_group_hosted_nodes_where_the_first_one_is():
    specs, _ = graph.describe("sim_arms", {"compose": "true"})
    procs = graph.processes(specs)
    names = [name for name, _ in procs]
    assert names == ["hw_sim", graph.CONTAINER[1], "map_server", "shape_planner", "frame_publisher",
                     "localizer", "navigator"]
    hosted = dict(procs)[graph.CONTAINER[1]]
    assert [s.executable for s in hosted] == [*graph.CONTROLLERS, "arm_controller"]
    plain, _ = graph.describe("sim_arms", {"compose": "false"})
    assert [name for name, _ in graph.processes(plain)] == [s.executable for s in plain]
