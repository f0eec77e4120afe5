"""Worlds shipped with the project, usable by name (``hospital``, ``escape_small_exit``, ...).

The format and its checks are ``common.world``'s; this package adds the shipped files and the
generators built on the format, so it sits above ``common`` and ``common`` never imports it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from common.world import World, read_world

HERE = Path(__file__).resolve().parent
DEFAULT_WORLD = "hospital"


def shipped() -> list[str]:
    """Names of the shipped worlds."""
    return sorted(p.stem for p in HERE.glob("*.json"))


def resolve(name_or_path: str | Path) -> Path:
    """A path as given, or the shipped world of that name when no such file exists."""
    path = Path(name_or_path)
    if path.exists() or path.suffix == ".json" or len(path.parts) > 1:
        return path
    candidate = HERE / f"{path.name}.json"
    return candidate if candidate.exists() else path


def load_world(name_or_path: str | Path) -> World:
    """Load and validate a world file, or a shipped world by name."""
    return read_world(resolve(name_or_path))


def add_robot_world_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """``--world`` (``what`` the service takes from it) and ``--robot``, for a service of
    one robot's stack that reads the map."""
    parser.add_argument(
        "--world", default=DEFAULT_WORLD, help=f"{what} (a file or shipped name; default hospital)"
    )
    parser.add_argument(
        "--robot",
        help="a fleet's robot (the world's sim.robots) whose own start area this stack is given",
    )


def robot_world(args: argparse.Namespace) -> World:
    """The world of ``--world`` as the robot of ``--robot`` is given it (its own start area)."""
    return load_world(args.world).for_robot(args.robot)
