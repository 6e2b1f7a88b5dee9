"""Body geometry that is not a dynamic-model parameter: ``config/geometry.yaml``.

``load_geometry()`` returns the validated mapping (m); ``footprint_radius()`` the radius
of the disc about the ball centre that the body covers seen from above, which every
collision check inflates obstacles or domains by.
"""
from __future__ import annotations

from .config import load_yaml
from .params import validate_params

__all__ = ["load_geometry", "footprint_radius"]

_KEYS = {"body_radius"}


def load_geometry() -> dict:
    """The body geometry (m), every key checked finite and positive."""
    raw = load_yaml("ballbot_dynamics", "geometry.yaml")
    if not isinstance(raw, dict) or set(raw) != _KEYS:
        raise ValueError(f"geometry.yaml: expected exactly the keys {sorted(_KEYS)}, got {raw!r}")
    geometry = validate_params(raw, _KEYS, "geometry.yaml")
    for key, value in geometry.items():
        if value <= 0.0:
            raise ValueError(f"geometry.yaml: {key!r} must be > 0, got {value}")
    return geometry


def footprint_radius() -> float:
    """Radius (m) of the body's footprint about the ball centre."""
    return load_geometry()["body_radius"]
