"""Energy conservation without input and friction, from a tilted start."""
import numpy as np
from scipy.integrate import solve_ivp

START = {
    "cart_pole": ([0.0, 0.3], [0.2, 0.0]),
    "planar_ballbot": ([0.0, 0.2], [0.5, 0.0]),
    "ballbot_3d": ([0.0, 0.0, 0.15, 0.2], [0.3, -0.2, 0.1, 0.0]),
    "ballbot_3d_arms": ([0.0, 0.0, 0.4, -0.3, -0.2, 0.5, 0.15, 0.2],
                        [0.3, -0.2, 1.0, 0.5, -0.7, 0.2, 0.1, 0.0]),
}


def test_energy_conserved(model):
    q0, qd0 = (np.asarray(v, float) for v in START[model.name])
    n = model.n
    u = np.zeros(model.m)

    def rhs(_t, x):
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], u)])

    sol = solve_ivp(rhs, (0.0, 1.5), np.concatenate([q0, qd0]), method="DOP853",
                    rtol=1e-11, atol=1e-11, dense_output=False, t_eval=np.linspace(0, 1.5, 31))
    assert sol.success
    E = np.array([sum(model.energy(x[:n], x[n:])) for x in sol.y.T])
    T_final = model.energy(sol.y[:n, -1], sol.y[n:, -1])[0]
    assert T_final > 1.0 * model.energy(q0, qd0)[0]  # it did fall: energy was exchanged
    scale = max(abs(E[0]), T_final)
    assert np.max(np.abs(E - E[0])) / scale < 1e-6
