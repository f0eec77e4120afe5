"""Map landmarks: junction sectors worked out by hand, visibility, line overlaps."""

import math

import numpy as np
import pytest

from common.world import world_from_dict
from services.localizer.landmarks import (
    junction_sectors,
    line_overlaps,
    map_landmarks,
    visible_corners,
)
from tests.conftest import inner_wall_room
from worlds import load_world


def test_a_t_junction_is_two_concave_corners_and_a_straight_wall():
    # a wall along x with a wall going up from (0, 0): from above, two 90 degree rooms
    segments = np.array([[-2.0, 0.0, 2.0, 0.0], [0.0, 0.0, 0.0, 2.0]])
    sectors = junction_sectors(np.array([0.0, 0.0]), segments)
    assert [(k, round(math.degrees(s)), round(math.degrees(w))) for k, s, w in sectors] == [
        ("concave", 0, 90),
        ("concave", 90, 90),
    ]


def test_an_l_corner_is_concave_inside_and_convex_outside_and_a_free_end_is_convex():
    segments = np.array([[0.0, 0.0, 2.0, 0.0], [0.0, 0.0, 0.0, 2.0]])
    sectors = junction_sectors(np.array([0.0, 0.0]), segments)
    assert [(k, round(math.degrees(w))) for k, _, w in sectors] == [
        ("concave", 90),
        ("convex", 270),
    ]
    (end,) = junction_sectors(np.array([2.0, 0.0]), segments)
    assert end[0] == "convex" and end[2] == pytest.approx(2 * math.pi)
    assert junction_sectors(np.array([5.0, 5.0]), segments) == []


def test_the_hospital_has_the_landmarks_of_its_map():
    landmarks = map_landmarks(load_world("hospital"))
    points = {
        (round(p[0], 2), round(p[1], 2), str(k))
        for p, k in zip(landmarks.points, landmarks.kinds, strict=True)
    }
    assert (1.5, 4.0, "convex") in points  # the jamb of door 0 on the hallway wall
    assert (0.0, 0.0, "concave") in points  # the building's corner, from inside
    assert (0.8, 0.4, "convex") in points  # cabinet 0's front corner
    # cabinet 0 stands against the outer wall: its corners there are concave from the room
    # only, and nothing is inside the cabinet
    at_wall = [
        s
        for p, s in zip(landmarks.points, landmarks.sectors, strict=True)
        if np.allclose(p, [0.8, 0.0])
    ]
    assert len(at_wall) == 1 and math.degrees(at_wall[0][0]) == pytest.approx(90)
    assert len(landmarks.lines) == len(landmarks.segments) == 21 + 6 * 4


def test_visibility_needs_range_view_sector_and_a_clear_line_of_sight():
    # a 4 x 4 room with an inner wall from (0, -2) to (0, 0): the robot at (-1, 0.5) facing +x
    landmarks = map_landmarks(inner_wall_room())
    visible = visible_corners(landmarks, np.array([-1.0, 0.5, 0.0]), range_max=9.0, fov_half=1.95)
    seen = {
        (round(p[0], 1), round(p[1], 1), str(k))
        for p, k in zip(landmarks.points[visible], landmarks.kinds[visible], strict=True)
    }
    assert (0.0, 0.0, "convex") in seen  # the inner wall's free end
    assert (0.0, -2.0, "concave") in seen  # the T-junction, from this side
    assert (2.0, -2.0, "concave") not in seen  # behind the inner wall
    assert (-2.0, 2.0, "concave") not in seen  # 2.16 rad to the left: out of the field of view
    assert (2.0, 2.0, "concave") in seen
    # facing the other way, the corner behind comes into view
    visible = visible_corners(
        landmarks, np.array([-1.0, 0.5, math.pi]), range_max=9.0, fov_half=1.95
    )
    seen = {(round(p[0], 1), round(p[1], 1)) for p in landmarks.points[visible]}
    assert (-2.0, 2.0) in seen and (2.0, 2.0) not in seen


def test_line_overlap_along_a_map_segment():
    landmarks = map_landmarks(
        world_from_dict({"points": [{"x": 0, "y": 0}, {"x": 4, "y": 0}], "walls": [[0, 1]]})
    )
    seen = np.array([[3.0, 0.1, 5.0, 0.1], [-2.0, 0.0, -1.0, 0.0], [1.0, 0.0, 2.0, 0.0]])
    np.testing.assert_allclose(line_overlaps(landmarks, seen)[:, 0], [1.0, -1.0, 1.0])
