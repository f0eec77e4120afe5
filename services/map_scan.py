"""The shell of the per-scan services that work on the robot's map (localizer, mapper).

It lives in the services layer, not in ``common.service``, because a map named by ``--world``
may be a shipped world, which only ``worlds`` (a layer above ``common``) knows.
"""

from __future__ import annotations

import argparse

from common.service import C, ScanService, Service
from common.session import SessionOptions
from common.world import World
from worlds import add_robot_world_arguments, robot_world


class MapScanService(ScanService[C]):
    """A per-scan service that works on the robot's map, named by ``--world``."""

    def __init__(self, options: SessionOptions, config: C | None = None, *, world: World) -> None:
        super().__init__(options, config)
        self.world = world

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        add_robot_world_arguments(parser, "the map")

    @classmethod
    def from_args(cls, args: argparse.Namespace, options: SessionOptions, config: C) -> Service[C]:
        return cls(options, config, world=robot_world(args))
