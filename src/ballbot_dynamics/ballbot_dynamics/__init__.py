"""ballbot_dynamics: symbolic (CasADi) Euler-Lagrange models of balancing robots. ROS-free.

Models (``load_model(name, params=None)``), SI units, REP-103 axes (x forward, y left,
z up, origin at the ball centre), q in rad unless named a position:

``cart_pole``        q = [x, phi]: cart position (m, actuated by a force), pole lean
                     (positive toward +x). Barto-Sutton-Anderson parameters.
``planar_ballbot``   q = [theta, phi]: ball angle relative to the body (actuated by the
                     drive torque), body lean; ball centre x = r (theta + phi). Table 3.1,
                     I_b = I'yy about the body CoM.
``ballbot_3d``       q = [theta_x, theta_y, phi_x, phi_y]: ball angles, body roll and
                     pitch, orientation R = R_y(phi_y) R_x(phi_x) (pitch, then roll about
                     the pitched x axis); ball centre x = r (theta_x + phi_y),
                     y = r (theta_y - phi_x). No yaw. Table 3.1.
``ballbot_3d_arms``  q = [theta_x, theta_y, arm_left_1, arm_left_2, arm_right_1,
                     arm_right_2, phi_x, phi_y]: body a rigid cylinder, two massless
                     2-DOF arms with end point masses (Table A.1). Joint 1 swings an arm
                     forward (0 hanging down, +pi/2 forward), joint 2 swings it toward +y.

Every model: ``M(q) qdd + C(q, qd) qd + G(q) + D(qd) = B u``, u the actuated generalized
forces (N m, or N for the cart), B a 0/1 selection of the actuated coordinates, D the
optional friction (``forward_dynamics(..., friction=True)``) on the ball/cart coordinates.
M, C qd and G are derived from T and V by ``lagrange.euler_lagrange``; forward dynamics
solve with an LDL^T factorisation of M. Motor currents map to u through ``drive``.
Shape-accelerated structure (thesis ch. 4): index sets on the Model, Gamma, Gamma', K_qs,
K_qx in ``shape``, the property (a)-(i) checker in ``properties``.

Speed: the numeric hot paths (``forward_dynamics``, ``forward_dynamics_batch``,
``rk4_step_function``/``rk4_step``) run as C compiled once per model and parameter set
into ``$BALLBOT_DYNAMICS_CACHE`` (default ``~/.cache/ballbot_dynamics``) when a C compiler
exists; ``BALLBOT_DYNAMICS_COMPILE=0`` or no compiler falls back to CasADi's VM with
identical results. The ``f_*`` CasADi handles stay symbolic (differentiable).

Parameters: ``load_params('cart_pole' | 'ballbot' | 'ballbot_arms' | <model name>,
overrides)`` reads ``config/*.yaml``; ``load_model(name, {'m_a': 2.0})`` overrides.
Models are cached per (name, parameters) in the process.
"""
from __future__ import annotations

from typing import Mapping

from .model import Model
from .params import MODEL_PARAMETER_SET, load_params

__all__ = ["load_model", "load_params", "Model", "MODEL_NAMES", "clear_model_cache"]

MODEL_NAMES = ("cart_pole", "planar_ballbot", "ballbot_3d", "ballbot_3d_arms")

_CACHE: dict = {}


def load_model(name: str, params: Mapping[str, float] | None = None) -> Model:
    """The Model ``name`` with its default parameters updated by ``params``.

    ``params`` may be a full parameter dict (e.g. from ``load_params``) or just the
    overrides; keys must belong to the model's parameter set. Cached per parameters.
    """
    if name not in MODEL_NAMES:
        raise ValueError(f"unknown model {name!r}; expected one of {list(MODEL_NAMES)}")
    p = load_params(MODEL_PARAMETER_SET[name], params)
    key = (name, tuple(sorted(p.items())))
    model = _CACHE.get(key)
    if model is None:
        from .models import BUILDERS
        model = _CACHE[key] = BUILDERS[name](p)
    return model


def clear_model_cache() -> None:
    """Drop the cached models (tests, or to free memory)."""
    _CACHE.clear()
