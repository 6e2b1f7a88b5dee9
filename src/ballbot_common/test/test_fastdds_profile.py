"""The Fast DDS profile of the per-process layout (ballbot_common.fastdds_profile)."""
from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from ballbot_common import fastdds_profile as fp

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_used_when_the_user_left_dds_alone():
    extra = fp.environment({"PATH": "/usr/bin"})
    assert list(extra) == [fp.PROFILE_ENV] and os.path.isfile(extra[fp.PROFILE_ENV])
    assert fp.wanted({"RMW_IMPLEMENTATION": "rmw_fastrtps_dynamic_cpp"})


@pytest.mark.parametrize("name", fp.USER_SETTINGS)
def test_a_users_own_fastdds_setup_is_left_alone(name):
    assert fp.environment({name: ""}) == {}     # set, even to nothing: the user's choice


def test_another_middleware_is_left_alone():
    assert fp.environment({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}) == {}


def test_the_profile_keeps_the_default_transports_with_a_short_port_health_check():
    root = ET.parse(fp.profile_path()).getroot()
    descriptors = {d.findtext("p:transport_id", namespaces=NS): d
                   for d in root.iterfind("p:transport_descriptors/p:transport_descriptor", NS)}
    participant = root.find("p:participant", NS)
    assert participant.get("is_default_profile") == "true"
    used = [t.text for t in participant.iterfind("p:rtps/p:userTransports/p:transport_id", NS)]
    # shared memory first (on one machine), UDPv4 for the rest: Fast DDS's own default set
    assert [descriptors[t].findtext("p:type", namespaces=NS) for t in used] == ["SHM", "UDPv4"]
    assert participant.findtext("p:rtps/p:useBuiltinTransports", namespaces=NS) == "false"
    timeout_ms = int(descriptors[used[0]].findtext("p:healthy_check_timeout_ms", namespaces=NS))
    # a port check holds the process's publishers for up to a third of the timeout: well
    # inside the 50 ms without a ball command that trips hw_sim's watchdog
    assert timeout_ms / 3 <= 20


def test_fast_dds_takes_the_profile_without_complaint():
    code = ("import rclpy\n"
            "rclpy.init()\n"
            "node = rclpy.create_node('profile_probe')\n"
            "node.create_publisher(__import__('std_msgs.msg').msg.String, 'profile_probe', 1)\n"
            "node.destroy_node()\n"
            "rclpy.shutdown()\n")
    env = {k: v for k, v in os.environ.items() if k not in fp.USER_SETTINGS}
    env[fp.PROFILE_ENV] = fp.profile_path()
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert "XMLPARSER" not in r.stdout + r.stderr and "Error" not in r.stdout + r.stderr, r
