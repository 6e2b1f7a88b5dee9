"""Model parameters: the thesis tables as YAML in ``config/``, validated and overridable.

Parameter sets (``load_params(name)``):

=================  =================  =============================================
name               file               used by
=================  =================  =============================================
``cart_pole``      cart_pole.yaml     ``cart_pole``
``ballbot``        ballbot.yaml       ``planar_ballbot``, ``ballbot_3d`` (Table 3.1)
``ballbot_arms``   ballbot_arms.yaml  ``ballbot_3d_arms`` (Table A.1)
=================  =================  =============================================

A model name is accepted in place of the set name (``load_params('ballbot_3d')`` is
``load_params('ballbot')``). Values are SI (m, kg, kg m^2, N m, N m s/rad, N m/A).
"""
from __future__ import annotations

import math
from typing import Mapping

from .config import load_yaml

__all__ = ["load_params", "validate_params", "PARAMETER_SETS", "MODEL_PARAMETER_SET"]

PACKAGE = "ballbot_dynamics"

PARAMETER_SETS = {
    "cart_pole": "cart_pole.yaml",
    "ballbot": "ballbot.yaml",
    "ballbot_arms": "ballbot_arms.yaml",
}

MODEL_PARAMETER_SET = {
    "cart_pole": "cart_pole",
    "planar_ballbot": "ballbot",
    "ballbot_3d": "ballbot",
    "ballbot_3d_arms": "ballbot_arms",
}

# Keys that must be strictly positive: masses, lengths that enter as lever arms of
# the balancing body, inertias whose zero makes M singular, gravity, drive constant.
_POSITIVE = {"m_c", "m_p", "m_w", "m_b", "m_a", "r", "l", "l_a", "I_w", "I_xx", "I_yy",
             "I_zz", "I_p", "g", "K_t"}
# Keys that may be zero (friction, optional arm inertias, offsets, smoothing).
_NON_NEGATIVE = {"D_c", "D_v", "I_a_xx", "I_a_yy", "I_a_zz", "d_y", "coulomb_smoothing"}


def _set_name(name: str) -> str:
    if name in PARAMETER_SETS:
        return name
    if name in MODEL_PARAMETER_SET:
        return MODEL_PARAMETER_SET[name]
    raise ValueError(f"unknown parameter set or model {name!r}; expected one of "
                     f"{sorted(set(PARAMETER_SETS) | set(MODEL_PARAMETER_SET))}")


def validate_params(params: Mapping[str, float], allowed: set[str] | None = None,
                    where: str = "parameters") -> dict:
    """Return a float copy of ``params``; raise ValueError on any bad entry.

    Unknown keys (not in ``allowed``), non-numeric or non-finite values, non-positive
    masses/lengths/inertias and negative friction are rejected, with the key named.
    """
    out = {}
    for key, value in params.items():
        if allowed is not None and key not in allowed:
            raise ValueError(f"{where}: unknown parameter {key!r}; known: {sorted(allowed)}")
        if isinstance(value, bool):
            raise ValueError(f"{where}: parameter {key!r} must be a number, got {value!r}")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: parameter {key!r} must be a number, got {value!r}") from None
        if not math.isfinite(number):
            raise ValueError(f"{where}: parameter {key!r} must be finite, got {value!r}")
        if key in _POSITIVE and number <= 0.0:
            raise ValueError(f"{where}: parameter {key!r} must be > 0, got {number!r}")
        if key in _NON_NEGATIVE and number < 0.0:
            raise ValueError(f"{where}: parameter {key!r} must be >= 0, got {number!r}")
        out[key] = number
    return out


def load_params(name: str, overrides: Mapping[str, float] | None = None) -> dict:
    """Parameters of set (or model) ``name`` from its YAML, with ``overrides`` applied.

    ``overrides`` may only name keys the YAML defines, e.g.
    ``load_params('ballbot_arms', {'m_a': 2.0})`` for a 2 kg arm payload.
    Raises ValueError for unknown names/keys and invalid values.
    """
    set_name = _set_name(name)
    raw = load_yaml(PACKAGE, PARAMETER_SETS[set_name])
    if not isinstance(raw, dict):
        raise ValueError(f"{PARAMETER_SETS[set_name]}: expected a mapping of parameters")
    params = validate_params(raw, None, PARAMETER_SETS[set_name])
    if overrides:
        params.update(validate_params(overrides, set(params), f"overrides of {set_name!r}"))
    return params
