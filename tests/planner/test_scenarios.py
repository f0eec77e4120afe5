"""Map and plan with the simulator core in the loop (no middleware), the robot standing where it
can see: an object on the route, a closed door, a person standing in a doorway."""

import copy
import itertools
import math

import numpy as np

from common.geometry import box_polygon, polygon_segments, segment_distances
from common.world import world_from_dict
from services.mapper.grid import (
    GridGeometry,
    GridParams,
    beam_cells,
    occupancy_percent,
    prior,
    update,
)
from services.planner.planner import CostGrid, PlannerParams, path_valid, plan
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS, RANGE_MAX, SimCore
from worlds import load_world

PARAMS = GridParams()
ANGLES = ANGLE_MIN + np.arange(BEAMS) * ANGLE_INCREMENT


def hospital(**sim):
    raw = copy.deepcopy(load_world("hospital").raw)
    raw["sim"].update({"objects": [], "movers": [], **sim})
    return world_from_dict(raw, "hospital variant")


def look_and_plan(world, goal, ticks=20):
    """The plan from the start on the prior alone, and again after ``ticks`` scans mapped."""
    core = SimCore(world, seed=0)
    geometry = GridGeometry.around(world, PARAMS.resolution, PARAMS.margin)
    logodds = prior(world, geometry, PARAMS)
    seen = (logodds != 0).reshape(-1)

    def cost_grid():
        occupancy = occupancy_percent(logodds, seen.reshape(logodds.shape))
        origin = (geometry.origin_x, geometry.origin_y)
        return CostGrid.from_occupancy(occupancy, origin, PARAMS.resolution, PlannerParams().cost)

    start = core.truth[:2]
    before = plan(cost_grid(), start, goal, PlannerParams())
    tick = core.observe()
    for _ in range(ticks):
        free, hit = beam_cells(
            geometry, tick.truth, tick.ranges.astype(float), ANGLES, RANGE_MAX, 3.0
        )
        update(logodds, free, hit, PARAMS)
        seen[free] = seen[hit] = True
        tick = core.step()
    grid = cost_grid()
    return before, plan(grid, start, goal, PlannerParams()), grid


def distance_to(points, outline):
    """Nearest approach (m) of a path to an outline's segments."""
    return float(segment_distances(np.hstack([points[:-1], points[1:]]), outline).min())


def crossing_x(points, y):
    """Where a path crosses the line y = ``y``."""
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        if (y0 - y) * (y1 - y) <= 0 and y0 != y1:
            return x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    raise AssertionError("the path does not cross")


def test_an_object_on_the_route_is_seen_mapped_and_planned_around():
    box = [[4.0, 4.55], [4.4, 4.55], [4.4, 4.95], [4.0, 4.95]]
    world = hospital(start={"x": 1.0, "y": 4.75, "a": 0.0}, objects=[{"polygon": box}])
    before, after, grid = look_and_plan(world, (8.0, 4.75))
    outline = polygon_segments(np.array(box))
    assert distance_to(before.points, outline) == 0.0  # straight through it
    assert not path_valid(grid.blocked, before.cells)  # the new grid blocks the old path
    assert distance_to(after.points, outline) >= 0.20


def test_a_closed_door_sends_the_path_through_another_door():
    # door 6 (x 8.0-8.8 on the wall y = 5.5) is closed; room 5's other door is x 6.0-6.6
    world = hospital(start={"x": 8.4, "y": 4.75, "a": math.pi / 2}, doors_closed=[6])
    before, after, _ = look_and_plan(world, (8.4, 7.0))
    assert 8.0 < crossing_x(before.points, 5.5) < 8.8
    assert 6.0 < crossing_x(after.points, 5.5) < 6.6


def test_a_person_standing_in_a_doorway_makes_the_path_take_the_other_door():
    person = {
        "length": 0.3, "width": 0.4, "velocity": 0.1, "trigger_radius": 0.0,
        "init_pose": [6.3, 5.5, 0.0], "final_pose": [6.31, 5.5, 0.0],
    }  # fmt: skip
    world = hospital(
        start={"x": 6.3, "y": 4.75, "a": math.pi / 2}, doors_closed=[], movers=[person]
    )
    before, after, _ = look_and_plan(world, (6.3, 7.0))
    assert 6.0 < crossing_x(before.points, 5.5) < 6.6
    assert 8.0 < crossing_x(after.points, 5.5) < 8.8
    outline = polygon_segments(box_polygon(6.3, 5.5, 0.0, 0.3, 0.4))
    assert distance_to(after.points, outline) > 0.5
