"""The thesis's navigation experiments (5.4) through the full graph (``./ballbot bench
navigation_scenarios``).

Every scenario runs the ``sim`` launch description's nodes as processes
(``ballbot_bringup.navigation_run.NavigationRun``: hw_sim and the controllers in one
container, map_server, frame_publisher, localizer and navigator beside them, lockstep)
and talks to it as a user does: goals on ``goal_pose`` and ``surveillance_goals``,
obstacles through ``hw_sim/set_obstacles``, pushes through ``hw_sim/apply_disturbance``.
The navigator runs on the localized pose (localizer's map -> odom); the figures are
judged on the simulator's ground truth. Collision: the body's footprint (a disc of the
robot description's body radius about the ball centre) never overlaps an occupied map
cell or a dynamic obstacle (``clearance`` > 0). Reference continuity: the reference the
outer loop tracked, rebuilt at every control tick from the reference_trajectory
messages, and its largest tick-to-tick jump (``largest_steps``); in the scenarios without
a disturbance every switch is graceful (the navigator reports no domain exit), so that
jump bounds the jump at every switch. The navigator's own count of the junction jumps
(``max_jump_*`` of its diagnostics) is reported beside it.

* ``p2p``: the goal (2, 2) at rest on the lab map from four starts around the two
  obstacles (teleported between runs with hw_sim/reset and initialpose), one tree: the
  navigator builds it for the first run and keeps it (the same goal), no replanning.
  Arrival error (target 0.1 m), clearance, peak speed, peak lean, largest jump.
* ``fast``: a straight run of 7.5 m on the corridor map through start_fast, cruise_fast
  and stop_fast: peak speed (target >= 1.16 m/s, the thesis's robot), peak lean.
* ``disturbance``: on the way to (2, 2) the robot is held and carried away (a sustained
  push of several seconds), then released: it recovers (domain exits, backup) and
  arrives.
* ``surveillance``: four goals on a loop round both obstacles (the gap between them is
  narrower than a policy needs), five loops completed.
* ``replanning``: a new static obstacle on the route and a moving one that stops at three
  positions in turn; the laser sees them, the trees are repaired (replanning time inside
  the node: its diagnostics), the robot avoids both and arrives.
* ``bad_goals``: while a run is under way, a goal with NaN, one outside the map, one in
  an obstacle, one no policy reaches, one in an unknown frame: each refused with its
  own message (navigator/status last_error), and the run goes on to its goal.

Figures (XY tracks with the plan, the obstacles the laser saw, speed and lean) are
written to ``bench/results/navigation_scenarios/``. ``--quick``: p2p from one start and
the bad goals only. Wall times depend on the machine's load (the graph runs in lockstep,
as fast as it can).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

GOAL = (2.0, 2.0)
STARTS = [(0.5, 0.5), (3.0, 0.5), (3.0, 3.0), (0.5, 3.0)]
OUT = Path(__file__).resolve().parent / "results" / "navigation_scenarios"
ARRIVAL_M = 0.1


def _rec(metric, value, unit, target=None, better="lower", note=""):
    out = {"metric": metric, "value": float(value), "unit": unit, "target": target,
           "better": better}
    if note:
        out["note"] = note
    return out


def _truth(run, t0=-math.inf, t1=math.inf):
    return run.rec.arrays(t0, t1)


def _judge(run, prefix: str, map_name: str, t0: float, t1: float, goal=None,
           circles=(), graceful=True) -> tuple[list[dict], dict]:
    """The records of one run segment [t0, t1] (s, simulated) on the ground truth."""
    from ballbot_bringup.navigation_run import (footprint_clearance, largest_steps, peak_lean,
                                                peak_speed, tracked_reference)
    tr = _truth(run, t0, t1)
    xy = np.stack([tr["x"], tr["y"]], 1)
    clear = footprint_clearance(map_name, tr["t"], xy, list(circles))
    out = [_rec(f"{prefix}.clearance_m", clear["static"], "m", 0.0, "higher",
                "smallest distance between the footprint and an occupied map cell (ground truth)")]
    if circles:
        out.append(_rec(f"{prefix}.obstacle_clearance_m", clear["dynamic"], "m", 0.0, "higher",
                        "smallest distance between the footprint and a dynamic obstacle"))
    out += [_rec(f"{prefix}.peak_speed_mps", peak_speed(tr), "m/s", None, "higher"),
            _rec(f"{prefix}.peak_lean_deg", math.degrees(peak_lean(tr)), "deg")]
    if goal is not None:
        err = math.dist((tr["x"][-1], tr["y"][-1]), goal)
        out.append(_rec(f"{prefix}.arrival_error_m", err, "m", ARRIVAL_M, "lower",
                        "ground truth at the end against the goal"))
    if graceful:
        ticks = np.arange(t0, t1, 0.005)        # every control period (the observer may miss some)
        steps = largest_steps(ticks, tracked_reference(run.nav.references, ticks))
        out += [_rec(f"{prefix}.reference_jump_position_m", steps["position"], "m"),
                _rec(f"{prefix}.reference_jump_velocity_mps", steps["velocity"], "m/s"),
                _rec(f"{prefix}.reference_jump_acceleration_mps2", steps["acceleration"], "m/s^2",
                     note="largest tick-to-tick change of the tracked reference's acceleration "
                          "(a continuous one changes by jerk x 5 ms)")]
    return out, {"t": tr["t"], "xy": xy, "v": np.hypot(tr["vx"], tr["vy"]),
                 "lean": np.degrees(np.arccos(np.clip(np.cos(tr["roll"]) * np.cos(tr["pitch"]), -1, 1)))}


def _nav_records(run, prefix: str) -> list[dict]:
    d = run.navigator_diagnostics()
    out = []
    for key, unit in (("max_jump_position", "m"), ("max_jump_velocity", "m/s"),
                      ("max_jump_acceleration", "m/s^2")):
        if key in d:
            out.append(_rec(f"{prefix}.navigator_{key}", float(d[key]), unit,
                            note="the navigator's own count over its graceful switches"))
    for key in ("graceful_switches", "domain_exits", "backups", "replans"):
        if key in d:
            out.append(_rec(f"{prefix}.{key}", float(d[key]), "count", None, "lower"))
    return out


def _plot(name: str, map_name: str, tracks: list, plan=None, circles=(), seen=None,
          title: str = "") -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ballbot_hw_sim.maps import load_map
    m = load_map(map_name)
    OUT.mkdir(parents=True, exist_ok=True)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1.2, 1]})
    ox, oy, _ = m.origin
    h, w = m.data.shape
    ax.imshow(m.occupied(), origin="lower", cmap="Greys", extent=(ox, ox + w * m.resolution,
                                                                   oy, oy + h * m.resolution))
    if seen is not None and seen[0].any():
        occ, res, origin = seen
        rr, cc = np.nonzero(occ)
        ax.scatter(origin[0] + (cc + 0.5) * res, origin[1] + (rr + 0.5) * res, s=18, marker="s",
                   color="tab:red", alpha=0.5, label="laser obstacles")
    for c in circles:
        ax.add_patch(plt.Circle((c.x, c.y), c.radius, color="tab:orange", alpha=0.4))
    if plan is not None and len(plan):
        ax.plot(plan[:, 0], plan[:, 1], "--", color="tab:blue", lw=1, label="first plan")
    for k, tr in enumerate(tracks):
        ax.plot(tr["xy"][:, 0], tr["xy"][:, 1], lw=1.5, label=tr.get("label", f"run {k}"))
        ax.plot(*tr["xy"][0], "o", color="k", ms=4)
        ax2.plot(tr["t"] - tr["t"][0], tr["v"], lw=1, label=f"speed {tr.get('label', k)}")
        ax2.plot(tr["t"] - tr["t"][0], tr["lean"] / 10.0, ":", lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, map)")
    ax.set_ylabel("y (m, map)")
    ax.set_title(title or name)
    ax.legend(fontsize=7, loc="upper left")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("speed (m/s); dotted: lean / 10 (deg)")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    path = OUT / f"{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _go(run, goal, sim_timeout=90.0, yaw=0.0):
    t0 = run.now()
    seen = run.goal(*goal, yaw)
    state = run.wait_result(seen, goal, sim_timeout)
    run.advance(run.now() + 0.5)
    return state, t0, run.now()


# ------------------------------------------------------------------------------ scenarios
def point_to_point(starts) -> list[dict]:
    from ballbot_bringup.navigation_run import NavigationRun
    records, tracks = [], []
    with NavigationRun("lab", start=(*starts[0], 0.0)) as run:
        run.wait_started()
        run.wait_navigator()
        for k, start in enumerate(starts):
            if k:
                run.reset(*start)
                run.advance(run.now() + 2.0)
                # a goal sent before the localized pose has moved would be "reached" at once
                far = math.dist(start, GOAL)
                run.wait_until(lambda: (s := run.status()) is not None
                               and abs(s.distance_remaining - far) < 0.1, 20.0,
                               f"the navigator's pose at the new start {start}")
            state, t0, t1 = _go(run, GOAL)
            recs, track = _judge(run, f"p2p.start{k}", "lab", t0, t1, GOAL)
            records += recs + [_rec(f"p2p.start{k}.succeeded", state == "succeeded", "bool", 1,
                                    "higher", f"start {start}")]
            track["label"] = f"from {start}"
            tracks.append(track)
        records += _nav_records(run, "p2p")
        d = run.navigator_diagnostics()
        records.append(_rec("p2p.trees_built", float(d.get("trees_built", math.nan)), "count", 1))
    _plot("p2p", "lab", tracks, title="point to point: goal (2, 2) at rest from four starts")
    arrivals = [r["value"] for r in records if r["metric"].endswith("arrival_error_m")]
    records.append(_rec("p2p.worst_arrival_error_m", max(arrivals), "m", ARRIVAL_M))
    return records


def fast_straight() -> list[dict]:
    from ballbot_bringup.navigation_run import NavigationRun
    start, goal = (0.5, 0.0), (8.0, 0.0)
    with NavigationRun("corridor", start=(*start, 0.0)) as run:
        run.wait_started()
        run.wait_navigator()
        state, t0, t1 = _go(run, goal, 60.0)
        recs, track = _judge(run, "fast", "corridor", t0, t1, goal)
        policies = sorted({s.active_policy_id.primitive for _, s in run.nav.statuses
                           if s.active_policy >= 0})
        recs += _nav_records(run, "fast")
    for r in recs:
        if r["metric"] == "fast.peak_speed_mps":
            r.update(target=1.16, better="higher", note="thesis: 1.16 m/s through three policies; "
                                                         f"policies run: {', '.join(policies)}")
    track["label"] = "fast straight line"
    _plot("fast", "corridor", [track], title="fast straight line (corridor map)")
    return recs + [_rec("fast.succeeded", state == "succeeded", "bool", 1, "higher"),
                   _rec("fast.policies", len(policies), "count", 3, "higher")]


def disturbance() -> list[dict]:
    from ballbot_bringup.navigation_run import NavigationRun
    with NavigationRun("lab", start=(0.5, 0.5, 0.0)) as run:
        t0, seen = run.start_goal(GOAL)
        run.advance(run.now() + 3.5)
        t_push = run.now()
        ok, msg = run.push(-25.0, 0.0, duration=2.0)          # held against its motion ...
        run.advance(run.now() + 2.0)
        ok2, msg2 = run.push(0.0, 20.0, duration=2.0)         # ... and carried aside
        msg = f"{msg}; {msg2}"
        state = run.wait_result(seen, GOAL, 120.0)
        run.advance(run.now() + 0.5)
        recs, track = _judge(run, "disturbance", "lab", t0, run.now(), GOAL, graceful=False)
        recovering = any(s.state == "recovering" for _, s in run.statuses_since(seen))
        recs += _nav_records(run, "disturbance")
    track["label"] = "held (25 N, 2 s), carried (20 N, 2 s)"
    _plot("disturbance", "lab", [track], title=f"disturbance: held and carried at t={t_push - t0:.1f} s")
    return recs + [_rec("disturbance.succeeded", state == "succeeded", "bool", 1, "higher", msg),
                   _rec("disturbance.recovering_seen", recovering, "bool", None, "higher")]


#: cruise pass-through goals on a loop round both boxes: the gap between the boxes (0.71 m
#: diagonally) is narrower than a policy's D' plus the footprint (2 x 0.44 m)
SURVEILLANCE = [(2.0, 0.5, 0.0), (3.0, 2.0, math.pi / 2), (1.5, 3.0, math.pi), (0.5, 1.5, -math.pi / 2)]


def surveillance(loops: int = 5) -> list[dict]:
    from ballbot_bringup.navigation_run import NavigationRun
    with NavigationRun("lab", start=(0.5, 0.5, 0.0)) as run:
        run.wait_started()
        run.wait_navigator()
        t0 = run.now()
        seen = run.patrol(SURVEILLANCE)

        def loops_done():
            d = run.navigator_diagnostics()
            return int(d.get("loops", 0)) >= loops
        run.wait_until(lambda: loops_done() or (run.status() is not None and run.status().state == "failed"),
                       40.0 * loops + 30.0, f"{loops} surveillance loops")
        done = int(run.navigator_diagnostics().get("loops", 0))
        recs, track = _judge(run, "surveillance", "lab", t0, run.now())
        recs += _nav_records(run, "surveillance")
        run.patrol([])
    track["label"] = f"{done} loops"
    _plot("surveillance", "lab", [track], title="surveillance: four goals around both obstacles")
    return recs + [_rec("surveillance.loops", done, "count", loops, "higher")]


def replanning() -> list[dict]:
    from ballbot_bringup.navigation_run import Circle, NavigationRun
    start, goal = (0.5, 0.5), (3.0, 2.5)
    circles = []
    with NavigationRun("lab", start=(*start, 0.0)) as run:
        run.wait_started()
        run.wait_navigator()
        t0 = run.now()
        static = Circle("box", 1.75, 0.5, 0.12, t0=run.now())      # on the route along y = 0.5
        run.set_obstacles([static])
        circles.append(static)
        seen = run.goal(*goal)
        # a person steps onto the right-hand route twice, then walks off to the bottom
        # right (a last stop 0.57 m from the goal, as before, left no valid rest policy
        # within a connecting motion of the goal in the lattice block the robot was in)
        moves = [(2.9, 1.2), (3.0, 1.7), (2.9, 0.6)]
        for k, (x, y) in enumerate(moves):
            run.advance(run.now() + 3.0)
            # a person steps where the robot is not: an obstacle that appears on the
            # robot would be a collision no planner could avoid
            for _ in range(20):
                here = run.rec.truth[-1]
                if math.hypot(here.x - x, here.y - y) > 0.15 + 0.184 + 0.3:
                    break
                run.advance(run.now() + 0.5)
            mover = Circle("person", x, y, 0.15, t0=run.now())
            run.set_obstacles([static, mover])
            circles.append(mover)
        state = run.wait_result(seen, goal, 120.0)
        run.advance(run.now() + 0.5)
        # each stop of the moving one counts while it stood there
        spans = [Circle(c.id, c.x, c.y, c.radius, t0=c.t0) for c in circles]
        recs, track = _judge(run, "replanning", "lab", t0, run.now(), goal,
                             circles=_standing(spans, run.now()))
        d = run.navigator_diagnostics()
        recs += _nav_records(run, "replanning")
        for key in ("replan_ms_mean", "replan_ms_max"):
            if key in d:
                recs.append(_rec(f"replanning.{key.replace('_ms', '')}_ms", float(d[key]), "ms",
                                 note="scan integration, tree repair and re-plan inside the node"))
    track["label"] = "with new obstacles"
    _plot("replanning", "lab", [track], circles=circles, title="dynamic replanning")
    return recs + [_rec("replanning.succeeded", state == "succeeded", "bool", 1, "higher")]


def _standing(circles, t_end):
    """The moving obstacle's stops as obstacles only while they stood (until the next)."""
    out = []
    for c, nxt in zip(circles, circles[1:] + [None]):
        if c.id == "box":
            out.append(c)
            continue
        later = [n for n in circles if n.id == c.id and n.t0 > c.t0]
        end = later[0].t0 if later else t_end
        out.append(_Window(c, end))
    return out


class _Window:
    """A circle present in [t0, t1) only (for the clearance metric)."""

    def __init__(self, c, t1):
        self.c, self.t0, self.t1 = c, c.t0, t1
        self.radius = c.radius

    def at(self, t):
        t = np.asarray(t, float)
        xy = self.c.at(t)
        xy[(t >= self.t1)] = 1e6              # gone
        return xy


def bad_goals() -> list[dict]:
    from ballbot_bringup.navigation_run import NavigationRun
    cases = [("not_finite", (math.nan, 1.0), "map"), ("outside_map", (9.0, 1.0), "map"),
             ("in_obstacle", (1.25, 2.25), "map"), ("not_covered", (0.25, 0.25), "map"),
             ("wrong_frame", (1.0, 1.0), "nowhere")]
    records, messages = [], {}
    with NavigationRun("lab", start=(0.5, 0.5, 0.0)) as run:
        t0, seen = run.start_goal(GOAL)
        for reason, (x, y), frame in cases:
            before = len(run.nav.statuses)
            run.goal(x, y, 0.0, frame)
            run.wait_until(lambda: any(f"({reason})" in s.last_error for _, s in run.statuses_since(before)),
                           10.0, f"the {reason} rejection")
            s = next(s for _, s in run.statuses_since(before) if f"({reason})" in s.last_error)
            messages[reason] = s.last_error
            records.append(_rec(f"bad_goals.{reason}.run_kept", s.state in ("executing", "recovering"),
                                "bool", 1, "higher", s.last_error))
        state = run.wait_result(seen, GOAL, 90.0)
        run.advance(run.now() + 0.5)
        recs, track = _judge(run, "bad_goals", "lab", t0, run.now(), GOAL)
    records += recs
    records.append(_rec("bad_goals.distinct_messages", len(set(messages.values())), "count",
                        len(cases), "higher"))
    records.append(_rec("bad_goals.succeeded", state == "succeeded", "bool", 1, "higher"))
    return records


def _scenario(name: str, function, *args) -> list[dict]:
    """The scenario's records; one that raised (a timeout, a refused goal) is reported
    as failed with the reason, and the next scenario runs."""
    try:
        return function(*args)
    except Exception as exc:           # noqa: BLE001 - every failure is a figure here
        return [_rec(f"{name}.succeeded", 0, "bool", 1, "higher", f"{type(exc).__name__}: {exc}")]


def run(quick: bool = False) -> list[dict]:
    t0 = time.monotonic()
    records = _scenario("p2p", point_to_point, STARTS[:1] if quick else STARTS)
    if not quick:
        records += _scenario("fast", fast_straight)
        records += _scenario("disturbance", disturbance)
        records += _scenario("surveillance", surveillance)
        records += _scenario("replanning", replanning)
    records += _scenario("bad_goals", bad_goals)
    records.append(_rec("wall_s", time.monotonic() - t0, "s", note="the whole benchmark, loaded machine"))
    return records
