"""Dispatch of ./ballbot: `setup` runs here (system Python); everything else is
handed to ballbot_bringup.cli inside the project's ROS environment, after a cheap
check that the build is current."""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import workspace  # noqa: E402


def main(argv: list[str]) -> int:
    if argv[:1] == ["setup"]:
        return workspace.main(argv[1:])
    try:
        workspace.ensure_setup()
    except workspace.SetupError as exc:
        print(f"ballbot setup: error: {exc}", file=sys.stderr)
        return 1
    python = str(workspace.venv_python())
    os.execve(python, [python, "-m", "ballbot_bringup.cli", *argv], workspace.ros_environment())


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
