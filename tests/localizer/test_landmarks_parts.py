"""The map's landmarks (services.localizer.landmarks) on hand-worked segments: each segment's
line, the directions that leave a point, the straight tolerance, a free-standing cabinet's
corners, the edges of what is visible and overlaps seen from either end."""

import math
from typing import Any

import numpy as np
import pytest

from common.world import World, world_from_dict
from services.localizer.landmarks import (
    STRAIGHT_TOLERANCE,
    _directions_at,
    junction_sectors,
    line_overlaps,
    map_landmarks,
    segment_lines,
    visible_corners,
)


def short_wall_room(a: tuple[float, float], b: tuple[float, float]) -> tuple[Any, int]:
    """The 4 m square room with a short wall from ``a`` to ``b``, as landmarks, and the index of
    its concave corner at (4, 0)."""
    corners = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0), a, b]
    points = [{"x": x, "y": y} for x, y in corners]
    walled = map_landmarks(
        world_from_dict({"points": points, "walls": [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5]]})
    )
    (far,) = [
        i
        for i, (p, k) in enumerate(zip(walled.points, walled.kinds, strict=True))
        if tuple(p) == (4.0, 0.0) and k == "concave"
    ]
    return walled, far


def test_each_segments_line_has_its_normal_away_from_the_origin() -> None:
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


def test_the_directions_leaving_a_point_sorted_and_each_once() -> None:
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


def test_a_kink_within_the_straight_tolerance_is_no_corner() -> None:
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


def free_cabinet_room() -> World:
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


def test_a_free_standing_cabinet_shows_four_convex_corners_and_nothing_inside() -> None:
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


def test_the_edges_of_visibility() -> None:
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


def test_overlaps_seen_from_either_end_and_partly_off_the_map_segment() -> None:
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


def test_a_line_through_the_origin_or_nearer_than_a_metre_keeps_its_normal() -> None:
    lines = segment_lines(np.array([[-1.0, -1.0, 1.0, 1.0], [0.0, 0.5, 1.0, 0.5]]))
    # through the origin (d = 0): the normal (-1, 1) / sqrt 2 as it comes
    np.testing.assert_allclose(lines, [[3 * math.pi / 4, 0.0], [math.pi / 2, 0.5]], atol=1e-12)


def test_directions_of_a_junction_where_one_wall_passes_through() -> None:
    # (1, 2) is the start of a wall along +x and lies inside a wall from (0, 1) to (2, 3)
    segments = np.array([[1.0, 2.0, 3.0, 2.0], [0.0, 1.0, 2.0, 3.0]])
    assert _directions_at(np.array([1.0, 2.0]), segments) == pytest.approx(
        [0.0, math.pi / 4, 5 * math.pi / 4]
    )
    # two walls leaving at the same angle (pi / 2) are one direction; 0 and 0.5 rad are two
    same = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 2.0], [0.0, 0.0, 1.0, 0.0]])
    assert _directions_at(np.array([0.0, 0.0]), same) == pytest.approx([0.0, math.pi / 2])
    close = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, math.cos(0.5), math.sin(0.5)]])
    assert _directions_at(np.array([0.0, 0.0]), close) == pytest.approx([0.0, 0.5])
    # 0.5 and -0.3 rad (5.98) are 0.8 rad apart across 0: two directions
    across = np.array(
        [[0.0, 0.0, math.cos(0.5), math.sin(0.5)], [0.0, 0.0, math.cos(-0.3), math.sin(-0.3)]]
    )
    assert _directions_at(np.array([0.0, 0.0]), across) == pytest.approx([0.5, 2 * math.pi - 0.3])
    # three walls, one of them at 2 pi - 1e-12 (the same as 0): three directions, not four
    wrap = np.array(
        [[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -1.0, 0.0],
         [0.0, 0.0, 1.0, -1e-12]]
    )  # fmt: skip
    assert _directions_at(np.array([0.0, 0.0]), wrap) == pytest.approx([0.0, math.pi / 2, math.pi])


def test_a_diamond_cabinet_shows_only_its_outside_corners() -> None:
    # a cabinet turned 45 degrees: its inside bisectors run along the axes
    points = [
        {"x": 0.0, "y": 0.0}, {"x": 4.0, "y": 0.0}, {"x": 4.0, "y": 4.0}, {"x": 0.0, "y": 4.0},
        {"x": 2.0, "y": 1.5}, {"x": 2.5, "y": 2.0}, {"x": 2.0, "y": 2.5}, {"x": 1.5, "y": 2.0},
    ]  # fmt: skip
    world = world_from_dict(
        {
            "points": points,
            "walls": [[0, 1], [1, 2], [2, 3], [3, 0]],
            "cabinets": [[[4, 5], [5, 6], [6, 7], [7, 4]]],
        },
        "diamond",
    )
    landmarks = map_landmarks(world)
    cabinet = [
        (tuple(map(float, p)), str(k))
        for p, k in zip(landmarks.points, landmarks.kinds, strict=True)
        if 1.0 < p[0] < 3.0 and 1.0 < p[1] < 3.0
    ]
    assert sorted(cabinet) == [
        ((1.5, 2.0), "convex"), ((2.0, 1.5), "convex"), ((2.0, 2.5), "convex"),
        ((2.5, 2.0), "convex"),
    ]  # fmt: skip


def test_visibility_range_and_near_occluders() -> None:
    landmarks = map_landmarks(free_cabinet_room())
    index = {
        (float(p[0]), float(p[1]), str(k)): i
        for i, (p, k) in enumerate(zip(landmarks.points, landmarks.kinds, strict=True))
    }
    corner = index[(0.0, 0.0, "concave")]
    # from (3, 0.2) facing the corner, 3.007 m away: out of a 2 m range, in a 3.1 m one
    pose = np.array([3.0, 0.2, math.pi + math.atan2(0.2, 3.0)])
    assert not visible_corners(landmarks, pose, 2.0, 1.0, margin=0.05)[corner]
    assert visible_corners(landmarks, pose, 3.1, 1.0, margin=0.05)[corner]
    # 0.5 m away: near enough to see (more than 0.1 m)
    near = np.array([0.3, 0.4, math.pi + math.atan2(0.4, 0.3)])
    assert visible_corners(landmarks, near, 9.0, 1.0)[corner]
    # a short wall 0.5 m before the corner (4, 0) hides it from (1, 0.5)
    walled, far = short_wall_room((3.5, 0.05), (3.5, 0.3))
    heading = math.atan2(-0.5, 3.0)
    assert not visible_corners(walled, np.array([1.0, 0.5, heading]), 9.0, 1.0)[far]
    # from (1, 2.5) the line passes x = 3.5 at y = 0.42, above the short wall
    assert visible_corners(walled, np.array([1.0, 2.5, math.atan2(-2.5, 3.0)]), 9.0, 1.0)[far]


def test_overlaps_along_a_map_segment_that_does_not_start_at_the_origin() -> None:
    landmarks = map_landmarks(free_cabinet_room())
    (right,) = [i for i, s in enumerate(landmarks.segments) if tuple(s) == (4.0, 0.0, 4.0, 4.0)]
    seen = np.array([[3.9, 1.0, 3.9, 2.5], [4.1, 3.5, 4.1, 5.0], [3.9, -2.0, 3.9, -1.0]])
    np.testing.assert_allclose(line_overlaps(landmarks, seen)[:, right], [1.5, 0.5, -1.0])
    # the top wall runs from (4, 4) to (0, 4): measured from (4, 4) along -x
    (top,) = [i for i, s in enumerate(landmarks.segments) if tuple(s) == (4.0, 4.0, 0.0, 4.0)]
    seen = np.array([[3.0, 3.9, 1.0, 3.9], [-1.0, 4.0, 0.5, 4.0]])
    np.testing.assert_allclose(line_overlaps(landmarks, seen)[:, top], [2.0, 0.5])


def test_an_occluder_a_few_centimetres_before_a_far_corner_hides_it() -> None:
    # a short wall up from (3.9, 0): 0.1 m before the corner (4, 0), 3 m from (1, 0.5); the
    # line of sight stops 0.03 m before the corner, so the wall still cuts it
    walled, far = short_wall_room((3.9, 0.0), (3.9, 0.3))
    pose = np.array([1.0, 0.5, math.atan2(-0.5, 3.0)])
    assert not visible_corners(walled, pose, 9.0, 1.0)[far]


@pytest.mark.parametrize(
    "pose", [(2.001, 1.0, math.pi / 2), (1.0, 2.001, 0.0)], ids=["below", "beside"]
)
def test_a_corner_seen_straight_along_an_axis_is_visible(pose: tuple[float, float, float]) -> None:
    # the free end (2, 2) of a wall down from the top at x = 2, seen from 1 m below it or 1 m
    # to its left, a millimetre off the axis: nothing lies between (the sight line stops 3 cm
    # short of the end, on the robot's side), so it is visible
    walled, _ = short_wall_room((2.0, 4.0), (2.0, 2.0))
    (end,) = [
        i
        for i, (p, k) in enumerate(zip(walled.points, walled.kinds, strict=True))
        if tuple(p) == (2.0, 2.0) and k == "convex"
    ]
    assert visible_corners(walled, np.array(pose), 9.0, 1.0)[end]
