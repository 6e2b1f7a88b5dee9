"""``./ballbot teleop``: keyboard teleoperation on ``cmd_vel``, with teleop_twist_keyboard's
keys (a ROS user's fingers know them).

``KeyboardTeleop`` (ROS-free) turns key presses into the twist to publish: linear x, y
(m/s) in the body's heading frame and angular z (rad/s), the conventions of
teleop_twist_keyboard / teleop_twist_joy. A terminal repeats a held key only after a
delay (typically 0.25 to 0.66 s), longer than the stack's cmd_vel timeout, so the twist
of the last movement key is repeated at ``rate`` for ``hold`` s after it; then one zero
twist goes out and publishing stops (the robot stops, and after the timeout keeps station
again). ``k`` or space stops at once. ``run`` is the loop with its clock, key source and
publisher given (the tests drive it without a terminal); ``main`` runs it on the
terminal with an rclpy publisher, and prints the robot's mode as it changes.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass

__all__ = ["KeyboardTeleop", "MOVE_BINDINGS", "SPEED_BINDINGS", "run", "main", "HELP"]

#: key -> (x, y, yaw) directions; shift for sideways (the holonomic ballbot)
MOVE_BINDINGS = {
    "i": (1, 0, 0), "o": (1, 0, -1), "j": (0, 0, 1), "l": (0, 0, -1), "u": (1, 0, 1),
    ",": (-1, 0, 0), ".": (-1, 0, 1), "m": (-1, 0, -1),
    "I": (1, 0, 0), "O": (1, -1, 0), "J": (0, 1, 0), "L": (0, -1, 0), "U": (1, 1, 0),
    "<": (-1, 0, 0), ">": (-1, -1, 0), "M": (-1, 1, 0),
}
#: key -> (speed factor, turn factor)
SPEED_BINDINGS = {"q": (1.1, 1.1), "z": (0.9, 0.9), "w": (1.1, 1.0), "x": (0.9, 1.0),
                  "e": (1.0, 1.1), "c": (1.0, 0.9)}
STOP_KEYS = ("k", " ")
QUIT_KEYS = ("\x03", "\x04")                      # Ctrl-C, Ctrl-D

HELP = """Driving the ballbot on cmd_vel (linear x, y in the heading frame, angular z):
   u    i    o          shift: U    I    O   (sideways)
   j    k    l                 J    K    L
   m    ,    .                 M    <    >
k or space: stop; q/z: speed and turn +-10 %; w/x: speed; e/c: turn; Ctrl-C: quit.
A cmd_vel while balancing or keeping station starts teleoperation; when the keys stop
the robot stops and keeps station again."""


@dataclass
class KeyboardTeleop:
    speed: float = 0.3            # m/s per unit key direction
    turn: float = 0.5             # rad/s
    hold: float = 0.6             # s a key's twist is repeated
    max_speed: float = 1.0        # m/s
    max_turn: float = 1.0         # rad/s

    def __post_init__(self):
        for name in ("speed", "turn", "hold", "max_speed", "max_turn"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"teleop {name} must be > 0, got {value!r}")
        self.speed, self.turn = min(self.speed, self.max_speed), min(self.turn, self.max_turn)
        self.direction = (0, 0, 0)
        self.pressed_at: float | None = None      # s, the last movement key
        self.zero_due = False
        self.quit = False

    def key(self, ch: str, t: float) -> str | None:
        """Take a key pressed at ``t`` (s); returns a line to show (speeds), or None."""
        if ch in QUIT_KEYS:
            self.quit = True
            self.zero_due = True
            self.pressed_at = None
            return "quit"
        if ch in MOVE_BINDINGS:
            self.direction = MOVE_BINDINGS[ch]
            self.pressed_at = t
            return None
        if ch in SPEED_BINDINGS:
            fs, ft = SPEED_BINDINGS[ch]
            self.speed = min(self.speed * fs, self.max_speed)
            self.turn = min(self.turn * ft, self.max_turn)
            return f"speed {self.speed:.2f} m/s, turn {self.turn:.2f} rad/s"
        if ch in STOP_KEYS:
            self.stop()
        return None

    def stop(self) -> None:
        self.direction = (0, 0, 0)
        self.pressed_at = None
        self.zero_due = True

    def twist(self, t: float) -> tuple[float, float, float] | None:
        """The twist (vx, vy m/s, wz rad/s) to publish at ``t``, or None (nothing)."""
        if self.pressed_at is not None and t - self.pressed_at <= self.hold:
            x, y, th = self.direction
            if (x, y, th) != (0, 0, 0):
                self.zero_due = True
                return (x * self.speed, y * self.speed, th * self.turn)
        if self.pressed_at is not None:
            self.pressed_at = None                 # the hold is over: one zero, then quiet
        if self.zero_due:
            self.zero_due = False
            return (0.0, 0.0, 0.0)
        return None


def run(core: KeyboardTeleop, read_key, publish, now, rate: float = 20.0, show=print,
        until=None) -> None:
    """The loop: ``read_key(timeout)`` returns a key or None after at most ``timeout`` s,
    ``publish(vx, vy, wz)`` sends a twist, ``now()`` is the time (s); it ends on Ctrl-C
    (after the zero twist) or when ``until()`` says so."""
    period = 1.0 / rate
    next_at = now()
    while True:
        ch = read_key(max(0.0, next_at - now()))
        if ch is not None:
            line = core.key(ch, now())
            if line and line != "quit":
                show(line)
        t = now()
        if t >= next_at or core.quit:
            tw = core.twist(t)
            if tw is not None:
                publish(*tw)
            next_at = t + period
        if core.quit and not core.zero_due or (until is not None and until()):
            return


def _terminal_keys():
    """A key reader on the terminal in cbreak mode, and the function restoring it."""
    import select
    import termios
    import tty
    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    tty.setcbreak(fd)

    def read_key(timeout: float):
        ready, _, _ = select.select([sys.stdin], [], [], timeout)
        return sys.stdin.read(1) if ready else None

    return read_key, lambda: termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="ballbot teleop", description="Keyboard teleoperation on cmd_vel (in a terminal), "
        "with teleop_twist_keyboard's keys.", epilog=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--speed", type=float, default=0.3, help="m/s (default 0.3)")
    parser.add_argument("--turn", type=float, default=0.5, help="rad/s (default 0.5)")
    parser.add_argument("--rate", type=float, default=20.0, help="Hz of cmd_vel while a key is held")
    parser.add_argument("--hold", type=float, default=0.6,
                        help="s a key keeps driving (longer than the terminal's key repeat delay)")
    parser.add_argument("--topic", default="cmd_vel")
    args = parser.parse_args(argv)
    try:
        core = KeyboardTeleop(args.speed, args.turn, args.hold)
        if not (math.isfinite(args.rate) and args.rate > 0):
            raise ValueError(f"rate must be > 0, got {args.rate}")
    except ValueError as exc:
        print(f"ballbot teleop: {exc}", file=sys.stderr)
        return 2
    if not sys.stdin.isatty():
        print("ballbot teleop: needs a terminal (reads the keyboard); for scripts publish "
              "geometry_msgs/Twist on cmd_vel", file=sys.stderr)
        return 2
    import rclpy
    from geometry_msgs.msg import Twist
    from std_msgs.msg import String

    from ballbot_common import qos
    rclpy.init()
    node = rclpy.create_node("ballbot_teleop")
    pub = node.create_publisher(Twist, args.topic, qos.CONTROL)
    node.create_subscription(String, "mode", lambda m: print(f"\rmode: {m.data}"), qos.LATCHED)

    def publish(vx, vy, wz):
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = float(vx), float(vy), float(wz)
        pub.publish(msg)

    def read_key(timeout):
        rclpy.spin_once(node, timeout_sec=0.0)
        return read(timeout)

    print(HELP)
    read, restore = _terminal_keys()
    try:
        run(core, read_key, publish, time.monotonic, args.rate)
    except KeyboardInterrupt:
        publish(0.0, 0.0, 0.0)
    finally:
        restore()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
