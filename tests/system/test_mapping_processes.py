"""Sim, localizer, mapper and planner as their own processes over a router."""

from __future__ import annotations

import numpy as np

from common.geometry import polygon_segments, segment_distances
from common.keys import Keys
from common.messages import Goal, Grid, Path, decode, encode
from pico.stack import Stack
from tests.conftest import wait_until
from worlds import load_world

KEYS = Keys()


def test_a_goal_gets_a_clear_path_from_the_processes(endpoint, tmp_path):
    world = load_world("hospital")
    with Stack(endpoint, log_dir=tmp_path) as stack:
        stack.start_router()
        stack.start_service("sim", "--world", "hospital", "--clock", "realtime")
        for name in ("localizer", "mapper"):
            stack.start_service(name, "--world", "hospital")
        stack.start_service("planner")
        session = stack.session()
        grids: list[Grid] = []
        paths: list[Path] = []
        session.declare_subscriber(
            KEYS.grid, lambda s: grids.append(decode(s.payload.to_bytes(), Grid))
        )
        session.declare_subscriber(
            KEYS.path, lambda s: paths.append(decode(s.payload.to_bytes(), Path))
        )
        wait_until(lambda: len(grids) >= 2, timeout=20, what="grids")
        goal = Goal(stamp=0.0, id=1, x=12.0, y=2.0, a=0.0, kind="waypoint", cabinet=None)
        session.put(KEYS.goal, encode(goal))
        wait_until(lambda: len(paths) > 0, timeout=20, what="a path")
        points = paths[-1].points
        assert paths[-1].goal_id == 1 and len(points) >= 3  # it goes round corners
        np.testing.assert_allclose(points[-1], [12.0, 2.0])
        solids = np.vstack([world.walls, *(polygon_segments(c.polygon) for c in world.cabinets)])
        assert segment_distances(np.hstack([points[:-1], points[1:]]), solids).min() >= 0.2 - 1e-9
        assert grids[-1].occupancy.shape == (grids[-1].height, grids[-1].width)
