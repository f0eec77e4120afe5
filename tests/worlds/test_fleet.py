"""Generated fleet hospitals: valid worlds with the cabinets and robots asked for, each robot's
start area its own and clear of every doorway's traffic zone, every cabinet reachable from every
start (the judge's shortest path), and the same world again for the same seed."""

import math

import numpy as np
import pytest

from common.geometry import FOOTPRINT_HALF_LENGTH
from common.paths import shortest_path
from common.traffic import TrafficParams, door_passages
from common.world import world_from_dict
from worlds.fleet import fleet_hospital


@pytest.mark.parametrize(("seed", "robots"), [(2, 3), (17, 4)])
def test_a_fleet_hospital_has_its_robots_and_cabinets_and_every_cabinet_is_reachable(seed, robots):
    world = world_from_dict(fleet_hospital(seed, robots=robots, cabinets=9), "fleet")
    assert len(world.cabinets) == 9 and len(world.doors) == 9
    assert [r.name for r in world.sim.robots] == [f"r{i + 1}" for i in range(robots)]
    zones = door_passages(world.doors, TrafficParams())
    starts = world.robot_starts()
    for start in starts:
        assert not any(zone.contains(start.pose[:2]) for zone in zones)
    # every cabinet and every other start reachable from the first start: all from all
    first = np.array(starts[0].pose[:2])
    goals = [c.target[:2] for c in world.cabinets] + [s.pose[:2] for s in starts[1:]]
    solid, radius = world.static_segments(), FOOTPRINT_HALF_LENGTH
    for goal in goals:
        target = np.array(goal)
        assert math.isfinite(shortest_path(first, (target, target), solid, radius)), goal
    areas = [np.asarray(r.start_area) for r in world.sim.robots]
    for i, a in enumerate(areas):  # no two start areas overlap
        for b in areas[i + 1 :]:
            assert a[:, 0].max() <= b[:, 0].min() or b[:, 0].max() <= a[:, 0].min()


def test_the_same_seed_gives_the_same_world_and_another_seed_another():
    assert fleet_hospital(5) == fleet_hospital(5)
    assert fleet_hospital(5) != fleet_hospital(6)
