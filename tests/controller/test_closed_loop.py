"""The hospital controller's pure parts (rope and field) on the simulator core, no middleware."""

import math

import numpy as np
import pytest

from common.features import scan_points
from common.geometry import from_frame, relative
from common.world import world_from_dict
from services.controller.potential_field import FieldParams, PotentialField
from services.controller.rope import RopeParams, follow_target, on_rope
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, RANGE_MAX, RANGE_MIN, SimCore


def corridor(width, length=8.0, heading=0.0):
    """A straight corridor along +x, ``width`` wide, closed at both ends; the robot starts at
    its west end facing ``heading`` (rad)."""
    h = width / 2
    corners = [(0.0, -h), (length, -h), (length, h), (0.0, h)]
    return world_from_dict(
        {
            "points": [{"x": x, "y": y} for x, y in corners],
            "walls": [[0, 1], [1, 2], [2, 3], [3, 0]],
            "sim": {"start": {"x": 0.5, "y": 0.0, "a": heading}},
        }
    )


def drive(world, field, goal_x, timeout=30.0):
    """Follow a straight path east from the start to ``x = goal_x`` on the odometry (whose
    frame is the start pose): the truth's (stamp, x) per tick and the core."""
    core, controller, rope = SimCore(world), PotentialField(params=field), RopeParams()
    start = (world.sim.start.x, world.sim.start.y, world.sim.start.a)
    gx, gy, ga = relative(start, (goal_x, start[1], 0.0))  # the goal in the odometry frame
    path, goal = np.array([[0.0, 0.0], [gx, gy]]), (gx, gy, ga)
    tick, track = core.observe(), []
    while tick.stamp < timeout and math.dist(tick.odom[:2], (gx, gy)) > 0.03:
        points, _ = scan_points(tick.ranges, ANGLE_MIN, ANGLE_INCREMENT, RANGE_MIN, RANGE_MAX)
        target = follow_target(np.array(tick.odom[:2]), goal, path, True, rope)
        command, _ = controller.step(tick.stamp, tick.odom, target, points)
        core.set_command(*command)
        tick = core.step()
        track.append((tick.stamp, tick.truth[0]))
    return np.array(track), core


def mean_speed(track, x0, x1):
    """Metres per second of simulated time between crossing x0 and x1 (the truth's)."""
    t0 = track[np.argmax(track[:, 1] >= x0), 0]
    t1 = track[np.argmax(track[:, 1] >= x1), 0]
    return (x1 - x0) / (t1 - t0)


def test_a_wide_corridor_is_driven_on_the_diagonal_at_more_than_065_m_s():
    track, core = drive(corridor(1.2), FieldParams(), goal_x=7.0)
    # the 4 m in the middle, after the first turn to the diagonal and before the slow down
    assert mean_speed(track, 2.0, 6.0) > 0.65
    assert core.collisions == 0 and core.min_clearance >= 0.04
    # the seed's envelope and heading: 0.5 m/s at most in any direction
    seed, _ = drive(corridor(1.2), FieldParams(envelope="disc", heading="travel"), goal_x=7.0)
    assert mean_speed(seed, 2.0, 6.0) == pytest.approx(0.5, abs=0.01)


def test_a_narrow_corridor_is_driven_facing_the_travel_with_the_clearance_kept():
    # 0.55 m wide: the diagonal's strip, 2 x 0.2121 m, would leave 6.3 cm either side, less
    # than its 5 cm margin once the robot is 1.3 cm off the middle; facing the travel (0.4 m
    # wide) leaves 7.5 cm, at 0.5 m/s
    track, core = drive(corridor(0.55), FieldParams(), goal_x=7.0)
    assert core.collisions == 0 and core.min_clearance >= 0.04
    assert mean_speed(track, 2.0, 6.0) == pytest.approx(0.5, abs=0.02)
    assert abs(math.sin(core.truth[2])) < math.sin(math.radians(5))  # facing east


def hallway_and_door(door_width, start):
    """A hallway north of y = 0 (to y = 1.6) and a room south of it (to y = -2), joined by a
    door ``door_width`` wide from x = 0; the robot starts at ``start`` (x, y, heading)."""
    corners = [(-2, 0), (0, 0), (door_width, 0), (4, 0), (4, 1.6), (-2, 1.6), (-2, -2), (4, -2)]
    return world_from_dict(
        {
            "points": [{"x": x, "y": y} for x, y in corners],
            "walls": [[0, 1], [2, 3], [3, 4], [4, 5], [5, 0], [0, 6], [6, 7], [7, 3]],
            "sim": {"start": {"x": start[0], "y": start[1], "a": start[2]}},
        }
    )


def follow(world, rope, waypoints, timeout=20.0):
    """Follow the path ``waypoints`` (world metres) on the coarse rope as the service does: the
    laser points handed to the rope in the odometry frame, the path's direction at the rope's
    target to the field; the core at the end."""
    core, controller = SimCore(world), PotentialField(params=FieldParams())
    start = (world.sim.start.x, world.sim.start.y, world.sim.start.a)
    path = np.array([relative(start, (x, y, 0.0))[:2] for x, y in waypoints])
    goal = (float(path[-1, 0]), float(path[-1, 1]), 0.0)
    tick = core.observe()
    while tick.stamp < timeout and math.dist(tick.odom[:2], goal[:2]) > 0.03:
        points, _ = scan_points(tick.ranges, ANGLE_MIN, ANGLE_INCREMENT, RANGE_MIN, RANGE_MAX)
        seen = from_frame(points, tick.odom)
        position = np.array(tick.odom[:2])
        target = follow_target(position, goal, path, False, rope, seen)
        way = target[2] if target is not None and on_rope(position, goal, rope) else None
        command, _ = controller.step(tick.stamp, tick.odom, target, points, way=way)
        core.set_command(*command)
        tick = core.step()
    return core


@pytest.mark.parametrize("start", [(2.5, 0.8), (3.0, 0.5), (1.5, 0.5)])
def test_a_rope_pulled_in_by_the_jamb_turns_into_a_narrow_door_with_more_room(start):
    # west along the hallway, then south through a 0.65 m door's middle: the 0.7 m rope's line
    # cuts the bend by the east jamb (0.65, 0); pulled in, it keeps the robot nearer the path
    world = hallway_and_door(0.65, (*start, math.pi))
    waypoints = [start, (0.325, start[1]), (0.325, -1.5)]
    cut = follow(world, RopeParams(rope_clearance=0.0), waypoints)
    pulled = follow(world, RopeParams(), waypoints)  # rope_clearance 0.06 m
    assert cut.collisions == pulled.collisions == 0
    assert math.dist(pulled.truth[:2], (0.325, -1.5)) < 0.05  # it got there
    assert pulled.min_clearance >= cut.min_clearance + 0.01
