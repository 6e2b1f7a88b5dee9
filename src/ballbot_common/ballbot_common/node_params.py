"""Declaring a node's ROS parameters from its package's YAML (the one source of defaults).

The defaults and the checks are ROS-free (``ballbot_dynamics.config``: ``node_defaults``,
``check_value``, the validators); this module declares them on an rclpy node:

* every parameter of ``config/<node>.yaml`` with its description (units, frame);
* read-only unless the node names it in ``dynamic`` with a function that applies a new
  value at run time (``ros2 param set`` on any other is refused, instead of answering
  "successful" and changing nothing);
* a numeric parameter whose validator is ``in_range(low, high)`` carries that range in
  its descriptor, so rclpy refuses values outside it with the range in the message;
* a wrong type, NaN/inf or a failed validator stops the node with ``ParameterError``
  naming the parameter (at start) or refuses the set (at run time).
"""

from __future__ import annotations

from typing import Any, Callable

from ballbot_dynamics.config import ParameterError, Validator, check_value, node_defaults

__all__ = ["declare_from_config", "ParameterError", "node_defaults", "check_value"]


def _descriptor(description: str, default: Any, validator: Validator | None, read_only: bool):
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    d = ParameterDescriptor(description=description, read_only=read_only)
    bounds = getattr(validator, "range", None)
    if bounds is not None and isinstance(default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(bounds[0]),
                                                     to_value=float(bounds[1]), step=0.0)]
    elif bounds is not None and isinstance(default, int) and not isinstance(default, bool):
        d.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]),
                                        step=1)]
    return d


def params_files(argv: list[str] | None = None) -> list[str]:
    """The ``--params-file`` paths of this process's ROS arguments."""
    import sys
    argv = sys.argv if argv is None else argv
    return [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--params-file"]


def _sets(doc: Any, node_name: str, name: str) -> bool:
    """Whether a --params-file document sets ``node_name``'s parameter ``name``."""
    if not isinstance(doc, dict):
        return False
    for key in (node_name, f"/{node_name}", "/**", "**"):
        params = (doc.get(key) or {}).get("ros__parameters") if isinstance(doc.get(key), dict) else None
        if not isinstance(params, dict):
            continue
        here = params
        for part in name.split("."):
            if not isinstance(here, dict) or part not in here:
                break
            here = here[part]
        else:
            return True
        if name in params:
            return True
    return False


def _source(node_name: str, name: str, argv: list[str] | None = None) -> str:
    """Where a parameter's value came from: the params files that set it, else the
    command line or the package default (text appended to an error)."""
    import yaml
    files = []
    for path in params_files(argv):
        try:
            with open(path) as f:
                if _sets(yaml.safe_load(f), node_name, name):
                    files.append(path)
        except (OSError, yaml.YAMLError):
            continue
    if files:
        return f" (set in {', '.join(files)})"
    return " (from the command line or the package's default)"


def declare_from_config(node, package: str, descriptions: dict[str, str],
                        validators: dict[str, Validator] | None = None,
                        filename: str | None = None,
                        dynamic: dict[str, Callable[[Any], None]] | None = None) -> dict[str, Any]:
    """Declare every parameter of the node's YAML; return their checked values.

    ``descriptions`` must describe every parameter; ``validators`` map a name to a
    predicate (``ballbot_dynamics.config``); ``dynamic`` maps the names that may change
    at run time to the function applying a new (checked) value.
    """
    from rcl_interfaces.msg import SetParametersResult

    defaults = node_defaults(package, node.get_name(), filename)
    missing = sorted(set(defaults) - set(descriptions))
    if missing:
        raise ParameterError(f"parameters without a description: {missing}")
    validators = validators or {}
    dynamic = dynamic or {}
    unknown = sorted(set(dynamic) - set(defaults))
    if unknown:
        raise ParameterError(f"dynamic parameters not in the YAML: {unknown}")
    values: dict[str, Any] = {}
    for name, default in defaults.items():
        descriptor = _descriptor(descriptions[name], default, validators.get(name),
                                 read_only=name not in dynamic)
        try:
            value = node.declare_parameter(name, default, descriptor).value
            values[name] = check_value(name, value, default, validators.get(name))
        except ParameterError as exc:
            raise ParameterError(f"{exc}{_source(node.get_name(), name)}") from None
        except Exception as exc:             # rclpy's type and range refusals
            if type(exc).__name__ not in ("InvalidParameterTypeException",
                                          "InvalidParameterValueException"):
                raise
            raise ParameterError(f"parameter '{name}': {exc}{_source(node.get_name(), name)}") from None

    def on_set(params) -> SetParametersResult:
        checked = []
        for param in params:
            if param.name not in dynamic:
                continue                      # read-only ones are refused by rclpy itself
            try:
                checked.append((param.name, check_value(param.name, param.value,
                                                        defaults[param.name],
                                                        validators.get(param.name))))
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        for name, value in checked:
            dynamic[name](value)
            values[name] = value
        return SetParametersResult(successful=True)

    if dynamic:
        node.add_on_set_parameters_callback(on_set)
    return values
