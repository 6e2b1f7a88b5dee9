"""The cold path: a fresh process plans durations nobody prepared without compiling."""
import json
import os
import shutil
import subprocess
import sys

import pytest

from ballbot_dynamics import load_model
from ballbot_dynamics.compiled import compiler_available
from ballbot_planner.residual import gamma_nodes

MODEL = "ballbot_3d_arms"

#: Runs in a fresh interpreter: records every process the planner starts (a compiler
#: would be one) and plans three never-prepared durations, constant, per-phase (dense
#: layout) and arm-constrained weights.
CHILD = r"""
import json, subprocess, sys
import numpy as np
spawned = []
class Recording(subprocess.Popen):
    def __init__(self, args, *a, **k):
        spawned.append([str(x) for x in (args if isinstance(args, (list, tuple)) else [args])])
        raise OSError("this test forbids starting processes")
subprocess.Popen = Recording
from ballbot_dynamics import load_model
from ballbot_planner import weights as wl
from ballbot_planner.shape_planner import ArmConstraint, ShapePlanner
from ballbot_planner.trajectories import Nonic, straight_line
model = load_model(sys.argv[1])
planner = ShapePlanner(model)
fifty = wl.from_sets(model, {"body": 0.5, "arm_left": 0.25, "arm_right": 0.25})
right, left = wl.from_sets(model, {"arm_right": 1.0}), wl.from_sets(model, {"arm_left": 1.0})
t = np.linspace(0.0, 9.37, 300)
wave = ArmConstraint(["arm_left_1"], t, (0.3 * np.sin(t) * np.sin(np.pi * t / 9.37))[:, None])
plans = [planner.plan(straight_line(2.0, 10.37), weights=fifty),
         planner.plan(Nonic(17.13, [0.0, 0.0], [0.0, -2.0]),
                      weights=wl.PhaseSchedule([right, left], [8.5], blend_time=0.5)),
         planner.plan(Nonic(9.37, [0.0, 0.0], [0.0, 0.0]), arm_constraint=wave)]
print(json.dumps({"spawned": spawned, "native": planner.gamma.native,
                  "sse": [p.sse for p in plans], "nodes": [int(p.node_index.size) for p in plans],
                  "samples": [int(p.t.size) for p in plans]}))
"""


@pytest.mark.skipif(not compiler_available(), reason="no C compiler: nothing is ever compiled")
def test_fresh_planner_for_unprepared_durations_compiles_nothing(tmp_path):
    # the disk cache as ./ballbot setup leaves it: this model's node libraries, nothing else
    libraries = gamma_nodes(load_model(MODEL)).libraries
    assert libraries, "the node libraries are compiled into the disk cache"
    cache = tmp_path / "cache"
    cache.mkdir()
    for lib in libraries:
        shutil.copy(lib, cache)
    before = sorted(os.listdir(cache))
    env = dict(os.environ, BALLBOT_DYNAMICS_CACHE=str(cache))
    out = subprocess.run([sys.executable, "-c", CHILD, MODEL], env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["spawned"] == []                 # no gcc (nor any other process)
    assert sorted(os.listdir(cache)) == before     # no new file in the disk cache
    assert result["native"]                        # ... and the compiled Gamma was used
    # real plans: every sample a node for the dense layouts, SSE within the tolerance
    assert result["nodes"][1] == result["samples"][1] and result["nodes"][2] == result["samples"][2]
    assert result["nodes"][0] < result["samples"][0]
    assert max(result["sse"][:2]) < 1e-3
