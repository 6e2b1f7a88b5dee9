"""Leg controller state machine: transitions of Fig. 3.20 and refusals."""
import numpy as np
import pytest

from ballbot_control.legs import LegController, LegInputs, LegParams
from ballbot_control.parts import node_values
from ballbot_dynamics.config import build

K = np.array([[0.0, -0.3], [0.26, 0.15], [-0.26, 0.15]])
C = np.array([0.12, 0.12, 0.12])


def make(**kw):
    """leg_controller.yaml's settings (with ``kw``) on this test's leg map."""
    return LegController(build(LegParams, node_values("leg_controller", kw),
                               given={"K_leg": K, "c_leg": C, "max_length": 0.4}))


class World:
    """Legs follow their speed commands; hoofs touch at c_leg + K tilt; tilt follows the legs."""

    def __init__(self, legs=None, tilt=(0.0, 0.0)):
        self.t = 0.0
        self.legs = np.array(C if legs is None else legs, float)
        self.offset = np.array(tilt, float)
        self.speed = 0.0
        self.status = "ok"

    @property
    def down(self):
        # hoofs reach the floor 3 cm before c_leg (the legs-adjust range)
        return tuple(bool(s >= c - 0.03) for s, c in zip(self.legs, C))

    def tilt(self):
        if all(self.down):   # on its legs: the tilt is set by the legs (least squares)
            return tuple(np.linalg.lstsq(K, self.legs - C, rcond=None)[0] + self.offset)
        return (0.0, 0.0)

    def inputs(self):
        return LegInputs(self.t, self.tilt(), (0.0, 0.0), tuple(self.legs), self.down,
                         self.speed, self.status)

    def step(self, v, dt=0.005):
        v = np.asarray(v)
        for i in range(3):
            if self.down[i] and v[i] > 0 and self.legs[i] >= C[i] + 0.03:
                v[i] = 0.0                     # stalls on the floor
        self.legs = np.maximum(0.0, self.legs + v * dt)
        self.t += dt


def run(ctrl, world, T, until=None):
    for _ in range(int(T / 0.005)):
        world.step(ctrl.step(world.inputs()))
        if until and until(ctrl):
            return True
    return False


def test_auto_start_rest_then_stand_up_with_adjust():
    w = World(tilt=(0.0, 0.0))
    w.offset = np.array([0.02, -0.03])            # body tilted on its legs
    c = make()
    c.step(w.inputs())
    assert c.phase == "REST" and c.mode == "rest"
    ok, msg = c.request("station_keep")
    assert ok, msg
    assert c.phase == "ADJUST" and c.mode == "rest"        # balance not on during the adjust
    assert run(c, w, 10.0, lambda c: c.phase == "STANDING_UP")
    assert np.max(np.abs(w.tilt())) < 0.003                 # levelled before balance on
    assert c.mode == "standing_up"
    assert run(c, w, 10.0, lambda c: c.phase == "BALANCING")
    assert np.all(w.legs <= 0.001) and c.mode == "station_keep"


def test_adjust_disabled_stands_up_directly():
    w = World()
    c = make(adjust_enabled=False)
    c.step(w.inputs())
    ok, _ = c.request("balance")
    assert ok and c.phase == "STANDING_UP"


def test_sit_down_until_all_hoofs_then_rest():
    w = World(legs=[0, 0, 0])
    c = make()
    c.step(w.inputs())
    assert c.phase == "BALANCING" and c.mode == "balance"   # auto: no hoof on the floor
    ok, msg = c.request("rest")
    assert ok, msg
    assert c.mode == "sitting_down"
    assert run(c, w, 10.0, lambda c: c.phase == "REST")
    assert all(w.down) and c.mode == "rest"


@pytest.mark.parametrize("speed, tilt, ok", [(0.3, 0.0, False), (0.05, 0.0, True), (0.0, 0.1, False)])
def test_rest_refused_while_moving_fast_or_leaning(speed, tilt, ok):
    w = World(legs=[0, 0, 0])
    c = make()
    c.step(w.inputs())
    w.speed = speed
    inp = w.inputs()
    inp.tilt = (0.0, tilt)
    got, msg = c.request("rest", inp)
    assert got is ok
    if not ok:
        assert "refused" in msg and c.phase == "BALANCING"


def test_refusals_fallen_unknown_and_unsafe_stand_up():
    w = World()
    c = make()
    c.step(w.inputs())
    assert c.request("fly")[0] is False
    w.status = "fallen"
    c.step(w.inputs())
    ok, msg = c.request("balance")
    assert not ok and "fallen" in msg
    w.status = "ok"
    c.step(w.inputs())
    assert c.phase == "REST"
    inp = w.inputs()
    inp.hoof_contact = (True, False, True)
    ok, msg = c.request("balance", inp)
    assert not ok and "hoofs" in msg
    inp = w.inputs()
    inp.tilt = (0.0, 0.3)
    ok, msg = c.request("balance", inp)
    assert not ok and "tilt" in msg


def test_mode_changes_while_balancing_and_watchdog():
    w = World(legs=[0, 0, 0])
    c = make()
    c.step(w.inputs())
    assert c.request("velocity")[0] and c.mode == "velocity"
    assert c.request("navigate")[0] and c.mode == "navigate"
    w.status = "watchdog"
    c.step(w.inputs())
    assert c.mode == "watchdog"
    ok, msg = c.request("balance")
    assert not ok and "watchdog" in msg


def test_a_watchdog_trip_latches_and_recovers_to_rest_with_hysteresis():
    """The trip latches 'watchdog' whatever the status does (no flapping back to a
    balancing mode); it ends at rest, reported, only after the status has been ok with
    every hoof down for watchdog_recovery_time; the user's mode is not restored."""
    w = World(legs=[0, 0, 0])
    c = make(watchdog_recovery_time=1.0)
    c.step(w.inputs())
    assert c.request("velocity")[0]
    w.status = "watchdog"
    modes = []
    for i in range(40):                       # the status flickers while the legs go down
        w.status = "watchdog" if i % 3 == 0 else "ok"
        run(c, w, 0.05)
        modes.append(c.mode)
    assert set(modes) == {"watchdog"}
    assert c.request("velocity")[0] is False   # refused while latched
    w.status = "ok"
    run(c, w, 5.0)                            # legs down (they extend in WATCHDOG), ok for 1 s
    assert all(w.down) and c.mode == "rest" and c.phase == "REST"
    assert ("WATCHDOG", "REST") in [(a, b) for _, a, b in c.transition_log]


def test_reset_onto_the_ball_while_resting_rebalances():
    w = World()
    c = make()
    c.step(w.inputs())
    assert c.phase == "REST"
    w.legs[:] = 0.0                                   # simulator reset: legs up, balancing
    run(c, w, 0.05)
    assert c.phase == "BALANCING"
