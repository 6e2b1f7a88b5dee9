"""Finding installed ROS 2 packages and executables, as `ros2 run` does.

Looks through ``AMENT_PREFIX_PATH`` (the project's ``install/`` overlay and the venv
underlay, or ``/opt/ros/jazzy`` on an apt install) without needing the ros2 CLI.
"""

from __future__ import annotations

import os
from pathlib import Path


class NotFoundError(LookupError):
    """A package or executable is not installed in any prefix of AMENT_PREFIX_PATH."""


def prefixes() -> list[Path]:
    return [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def package_prefix(package: str) -> Path:
    """The install prefix that holds ``package`` (its ament resource marker)."""
    for prefix in prefixes():
        if (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).exists():
            return prefix
    raise NotFoundError(f"package '{package}' not found in AMENT_PREFIX_PATH "
                        f"({os.environ.get('AMENT_PREFIX_PATH', '')!r})")


def package_share(package: str) -> Path:
    return package_prefix(package) / "share" / package


def executables(package: str) -> list[str]:
    lib = package_prefix(package) / "lib" / package
    if not lib.is_dir():
        return []
    return sorted(f.name for f in lib.iterdir() if f.is_file() and os.access(f, os.X_OK))


def find_executable(package: str, executable: str) -> Path:
    """``lib/<package>/<executable>`` in the prefix of ``package``."""
    path = package_prefix(package) / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        available = ", ".join(executables(package)) or "none"
        raise NotFoundError(f"no executable '{executable}' in package '{package}' "
                            f"(available: {available})")
    return path
