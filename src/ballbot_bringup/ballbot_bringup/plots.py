"""``./ballbot plot BAG -o DIR``: PNG figures of a recorded run (matplotlib, Agg).

Figures (each made from whatever subset of topics the bag has; a figure notes the
topics it wanted and did not find):

* ``xy_track.png``      ball track over the map (OccupancyGrid background, obstacles
  black): ground truth (map frame), the estimate (``odom``, aligned to the map at the
  first common instant when ground truth exists), the planned ``plan`` and
  ``reference_trajectory``, the cells the navigator's laser grid saw as obstacles
  (``policy_markers``), the goal, start and end markers.
* ``body_angles.png``   roll and pitch in degrees: estimated (``ballbot_state``) vs
  desired (``body_angle_cmd``).
* ``velocity.png``      ball velocity x, y and speed: estimate, ground truth, ``cmd_vel``.
* ``motor_currents.png`` the four roller currents of ``ball_motor_cmd`` in A.

On every time axis mode changes (``mode`` topic, else ``ballbot_state.mode``) are
labelled vertical lines and disturbances (a ``*disturbance*`` topic or ``diagnostics``
entries that mention a disturbance/push) are shaded. Time is simulation time when the
bag has ``clock`` (receive times mapped through it), else seconds since the bag start.
Reading uses ``bagio`` only (no ROS needed).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bagio import BagError, BagReader

FIGURES = ("xy_track.png", "body_angles.png", "velocity.png", "motor_currents.png")
MOTOR_NAMES = ("x_pos", "x_neg", "y_pos", "y_neg")


# ------------------------------------------------------------------ loading
@dataclass
class BagData:
    path: Path
    start_ns: int
    topics: dict[str, str]                          # bag topic -> type
    series: dict[str, list[tuple[int, Any]]] = field(default_factory=dict)
    clock_recv: np.ndarray | None = None
    clock_val: np.ndarray | None = None

    def find(self, name: str) -> str | None:
        """The bag topic for a relative name: exact '/name', else a unique '.../name'."""
        exact = "/" + name.strip("/")
        if exact in self.topics:
            return exact
        hits = [t for t in self.topics if t.endswith(exact)]
        return hits[0] if len(hits) == 1 else None

    def get(self, name: str) -> list[tuple[int, Any]]:
        topic = self.find(name)
        return self.series.get(topic, []) if topic else []

    def seconds(self, t_ns) -> np.ndarray:
        t = np.asarray(t_ns, dtype=np.int64)
        if self.clock_recv is not None:
            return np.interp(t.astype(np.float64), self.clock_recv, self.clock_val)
        return (t - self.start_ns) / 1e9

    @property
    def time_label(self) -> str:
        return "sim time [s]" if self.clock_recv is not None else "time since bag start [s]"


WANTED = ("map", "ground_truth/odom", "odom", "ballbot_state", "body_angle_cmd", "plan",
          "reference_trajectory", "ball_motor_cmd", "mode", "cmd_vel", "goal_pose",
          "diagnostics", "clock", "policy_markers")


def load(bag: str | Path) -> BagData:
    with BagReader(bag) as reader:
        info = reader.info()
        data = BagData(Path(bag), info.start_ns, reader.topic_types())
        topics = [t for t in (data.find(n) for n in WANTED) if t]
        topics += [t for t in data.topics if "disturbance" in t and t not in topics]
        for topic, t, msg in reader.messages(topics):
            data.series.setdefault(topic, []).append((t, msg))
    clock = data.series.pop(data.find("clock"), None) if data.find("clock") else None
    if clock and len(clock) >= 2:
        recv = np.array([t for t, _ in clock], dtype=np.float64)
        val = np.array([m.clock.sec + m.clock.nanosec * 1e-9 for _, m in clock])
        order = np.argsort(recv, kind="stable")
        data.clock_recv, data.clock_val = recv[order], val[order]
    return data


# ------------------------------------------------------------------- events
def mode_changes(data: BagData) -> list[tuple[float, str]]:
    series = data.get("mode")
    if series:
        samples = [(t, m.data) for t, m in series]
    else:
        samples = [(t, m.mode) for t, m in data.get("ballbot_state")]
    out, last = [], None
    for t, mode in samples:
        if mode != last:
            out.append((float(data.seconds([t])[0]), mode or "?"))
            last = mode
    return out


def _force_of(msg) -> tuple[float, float] | None:
    for path in (("wrench", "force"), ("force",), ("vector",)):
        obj = msg
        for attr in path:
            obj = getattr(obj, attr, None)
            if obj is None:
                break
        if obj is not None and hasattr(obj, "x"):
            return float(obj.x), float(obj.y)
    return None


def disturbances(data: BagData) -> list[tuple[float, float, str]]:
    """(start s, end s, label) intervals of applied disturbances."""
    out: list[tuple[float, float, str]] = []
    for topic in [t for t in data.series if "disturbance" in t]:
        series = data.series[topic]
        active = None
        for t, msg in series:
            ts = float(data.seconds([t])[0])
            if hasattr(msg, "force_x"):  # ApplyDisturbance-like record
                dur = float(getattr(msg, "duration", 0.0)) or 0.1
                out.append((ts, ts + dur, f"push ({msg.force_x:.0f}, {msg.force_y:.0f}) N"))
                continue
            f = _force_of(msg)
            if f is None:
                continue
            on = math.hypot(*f) > 1e-9
            if on and active is None:
                active = (ts, f)
            elif not on and active is not None:
                out.append((active[0], ts, f"push ({active[1][0]:.0f}, {active[1][1]:.0f}) N"))
                active = None
        if active is not None and series:
            out.append((active[0], float(data.seconds([series[-1][0]])[0]),
                        f"push ({active[1][0]:.0f}, {active[1][1]:.0f}) N"))
    for t, msg in data.get("diagnostics"):
        for status in msg.status:
            text = f"{status.name} {status.message}".lower()
            if "disturb" not in text and "push" not in text:
                continue
            values = {kv.key: kv.value for kv in status.values}
            try:
                dur = float(values.get("duration", 0.1))
                label = (f"push ({float(values['force_x']):.0f}, "
                         f"{float(values['force_y']):.0f}) N")
            except (KeyError, ValueError):
                dur, label = 0.1, status.message or "disturbance"
            ts = float(data.seconds([t])[0])
            out.append((ts, ts + dur, label))
    # the same push reported twice (topic and diagnostics) is shown once
    out.sort()
    merged: list[tuple[float, float, str]] = []
    for iv in out:
        if merged and abs(iv[0] - merged[-1][0]) < 0.05:
            continue
        merged.append(iv)
    return merged


def mark_events(axes, modes, pushes, label_axis=None) -> None:
    for ax in axes:
        for t0, t1, _ in pushes:
            ax.axvspan(t0, t1, color="tab:orange", alpha=0.25, lw=0)
        for t, _ in modes:
            ax.axvline(t, color="0.35", ls="--", lw=0.8)
    ax = label_axis if label_axis is not None else axes[0]
    trans = ax.get_xaxis_transform()
    for t, mode in modes:
        ax.text(t, 1.01, mode, transform=trans, rotation=30, fontsize=8, ha="left",
                va="bottom", color="0.2")
    for t0, t1, label in pushes:
        ax.text(0.5 * (t0 + t1), 0.97, label, transform=trans, fontsize=7, ha="center",
                va="top", color="tab:orange")


def _missing_note(fig, data: BagData, names) -> list[str]:
    missing = [n for n in names if not data.get(n)]
    if missing:
        fig.text(0.01, 0.005, "not in bag (or empty): " + ", ".join("/" + n for n in missing),
                 fontsize=8, color="tab:red", ha="left", va="bottom")
    return missing


def _no_data(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


# -------------------------------------------------------------------- geometry
def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _pose_track(series) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = np.array([s[0] for s in series], dtype=np.int64)
    x = np.array([m.pose.pose.position.x for _, m in series])
    y = np.array([m.pose.pose.position.y for _, m in series])
    yaw = np.array([_yaw(m.pose.pose.orientation) for _, m in series])
    return t, x, y, yaw


def _odom_to_map(gt, od):
    """(c, s, tx, ty) of map_T_odom from the first ground-truth/estimate pair."""
    if not gt or not od:
        return None
    tg, xg, yg, wg = _pose_track(gt)
    to, xo, yo, wo = _pose_track(od)
    i = int(np.argmin(np.abs(tg - to[0])))  # the ground truth nearest the first estimate
    dyaw = wg[i] - wo[0]
    c, s = math.cos(dyaw), math.sin(dyaw)
    tx = xg[i] - (c * xo[0] - s * yo[0])
    ty = yg[i] - (s * xo[0] + c * yo[0])
    return c, s, tx, ty


def _apply(T, x, y):
    c, s, tx, ty = T
    return c * x - s * y + tx, s * x + c * y + ty


# --------------------------------------------------------------------- figures
def plot_xy(data: BagData, out: Path, plt) -> Path:
    fig, ax = plt.subplots(figsize=(8, 7))
    bounds: list[tuple[float, float]] = []
    grid = data.get("map")
    g = grid[-1][1] if grid else None
    if g is not None and not (g.info.resolution > 0 and g.info.width * g.info.height > 0
                              and len(g.data) == g.info.width * g.info.height):
        fig.text(0.99, 0.005, "map ignored: empty or inconsistent OccupancyGrid", fontsize=8,
                 color="tab:red", ha="right", va="bottom")
        g = None
    if g is not None:
        w, h, res = g.info.width, g.info.height, g.info.resolution
        ox, oy = g.info.origin.position.x, g.info.origin.position.y
        cells = np.asarray(g.data, dtype=np.int16).reshape(h, w)
        img = np.full((h, w), 1.0)
        img[cells < 0] = 0.8
        img[cells >= 50] = 0.0
        img[(cells > 0) & (cells < 50)] = 0.6
        ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", interpolation="nearest",
                  extent=(ox, ox + w * res, oy, oy + h * res), zorder=0)
        map_extent = (ox, ox + w * res, oy, oy + h * res)
        ax.plot([], [], "s", color="black", label="obstacles (map)")
    else:
        map_extent = None
    gt, od = data.get("ground_truth/odom"), data.get("odom")
    T = _odom_to_map(gt, od)
    main_track = None
    if gt:
        _, x, y, _ = _pose_track(gt)
        ax.plot(x, y, color="tab:blue", lw=1.8, label="ground truth (map)", zorder=3)
        main_track = (x, y)
    est = od or []
    if est:
        _, x, y, _ = _pose_track(est)
        if T is not None:
            x, y = _apply(T, x, y)
            label = "estimate /odom (aligned to map at start)"
        else:
            label = "estimate /odom (odom frame)"
        ax.plot(x, y, color="tab:green", lw=1.2, ls="-", alpha=0.9, label=label, zorder=4)
        main_track = main_track or (x, y)
    elif data.get("ballbot_state"):
        st = data.get("ballbot_state")
        x = np.array([m.x for _, m in st])
        y = np.array([m.y for _, m in st])
        ax.plot(x, y, color="tab:green", lw=1.2, label="estimate /ballbot_state (odom frame)")
        main_track = main_track or (x, y)
    plans = data.get("plan")
    for i, (_, path) in enumerate(plans):
        px = np.array([p.pose.position.x for p in path.poses])
        py = np.array([p.pose.position.y for p in path.poses])
        last = i == len(plans) - 1
        ax.plot(px, py, color="tab:purple", lw=1.5 if last else 0.8, ls="--",
                alpha=1.0 if last else 0.3, label="plan (latest)" if last else None, zorder=2)
        if len(px):
            bounds += [(px.min(), py.min()), (px.max(), py.max())]
    refs = data.get("reference_trajectory")
    for i, (_, ref) in enumerate(refs):
        if not ref.points:
            continue
        rx = np.array([p.position[0] for p in ref.points])
        ry = np.array([p.position[1] for p in ref.points])
        if ref.header.frame_id == "odom" and T is not None:
            rx, ry = _apply(T, rx, ry)
        last = i == len(refs) - 1
        ax.plot(rx, ry, color="tab:red", lw=1.3 if last else 0.7, ls=":",
                alpha=1.0 if last else 0.35,
                label="reference_trajectory (latest)" if last else None, zorder=2)
        bounds += [(rx.min(), ry.min()), (rx.max(), ry.max())]
    seen = laser_obstacles(data)
    if len(seen):
        ax.scatter(seen[:, 0], seen[:, 1], s=14, marker="s", color="tab:red", alpha=0.6,
                   zorder=5, label="obstacles the laser saw (navigator)")
        bounds += [tuple(seen.min(axis=0)), tuple(seen.max(axis=0))]
    for i, (_, goal) in enumerate(data.get("goal_pose")):
        ax.plot(goal.pose.position.x, goal.pose.position.y, "*", color="gold", ms=16,
                mec="black", zorder=6, label="goal" if i == 0 else None)
        bounds.append((goal.pose.position.x, goal.pose.position.y))
    if main_track is not None and len(main_track[0]):
        x, y = main_track
        ax.plot(x[0], y[0], "o", color="tab:green", mec="black", ms=9, zorder=7, label="start")
        ax.plot(x[-1], y[-1], "X", color="tab:red", mec="black", ms=10, zorder=7, label="end")
        bounds += [(x.min(), y.min()), (x.max(), y.max())]
    if bounds:
        b = np.array(bounds)
        lo, hi = b.min(axis=0) - 1.0, b.max(axis=0) + 1.0
        if map_extent is not None:
            lo = np.maximum(lo, [map_extent[0], map_extent[2]])
            hi = np.minimum(hi, [map_extent[1], map_extent[3]])
        if np.all(hi > lo):
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
    else:
        _no_data(ax, "no track, plan or reference in the bag")
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m] (map frame)")
    ax.set_ylabel("y [m] (map frame)")
    ax.set_title("Ball XY track")
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8, framealpha=0.85)
    _missing_note(fig, data, ["map", "ground_truth/odom", "odom", "plan",
                              "reference_trajectory"])
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    path = out / "xy_track.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def laser_obstacles(data: BagData) -> np.ndarray:
    """(K, 2) map-frame centres of every cell the navigator's laser grid marked as an
    obstacle during the run (its ``laser_obstacles`` markers, all messages)."""
    pts = {(round(p.x, 3), round(p.y, 3)) for _, arr in data.get("policy_markers")
           for m in arr.markers if m.ns == "laser_obstacles" for p in m.points}
    return np.array(sorted(pts), dtype=float).reshape(-1, 2)


def _time_fig(plt, rows: int, title: str):
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.6 * rows + 0.8), sharex=True)
    axes = np.atleast_1d(axes)
    fig.suptitle(title)
    return fig, list(axes)


def _finish_time_fig(fig, axes, data, modes, pushes, out: Path, name: str, wanted, plt) -> Path:
    mark_events(axes, modes, pushes)
    axes[-1].set_xlabel(data.time_label)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    _missing_note(fig, data, wanted)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    path = out / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_body_angles(data, out, plt, modes, pushes) -> Path:
    fig, axes = _time_fig(plt, 2, "Body lean: desired vs estimated")
    st, cmd = data.get("ballbot_state"), data.get("body_angle_cmd")
    for ax, name in zip(axes, ("roll", "pitch")):
        if st:
            ax.plot(data.seconds([t for t, _ in st]), np.degrees([getattr(m, name) for _, m in st]),
                    color="tab:blue", lw=1.2, label=f"{name} estimated (ballbot_state)")
        if cmd:
            ax.plot(data.seconds([t for t, _ in cmd]),
                    np.degrees([getattr(m, name) for _, m in cmd]), color="tab:red", lw=1.0,
                    ls="--", label=f"{name} desired (body_angle_cmd)")
        if not st and not cmd:
            _no_data(ax, "no ballbot_state / body_angle_cmd")
        ax.set_ylabel(f"{name} [deg]")
    return _finish_time_fig(fig, axes, data, modes, pushes, out, "body_angles.png",
                            ["ballbot_state", "body_angle_cmd"], plt)


def plot_velocity(data, out, plt, modes, pushes) -> Path:
    fig, axes = _time_fig(plt, 3, "Ball velocity")
    st, gt, cv = data.get("ballbot_state"), data.get("ground_truth/odom"), data.get("cmd_vel")
    if st:
        t = data.seconds([t for t, _ in st])
        vx, vy = np.array([m.vx for _, m in st]), np.array([m.vy for _, m in st])
        axes[0].plot(t, vx, color="tab:blue", lw=1.2, label="estimate (odom frame)")
        axes[1].plot(t, vy, color="tab:blue", lw=1.2, label="estimate (odom frame)")
        axes[2].plot(t, np.hypot(vx, vy), color="tab:blue", lw=1.2, label="estimate")
    if gt:
        t = data.seconds([t for t, _ in gt])
        _, _, _, yaw = _pose_track(gt)
        bx = np.array([m.twist.twist.linear.x for _, m in gt])
        by = np.array([m.twist.twist.linear.y for _, m in gt])
        # REP-105: Odometry twist is in the child frame; rotate into the map frame
        vx, vy = np.cos(yaw) * bx - np.sin(yaw) * by, np.sin(yaw) * bx + np.cos(yaw) * by
        axes[0].plot(t, vx, color="black", lw=0.9, alpha=0.7, label="ground truth (map frame)")
        axes[1].plot(t, vy, color="black", lw=0.9, alpha=0.7, label="ground truth (map frame)")
        axes[2].plot(t, np.hypot(vx, vy), color="black", lw=0.9, alpha=0.7,
                     label="ground truth")
    if cv:
        t = data.seconds([t for t, _ in cv])
        axes[0].step(t, [m.linear.x for _, m in cv], where="post", color="tab:red", ls="--",
                     lw=1.0, label="cmd_vel (odom frame)")
        axes[1].step(t, [m.linear.y for _, m in cv], where="post", color="tab:red", ls="--",
                     lw=1.0, label="cmd_vel (odom frame)")
    if not (st or gt or cv):
        _no_data(axes[0], "no ballbot_state / ground_truth/odom / cmd_vel")
    for ax, lab in zip(axes, ("v_x [m/s]", "v_y [m/s]", "speed [m/s]")):
        ax.set_ylabel(lab)
    return _finish_time_fig(fig, axes, data, modes, pushes, out, "velocity.png",
                            ["ballbot_state", "ground_truth/odom", "cmd_vel"], plt)


def plot_currents(data, out, plt, modes, pushes) -> Path:
    fig, axes = _time_fig(plt, 2, "Ball drive motor currents (ball_motor_cmd)")
    cmd = data.get("ball_motor_cmd")
    if cmd:
        t = data.seconds([t for t, _ in cmd])
        cur = np.array([np.asarray(m.currents, dtype=float) for _, m in cmd])
        for i, (name, color) in enumerate(zip(MOTOR_NAMES, ("tab:blue", "tab:cyan",
                                                            "tab:red", "tab:orange"))):
            axes[i // 2].plot(t, cur[:, i], color=color, lw=1.0, label=name)
    else:
        _no_data(axes[0], "no ball_motor_cmd")
    axes[0].set_ylabel("x rollers [A]")
    axes[1].set_ylabel("y rollers [A]")
    return _finish_time_fig(fig, axes, data, modes, pushes, out, "motor_currents.png",
                            ["ball_motor_cmd"], plt)


def log_data(log) -> BagData:
    """A closed-loop run (``closed_loop.Log``) as the messages a bag of the same run
    would hold (ground truth, estimate, lean command, currents, mode, the push), so every
    figure draws it as it draws a bag."""
    from ballbot_msgs.msg import BallbotState, BallMotorCommand, BodyAngleCommand
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String

    data = BagData(Path("closed_loop"), 0, {})
    ns = [int(round(t * 1e9)) for t in log.t]

    def put(topic, kind, msgs):
        data.topics["/" + topic] = kind
        data.series["/" + topic] = list(zip(ns, msgs))

    def odom(i, key, src):
        o = Odometry()
        o.pose.pose.position.x, o.pose.pose.position.y = float(src["x"][i]), float(src["y"][i])
        yaw = float(src[key][i])
        o.pose.pose.orientation.z, o.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        c, sn = math.cos(yaw), math.sin(yaw)
        vx, vy = float(src["vx"][i]), float(src["vy"][i])
        o.twist.twist.linear.x, o.twist.twist.linear.y = c * vx + sn * vy, -sn * vx + c * vy
        return o

    def state(i):
        m = BallbotState()
        e = log.estimate
        m.x, m.y, m.vx, m.vy = (float(e[k][i]) for k in ("x", "y", "vx", "vy"))
        m.roll, m.pitch, m.yaw = float(e["roll"][i]), float(e["pitch"][i]), float(e["yaw"][i])
        m.mode = log.mode[i]
        return m

    idx = range(len(ns))
    put("ground_truth/odom", "nav_msgs/msg/Odometry", [odom(i, "heading", log.truth) for i in idx])
    put("odom", "nav_msgs/msg/Odometry", [odom(i, "yaw", log.estimate) for i in idx])
    put("ballbot_state", "ballbot_msgs/msg/BallbotState", [state(i) for i in idx])
    put("body_angle_cmd", "ballbot_msgs/msg/BodyAngleCommand",
        [BodyAngleCommand(roll=float(r), pitch=float(p)) for r, p in log.lean_command])
    put("ball_motor_cmd", "ballbot_msgs/msg/BallMotorCommand",
        [BallMotorCommand(currents=[float(c) for c in row]) for row in log.currents])
    put("mode", "std_msgs/msg/String", [String(data=m) for m in log.mode])
    pushes = []
    for fx, fy in log.push:
        w = WrenchStamped()
        w.wrench.force.x, w.wrench.force.y = float(fx), float(fy)
        pushes.append(w)
    put("hw_sim/disturbance", "geometry_msgs/msg/WrenchStamped", pushes)
    data.clock_recv = np.asarray(ns, dtype=np.float64)
    data.clock_val = np.asarray(log.t, dtype=np.float64)
    return data


def make_plots(bag, out_dir: str | Path) -> list[Path]:
    """Write the figures of a bag (a path), or of a closed-loop ``Log``, into out_dir;
    returns their paths (BagError on a bad bag)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = load(bag) if isinstance(bag, (str, Path)) else log_data(bag)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    modes, pushes = mode_changes(data), disturbances(data)
    return [plot_xy(data, out, plt),
            plot_body_angles(data, out, plt, modes, pushes),
            plot_velocity(data, out, plt, modes, pushes),
            plot_currents(data, out, plt, modes, pushes)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="ballbot plot", description="PNG figures from a rosbag2 bag: " + ", ".join(FIGURES))
    parser.add_argument("bag", help="rosbag2 directory (with metadata.yaml)")
    parser.add_argument("-o", "--output", required=True, help="directory for the PNG files")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        paths = make_plots(args.bag, args.output)
    except BagError as exc:
        print(f"ballbot plot: {exc}", file=sys.stderr)
        return 1
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
