"""The map's landmarks (services.localizer.landmarks) on hand-worked segments: each segment's
line, the directions that leave a point, the straight tolerance, a free-standing cabinet's
corners, the edges of what is visible and overlaps seen from either end."""

import math

import numpy as np
import pytest

from common.world import world_from_dict
from services.localizer.landmarks import (
    STRAIGHT_TOLERANCE,
    _directions_at,
    junction_sectors,
    line_overlaps,
    map_landmarks,
    segment_lines,
    visible_corners,
)


def test_each_segments_line_has_its_normal_away_from_the_origin():
    segments = np.array(
        [
            [3.0, -1.0, 3.0, 1.0],  # x = 3: phi 0, d 3
            [-3.0, -1.0, -3.0, 1.0],  # x = -3: phi pi, d 3
            [1.0, 2.0, -1.0, 2.0],  # y = 2, drawn leftwards: phi pi / 2, d 2
            [0.0, 2.0, 2.0, 0.0],  # x + y = 2: phi pi / 4, d sqrt 2
            [0.0, -1.0, 1.0, -1.0],  # y = -1: phi -pi / 2, d 1
        ]
    )
    lines = segment_lines(segments)
    np.testing.assert_allclose(
        lines,
        [[0.0, 3.0], [math.pi, 3.0], [math.pi / 2, 2.0], [math.pi / 4, math.sqrt(2)],
         [-math.pi / 2, 1.0]],
        atol=1e-12,
    )  # fmt: skip


def test_the_directions_leaving_a_point_sorted_and_each_once():
    segments = np.array(
        [
            [0.0, 0.0, 2.0, 0.0],  # leaves (0, 0) at 0
            [0.0, 2.0, 0.0, 0.0],  # ends at (0, 0): leaves it at pi / 2
            [0.0, 0.0, 1.0, 0.0],  # at 0 again: once
            [-1.0, -1.0, 1.0, -1.0],  # passes below, not through
        ]
    )
    assert _directions_at(np.array([0.0, 0.0]), segments) == pytest.approx([0.0, math.pi / 2])
    # a point inside a segment: both ways along it
    through = np.array([[-1.0, 1.0, 1.0, -1.0]])
    assert _directions_at(np.array([0.0, 0.0]), through) == pytest.approx(
        [3 * math.pi / 4, 7 * math.pi / 4]
    )
    # near an end (1e-7 m) counts as the end; 1e-5 m from a segment is off it
    assert _directions_at(np.array([2.0, 1e-7]), segments[:1]) == pytest.approx([math.pi])
    assert _directions_at(np.array([1.0, 1e-5]), segments[:1]) == []
    # just beyond an end (t > 1) is not on the segment
    assert _directions_at(np.array([2.5, 0.0]), segments[:1]) == []
    # directions on either side of 0 that are the same to 1e-9 (0 and 2 pi) are one
    wrap = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, -1e-12]])
    assert len(_directions_at(np.array([0.0, 0.0]), wrap)) == 1


def test_a_kink_within_the_straight_tolerance_is_no_corner():
    assert pytest.approx(math.radians(5)) == STRAIGHT_TOLERANCE
    for degrees, corners in [(4.0, 0), (6.0, 2)]:
        a = math.radians(180 - degrees)
        segments = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, math.cos(a), math.sin(a)]])
        sectors = junction_sectors(np.array([0.0, 0.0]), segments)
        assert len(sectors) == corners, degrees
    # a 6 degree kink: a concave sector of 174 degrees and a convex one of 186
    kinds = [(k, round(math.degrees(w))) for k, _, w in sectors]
    assert kinds == [("concave", 174), ("convex", 186)]
    # three walls: every sector between neighbours, the last one wrapping round
    star = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, -1.0, 1.0], [0.0, 0.0, -1.0, -1.0]])
    sectors = junction_sectors(np.array([0.0, 0.0]), star)
    assert [(k, round(math.degrees(s)), round(math.degrees(w))) for k, s, w in sectors] == [
        ("concave", 0, 135),
        ("concave", 135, 90),
        ("concave", 225, 135),
    ]


def free_cabinet_room():
    points = [
        {"x": 0.0, "y": 0.0}, {"x": 4.0, "y": 0.0}, {"x": 4.0, "y": 4.0}, {"x": 0.0, "y": 4.0},
        {"x": 2.0, "y": 2.0}, {"x": 2.5, "y": 2.0}, {"x": 2.5, "y": 2.5}, {"x": 2.0, "y": 2.5},
    ]  # fmt: skip
    return world_from_dict(
        {
            "points": points,
            "walls": [[0, 1], [1, 2], [2, 3], [3, 0]],
            "cabinets": [[[4, 5], [5, 6], [6, 7], [7, 4]]],
        },
        "free_cabinet",
    )


def test_a_free_standing_cabinet_shows_four_convex_corners_and_nothing_inside():
    # the room's corners are concave from inside and, the walls having no thickness, convex
    # from outside; the cabinet's only convex, its inside left out
    landmarks = map_landmarks(free_cabinet_room())
    corners = {
        (float(p[0]), float(p[1]), str(k))
        for p, k in zip(landmarks.points, landmarks.kinds, strict=True)
    }
    assert corners == {
        (0.0, 0.0, "concave"), (4.0, 0.0, "concave"), (4.0, 4.0, "concave"),
        (0.0, 4.0, "concave"), (0.0, 0.0, "convex"), (4.0, 0.0, "convex"),
        (4.0, 4.0, "convex"), (0.0, 4.0, "convex"), (2.0, 2.0, "convex"),
        (2.5, 2.0, "convex"), (2.5, 2.5, "convex"), (2.0, 2.5, "convex"),
    }  # fmt: skip
    assert landmarks.count == 12 and landmarks.sectors.shape == (12, 2)
    assert landmarks.segments.shape == (8, 4) and landmarks.lines.shape == (8, 2)
    # the cabinet's corner at (2, 2) shows the 270 degrees outside it, from 90 degrees round
    (sector,) = [
        s for p, s in zip(landmarks.points, landmarks.sectors, strict=True) if tuple(p) == (2, 2)
    ]
    assert sector == pytest.approx([math.pi / 2, 3 * math.pi / 2])


def test_the_edges_of_visibility():
    landmarks = map_landmarks(free_cabinet_room())
    index = {
        (float(p[0]), float(p[1]), str(k)): i
        for i, (p, k) in enumerate(zip(landmarks.points, landmarks.kinds, strict=True))
    }
    corner = index[(0.0, 0.0, "concave")]
    # the room's corner (0, 0) from (1, 1), facing it (bearing 0)
    facing = np.array([1.0, 1.0, -3 * math.pi / 4])
    assert visible_corners(landmarks, facing, 9.0, 1.0)[corner]
    # range: strictly less than range_max (sqrt 2 = 1.414...)
    assert not visible_corners(landmarks, facing, math.sqrt(2), 1.0)[corner]
    assert visible_corners(landmarks, facing, 1.5, 1.0)[corner]
    # the field of view: the corner at bearing 1.0 rad is out of a half-width of 1.0
    turned = np.array([1.0, 1.0, -3 * math.pi / 4 + 1.0])
    assert not visible_corners(landmarks, turned, 9.0, 1.0)[corner]
    assert visible_corners(landmarks, turned, 9.0, 1.01)[corner]
    # nearer than 0.1 m: not a corner to see
    close = np.array([0.05, 0.05, -3 * math.pi / 4])
    assert not visible_corners(landmarks, close, 9.0, 1.0)[corner]
    # the sector: from (3, 0.2) the corner (0, 0) is 3.8 degrees inside its sector's edge
    # (the wall y = 0), within a margin of 0.1 rad, outside one of 0.05
    low = np.array([3.0, 0.2, math.pi])
    assert not visible_corners(landmarks, low, 9.0, 1.0)[corner]
    assert visible_corners(landmarks, low, 9.0, 1.0, margin=0.05)[corner]
    # and on the other edge (the wall x = 0)
    side = np.array([0.2, 3.0, -math.pi / 2])
    assert not visible_corners(landmarks, side, 9.0, 1.0)[corner]
    assert visible_corners(landmarks, side, 9.0, 1.0, margin=0.05)[corner]
    # the cabinet hides the room's far corner (4, 4) from (1, 1)
    far = index[(4.0, 4.0, "concave")]
    assert not visible_corners(landmarks, np.array([1.0, 1.0, math.pi / 4]), 9.0, 1.0)[far]
    assert visible_corners(landmarks, np.array([3.0, 1.0, math.pi / 2]), 9.0, 1.0)[far]


def test_overlaps_seen_from_either_end_and_partly_off_the_map_segment():
    landmarks = map_landmarks(free_cabinet_room())
    seen = np.array(
        [
            [3.0, 0.1, 1.0, 0.1],  # the bottom wall's x 1..3, drawn backwards: 2 m
            [-1.0, 0.0, 0.5, 0.0],  # from before its start: 0.5 m
            [3.5, 0.0, 6.0, 0.0],  # past its end: 0.5 m
            [5.0, 0.0, 7.0, 0.0],  # beyond it: 1 m apart
        ]
    )
    bottom = [i for i, s in enumerate(landmarks.segments) if tuple(s) == (0.0, 0.0, 4.0, 0.0)]
    overlaps = line_overlaps(landmarks, seen)
    assert overlaps.shape == (4, 8)
    np.testing.assert_allclose(overlaps[:, bottom[0]], [2.0, 0.5, 0.5, -1.0])
