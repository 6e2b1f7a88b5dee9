"""The workspace's tf2_msgs stand-in (src/tf2_msgs) is the upstream interface package.

* its type hashes (RIHS01) are those rosidl computes for the upstream ROS 2 Jazzy
  definitions (typed below as ros2/geometry2 ships them), and TFMessage's is the hash
  published by the real package;
* the hash a publisher announces on the graph is the same (the C type support agrees);
* with a tf2_msgs already on the AMENT_PREFIX_PATH (an apt install) the stand-in
  configures, builds and installs nothing.
"""
import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
STAND_IN = ROOT / "src" / "tf2_msgs"
VENV = ROOT / ".venv"
INSTALL = ROOT / "install"

#: tf2_msgs/msg/TFMessage as built from ros2/geometry2 (Jazzy): the hash that
#: subscribers of an apt install's /tf expect
UPSTREAM_TFMESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"

#: the upstream definitions (comments and constants do not enter the hash; the fields,
#: their types and order do)
UPSTREAM = {
    "msg/TFMessage.msg": "geometry_msgs/TransformStamped[] transforms\n",
    "msg/TF2Error.msg": ("uint8 NO_ERROR = 0\nuint8 LOOKUP_ERROR = 1\nuint8 CONNECTIVITY_ERROR = 2\n"
                         "uint8 EXTRAPOLATION_ERROR = 3\nuint8 INVALID_ARGUMENT_ERROR = 4\n"
                         "uint8 TIMEOUT_ERROR = 5\nuint8 TRANSFORM_ERROR = 6\n\n"
                         "uint8 error\nstring error_string\n"),
    "srv/FrameGraph.srv": "---\nstring frame_yaml\n",
    "action/LookupTransform.action": (
        "string target_frame\nstring source_frame\nbuiltin_interfaces/Time source_time\n"
        "builtin_interfaces/Duration timeout\nbuiltin_interfaces/Time target_time\n"
        "string fixed_frame\nbool advanced\n---\ngeometry_msgs/TransformStamped transform\n"
        "tf2_msgs/TF2Error error\n---\n"),
}


def _hashes(json_path: Path) -> dict:
    return {h["type_name"]: h["hash_string"]
            for h in json.loads(json_path.read_text())["type_hashes"]}


def _rosidl_hashes(tmp_path: Path) -> dict:
    """rosidl's type hashes of the upstream definitions: .msg/.srv/.action -> .idl
    (rosidl_adapter) -> type descriptions and hashes (rosidl_generator_type_description)."""
    from rosidl_adapter.action import convert_action_to_idl
    from rosidl_adapter.msg import convert_msg_to_idl
    from rosidl_adapter.srv import convert_srv_to_idl
    from rosidl_generator_type_description import generate_type_hash

    pkg = tmp_path / "tf2_msgs"
    idl_dir = tmp_path / "idl"
    convert = {"msg": convert_msg_to_idl, "srv": convert_srv_to_idl, "action": convert_action_to_idl}
    tuples = []
    for rel, text in UPSTREAM.items():
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text(text)
        kind = rel.split("/")[0]
        out = convert[kind](pkg, "tf2_msgs", Path(rel), idl_dir / kind)
        tuples.append(f"{idl_dir}:{kind}/{Path(out).name}")
    share = VENV / "share"
    deps = ("builtin_interfaces", "geometry_msgs", "std_msgs", "action_msgs",
            "unique_identifier_msgs", "service_msgs")
    args = {"package_name": "tf2_msgs", "output_dir": str(tmp_path / "out"), "idl_tuples": tuples,
            "include_paths": [f"{d}:{share / d}" for d in deps]}
    args_file = tmp_path / "args.json"
    args_file.write_text(json.dumps(args))
    hashes = {}
    for f in generate_type_hash(str(args_file)):
        hashes.update(_hashes(Path(f)))
    return hashes


@pytest.fixture(scope="module")
def installed():
    share = INSTALL / "share" / "tf2_msgs"
    if not (INSTALL / "share" / "ament_index" / "resource_index" / "packages" / "tf2_msgs").exists():
        pytest.fail("the tf2_msgs stand-in is not installed in install/ (run ./ballbot setup)")
    return share


def test_type_hashes_equal_rosidl_of_the_upstream_definitions(installed, tmp_path):
    expected = _rosidl_hashes(tmp_path)
    built = {}
    for f in installed.rglob("*.json"):
        built.update(_hashes(f))
    names = ["tf2_msgs/msg/TFMessage", "tf2_msgs/msg/TF2Error", "tf2_msgs/srv/FrameGraph",
             "tf2_msgs/action/LookupTransform"]
    for name in names:
        assert built[name] == expected[name], name
    assert built["tf2_msgs/msg/TFMessage"] == UPSTREAM_TFMESSAGE_HASH


def test_graph_announces_the_upstream_hash(ros):
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    node = ros.node("tf_hash_probe")
    pub = node.create_publisher(TFMessage, "/tf", 10)
    pub.publish(TFMessage(transforms=[TransformStamped()]))
    infos = node.get_publishers_info_by_topic("/tf")
    mine = [i for i in infos if i.node_name == "tf_hash_probe"]
    assert mine and mine[0].topic_type == "tf2_msgs/msg/TFMessage"
    assert str(mine[0].topic_type_hash) == UPSTREAM_TFMESSAGE_HASH


def _configure(tmp_path: Path, ament_prefix_path: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, AMENT_PREFIX_PATH=ament_prefix_path,
               CMAKE_PREFIX_PATH=str(VENV))
    build, prefix = tmp_path / "build", tmp_path / "prefix"
    cmd = ["cmake", "-S", str(STAND_IN), "-B", str(build), f"-DCMAKE_INSTALL_PREFIX={prefix}",
           f"-DPython3_EXECUTABLE={VENV / 'bin' / 'python'}", "-DBUILD_TESTING=OFF", "-Wno-dev"]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    for step in (["cmake", "--build", str(build)], ["cmake", "--install", str(build)]):
        done = subprocess.run(step, env=env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout + done.stderr
    return out


def test_an_installed_tf2_msgs_is_left_alone(tmp_path):
    underlay = tmp_path / "opt_ros"
    marker = underlay / "share" / "ament_index" / "resource_index" / "packages" / "tf2_msgs"
    marker.parent.mkdir(parents=True)
    marker.write_text("")
    out = _configure(tmp_path, f"{underlay}:{VENV}")
    assert "builds and installs nothing" in out.stdout
    prefix = tmp_path / "prefix"
    installed = [p for p in prefix.rglob("*")] if prefix.exists() else []
    assert installed == []
