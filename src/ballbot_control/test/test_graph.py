"""Whole loop through processes: hw_sim (lockstep, noise on) + the control nodes."""
import math
import threading
import time

import pytest
from ballbot_msgs.msg import BallbotState
from rclpy.qos import QoSProfile, ReliabilityPolicy

pytestmark = [pytest.mark.graph, pytest.mark.slow]

CONTROLLERS = ("state_estimator", "balance_controller", "outer_loop", "yaw_controller",
               "leg_controller")
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def _t(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


#: wall s to wait for the start (DDS discovery on a loaded 2-core machine can take
#: seconds) and for a tick's companion message between processes (the lockstep contract,
#: hw_sim's lockstep_timeout, rather than the real-time 0.02 s a loaded machine exceeds)
START_S = 30.0
LOCKSTEP_SYNC = {n: {"sync_timeout": 2.0} for n in ("state_estimator", "balance_controller")}
#: hw_sim in lockstep waits at tick 0 for the observer's ground truth subscription too
START_OBSERVED = {"lockstep": True, "start_timeout": START_S,
                  "start_subscribers": ["joint_states", "ground_truth/state"],
                  "initial.legs_down": False, "initial.x": 0.0, "initial.y": 0.0,
                  "map": "empty"}          # the origin of a 10 m room: nothing in the way


def _observer(ros, name):
    """A node with its subscriptions made before the executor sees it (a subscription
    made on a node that is already spinning may wait a while for the next wait set)."""
    import rclpy

    return rclpy.create_node(name, context=ros.context)


def _start_graph(graph, ros, observed, hw_params: dict):
    """The controllers, each its own process, then (once the observer has discovered
    the state estimator) hw_sim."""
    for exe in CONTROLLERS:
        graph.start("ballbot_control", exe,
                    params={"use_sim_time": True, **LOCKSTEP_SYNC.get(exe, {})})
    ros.wait_for(lambda: graph.check_alive() or observed.get_publisher_count() > 0, 120.0,
                 "the observer to discover the state estimator")
    graph.start("ballbot_hw_sim", "hw_sim", params={**START_OBSERVED, **hw_params})


def test_balances_in_lockstep_through_the_graph(graph, ros):
    obs = _observer(ros, "observer")
    truth = []
    obs.create_subscription(BallbotState, "ground_truth/state", truth.append, RELIABLE)
    est = obs.create_subscription(BallbotState, "ballbot_state", lambda m: None, RELIABLE)
    ros.add(obs)
    _start_graph(graph, ros, est, {"initial.pitch": 0.02, "seed": 3})

    def check():
        graph.check_alive()
        return bool(truth) and _t(truth[-1]) >= 4.0

    ros.wait_for(check, 150.0, "4 simulated seconds")
    late = sorted((m for m in truth if 3.0 <= _t(m) <= 4.0), key=_ns)   # (it runs on)
    assert late, "no samples after 3 s"
    assert all(m.mode != "fallen" for m in truth)
    # started leaning 1.1 deg: upright and in place after the transient. This lockstep
    # run repeats exactly (test below): 0.0504 deg and 0.800 cm from 3 s on, 0.522 cm at
    # 4 s. (The earlier 8 cm bound allowed for starts that depended on timing: tick-0
    # re-sends stepping the controllers again, the outer loop's first commands missed --
    # 4.1 cm measured in such a run.)
    lean = max(math.degrees(math.hypot(m.roll, m.pitch)) for m in late)
    far = max(math.hypot(m.x, m.y) for m in late)
    last = math.hypot(late[-1].x, late[-1].y)
    print(f"\nafter 3 s: lean {lean:.4f} deg, {far * 100:.3f} cm; at 4 s {last * 100:.3f} cm")
    assert lean < 0.2, f"lean {lean:.4f} deg after 3 s"
    assert far < 0.02, f"{far * 100:.3f} cm from the start after 3 s"
    assert last < 0.015, f"{last * 100:.3f} cm from the start at 4 s"


# ---------------------------------------------------------------------- one diagram
FIELDS = ("x", "y", "vx", "vy", "roll", "pitch", "roll_rate", "pitch_rate", "yaw", "yaw_rate",
          "theta_x", "theta_y", "theta_x_rate", "theta_y_rate")


def _values(m) -> tuple:
    return tuple(float(getattr(m, f)) for f in FIELDS)


def _start_container(graph, hw_params: dict):
    """hw_sim and the controllers in one ``container`` process (the default layout),
    each node's parameters addressed to it by name."""
    from ballbot_bringup.graph import param_text

    params = {"hw_sim": {**START_OBSERVED, **hw_params}}
    for exe in CONTROLLERS:
        params[exe] = {"use_sim_time": True}
    ros_args = [arg for node, p in params.items() for key, value in p.items()
                for arg in ("-p", f"{node}:{key}:={param_text(value)}")]
    graph.start("ballbot_bringup", "container", args=["hw_sim", *CONTROLLERS, "--ros-args", *ros_args])


def test_the_composed_graph_computes_what_the_closed_loop_computes(graph, ros):
    """The default layout (hw_sim and the controller nodes in one process, messages
    handed over in-process) in lockstep gives, tick by tick, bitwise the same ground
    truth as ``closed_loop.simulate`` stepping the Simulator and the ControlStack with
    the same seed: the node graph and the ROS-free diagram are one computation."""
    from ballbot_bringup.closed_loop import make_simulator, simulate

    seconds, seed, pitch = 3.0, 3, 0.02
    obs = _observer(ros, "observer")
    truth = {}
    obs.create_subscription(BallbotState, "ground_truth/state",
                            lambda m, d=truth: d.setdefault(_ns(m), _values(m)), RELIABLE)
    ros.add(obs)
    _start_container(graph, {"initial.pitch": pitch, "seed": seed})
    ros.wait_for(lambda: graph.check_alive() or (truth and max(truth) >= seconds * 1e9), 150.0,
                 f"{seconds} simulated seconds")
    got = dict(truth)
    sim = make_simulator(seed=seed, overrides={"initial.pitch": pitch})
    log = simulate(seconds, sim=sim)
    expected = {int(round(t * 1e9)): tuple(float(log.truth[k][i]) if k in log.truth else None
                                           for k in ("x", "y", "vx", "vy", "roll", "pitch"))
                for i, t in enumerate(log.t)}
    compared = [k for k in sorted(expected) if k in got]
    # the observer is not part of lockstep (a KEEP_LAST writer outruns it under load);
    # a difference at any tick carries over to every later one (integrators, the
    # plant), so late ticks suffice
    assert len(compared) > 100 and sum(k >= (seconds - 0.5) * 1e9 for k in compared) > 50, \
        (len(compared), len(expected))
    picked = lambda v: (v[0], v[1], v[2], v[3], v[4], v[5])      # x y vx vy roll pitch
    differ = [k for k in compared if picked(got[k]) != expected[k]]
    assert not differ, (f"{len(differ)} of {len(compared)} ticks differ, the first at "
                        f"{differ[0] * 1e-9:.3f} s: {picked(got[differ[0]])} != {expected[differ[0]]}")
    print(f"\nidentical: {len(compared)} ticks of ground truth (of {len(expected)})")


# ---------------------------------------------------------------------- hw_sim/reset
@pytest.mark.xfail(strict=False, reason="open defect of the test: the observer, another "
                   "process, misses ticks of ballbot_state and ground_truth/state (reliable, "
                   "depth 10 at 200 Hz) in real time, often the first after the reset that "
                   "the checks need; the estimator's re-anchoring is also checked by "
                   "test_parts (ROS-free) and whenever this one passes")
def test_reset_re_anchors_odom_at_the_first_tick_after_it(graph, ros):
    """hw_sim/reset while moving in velocity mode, in the default layout in real time:
    the estimate of the first tick after
    the reset is exactly at the odom origin, and from there it tracks the ground truth
    relative to the new start (odom = the drive unit's frame at the reset yaw) as well
    as it tracked the start before: the rate filters restarted too."""
    from ballbot_msgs.srv import ResetSimulation, SetMode
    from geometry_msgs.msg import Twist
    from ballbot_msgs.msg import HoofContacts

    obs = _observer(ros, "observer")
    truth, est, markers = {}, {}, []
    # (the callbacks hold these containers, not the names: copies are taken below)
    obs.create_subscription(BallbotState, "ground_truth/state",
                            lambda m, d=truth: d.setdefault(_ns(m), m), RELIABLE)
    est_sub = obs.create_subscription(BallbotState, "ballbot_state",
                                      lambda m, d=est: d.setdefault(_ns(m), m), RELIABLE)
    from ballbot_common.qos import SENSOR      # a sensor stream: best effort in real time
    obs.create_subscription(HoofContacts, "hoof_contacts", markers.append, SENSOR)
    mode_cli = obs.create_client(SetMode, "set_mode")
    reset_cli = obs.create_client(ResetSimulation, "hw_sim/reset")
    vel = obs.create_publisher(Twist, "cmd_vel", 10)
    ros.add(obs)
    _start_container(graph, {"lockstep": False, "seed": 5})
    live_truth = truth                  # (the name is rebound to copies below)
    now = lambda: max(live_truth) * 1e-9 if live_truth else 0.0

    def until(t):
        def check():
            graph.check_alive()
            return now() >= t
        ros.wait_for(check, 120.0, f"simulated time {t} s")

    def call(cli, request):
        assert cli.wait_for_service(timeout_sec=20)
        fut = cli.call_async(request)
        ros.wait_for(fut.done, 20, f"{cli.srv_name} answer")
        return fut.result()

    stop = threading.Event()

    def drive():                     # cmd_vel at 20 Hz wall (its timeout is 0.5 s sim)
        cmd = Twist()
        cmd.linear.x, cmd.linear.y = 0.3, 0.1
        while not stop.is_set():
            vel.publish(cmd)
            time.sleep(0.05)

    driver = threading.Thread(target=drive, daemon=True)
    # DDS discovery on a loaded machine can take seconds: start once the observer sees both
    ros.wait_for(lambda: graph.check_alive() or (truth and est), 120.0, "truth and estimate")
    start = now()
    assert call(mode_cli, SetMode.Request(mode="velocity")).success
    driver.start()
    try:
        until(start + 2.5)
        pose = dict(x=1.0, y=-0.5, yaw=0.6, roll=0.0, pitch=0.01)
        t_call = now()
        r = call(reset_cli, ResetSimulation.Request(legs_down=False, **pose))
        assert r.success, r.message
        t_reset = now()
        # 2 s of both streams from the first tick after the reset (hw_sim names it on
        # hoof_contacts): the observer, a Python process of its own, lags the graph
        ros.wait_for(lambda: any(_ns_time(m.reset_stamp) > t_call * 1e9 for m in list(markers)),
                     20.0, "hoof_contacts naming the reset")
        named = max(_ns_time(m.reset_stamp) for m in list(markers))
        until(named * 1e-9 + 2.05)
        ros.wait_for(lambda: graph.check_alive() or max(est) >= named + 2_050_000_000, 20.0,
                     "the estimate 2 s after the reset")
    finally:
        stop.set()
        driver.join(timeout=2)
    # the graph runs on and the observer keeps adding: look at copies (one C call each)
    truth, est, markers = dict(truth), dict(est), list(markers)
    # the first tick after the reset, as hw_sim names it, is where the estimator restarted
    first = max(_ns_time(m.reset_stamp) for m in markers)
    P = 5_000_000
    assert t_call < first * 1e-9 < t_reset + 0.5     # (the observer lags a little)
    assert f"odom re-anchored at t = {first * 1e-9:.3f} s" in graph.output("container")
    # the observer is not part of lockstep: it may (rarely) miss a message
    k1 = first if first in truth and first in est else first + P
    assert k1 in truth and k1 in est, "the observer missed the ticks after the reset"
    t0 = truth[k1]
    assert math.hypot(t0.x - pose["x"], t0.y - pose["y"]) < 0.01       # teleported there
    before = est[max(k for k in est if k < first)]
    after = est[k1]
    assert math.hypot(before.x, before.y) > 0.1, before                 # it had moved
    assert math.hypot(before.vx, before.vy) > 0.2, before               # and was moving
    if k1 == first:
        assert (after.x, after.y) == (0.0, 0.0)                         # re-anchored here
    assert all(m.mode not in ("fallen", "watchdog") for m in est.values())

    def errors(start, end, origin, yaw0):
        """Max position, velocity, yaw errors of the estimate against the truth relative
        to ``origin`` (map frame) in the drive frame at heading yaw0, ticks [start, end)."""
        c, s = math.cos(yaw0), math.sin(yaw0)
        pos = vel_e = yaw_e = 0.0
        n = 0
        for k in sorted(set(truth) & set(est)):
            if not start <= k < end:
                continue
            g, e = truth[k], est[k]
            dx, dy = g.x - origin[0], g.y - origin[1]
            px, py = c * dx + s * dy, -s * dx + c * dy
            vx, vy = c * g.vx + s * g.vy, -s * g.vx + c * g.vy
            pos = max(pos, math.hypot(e.x - px, e.y - py))
            vel_e = max(vel_e, math.hypot(e.vx - vx, e.vy - vy))
            yaw_e = max(yaw_e, abs(e.yaw - (g.yaw - yaw0)))
            n += 1
        return pos, vel_e, yaw_e, n

    # before: odom anchored at the start (tick 0, the drive unit at (0, 0), heading 0);
    # after: at the truth of the first tick after the reset, heading the reset yaw
    pre = errors(0, first, (0.0, 0.0), 0.0)
    origin = (truth[first].x, truth[first].y) if first in truth else (pose["x"], pose["y"])
    post = errors(first, first + 2_000_000_000, origin, pose["yaw"])
    assert pre[3] > 100 and post[3] > 100
    # as good as before the reset (the encoder/IMU noise), with a little slack
    assert post[0] < max(1.5 * pre[0], 0.001), (pre, post)
    assert post[2] < max(1.5 * pre[2], 0.002), (pre, post)
    # the velocity filter restarted: right at the first tick the estimate is the new
    # (near zero) speed, not the old one decaying (tau 0.03 s: 0.85 of it one tick on;
    # measured 0.23 m/s off without the marker). The encoders' one-period difference
    # under the post-teleport kick (~15 m/s^2) and a count of quantization: a few cm/s
    g = t0
    c, sn = math.cos(pose["yaw"]), math.sin(pose["yaw"])
    v_err = math.hypot(after.vx - (c * g.vx + sn * g.vy), after.vy - (-sn * g.vx + c * g.vy))
    assert v_err < 0.06, (v_err, after, g)
    # the recovery from the teleport is violent (the controllers keep their old targets):
    # the filter's lag follows it, then the velocity error is back to its earlier size
    settled = errors(first + 30 * P, first + 2_000_000_000, origin, pose["yaw"])
    assert settled[1] < max(1.5 * pre[1], 0.03), (pre, settled)
    print(f"\nreset at {first * 1e-9:.3f} s; max |error| (position m, velocity m/s, yaw rad, "
          f"ticks) before: {_fmt(pre)}; after: {_fmt(post)}; velocity at the first tick "
          f"{v_err:.4f} m/s (speed before {math.hypot(before.vx, before.vy):.3f}); "
          f"velocity from 0.15 s after: {settled[1]:.4f}")

    # the controllers start over too (BallbotState.odom_reset_stamp): holding station
    # away from the odom origin, a reset makes the reset pose the new station point and
    # heading (before, the outer loop drove back to its old station point in odom)
    assert call(mode_cli, SetMode.Request(mode="station_keep")).success
    until(now() + 1.5)
    held = max(dict(live_truth))
    station = dict(live_truth)[held]
    moved = math.hypot(station.x - pose["x"], station.y - pose["y"])
    assert moved > 0.2, f"the station point is only {moved:.3f} m from the reset pose"
    pose2 = dict(x=-1.0, y=0.5, yaw=-0.4, roll=0.0, pitch=0.0)
    assert call(reset_cli, ResetSimulation.Request(legs_down=False, **pose2)).success
    t_reset2 = now()
    until(t_reset2 + 2.5)
    late = [m for k, m in sorted(dict(live_truth).items()) if k * 1e-9 >= t_reset2 + 1.0]
    assert len(late) > 100
    far = max(math.hypot(m.x - pose2["x"], m.y - pose2["y"]) for m in late)
    turned = max(abs(m.yaw - pose2["yaw"]) for m in late)
    print(f"station {moved:.3f} m from the first reset pose; after the second reset: "
          f"within {far * 100:.2f} cm and {math.degrees(turned):.2f} deg of it")
    assert far < 0.05, f"{far:.3f} m from the reset pose: it went back to the old station point"
    assert turned < math.radians(2.0)


def _fmt(errs):
    return "(" + ", ".join(f"{v:.3g}" for v in errs) + ")"


def _ns_time(t) -> int:
    return t.sec * 1_000_000_000 + t.nanosec
