"""The cores in closed loop with the nonlinear 3D model (friction on, currents clipped)."""
import numpy as np
import pytest

from ballbot_control.intent import IntentDetector
from plant import Plant, make_cascade

DT = 0.005


def simulate(plant, bal, outer, T, force=None, push=(1.0, 1.2), dt=DT, on_step=None):
    log = []
    for k in range(int(round(T / dt))):
        t = k * dt
        cmd = outer.step(t, plant.position, plant.velocity, dt)
        i = bal.step(plant.body(), cmd, dt)
        f = force if force is not None and push[0] <= t < push[1] else None
        plant.step(i, force=f)
        if on_step:
            on_step(t, cmd, i)
        log.append((t + dt, *plant.position, *plant.velocity, plant.q("phi_x"), plant.q("phi_y")))
    return np.array(log)


@pytest.mark.parametrize("rate", [200.0, 500.0])
def test_balancing_from_a_tilt_converges(rate):
    dt = 1.0 / rate
    plant = Plant(dt=dt, substeps=max(1, int(round(1000 * dt))))
    _, bal, outer = make_cascade(dt=dt)
    plant.x[plant.i["phi_y"]] = np.radians(3.0)
    plant.x[plant.i["phi_x"]] = np.radians(-2.0)
    outer.keep_station(plant.position)
    start = plant.position.copy()
    log = simulate(plant, bal, outer, 8.0, dt=dt)
    late = log[log[:, 0] > 5.0]
    assert np.degrees(np.max(np.abs(late[:, 5:7]))) < 0.1
    assert np.max(np.hypot(*(late[:, 1:3] - start).T)) < 0.05


def test_station_keeping_returns_and_holds():
    plant = Plant()
    _, bal, outer = make_cascade()
    outer.keep_station([0.3, -0.2])
    log = simulate(plant, bal, outer, 10.0)
    err = np.hypot(log[:, 1] - 0.3, log[:, 2] + 0.2)
    assert err[log[:, 0] > 6.0].max() < 0.015


def test_push_50N_survives_and_returns():
    plant = Plant()
    _, bal, outer = make_cascade()
    outer.keep_station([0.0, 0.0])
    log = simulate(plant, bal, outer, 6.2, force=[50.0, 0.0])
    lean = np.degrees(np.hypot(log[:, 5], log[:, 6]))
    assert lean.max() < 10.0
    assert np.max(np.abs(log[:, 1])) > 0.05          # the push did move it
    assert np.hypot(*log[-1, 1:3]) < 0.05            # back within 5 s of the push


@pytest.mark.parametrize("direction", [(1.0, 0.0), (0.0, -1.0)])
def test_velocity_step_is_tracked(direction):
    plant = Plant()
    _, bal, outer = make_cascade()
    v_cmd = 0.5 * np.array(direction)
    outer.start_velocity(plant.position, plant.velocity)
    outer.set_velocity(v_cmd)
    log = simulate(plant, bal, outer, 4.0)
    after = log[log[:, 0] >= 2.0]
    err = np.hypot(*(after[:, 3:5] - v_cmd).T)
    assert err.max() < 0.05                          # within 10 % of 0.5 m/s after 2 s


def test_saturation_holds_far_from_the_station():
    plant = Plant()
    _, bal, outer = make_cascade(max_lean=0.08)
    outer.keep_station([3.0, 2.0])
    leans, currents = [], []
    simulate(plant, bal, outer, 6.0, on_step=lambda t, c, i: (
        leans.append(np.hypot(c.roll, c.pitch)), currents.append(np.max(np.abs(i)))))
    assert max(leans) <= 0.08 + 1e-12
    assert max(leans) > 0.079                        # it did saturate
    assert max(currents) <= 20.0 + 1e-12
    assert abs(plant.q("phi_y")) < 0.3 and abs(plant.q("phi_x")) < 0.3   # still up


@pytest.mark.parametrize("force, moves", [(20.0, False), (80.0, True)])
def test_intent_soft_push_keeps_hard_push_moves_the_station(force, moves):
    plant = Plant()
    intent = IntentDetector(speed_threshold=0.42, settle_speed=0.03, settle_time=0.5)
    _, bal, outer = make_cascade(intent=intent)
    outer.keep_station([0.0, 0.0])
    log = simulate(plant, bal, outer, 7.0, force=[0.0, force])
    assert outer.mode == "station_keep"
    moved = np.hypot(*outer.station)
    if moves:
        assert intent.pushes >= 1 and moved > 0.05
        assert np.hypot(*(log[-1, 1:3] - outer.station)) < 0.02
    else:
        assert intent.pushes == 0 and moved == 0.0
        assert np.hypot(*log[-1, 1:3]) < 0.02


def test_trajectory_tracking_with_planned_shape_feedforward():
    """A planned 1 m x 0.5 m motion (min-jerk, 4 s) with its constant-shape lean (Fig. 4.1)."""
    from ballbot_control.outer_loop import Reference
    plant = Plant()
    design, bal, outer = make_cascade()
    k_acc = design["x"].plane.k_acc
    T, dt_ref = 4.0, 0.01
    t = np.arange(0.0, T + 1e-9, dt_ref)
    s = t / T
    goal = np.array([1.0, 0.5])
    pos = np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, goal)
    vel = np.outer((30 * s**2 - 60 * s**3 + 30 * s**4) / T, goal)
    acc = np.outer((60 * s - 180 * s**2 + 120 * s**3) / T**2, goal)
    jerk = np.outer((60 - 360 * s + 360 * s**2) / T**3, goal)
    lean = acc / k_acc                                    # planes: [x lean, y lean]
    angles = np.stack([-lean[:, 1], lean[:, 0]], 1)       # [roll, pitch]
    rates = np.stack([-jerk[:, 1], jerk[:, 0]], 1) / k_acc
    snap = np.outer((-360 + 720 * s) / T**4, goal) / k_acc
    # the feasible position the planned shape produces (linearized Gamma, as the planner
    # integrates q_x''^p): x'' = k_acc lean + k_jerk lean''
    acc_p = acc + design["x"].plane.k_jerk * snap
    vel_p = np.vstack([np.zeros(2), np.cumsum((acc_p[1:] + acc_p[:-1]) / 2 * dt_ref, 0)])
    pos = np.vstack([np.zeros(2), np.cumsum((vel_p[1:] + vel_p[:-1]) / 2 * dt_ref, 0)])
    vel, acc = vel_p, acc_p
    goal = pos[-1]
    ref = Reference(t, pos, vel, acc, angles, rates, np.stack([-snap[:, 1], snap[:, 0]], 1))
    outer.follow(ref, 0.5)
    log = simulate(plant, bal, outer, 7.0)
    tau = log[:, 0] - 0.5
    ref_pos = np.stack([np.interp(tau, t, pos[:, 0]), np.interp(tau, t, pos[:, 1])], 1)
    err = np.hypot(*(log[:, 1:3] - ref_pos).T)
    assert err.max() < 0.05
    assert np.hypot(*(log[-1, 1:3] - goal)) < 0.02
    assert outer.mode == "station_keep"                   # keeps station at the end
    # without the planned shape the same feedback tracks far worse
    plant2 = Plant()
    _, bal2, outer2 = make_cascade()
    outer2.follow(Reference(t, pos, vel, acc, np.zeros_like(angles), np.zeros_like(rates),
                            np.zeros_like(rates)), 0.5)
    log2 = simulate(plant2, bal2, outer2, 7.0)
    err2 = np.hypot(*(log2[:, 1:3] - ref_pos).T)
    assert err2.max() > 2 * err.max()
