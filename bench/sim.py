"""Benchmark of the simulated hardware (``./ballbot bench sim``).

Simulated seconds per wall second (real-time factor) for ``ballbot_3d`` and
``ballbot_3d_arms`` at the default 1 kHz physics / 200 Hz control rates:

* ``<model>.sim.no_ros.realtime_factor``: the ``Simulator`` core alone, balancing from
  a 0.01 rad lean under a trivial full-state LQR (on the true state, gains from the
  model's linearization; ball torques to the four currents, arm torques for the arms),
  with all sensors (IMU, encoders, 10 Hz laser on the lab map) computed every control
  period. The run must stay upright (reported in the note). Target for ballbot_3d:
  over 10x real time.
* ``<model>.sim.no_ros.realtime_factor_per_cpu_s``: the same per CPU second of the
  process (the wall-clock figure drops when other jobs share the cores).
* ``<model>.sim.no_ros.physics_only.realtime_factor``: the same without sensors
  (``Simulator.step``), the integrator's own cost.
* ``<model>.sim.ros_lockstep.realtime_factor``: the ``hw_sim`` node in lockstep, with a
  trivial controller node answering every ``ground_truth/state`` message with the same
  LQR as a stamped ``ball_motor_cmd`` (and ``arm_cmd`` for the arms model; both are
  lockstep topics) -- both nodes in one process, one single-threaded executor, DDS on
  localhost, an isolated ROS domain.
The first construction of a model's plant compiles it to C (cached on disk); that
build time is reported once per model (``<model>.sim.build_s``, no target).
"""
from __future__ import annotations

import os
import time

MODELS = ("ballbot_3d", "ballbot_3d_arms")
TARGETS = {"ballbot_3d": 10.0}


def _lqr(model):
    """Gain K (m x 2n) of u = -K x for the model's linearization at upright."""
    import numpy as np
    from scipy.linalg import solve_continuous_are

    A, B = model.linearize(friction=True)
    n = model.n
    q = np.ones(2 * n)
    q[[model.q_names.index("phi_x"), model.q_names.index("phi_y")]] = 100.0
    Q, R = np.diag(q), np.eye(model.m)
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


class _Controller:
    """u = -K x; ball rows to four currents (drive.ball_torques_to_currents), rest arm torques."""

    def __init__(self, model):
        from ballbot_dynamics import drive
        self.K = _lqr(model)
        self.model = model
        self.drive = drive
        self.ball_rows = [int(i) for i in range(model.m) if model.actuated_idx[i] in model.position_idx]
        self.arm_rows = [i for i in range(model.m) if i not in self.ball_rows]

    def __call__(self, x):
        u = -self.K @ x
        currents = self.drive.ball_torques_to_currents(u[self.ball_rows], self.model.params)
        return [float(c) for c in currents], [float(v) for v in u[self.arm_rows]]


def _no_ros(model: str, seconds: float) -> tuple[float, float, float, str]:
    from ballbot_hw_sim.sim_config import sim_config
    from ballbot_hw_sim.simulator import Simulator

    t0 = time.perf_counter()
    sim = Simulator(sim_config({"model": model, "initial.legs_down": False,
                                    "initial.pitch": 0.01}))
    build = time.perf_counter() - t0
    ctrl = _Controller(sim.model)
    arms = ["arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2"]
    periods = int(seconds * sim.control_rate)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(periods):
        currents, arm = ctrl(sim.X[: 2 * sim.model.n])
        sim.set_ball_currents(currents)
        if arm:
            sim.set_arm_torques(arms, arm)
        sim.step_control()
    full = periods / sim.control_rate / (time.perf_counter() - t0)
    full_cpu = periods / sim.control_rate / (time.process_time() - c0)
    note = (f"status {sim.status}, lean {sim.lean_angle():.4f} rad after {seconds:g} s; "
            f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    sim.reset(0.5, 0.5, 0.0, 0.0, 0.0, True)
    ticks = int(seconds * sim.physics_rate)
    t0 = time.perf_counter()
    for _ in range(periods):
        sim.set_ball_currents([0.5, 0.5, -0.5, -0.5])
        for _ in range(sim.substeps):
            sim.step_physics()
    physics = ticks / sim.physics_rate / (time.perf_counter() - t0)
    return full, full_cpu, physics, build, note


def _ros_lockstep(model: str, seconds: float) -> tuple[float, str]:
    from ballbot_bringup.ros_domain import isolate
    isolate()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    import numpy as np
    from ballbot_msgs.msg import ArmCommand, BallbotState, BallMotorCommand

    from ballbot_hw_sim.nodes.hw_sim import HwSimNode

    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        from ballbot_dynamics import load_model
        has_arms = model == "ballbot_3d_arms"
        law = _Controller(load_model(model))
        names = load_model(model).q_names
        ctrl = rclpy.create_node("bench_controller", context=context)
        pub = ctrl.create_publisher(BallMotorCommand, "ball_motor_cmd", 10)
        pub_arm = ctrl.create_publisher(ArmCommand, "arm_cmd", 10) if has_arms else None
        arm_names = ["arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2"]

        def on_state(msg):
            values = {"theta_x": msg.theta_x, "theta_y": msg.theta_y, "phi_x": msg.roll,
                      "phi_y": msg.pitch}
            rates = {"theta_x": msg.theta_x_rate, "theta_y": msg.theta_y_rate,
                     "phi_x": msg.roll_rate, "phi_y": msg.pitch_rate}
            for k, nm in enumerate(arm_names):
                values[nm], rates[nm] = msg.arm_position[k], msg.arm_velocity[k]
            x = np.array([values[nm] for nm in names] + [rates[nm] for nm in names])
            currents, arm = law(x)
            cmd = BallMotorCommand()
            cmd.header.stamp = msg.header.stamp
            cmd.currents = currents
            pub.publish(cmd)
            if pub_arm is not None:
                a = ArmCommand()
                a.header.stamp = msg.header.stamp
                a.joint_names, a.effort = arm_names, arm
                pub_arm.publish(a)

        ctrl.create_subscription(BallbotState, "ground_truth/state", on_state, 10)
        params = {"model": model, "lockstep": True,
                  "lockstep_timeout": 2.0, "initial.legs_down": False, "initial.pitch": 0.01}
        sim = HwSimNode(context=context,
                        parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        executor.add_node(ctrl)
        executor.add_node(sim)
        deadline = time.monotonic() + 20.0
        while sim.sim.control_tick < 10 and time.monotonic() < deadline:   # discovery, start
            executor.spin_once(timeout_sec=0.01)
        k0, t0 = sim.sim.control_tick, time.perf_counter()
        target = k0 + int(seconds * sim.sim.control_rate)
        deadline = time.monotonic() + 30.0 + 10.0 * seconds
        while sim.sim.control_tick < target and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        wall = time.perf_counter() - t0
        done = sim.sim.control_tick - k0
        rtf = done / sim.sim.control_rate / wall
        note = (f"{done} control periods, {sim.counts['lockstep_timeouts']} lockstep timeouts, "
                f"status {sim.sim.status}")
        for node in (sim, ctrl):
            executor.remove_node(node)
            node.destroy_node()
        return rtf, note
    finally:
        executor.shutdown(timeout_sec=1.0)
        context.try_shutdown()


def run(quick: bool = False) -> list[dict]:
    seconds = 2.0 if quick else 20.0
    ros_seconds = 1.0 if quick else 10.0
    records = []
    for model in MODELS:
        full, full_cpu, physics, build, note = _no_ros(model, seconds)
        records += [
            {"metric": f"{model}.sim.no_ros.realtime_factor", "value": full, "unit": "x",
             "target": TARGETS.get(model), "better": "higher", "note": note},
            {"metric": f"{model}.sim.no_ros.realtime_factor_per_cpu_s", "value": full_cpu,
             "unit": "x", "target": None, "better": "higher",
             "note": "simulated s per CPU s of this process (insensitive to other load)"},
            {"metric": f"{model}.sim.no_ros.physics_only.realtime_factor", "value": physics,
             "unit": "x", "target": None, "better": "higher"},
            {"metric": f"{model}.sim.build_s", "value": build, "unit": "s", "target": None,
             "better": "lower", "note": "plant construction incl. native compile unless cached"},
        ]
        rtf, note = _ros_lockstep(model, ros_seconds)
        records.append({"metric": f"{model}.sim.ros_lockstep.realtime_factor", "value": rtf,
                        "unit": "x", "target": None, "better": "higher", "note": note})
    return records


if __name__ == "__main__":
    for r in run(quick="--quick" in os.sys.argv):
        print(f"{r['metric']:55s} {r['value']:10.4g} {r['unit']}  {r.get('note', '')}")
