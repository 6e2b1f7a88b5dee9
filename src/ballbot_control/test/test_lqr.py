import numpy as np
import pytest

from ballbot_control import lqr


@pytest.mark.parametrize("rate", [200.0, 500.0])
def test_design_is_stable_and_factors_the_lqr(rate):
    d = lqr.design("ballbot_3d", dt=1.0 / rate)
    for axis, pd in d.items():
        assert pd.spectral_radius < 1.0
        assert np.all(pd.closed_loop_poles.real < 0)
        K = pd.K
        # the cascade is the LQR state feedback split in two loops
        assert pd.outer.kp == pytest.approx(K[0] / K[1])
        assert pd.outer.kd == pytest.approx(K[2] / K[1])
        assert pd.inner.k_angle == pytest.approx(K[1])
        # restoring signs: a positive lean error needs a positive ball torque (b < 0)
        assert pd.plane.b < 0 and pd.inner.k_angle < 0 and pd.outer.kp > 0 and pd.outer.kd > 0
        # K is optimal: the Riccati residual vanishes
        Az, Bz = lqr.position_coordinates(pd.plane)
        assert np.all(np.linalg.eigvals(Az - Bz @ K[None]).real < 0)


def test_planes_follow_the_model_sign_conventions():
    planes = lqr.plane_models("ballbot_3d")
    for p in planes.values():
        assert p.a > 0                      # gravity: the body falls
        assert p.k_acc == pytest.approx(8.4, rel=0.05)   # ~13.4 deg per 2 m/s^2 (thesis 4.2.6)
    # I_xx (roll) differs from I_yy (pitch): the planes are designed separately
    assert planes["x"].a != planes["y"].a


def test_verify_cascade_detects_an_unstable_loop():
    d = lqr.design("ballbot_3d", dt=0.005)["x"]
    bad = lqr.OuterGains(-d.outer.kp, d.outer.kd)       # positive position feedback
    assert lqr.verify_cascade(d.plane, d.inner, bad, 0.005) > 1.0
    weak = lqr.InnerGains(-1.0, -1.0, 0.0, d.inner.ff_angle, d.inner.ff_accel)   # cannot hold the body
    assert lqr.verify_cascade(d.plane, weak, d.outer, 0.005) > 1.0


def test_design_raises_on_unstable_sampling():
    w = lqr.load_design()
    with pytest.raises(ValueError, match="unstable"):
        lqr.design("ballbot_3d", w, dt=0.2)


def test_arms_model_design():
    d = lqr.design("ballbot_3d_arms", dt=0.005)
    assert all(pd.spectral_radius < 1 for pd in d.values())


def test_outer_lag_is_verified():
    # one period of outer-loop delay is harmless for the robot without arms at 200 Hz...
    lqr.design("ballbot_3d", dt=0.005, outer_lag=True)
    lqr.design("ballbot_3d", dt=0.002, outer_lag=True)
    # ...but not for the heavier arms model (fast pole near -83 rad/s) at 200 Hz
    with pytest.raises(ValueError):
        lqr.design("ballbot_3d_arms", dt=0.005, outer_lag=True)
    lqr.design("ballbot_3d_arms", dt=0.002, outer_lag=True)
