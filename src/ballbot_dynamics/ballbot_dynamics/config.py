"""Configuration, the one loader every package calls (ROS-free, the bottom layer).

* ``package_config_path`` / ``load_yaml``: a package's ``config/<file>.yaml``.
* ``node_defaults(package, node)``: the flattened ``ros__parameters`` of a node's
  ``config/<node>.yaml`` (the ``--params-file`` form ``<node>: {ros__parameters: ...}``),
  the one source of every default: ROS nodes declare them (``ballbot_common.node_params``)
  and the ROS-free cores build their typed configurations from them.
* ``build(cls, values)``: a typed (nested dataclass) configuration from flat dotted
  values, every field required, so the cores take typed configs, never dicts keyed by
  ROS parameter names, and no default is written again in Python.
* ``check_value`` and the validators (``positive``, ``non_negative``, ``length``,
  ``one_of``, ``in_range``): type and range checks shared by nodes and cores; a bad value
  raises ``ParameterError`` naming the parameter.

Files are found in two layouts, tried in this order:

Two layouts are supported, tried in this order:

1. next to the source: ``Path(<package>.__file__).parent.parent / 'config'``. This is the
   source tree (``PYTHONPATH=src/<package>``) and a colcon ``--symlink-install``.
2. the installed share directory, ``get_package_share_directory(package) / 'config'``,
   when ``ament_index_python`` is importable (plain colcon install or apt layout).

Deliberately ROS-free: ament_index_python is optional.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
import pathlib
import typing
from typing import Any, Callable, Mapping

import yaml

__all__ = ["package_config_path", "load_yaml", "node_defaults", "ParameterError",
           "check_value", "positive", "non_negative", "length", "one_of", "in_range",
           "Validator", "build"]

#: a predicate on a parameter value: True, or the text of what is wrong
Validator = Callable[[Any], "bool | str"]


class ParameterError(ValueError):
    """A parameter has the wrong type or a value outside its valid range."""


def _source_candidate(package: str) -> pathlib.Path | None:
    try:
        module = importlib.import_module(package)
    except ImportError:
        return None
    file = getattr(module, "__file__", None)
    if not file:
        return None
    return pathlib.Path(file).resolve().parent.parent / "config"


def _share_candidate(package: str) -> pathlib.Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return pathlib.Path(get_package_share_directory(package)) / "config"
    except Exception:  # PackageNotFoundError and friends: not installed there
        return None


def package_config_path(package: str, filename: str) -> pathlib.Path:
    """Path of ``config/<filename>`` of ROS package ``package``.

    Raises FileNotFoundError naming both places tried (a place that could not be
    determined is named as such).
    """
    tried = []
    source = _source_candidate(package)
    if source is not None:
        path = source / filename
        if path.is_file():
            return path
        tried.append(str(path))
    else:
        tried.append(f"<source tree: python package {package!r} not importable>")
    share = _share_candidate(package)
    if share is not None:
        path = share / filename
        if path.is_file():
            return path
        tried.append(str(path))
    else:
        tried.append(f"<share directory of {package!r}: ament_index_python missing or package not installed>")
    raise FileNotFoundError(
        f"config file {filename!r} of package {package!r} not found; tried: " + "; ".join(tried))


def load_yaml(package: str, filename: str) -> Any:
    """Parse ``config/<filename>`` of ``package`` (see package_config_path)."""
    with open(package_config_path(package, filename), "r", encoding="utf-8") as stream:
        return yaml.safe_load(stream)


def node_defaults(package: str, node_name: str, filename: str | None = None) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` in ``config/<filename or node_name>.yaml``,
    flattened to dotted names (``legs: {k: 1}`` -> ``legs.k``)."""
    name = filename or f"{node_name}.yaml"
    data = load_yaml(package, name) or {}
    try:
        params = data[node_name]["ros__parameters"]
    except (KeyError, TypeError) as exc:
        raise ParameterError(f"{package}/config/{name} has no "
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


def check_value(name: str, value: Any, default: Any, validator: Validator | None = None) -> Any:
    """``value`` type-checked against the default's type (an int is accepted for a float),
    NaN/inf refused, then ``validator`` run; raises ParameterError naming ``name``."""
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


def positive(value) -> bool | str:
    return True if value > 0 else "must be > 0"


def non_negative(value) -> bool | str:
    return True if value >= 0 else "must be >= 0"


def length(n: int) -> Validator:
    def validate(value) -> bool | str:
        return True if len(value) == n else f"must have {n} entries"
    return validate


def one_of(*choices) -> Validator:
    def validate(value) -> bool | str:
        return True if value in choices else f"must be one of {list(choices)}"
    return validate


def in_range(low: float, high: float) -> Validator:
    """low <= value <= high; the range is reported (and declared on ROS parameters)."""
    def validate(value) -> bool | str:
        return True if low <= value <= high else f"must be within [{low:g}, {high:g}]"
    validate.range = (low, high)
    return validate


def build(cls, values: Mapping[str, Any], prefix: str = "", where: str = "",
          given: Mapping[str, Any] | None = None):
    """An instance of dataclass ``cls`` from flat dotted ``values`` (``node_defaults``'
    form): field ``f`` reads ``prefix + f``; a dataclass-typed field reads its own fields
    under ``prefix + f + '.'``. Every field must be present (ParameterError naming it and
    ``where``); numbers are type-checked (an int is accepted for a float) and finite;
    lists become tuples. Keys that no field reads are ignored (a node's YAML also holds
    the node's own settings). ``given``: values of fields that come from elsewhere (not
    the YAML), taken as they are."""
    hints = typing.get_type_hints(cls)
    kwargs = dict(given or {})
    for f in dataclasses.fields(cls):
        if f.name in kwargs:
            continue
        kind = hints[f.name]
        name = prefix + f.name
        if dataclasses.is_dataclass(kind):
            kwargs[f.name] = build(kind, values, name + ".", where)
            continue
        if name not in values:
            raise ParameterError(f"{where or cls.__name__}: missing parameter '{name}'")
        value = values[name]
        origin = typing.get_origin(kind) or kind
        default = {bool: False, int: 0, float: 0.0, str: ""}.get(origin)
        if origin in (tuple, list):
            default = []
        value = check_value(name, value, default) if default is not None else value
        kwargs[f.name] = tuple(value) if origin is tuple else value
    return cls(**kwargs)
