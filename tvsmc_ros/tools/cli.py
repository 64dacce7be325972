"""``tvsmc``: one entry point with subcommands, like ``ros2``.

Each subcommand lives in ``tvsmc_ros/tools/<name>.py`` and exposes ``main(argv) -> int``; the
module is imported only when its subcommand runs, so ``tvsmc sim`` never imports rclpy.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

SUBCOMMANDS: dict[str, str] = {
    "sim": "offline closed-loop simulation of a scenario (no ROS)",
    "run": "start plant, trajectory, controller and recorder, run, analyse, plot",
    "analyze": "metrics tables and plots from recorded bags",
    "play": "republish a recorded bag with its original timing",
    "recover": "rebuild a readable bag from one whose recorder was killed",
    "reproduce": "run the paper's experiments through the ROS graph and write a report",
    "sweep": "Monte Carlo robustness sweep on the offline simulator",
}


def _usage() -> str:
    lines = ["usage: tvsmc <command> [options]", "", "commands:"]
    lines += [f"  {name:<10} {text}" for name, text in SUBCOMMANDS.items()]
    lines += ["", "tvsmc <command> --help for the options of one command"]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(_usage())
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(f"tvsmc: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    try:
        module = importlib.import_module(f"tvsmc_ros.tools.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"tvsmc_ros.tools.{name}":
            print(f"tvsmc: command {name!r} is not available in this build", file=sys.stderr)
            return 2
        raise
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
