"""./ballbot teleop: the key core, its loop driven without a terminal, and cmd_vel out."""
import subprocess
import sys

import pytest

from ballbot_bringup.teleop import KeyboardTeleop, main, run


def test_keys_give_teleop_twist_keyboard_twists_held_then_one_zero():
    core = KeyboardTeleop(speed=0.3, turn=0.5, hold=0.6)
    assert core.twist(0.0) is None                         # nothing pressed: silent
    core.key("i", 0.0)
    assert core.twist(0.05) == (0.3, 0.0, 0.0)             # forward, heading frame
    assert core.twist(0.6) == (0.3, 0.0, 0.0)              # held through the repeat delay
    assert core.twist(0.65) == (0.0, 0.0, 0.0)             # then one zero
    assert core.twist(0.7) is None                         # and quiet
    core.key("J", 1.0)
    assert core.twist(1.0) == (0.0, 0.3, 0.0)              # shift: sideways (left)
    core.key("u", 1.1)
    assert core.twist(1.1) == (0.3, 0.0, 0.5)              # forward and turning left
    core.key("k", 1.2)
    assert core.twist(1.2) == (0.0, 0.0, 0.0) and core.twist(1.25) is None
    assert core.key("q", 2.0).startswith("speed 0.33")
    for _ in range(40):
        core.key("q", 2.0)
    assert core.speed == core.max_speed and core.turn == core.max_turn
    with pytest.raises(ValueError):
        KeyboardTeleop(speed=float("nan"))


def test_the_loop_publishes_at_its_rate_and_quits_after_a_zero():
    clock = [0.0]
    keys = {0.0: "i", 1.0: "l", 3.0: "\x03"}
    sent = []

    def read_key(timeout):
        t = clock[0]
        clock[0] = round(t + max(timeout, 0.001), 6)
        due = [k for k in keys if t <= k < clock[0]]
        return keys.pop(due[0]) if due else None

    run(KeyboardTeleop(hold=0.6), read_key, lambda *tw: sent.append((clock[0], tw)),
        lambda: clock[0], rate=20.0, show=lambda line: None)
    forward = [t for t, tw in sent if tw == (0.3, 0.0, 0.0)]
    turning = [t for t, tw in sent if tw == (0.0, 0.0, -0.5)]
    zeros = [t for t, tw in sent if tw == (0.0, 0.0, 0.0)]
    assert 12 <= len(forward) <= 14                        # 0.6 s at 20 Hz
    assert 12 <= len(turning) <= 14
    assert len(zeros) == 3 and sent[-1][1] == (0.0, 0.0, 0.0)   # after each hold, and on quit
    assert sent[-1][0] == pytest.approx(3.0, abs=0.06)


def test_teleop_needs_a_terminal():
    out = subprocess.run([sys.executable, "-c", "import sys; from ballbot_bringup.teleop import main; "
                          "sys.exit(main([]))"], stdin=subprocess.DEVNULL, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "terminal" in out.stderr
    assert main(["--speed", "-1"]) == 2


def test_cmd_vel_goes_out_as_a_twist(ros):
    from geometry_msgs.msg import Twist
    from ballbot_common import qos
    node = ros.node("teleop_under_test")
    pub = node.create_publisher(Twist, "cmd_vel", qos.CONTROL)
    got = []
    ros.node("teleop_listener").create_subscription(Twist, "cmd_vel", got.append, qos.CONTROL)
    ros.wait_for(lambda: pub.get_subscription_count() > 0, 10.0, "subscription")

    def publish(vx, vy, wz):
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = vx, vy, wz
        pub.publish(msg)

    import time
    keys = iter(["U", None, None, "\x03"])
    run(KeyboardTeleop(hold=5.0), lambda timeout: (time.sleep(min(timeout, 0.05)), next(keys, None))[1],
        publish, time.monotonic, rate=20.0, show=lambda line: None)
    ros.wait_for(lambda: len(got) >= 2 and got[-1].linear.x == 0.0, 5.0, "twists, then a zero")
    assert (got[0].linear.x, got[0].linear.y, got[0].angular.z) == (0.3, 0.3, 0.0)
    assert all(m.linear.x == 0.3 for m in got[:-1])
