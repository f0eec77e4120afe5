"""A fleet's world file (``sim.robots``): where each robot starts, the world each robot's
stack is given (its own start area), and what cannot be a fleet's start, refused naming the
entry."""

import math
import re

import numpy as np
import pytest

from common.world import SINGLE_ROBOT, WorldError
from tests.conftest import QUIET, at, fleet_room, square_room

AREA = [[-1.0, 1.0], [1.0, 1.0], [1.0, 3.0], [-1.0, 3.0]]


def test_a_world_without_robots_has_one_at_its_start():
    (only,) = square_room(noise=QUIET).robot_starts()
    assert (only.name, only.pose) == (SINGLE_ROBOT, (0.0, 0.0, 0.0))
    world = fleet_room([at("a", 0.0, 0.0, 7.0), {"name": "b", "start_area": AREA}])
    assert [(s.name, s.pose) for s in world.robot_starts()] == [
        ("a", (0.0, 0.0, pytest.approx(7.0 - 2 * math.pi))),
        ("b", (0.0, 2.0, 0.0)),
    ]


@pytest.mark.parametrize(
    ("robots", "sim", "message"),
    [
        ([at("a", 0, 0)], {"start": {"x": 0.0, "y": 0.0}}, "sim.start: with sim.robots, each"),
        ([at("a", 0.0, 0.0), at("a", 2.0, 0.0)], {}, "sim.robots[1].name: 'a' names two robots"),
        (
            [at("a", 0.0, 0.0), at("b", 0.15, 0.0)],
            {},
            "sim.robots[1]: the robot's footprint at (0.15, 0.0) overlaps sim.robots[0] ('a')",
        ),
        ([at("a", 3.95, 0.0)], {}, "sim.robots[0]: the robot's footprint at (3.95, 0.0) overlaps"),
        ([{"name": "a"}], {}, "sim.robots[0]: a robot needs a start or a start_area"),
        ([at("sim", 0.0, 0.0)], {}, "sim.robots[0].name: 'sim' is a key of its own"),
        ([at("scan", 0.0, 0.0)], {}, "sim.robots[0].name: 'scan' is a key of its own"),
        ([at("A", 0.0, 0.0)], {}, "sim.robots[0].name: "),
        (
            [{**at("a", 2.0, 2.0), "start_area": [[-1.0, -1.0], [1.0, -1.0], [0.0, 1.0]]}],
            {},
            "sim.robots[0].start: the start is outside its start_area",
        ),
    ],
)
def test_a_fleet_start_that_cannot_be_is_refused_naming_the_entry(robots, sim, message):
    with pytest.raises(WorldError, match="^fleet_room: " + re.escape(message)):
        fleet_room(robots, **sim)


def test_each_robots_stack_is_given_its_own_start_area():
    world = fleet_room([at("a", 0.0, 0.0), {"name": "b", "start_area": AREA}])
    assert world.for_robot(None) is world and world.for_robot("a") is world  # a has none
    np.testing.assert_array_equal(world.for_robot("b").start_area, AREA)
    with pytest.raises(ValueError, match=r"has no robot 'c' \(its robots: a, b\)"):
        world.for_robot("c")
    with pytest.raises(ValueError, match=r"has no robot 'a' \(it has a single robot\)"):
        square_room(noise=QUIET).for_robot("a")
