"""Locate and read a package's ``config/`` YAML files (shared by every package).

Two layouts are supported, tried in this order:

1. next to the source: ``Path(<package>.__file__).parent.parent / 'config'``. This is the
   source tree (``PYTHONPATH=src/<package>``) and a colcon ``--symlink-install``.
2. the installed share directory, ``get_package_share_directory(package) / 'config'``,
   when ``ament_index_python`` is importable (plain colcon install or apt layout).

Deliberately ROS-free: ament_index_python is optional.
"""
from __future__ import annotations

import importlib
import pathlib
from typing import Any

import yaml

__all__ = ["package_config_path", "load_yaml"]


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
