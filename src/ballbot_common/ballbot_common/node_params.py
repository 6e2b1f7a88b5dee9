"""Declaring a node's ROS parameters from its package's YAML (the one source of defaults).

Each node's defaults live in ``<package>/config/<node>.yaml`` in the ``--params-file``
form (``<node>: {ros__parameters: {...}}``), so the same file serves ``ros2 run`` (no
file given: these defaults), launch descriptions (passed as a params file) and tests.
This module imports rclpy types only inside the function, so the package stays usable
without ROS.
"""

from __future__ import annotations

import math
from typing import Any, Callable

from ballbot_dynamics.config import load_yaml


class ParameterError(ValueError):
    """A parameter has the wrong type or a value outside its valid range."""


def node_defaults(package: str, node_name: str, filename: str | None = None) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` in ``config/<filename or node_name>.yaml``."""
    data = load_yaml(package, filename or f"{node_name}.yaml") or {}
    try:
        params = data[node_name]["ros__parameters"]
    except (KeyError, TypeError) as exc:
        raise ParameterError(f"{package}/config/{filename or node_name + '.yaml'} has no "
                             f"'{node_name}: ros__parameters:' section") from exc
    return _flatten(params)


def _flatten(tree: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def declare_from_config(node, package: str, descriptions: dict[str, str],
                        validators: dict[str, Callable[[Any], bool | str]] | None = None,
                        filename: str | None = None) -> dict[str, Any]:
    """Declare every parameter of the node's YAML with its description; return values.

    ``descriptions`` must describe every parameter (units and frame); ``validators``
    map a name to a predicate returning True, or an error text. Wrong types,
    non-finite floats and failed validators raise ParameterError naming the
    parameter, so a malformed parameter stops the node with a clear message.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    defaults = node_defaults(package, node.get_name(), filename)
    missing = sorted(set(defaults) - set(descriptions))
    if missing:
        raise ParameterError(f"parameters without a description: {missing}")
    values: dict[str, Any] = {}
    for name, default in defaults.items():
        descriptor = ParameterDescriptor(description=descriptions[name])
        value = node.declare_parameter(name, default, descriptor).value
        values[name] = check_value(name, value, default, (validators or {}).get(name))
    return values


def check_value(name: str, value: Any, default: Any,
                validator: Callable[[Any], bool | str] | None = None) -> Any:
    """Type-check ``value`` against the default's type, reject NaN/inf, run validator."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, (list, tuple)):
        ok = isinstance(value, (list, tuple))
        value = list(value) if ok else value
    else:
        ok = True
    if not ok:
        raise ParameterError(f"parameter '{name}': expected {type(default).__name__}, "
                             f"got {value!r}")
    numbers = value if isinstance(value, list) else [value]
    if any(isinstance(v, float) and not math.isfinite(v) for v in numbers):
        raise ParameterError(f"parameter '{name}' must be finite, got {value!r}")
    if validator is not None:
        verdict = validator(value)
        if verdict is not True:
            why = verdict if isinstance(verdict, str) else "out of range"
            raise ParameterError(f"parameter '{name}' = {value!r}: {why}")
    return value
