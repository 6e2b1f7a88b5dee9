"""The setup machinery of ./ballbot (tools/workspace.py) and the CLI entry."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("workspace", ROOT / "tools" / "workspace.py")
workspace = importlib.util.module_from_spec(spec)
spec.loader.exec_module(workspace)


def test_second_setup_is_a_no_op():
    out = subprocess.run([str(ROOT / "ballbot"), "setup"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "up to date" in out.stderr and "colcon" not in out.stderr


def test_fingerprint_tracks_build_files_not_python_sources(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "pkg").mkdir(parents=True)
    (pkg / "config").mkdir()
    (pkg / "setup.py").write_text("setup()")
    (pkg / "package.xml").write_text("<package/>")
    (pkg / "pkg" / "mod.py").write_text("x = 1")
    before = workspace.package_fingerprint(pkg)
    (pkg / "pkg" / "mod.py").write_text("x = 2")  # symlink-installed: no rebuild
    assert workspace.package_fingerprint(pkg) == before
    (pkg / "config" / "new.yaml").write_text("a: 1")  # new data file: rebuild
    after_config = workspace.package_fingerprint(pkg)
    assert after_config != before
    (pkg / "setup.py").write_text("setup(entry_points={})")  # new executable: rebuild
    assert workspace.package_fingerprint(pkg) != after_config


def test_compiled_package_fingerprint_covers_every_file(tmp_path):
    pkg = tmp_path / "msgs"
    (pkg / "msg").mkdir(parents=True)
    (pkg / "CMakeLists.txt").write_text("project(msgs)")
    (pkg / "msg" / "A.msg").write_text("float64 x")
    before = workspace.package_fingerprint(pkg)
    (pkg / "msg" / "A.msg").write_text("float64 y")
    assert workspace.package_fingerprint(pkg) != before


def test_cmake_exports_rewritten(tmp_path, monkeypatch):
    venv = tmp_path / "venv"
    cmake = venv / "share" / "foo" / "cmake" / "fooExport.cmake"
    cmake.parent.mkdir(parents=True)
    cmake.write_text('INTERFACE_INCLUDE_DIRECTORIES "/opt/python/cp311-cp311/include/python3.11;'
                     '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"')
    marker = venv / "share" / "ament_index" / "resource_index" / "parent_prefix_path" / "foo"
    marker.parent.mkdir(parents=True)
    marker.write_text("/opt/python/cp311-cp311")
    monkeypatch.setattr(workspace, "VENV", venv)
    monkeypatch.setattr(workspace, "venv_python", lambda: Path(sys.executable))
    workspace.fix_wheel_cmake_exports()
    text = cmake.read_text()
    assert "/opt/python" not in text
    import numpy
    import sysconfig
    assert sysconfig.get_paths()["include"] in text and numpy.get_include() in text
    assert marker.read_text() == str(venv)


def test_missing_compiler_names_the_fix(monkeypatch):
    monkeypatch.setattr(workspace.shutil, "which",
                        lambda tool: None if tool in ("cc", "gcc") else "/usr/bin/" + tool)
    with pytest.raises(workspace.SetupError, match="C compiler.*apt-get install"):
        workspace.check_prerequisites()


def test_wrong_python_names_the_fix(monkeypatch):
    monkeypatch.setattr(workspace, "PYVER", "3.99")
    with pytest.raises(workspace.SetupError, match="Python 3.99 is required"):
        workspace.check_prerequisites()


def test_environment_keeps_user_choices():
    env = workspace.ros_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                                     "ROS_DOMAIN_ID": "42", "PATH": "/usr/bin"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert env["ROS_DOMAIN_ID"] == "42"
    default = workspace.ros_environment({"PATH": "/usr/bin"})
    assert default["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert default["AMENT_PREFIX_PATH"].split(os.pathsep)[:2] == [str(workspace.INSTALL),
                                                                   str(workspace.VENV)]


def test_colcon_lists_the_workspace_packages():
    out = subprocess.run([str(ROOT / "ballbot"), "exec", "--", "colcon", "list", "--names-only",
                          "--base-paths", str(ROOT / "src")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert sorted(out.stdout.split()) == ["ballbot_bringup", "ballbot_common", "ballbot_control",
                                          "ballbot_dynamics", "ballbot_hw_sim",
                                          "ballbot_localization", "ballbot_msgs",
                                          "ballbot_planner", "tf2_msgs"]


def test_unimplemented_subcommand_says_so(monkeypatch, capsys):
    from ballbot_bringup import cli
    monkeypatch.setitem(cli.DELEGATED, "future", ("no_such_module", "later", "future thing"))
    with pytest.raises(SystemExit) as info:
        cli.main(["future"])
    assert info.value.code != 0
    assert "not implemented yet: future thing" in capsys.readouterr().err


def test_every_subcommand_has_help():
    for cmd in ["setup", "demo", "test", "launch", "run", "exec", "goal", "patrol", "push", "bag",
                "plot", "bench"]:
        out = subprocess.run([str(ROOT / "ballbot"), cmd, "--help"], capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0, (cmd, out.stderr)
        assert "usage" in out.stdout.lower(), cmd


def _fake_venv(tmp_path, monkeypatch, shebang_root):
    root = tmp_path / "clone"
    venv = root / ".venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "bin" / "python").symlink_to(sys.executable)
    (venv / "bin" / "colcon").write_text(f"#!{shebang_root}/.venv/bin/python\nimport colcon\n")
    monkeypatch.setattr(workspace, "ROOT", root)
    monkeypatch.setattr(workspace, "VENV", venv)
    monkeypatch.setattr(workspace, "STAMP", venv / ".ballbot-stamp.json")
    return root, venv


def test_a_moved_or_copied_clone_is_noticed(tmp_path, monkeypatch):
    """A clone moved or copied with its .venv: the venv's scripts start the old path's
    Python (a moved clone died with a traceback, .venv/bin/colcon not found)."""
    root, venv = _fake_venv(tmp_path, monkeypatch, "/somewhere/else")
    problem = workspace.venv_problem()
    assert problem and "/somewhere/else/.venv/bin/python" in problem and "moved or copied" in problem
    (venv / "bin" / "colcon").write_text(f"#!{venv}/bin/python\n")
    assert workspace.venv_problem() is None
    (venv / ".ballbot-stamp.json").write_text('{"root": "/old/clone", "packages": {}}')
    assert "made for /old/clone" in workspace.venv_problem()


def test_a_half_built_venv_is_noticed(tmp_path, monkeypatch):
    root, venv = _fake_venv(tmp_path, monkeypatch, "/x")
    (venv / "bin" / "python").unlink()
    assert "half-built" in workspace.venv_problem()


def test_a_broken_venv_is_rebuilt_or_the_fix_named(tmp_path, monkeypatch):
    """ensure_setup rebuilds what cannot serve the clone; when that fails the error
    names the command to run."""
    root, venv = _fake_venv(tmp_path, monkeypatch, "/somewhere/else")
    for name in ("BUILD", "INSTALL", "LOG"):
        monkeypatch.setattr(workspace, name, root / name.lower())
    (root / "install").mkdir()
    calls = []

    def failing_setup(force=False):
        calls.append(force)
        raise workspace.SetupError("pip failed")
    monkeypatch.setattr(workspace, "setup", failing_setup)
    with pytest.raises(workspace.SetupError) as err:
        workspace.ensure_setup()
    assert calls == [True] and not venv.exists() and not (root / "install").exists()
    assert "rm -rf" in str(err.value) and "ballbot setup" in str(err.value)
