"""Fourth-order double integration used by the shape planner's residual."""
import numpy as np
import pytest

from ballbot_planner.quadrature import Quadrature


def _errors(nodes, h):
    Q = Quadrature(nodes)
    t = h * np.asarray(nodes, float)
    a = np.stack([np.sin(t), np.cos(0.7 * t)], axis=1)
    v, p = Q.integrate(a, h)
    v_ref = np.stack([1 - np.cos(t), np.sin(0.7 * t) / 0.7], axis=1)
    p_ref = np.stack([t - np.sin(t), (1 - np.cos(0.7 * t)) / 0.49], axis=1)
    return np.max(np.abs(v - v_ref)), np.max(np.abs(p - p_ref)), Q, a


def test_uniform_weights_and_fourth_order_convergence():
    Q = Quadrature(np.arange(11))
    assert np.allclose(Q.wv[3] * 24, [-1, 13, 13, -1])       # interior: exact for cubics
    ev1, ep1, _, _ = _errors(np.arange(101), 0.1)            # 10 s at 0.1 s
    ev2, ep2, _, _ = _errors(np.arange(201), 0.05)
    assert ep1 < 2e-5 and ev1 < 5e-6
    assert ep1 / ep2 > 12 and ev1 / ev2 > 12                  # O(h^4)
    # exact for cubic accelerations, also on non-uniform nodes
    nodes = np.array([0, 1, 3, 4, 7, 8, 10, 13])
    Q = Quadrature(nodes)
    t = nodes.astype(float)
    v, p = Q.integrate((t ** 3 - 2 * t)[:, None], 1.0)
    assert np.allclose(v[:, 0], t ** 4 / 4 - t ** 2, atol=1e-9)
    assert np.allclose(p[:, 0], t ** 5 / 20 - t ** 3 / 3, atol=1e-9)


def test_matrices_equal_the_recursion():
    nodes = np.r_[0:100:10, 100, 103]
    _, _, Q, a = _errors(nodes, 0.01)
    v, p = Q.integrate(a, 0.01)
    Lv, Lp = Q.matrices()
    assert np.allclose(0.01 * Lv @ a, v, atol=1e-14)
    assert np.allclose(1e-4 * Lp @ a, p, atol=1e-14)
    with pytest.raises(ValueError):
        Quadrature([0, 2, 2])


@pytest.mark.parametrize("nodes", [np.arange(2), np.arange(3), np.arange(5), np.r_[0:100:10, 100, 103],
                                   np.r_[0:1000:10, 1000, 1001], np.arange(1001)])
def test_position_rows_are_rows_of_the_position_map(nodes):
    """The residual's integration rows (column sums plus a band) equal the dense map's."""
    Q = Quadrature(nodes)
    _, Lp = Q.matrices()
    n = len(nodes)
    rows = np.unique(np.r_[0, 1, n // 2, n - 2, n - 1, np.arange(0, n, 7)].clip(0, n - 1))
    assert np.allclose(Q.position_rows(rows), Lp[rows], rtol=0, atol=1e-12 * np.abs(Lp).max())
