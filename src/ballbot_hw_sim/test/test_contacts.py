"""Collisions: contact geometry, the plant's contact law, and the robot against a wall and a
moving obstacle (ROS-free)."""
import math

import numpy as np
import pytest

from ballbot_hw_sim.contacts import (SLOT_SIZE, SLOTS, ContactFinder, _boxes_signed_distance,
                                     _circles_signed_distance, slots_array)
from ballbot_hw_sim.maps import OccupancyMap
from ballbot_hw_sim.obstacles import BOX, CIRCLE, Obstacle
from ballbot_hw_sim.plant import Plant
from ballbot_hw_sim.sim_config import sim_config
from ballbot_hw_sim.simulator import Simulator

WALL_X = 1.5


def wall_map():
    data = np.zeros((80, 120), np.int8)                         # 6 m x 4 m from (-2, -2)
    col = int(round((WALL_X + 2.0) / 0.05))
    data[:, col:col + 4] = 100
    return OccupancyMap(data, 0.05, (-2.0, -2.0, 0.0))


def test_signed_distances_to_boxes_and_circles():
    boxes = np.array([[0.0, 0.0, 0.0, 0.5, 0.25], [2.0, 0.0, math.pi / 4, 0.1, 0.1]])
    P = np.array([[1.0, 0.0], [0.0, 0.1], [2.0, 0.3]])
    d, q = _boxes_signed_distance(P, boxes)
    assert d[0, 0] == pytest.approx(0.5) and tuple(q[0, 0]) == pytest.approx((0.5, 0.0))
    assert d[1, 0] == pytest.approx(-0.15) and q[1, 0][1] == pytest.approx(0.25)   # inside
    assert d[2, 1] == pytest.approx(0.3 - 0.1 * math.sqrt(2))                         # a corner
    d, q = _circles_signed_distance(P, np.array([[1.0, 1.0, 0.5]]))
    assert d[0, 0] == pytest.approx(0.5) and tuple(q[0, 0]) == pytest.approx((1.0, 0.5))


def test_the_finder_gives_the_wall_plane_at_the_closest_height():
    finder = ContactFinder(wall_map(), 0.106, 0.184, 0.106, 1.394, margin=0.05)
    # far from the wall: nothing (the distance transform says so)
    assert finder.candidates((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), np.zeros((0, 3)),
                             np.zeros((0, 5)), [], [], [], []) == []
    # leaning towards the wall: the top of the axis is closest
    x = WALL_X - 0.184 - 0.03
    planes = finder.candidates((x - 0.1, 0.0), (x - 0.09, 0.0), (x, 0.0), np.zeros((0, 3)),
                               np.zeros((0, 5)), [], [], [], [])
    body = [p for p in planes if p.part == "body"]
    assert len(body) == 1 and not [p for p in planes if p.part == "ball"]
    p = body[0]
    assert tuple(p.normal) == pytest.approx((-1.0, 0.0))
    assert p.offset == pytest.approx(-WALL_X, abs=1e-9)              # n . q = -1.5
    assert p.height == pytest.approx(1.394) and p.gap == pytest.approx(0.03, abs=1e-9)
    slots = slots_array(planes, 0.5, 0.0, math.pi).reshape(SLOTS, SLOT_SIZE)
    # in a drive-unit frame at (0.5, 0) turned by pi the normal is +x, the plane x = 1
    assert tuple(slots[0, :6]) == pytest.approx((1.0, 1.0, 1.394, 1.0, 0.0, -1.0))
    assert not slots[1:].any()


def test_beyond_the_map_edge_is_a_wall():
    # the map ends at y = 2 m with free cells: the robot still meets a wall there
    finder = ContactFinder(wall_map(), 0.106, 0.184, 0.106, 1.394, margin=0.05)
    y = 2.0 - 0.184 - 0.02
    planes = finder.candidates((0.0, y), (0.0, y), (0.0, y), np.zeros((0, 3)),
                               np.zeros((0, 5)), [], [], [], [])
    body = [p for p in planes if p.part == "body"]
    assert body and tuple(body[0].normal) == pytest.approx((0.0, -1.0))
    assert body[0].offset == pytest.approx(-2.0) and body[0].gap == pytest.approx(0.02, abs=1e-9)


def test_the_contact_law_spring_damper_and_friction():
    """One body plane penetrated by 1 cm while the body point moves into it at 0.1 m/s
    and along it at 0.2 m/s: F_n = k pen + c pen', friction mu F_n against the sliding."""
    sim = Simulator(sim_config({"initial.legs_down": False}), load_grid=False)
    c = sim.config.contacts
    plant = Plant(sim.model, sim.leg_geometry, sim._plant_config, sim.dt, contacts=True)
    X = sim.X.copy()
    n = sim.model.n
    r = sim.params["r"]
    # the ball rolls at (0.1, 0.2) m/s under an upright, still body
    X[n + plant.i_theta[0]], X[n + plant.i_theta[1]] = 0.1 / r, 0.2 / r
    h = 1.0
    slot = np.zeros(SLOTS * SLOT_SIZE)
    #             active body h   n_x  n_y  d0: plane x = R + 0.01 ahead of the axis
    slot[:8] = (1.0, 1.0, h, -1.0, 0.0, -(sim.robot.body_radius - 0.01), 0.0, 0.0)
    P = np.concatenate([np.zeros(plant.np_ - slot.size), slot])
    plant.step(X, P)
    F = plant.contact_output[0]
    pen = 0.01
    F_n = c.stiffness * pen + c.damping * 0.1
    assert F[3] == pytest.approx(pen, rel=1e-6)
    assert F[0] == pytest.approx(-F_n, rel=1e-6)                    # pushes back along -x
    smooth = 0.2 / math.hypot(0.2, c.friction_smoothing)
    assert F[1] == pytest.approx(-c.friction * F_n * smooth, rel=1e-6)   # against the sliding
    assert abs(F[2]) < 1e-6 * F_n
    # an inactive slot, or no penetration: no force
    slot[0] = 0.0
    plant.step(X, np.concatenate([np.zeros(plant.np_ - slot.size), slot]))
    assert not plant.contact_output.any()


def test_rolling_into_a_wall_the_body_stops_there_and_bounces():
    """Motors off, the robot rolling at 0.5 m/s towards a wall: the body touches it
    (reported), the penetration stays below 2 cm, and the ball comes back off the wall."""
    cfg = sim_config({"initial.legs_down": False, "friction": False})
    sim = Simulator(cfg, grid=wall_map())
    assert sim.reset(WALL_X - 0.184 - 0.1, 0.0, 0.0, 0.0, 0.0, False, 0.5, 0.0).accepted
    pens, vx = [], []
    for _ in range(120):                                          # 0.6 s
        sim.set_ball_currents([0.0] * 4)
        m = sim.step_control()
        pens.append(max((c["penetration"] for c in sim.contacts), default=0.0))
        vx.append(m.truth["vx"])
    events = [t for _, t in sim.take_events() if t.startswith("contact")]
    assert any("body touches map" in t for t in events)
    assert 0.001 < max(pens) < 0.02
    assert min(vx) < -0.05                                         # bounced back
    assert all(math.isfinite(v) for v in vx)
    assert sim.ground_truth()["x"] < WALL_X - 0.15


def test_a_moving_box_pushes_the_resting_robot_and_is_named():
    sim = Simulator(sim_config({"initial.legs_down": True, "initial.x": 0.0,
                                "initial.y": 0.0}), load_grid=False)
    box = Obstacle(id="cart", shape=BOX, x=0.6, y=0.0, size_x=0.3, size_y=0.6, vx=-0.3)
    assert sim.set_obstacles([box]).accepted
    seen = []
    for _ in range(400):                                          # 2 s
        sim.set_ball_currents([0.0] * 4)
        sim.step_control()
        seen += [c for c in sim.contacts]
    assert seen and all(c["obstacle"] == "cart" and c["part"] == "body" for c in seen)
    assert all(c["force"][0] < 0 for c in seen)                  # pushed along -x
    assert sim.ground_truth()["x"] < -0.05                        # it moved the robot
    with pytest.raises(ValueError):
        Obstacle(id="c", shape=CIRCLE, x=0.0, y=0.0, radius=0.0).validate()
