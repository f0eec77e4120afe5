import math

import numpy as np
import pytest

from common.geometry import segment_distances
from common.world import world_from_dict
from pico.evaluation import escape_lower_bound, past_finish, pocket_depth_reached, shortest_path
from worlds.escape import Pocket, escape_room, pocket_openings


def corridor_world(start):
    """A 1 m wide corridor along +x from x = 0 to 6, closed at x = 0; finish at x = 4."""
    points = [
        {"x": 0.0, "y": -0.5},
        {"x": 6.0, "y": -0.5},
        {"x": 6.0, "y": 0.5},
        {"x": 0.0, "y": 0.5},
    ]
    return world_from_dict(
        {
            "points": points,
            "walls": [[0, 1], [2, 3], [3, 0]],
            "sim": {
                "start": {"x": start[0], "y": start[1], "a": 0.0},
                "finish": [[4.0, -0.5], [4.0, 0.5]],
            },
        }
    )


def test_past_finish_needs_the_whole_footprint_beyond_the_line():
    world = corridor_world((1.0, 0.0))
    assert not past_finish(world, (4.05, 0.0, 0.0))  # the back is 0.05 m short
    assert past_finish(world, (4.11, 0.0, 0.0))
    assert not past_finish(world, (4.15, 0.0, math.pi / 2))  # sideways it is 0.4 m long
    assert past_finish(world, (4.21, 0.0, math.pi / 2))


def test_lower_bound_of_a_straight_run_is_distance_at_the_diagonal_speed():
    world = corridor_world((1.0, 0.0))
    # straight ahead to the line moved 0.1 m on: 3.1 m, at best at 0.5 m/s on each axis at once,
    # sqrt(0.5^2 + 0.5^2) = 0.70711 m/s along the robot's diagonal
    assert escape_lower_bound(world) == pytest.approx(3.1 / 0.70710678, abs=1e-6)
    assert escape_lower_bound(world, speed=0.5) == pytest.approx(3.1 / 0.5, abs=1e-6)


def test_shortest_path_goes_round_a_wall_with_clearance():
    walls = np.array([[1.0, -1.0, 1.0, 1.0]])  # a wall between start and goal
    length = shortest_path(
        np.array([0.0, 0.0]), (np.array([2.0, 0.0]), np.array([2.0, 0.0])), walls, 0.1
    )
    # exact: tangent, arc round the disc of 0.1 m at the wall's end (1, 1), tangent
    d, r = math.sqrt(2.0), 0.1
    tangent = math.sqrt(d * d - r * r)
    arc = r * (2 * math.pi - math.pi / 2 - 2 * math.acos(r / d))
    exact = 2 * tangent + arc
    assert exact - 1e-9 <= length <= exact * 1.01  # corners are polygons of 8 points


def test_segment_distances_hand_cases():
    a = np.array([[0.0, 0.0, 2.0, 0.0]])
    b = np.array(
        [[1.0, -1.0, 1.0, 1.0], [0.0, 1.0, 2.0, 1.0], [3.0, 0.0, 4.0, 0.0], [2.0, 0.0, 3.0, 1.0]]
    )
    np.testing.assert_allclose(segment_distances(a, b), [[0.0, 1.0, 1.0, 0.0]])


def test_how_far_a_run_got_into_a_pocket_is_measured_past_its_mouth_line():
    square = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    pocket = Pocket(side=0, start=1.5, width=0.8, depth=0.7)  # x 1.5-2.3 at y = 0, out is -y
    room = escape_room("t", square, 2, 1.5, 1.0, 4.0, (2.0, 2.0, 0.0), pockets=[pocket])
    [(p0, p1, normal, depth)] = pocket_openings(room["_room"])
    np.testing.assert_allclose([p0, p1, normal], [[1.5, 0.0], [2.3, 0.0], [0.0, -1.0]])
    assert depth == pytest.approx(0.7)
    stays_out = np.array([[2.0, 2.0], [1.9, 0.3], [1.9, 0.01]])
    assert pocket_depth_reached([(p0, p1, normal, depth)], stays_out) == 0.0
    goes_in = np.vstack([stays_out, [[1.9, -0.25], [1.9, -0.1]]])
    assert pocket_depth_reached([(p0, p1, normal, depth)], goes_in) == pytest.approx(0.25)
    beside = np.array([[1.2, -0.5], [2.6, -0.5]])  # past the line, but outside the mouth's ends
    assert pocket_depth_reached([(p0, p1, normal, depth)], beside) == 0.0
