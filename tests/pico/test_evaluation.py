import math

import numpy as np
import pytest

from common.geometry import segment_distances
from common.world import world_from_dict
from pico.evaluation import escape_lower_bound, past_finish, shortest_path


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


def test_lower_bound_of_a_straight_run_is_distance_over_half_a_metre_per_second():
    world = corridor_world((1.0, 0.0))
    # straight ahead to the line moved 0.1 m on: 3.1 m at 0.5 m/s
    assert escape_lower_bound(world) == pytest.approx(3.1 / 0.5, abs=1e-6)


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
