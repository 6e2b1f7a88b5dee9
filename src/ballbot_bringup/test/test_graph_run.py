"""GraphRun's processes come from the launch description (ballbot_bringup.graph) and the
launcher's command lines; short runs through the composed graphs balance."""
import pytest

from ballbot_bringup import graph, launcher
from ballbot_bringup.graph_run import CONTROLLERS, graph_run_processes


def _params(argv, prefix=""):
    """-p key:=value pairs of a command line (only those addressed to ``prefix``)."""
    out = {}
    for flag, arg in zip(argv, argv[1:]):
        if flag == "-p" and arg.startswith(prefix):
            key, _, value = arg[len(prefix):].partition(":=")
            out[key] = value
    return out


def test_processes_are_the_description_nodes_with_launcher_argv():
    procs = dict(graph_run_processes(rate=500, lockstep=False, legs_down=True, seed=4,
                                     compose="false"))
    assert list(procs) == [*CONTROLLERS, "hw_sim"]          # hw_sim last, no map_server
    specs = {s.name: s for s in graph.describe("sim", {"rate": "500", "lockstep": "false",
                                                       "legs_down": "true", "compose": "false"})[0]}
    # a controller's command line is exactly the launcher's for the description's node
    assert procs["outer_loop"] == launcher.node_argv(specs["outer_loop"])
    hw = _params(procs["hw_sim"])
    assert hw["control_rate"] == "500.0" and hw["lockstep"] == "false"   # one type: double
    assert hw["initial.legs_down"] == "true" and hw["seed"] == "4"
    assert hw["physics_rate"] == "1000" and hw["use_sim_time"] == "false"
    assert "--params-file" in procs["hw_sim"]
    assert _params(procs["balance_controller"])["control_rate"] == "500.0"


def test_overrides_are_typed_and_checked():
    procs = dict(graph_run_processes(
        model="ballbot_3d_arms", arms=True, planner=True, compose="false",
        hw_params={"lockstep_timeout": 60, "initial.roll": 0.01},
        node_params={"shape_planner": {"preload_models": ["ballbot_3d_arms"]}}))
    assert {"arm_controller", "shape_planner"} <= set(procs)
    hw = _params(procs["hw_sim"])
    assert hw["lockstep_timeout"] == "60.0" and hw["model"] == "ballbot_3d_arms"
    assert _params(procs["arm_controller"])["model"] == "ballbot_3d_arms"
    assert _params(procs["shape_planner"])["preload_models"] == "[ballbot_3d_arms]"
    with pytest.raises(ValueError, match="declares no parameter 'no_such'"):
        graph_run_processes(node_params={"outer_loop": {"no_such": 1}})
    with pytest.raises(ValueError, match="not nodes of this run"):
        graph_run_processes(node_params={"navigator": {}})


def test_container_hosts_hw_sim_and_every_controller():
    """compose="all" (the default): one container process, told its nodes by name,
    each node's parameters addressed to it (hw_sim makes the time: no sim time)."""
    procs = dict(graph_run_processes(arms=True, model="ballbot_3d_arms",
                                     node_params={"leg_controller": {"adjust_enabled": False}}))
    assert list(procs) == ["container"]
    argv = procs["container"]
    assert argv[0].endswith("container")
    names = argv[1:argv.index("--ros-args")]
    assert names == ["hw_sim", *CONTROLLERS, "arm_controller"]
    assert argv.count("--params-file") == len(names)
    assert _params(argv, "hw_sim:")["use_sim_time"] == "false"
    assert _params(argv, "arm_controller:")["model"] == "ballbot_3d_arms"
    assert _params(argv, "leg_controller:")["adjust_enabled"] == "false"


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.parametrize("compose", ["all", "false"])
def test_a_short_lockstep_run_balances_in_each_layout(tmp_path, compose):
    """The composed container and one process per node balance in lockstep; the
    observer outside gets ground truth and the estimate through DDS."""
    from ballbot_bringup.graph_run import GraphRun

    g = GraphRun(compose=compose, log_dir=tmp_path / "logs")
    try:
        g.wait_started()
        t0 = g.now()
        g.advance(t0 + 1.0)
        assert g.latest_status != "fallen"
        a = g.rec.arrays(t0)
        assert len(a["t"]) > 50 and max(abs(a["roll"]).max(), abs(a["pitch"]).max()) < 0.05
        assert len(g.rec.arrays(t0, source="est")["t"]) > 50
        ok, msg = g.set_mode("station_keep")
        assert ok, msg
    finally:
        codes = g.close()
    assert all(c == 0 for c in codes.values()), codes


def test_harnesses_outside_a_test_run_get_private_domains():
    """Two GraphRun-driving processes (benchmarks) never share a ROS domain: each
    reserves its own while it lives; a process inside a test run keeps the run's."""
    import os
    import subprocess
    import sys
    code = ("import os, sys, time\n"
            "from ballbot_bringup.ros_domain import isolate\n"
            "d = isolate(); assert os.environ['ROS_DOMAIN_ID'] == str(d)\n"
            "assert isolate() == d\n"
            "print(d, flush=True); sys.stdin.readline()\n")
    env = {k: v for k, v in os.environ.items() if k not in ("BALLBOT_TEST_DOMAIN_ID", "ROS_DOMAIN_ID")}
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True) for _ in range(2)]
    try:
        domains = [int(p.stdout.readline()) for p in procs]
    finally:
        for p in procs:
            p.communicate("\n", timeout=10)
    assert len(set(domains)) == 2 and all(101 <= d <= 200 for d in domains), domains
    inside = subprocess.run([sys.executable, "-c", code], env={**env, "BALLBOT_TEST_DOMAIN_ID": "7"},
                            input="\n", capture_output=True, text=True, timeout=10)
    assert inside.stdout.split() == ["7"], inside.stderr
