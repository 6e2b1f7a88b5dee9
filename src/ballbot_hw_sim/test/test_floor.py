"""The inclined floor: its geometry, the gravity it adds to the model, the equilibrium
on a ramp and energy conservation (ROS-free)."""
import math

import numpy as np
import pytest

from ballbot_hw_sim.floor import Floor, MAX_INCLINE
from ballbot_hw_sim.maps import MapError, load_map
from ballbot_hw_sim.sim_config import sim_config
from ballbot_hw_sim.simulator import Simulator

A4 = math.radians(4.0)


@pytest.mark.parametrize("direction", [0.0, 1.0, -2.5])
def test_the_floor_rises_towards_its_direction_and_gravity_pulls_down_it(direction):
    floor = Floor(A4, direction)
    d = np.array([math.cos(direction), math.sin(direction), 0.0])
    uphill = floor.rotation @ d
    assert uphill[2] == pytest.approx(math.sin(A4))              # 1 m along it: sin(a) up
    R = floor.rotation
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    g = floor.gravity(0.0)
    assert np.linalg.norm(g) == pytest.approx(9.81)
    assert g[:2] @ d[:2] == pytest.approx(-9.81 * math.sin(A4))  # down the slope
    assert g[2] == pytest.approx(-9.81 * math.cos(A4))
    # in a drive-unit frame turned by yaw0 the same vector, turned
    yaw0 = 0.7
    gd = floor.gravity(yaw0)
    c, s = math.cos(yaw0), math.sin(yaw0)
    np.testing.assert_allclose([c * gd[0] - s * gd[1], s * gd[0] + c * gd[1], gd[2]], g, atol=1e-12)


def test_lean_conversions_round_trip_and_are_the_identity_on_a_flat_floor():
    floor = Floor(A4, 0.4)
    for roll, pitch in [(0.0, 0.0), (0.05, -0.02), (-0.1, 0.08)]:
        phi = floor.lean_from_normal(roll, pitch, 0.3)
        back = floor.lean_from_vertical(*phi, 0.3)
        np.testing.assert_allclose(back, (roll, pitch), atol=1e-12)
    # upright (from the vertical) is the incline from the normal, leaning downhill
    phi_x, phi_y = Floor(A4, 0.0).lean_from_normal(0.0, 0.0)
    assert phi_y == pytest.approx(A4) and phi_x == pytest.approx(0.0, abs=1e-12)
    assert Floor().lean_from_vertical(0.1, 0.2) == (0.1, 0.2)


def test_a_floor_beyond_5_deg_is_refused():
    with pytest.raises(ValueError, match="5 deg"):
        Floor(MAX_INCLINE * 1.1)
    with pytest.raises(Exception, match="floor.incline"):
        sim_config({"floor.incline": 0.1})


def test_the_ramp_equilibrium_is_the_static_lean_with_the_weight_on_the_drive():
    """On a 4 deg ramp rising to +x, the ball and body at rest are in equilibrium only
    with the body leaning into the slope by asin(M r sin a / (m_b l)) from the vertical
    and a ball torque of M g r sin a: solved from the plant's accelerations."""
    sim = Simulator(sim_config({"floor.incline": A4, "initial.legs_down": False,
                                "friction": False, "drive.body_reaction": False}), load_grid=False)
    pl, p = sim.plant, sim.params
    M = p["m_b"] + p["m_w"]

    def accelerations(lean, torque):
        X = sim.X.copy()
        X[pl.sl_qd] = 0.0
        X[pl.i_phi_y] = sim.floor.lean_from_normal(0.0, lean)[1]
        P = np.zeros(pl.np_)
        P[pl.sl_u] = [torque, 0.0]
        Xn, _, _ = pl.step(X, P)
        return (Xn[pl.sl_qd] / pl.dt)[[pl.i_theta[0], pl.i_phi_y]]

    # Newton on (lean, torque) for zero ball and body accelerations
    z = np.zeros(2)
    for _ in range(8):
        f = accelerations(*z)
        J = np.stack([(accelerations(*(z + e)) - f) / 1e-6 for e in np.eye(2) * 1e-6], 1)
        z = z - np.linalg.solve(J, f)
    lean, torque = z
    assert lean == pytest.approx(Floor.static_lean(A4, M, p["r"], p["m_b"], p["l"]), rel=2e-3)
    assert math.degrees(lean) == pytest.approx(0.643, abs=0.002)
    assert torque == pytest.approx(M * p["g"] * p["r"] * math.sin(A4), rel=2e-3)
    flat = Simulator(sim_config({"initial.legs_down": False}), load_grid=False)
    i = flat.plant.i_dg
    assert np.allclose(flat.plant.constants[i:i + 3], 0.0)


def test_energy_with_the_ramp_potential_is_conserved():
    """Friction off, motors off, the body let go from a lean: T + V_model - dg . sum m_i p_i
    stays constant (the slope's force is the gradient of its potential)."""
    sim = Simulator(sim_config({"floor.incline": A4, "floor.incline_direction": 0.6,
                                "initial.legs_down": False, "friction": False,
                                "initial.pitch": 0.01, "initial.roll": -0.01}), load_grid=False)
    model, pl = sim.model, sim.plant
    dg = sim.floor.gravity_change(sim.yaw0)

    def energy():
        q, qd = sim.q, sim.qd
        T, V = model.energy(q, qd)
        return T + V - float(dg @ np.asarray(model.f_mass_moment(q)).ravel())

    e0 = energy()
    moved = 0.0
    for _ in range(400):                                         # 0.4 s of free motion
        sim._physics_tick()
        moved = max(moved, abs(energy() - e0))
    assert sim.lean_angle() > 0.02                               # it did fall some way
    assert moved < 1e-4 * abs(sim.model.params["m_b"] * 9.81 * sim.model.params["l"])
    # and the ball rolled down the slope (direction 0.6 rad rises; down is the opposite)
    truth = sim.ground_truth()
    down = -np.array([math.cos(0.6), math.sin(0.6)])
    assert (np.array([truth["vx"], truth["vy"]]) @ down) > 0.01


def test_a_maps_incline_sets_the_floor_and_a_bad_one_is_refused(tmp_path):
    assert load_map("lab_ramp").incline == pytest.approx(A4)            # the shipped ramp
    lab = load_map("lab")
    yaml_path = tmp_path / "ramp.yaml"
    pgm = lab.source.replace(".yaml", ".pgm")
    yaml_path.write_text(f"image: {pgm}\nresolution: 0.05\norigin: [-0.1, -0.1, 0.0]\n"
                         f"negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
                         f"incline: {A4}\nincline_direction: 1.5707963\n")
    ramp = load_map(str(yaml_path))
    assert ramp.incline == pytest.approx(A4)
    sim = Simulator(sim_config({"map": str(yaml_path), "initial.legs_down": False}))
    assert sim.floor.incline == pytest.approx(A4)
    assert sim.floor.direction == pytest.approx(math.pi / 2)
    # the parameter wins over the map
    sim = Simulator(sim_config({"map": str(yaml_path), "floor.incline": 0.02,
                                "initial.legs_down": False}))
    assert sim.floor.incline == pytest.approx(0.02) and sim.floor.direction == 0.0
    yaml_path.write_text(yaml_path.read_text().replace(f"incline: {A4}", "incline: 0.3"))
    with pytest.raises(MapError, match="incline"):
        load_map(str(yaml_path))


def test_the_imu_sees_the_slope_and_the_truth_reports_the_lean_from_the_vertical():
    sim = Simulator(sim_config({"floor.incline": A4, "initial.legs_down": True,
                                "imu.orientation_noise": 0.0, "imu.accel_noise": 0.0}),
                    load_grid=False)
    m = sim.measurement
    assert m.imu.pitch == pytest.approx(0.0, abs=1e-9)           # reset upright: vertical body
    assert m.truth["pitch"] == pytest.approx(0.0, abs=1e-9)
    assert sim.q[sim.plant.i_phi_y] == pytest.approx(A4)         # 4 deg from the floor normal
    f = m.imu.linear_acceleration                                # at rest: -g in the body frame
    assert np.linalg.norm(f) == pytest.approx(9.81, rel=1e-3) and abs(f[0]) < 1e-6
    legs = sim.leg_positions                                     # the floor rises to the front:
    assert legs[0] < legs[1] - 0.02 and legs[1] == pytest.approx(legs[2])   # leg 1 shorter
