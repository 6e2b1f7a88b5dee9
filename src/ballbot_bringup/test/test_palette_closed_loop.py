"""The palette against the real closed loop (3D model + control stack, noise on): the
judge on true runs, the fast straight through three policies, and ``./ballbot palette``."""
import numpy as np
import pytest

from ballbot_bringup import palette_cli
from ballbot_bringup.closed_loop import simulate_policies, simulate_policy
from ballbot_planner.palette import load_default_palette, load_palette
from ballbot_planner.verification import evaluate_run


@pytest.fixture(scope="module")
def palette():
    return load_default_palette()


def test_a_start_on_the_accepted_boundary_passes_and_one_far_outside_fails(palette):
    p = palette.policies[palette.index("turn_left_slow_tight")]
    cov = np.linalg.inv(p.start_set.shape)
    edge = np.array([-np.sqrt(cov[0, 0]), 0.0, 0.0, 0.0])        # on the boundary of S
    judged = evaluate_run(p, simulate_policy(p, edge, seed=11), 0.2)
    assert judged["margin"] >= 0.0, judged
    far = evaluate_run(p, simulate_policy(p, 4.0 * edge, seed=11), 0.2)
    assert far["margin"] < 0.0 and far["worst_check"] in ("outer", "goal"), far


def test_fast_straight_through_three_policies(palette):
    placed, origin = palette.chain(("start_fast", "cruise_fast", "stop_fast"))
    run = simulate_policies(placed, np.zeros(4), seed=0)
    assert not run.fallen
    assert np.max(np.linalg.norm(run.z[:, 2:], axis=1)) >= 1.16
    assert np.degrees(np.max(run.lean)) <= 7.0
    for a, b in zip(placed, placed[1:]):        # graceful switches: no reference jump
        assert np.linalg.norm(a.acceleration[-1] - b.acceleration[0]) < 1e-9
    assert np.linalg.norm(run.z[-1, :2] - origin) < 0.1


def test_info_and_plot_of_the_shipped_palette(tmp_path, capsys):
    assert palette_cli.main(["info"]) == 0
    out = capsys.readouterr().out
    assert "gracefully prepares" in out and "cruise_fast" in out and "held-out" in out
    assert "policies without a successor: none" in out
    assert palette_cli.main(["plot", "-o", str(tmp_path), "--only", "start_fast"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        f"policy_{load_default_palette().index('start_fast'):02d}_start_fast.png", "primitives.png"]


def test_the_shipped_palette_on_the_lab_map(tmp_path, capsys):
    """``palette plot --map``: the policy tree on a shipped map; a goal no rest
    policy can end at is refused with the reason, not drawn."""
    only = ["plot", "-o", str(tmp_path), "--only", "rest", "--map", "lab"]
    assert palette_cli.main(only + ["--goal", "2.5", "2.5"]) == 0
    assert (tmp_path / "tree_lab.png").stat().st_size > 10_000
    assert palette_cli.main(only + ["--goal", "1.25", "2.25"]) == 2     # inside a box
    assert "1.25 2.25 on lab" in capsys.readouterr().err


def test_build_a_partial_palette_from_the_command(tmp_path):
    out = tmp_path / "p.npz"
    assert palette_cli.main(["build", "--only", "cruise_slow", "--samples", "3", "--heldout",
                             "2", "--workers", "0", "-o", str(out)]) == 0
    built = load_palette(out)
    assert built.names == ["cruise_slow"]
    v = built.policies[0].verification
    assert v["samples"] == 3 and v["samples_total"] >= 3
    assert built.info["heldout"]["samples"] == 2
    assert built.info["build"]["partial"] == ["cruise_slow"]


@pytest.mark.slow
def test_a_dask_cluster_verifies_like_local_processes():
    """The real simulator with noise: the same seeds give the same verdicts and margins on
    a dask.distributed LocalCluster as on a local process pool."""
    distributed = pytest.importorskip("distributed")
    from ballbot_planner.domains import DomainDesign
    from ballbot_planner.palette import design_primitives, load_design
    from ballbot_planner.verification import VerificationSettings, open_executor, verify_policies

    design = load_design()
    prims = design_primitives(design, only={"cruise_slow"})
    domain = DomainDesign.from_config(design["domains"])
    settings = VerificationSettings(samples=4, seed=5, max_attempts=1, heldout_seed=6)
    with open_executor(workers=2) as ex:
        local = verify_policies(prims, domain, simulate_policy, settings, ex)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with open_executor(scheduler=cluster.scheduler_address) as ex:
            remote = verify_policies(prims, domain, simulate_policy, settings, ex)
    assert local[0].verification == remote[0].verification
    assert local[0].verification["attempts"][0]["samples"] == 4
