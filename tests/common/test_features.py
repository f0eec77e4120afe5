import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.features import (
    FeatureParams,
    _PrefixSums,
    corner_kind,
    corners_and_edges,
    fit_line,
    intersect,
    scan_points,
    split_and_merge,
)
from common.raycast import cast
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS
from tests.conftest import square_room


def scan_of(segments, pose=(0.0, 0.0, 0.0), noise=0.0, seed=0):
    ranges = cast(pose, np.asarray(segments, dtype=float), ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    rng = np.random.default_rng(seed)
    ranges = np.where(ranges <= 10.0, ranges + rng.uniform(-noise, noise, BEAMS), 0.0)
    return scan_points(ranges, ANGLE_MIN, ANGLE_INCREMENT, 0.01, 10.0)


def test_scan_points_drops_out_of_range_beams_and_converts_to_cartesian():
    ranges = np.zeros(BEAMS)
    ranges[0], ranges[500], ranges[999], ranges[10] = 1.0, 2.0, 3.0, 12.0
    points, beams = scan_points(ranges, ANGLE_MIN, ANGLE_INCREMENT, 0.01, 10.0)
    assert beams.tolist() == [0, 500, 999]
    angle = ANGLE_MIN + 500 * ANGLE_INCREMENT
    np.testing.assert_allclose(points[1], [2 * math.cos(angle), 2 * math.sin(angle)])
    np.testing.assert_allclose(points[0], [math.cos(-2.0), math.sin(-2.0)])


@pytest.mark.parametrize("direction", [0.0, math.pi / 2, 1.0, -2.3])
def test_total_least_squares_fits_any_orientation(direction):
    rng = np.random.default_rng(1)
    t = np.linspace(-1, 1, 50)
    d = np.array([math.cos(direction), math.sin(direction)])
    points = np.array([0.5, -0.3]) + t[:, None] * d + rng.normal(0, 0.002, (50, 2))
    line = fit_line(points)
    assert abs(abs(float(line.direction @ d)) - 1.0) < 1e-4  # y = ax + b fails at pi/2
    assert line.distance(np.array([[0.5, -0.3]]))[0] < 0.002


def test_a_square_room_gives_its_walls_including_those_parallel_to_the_y_axis():
    room = square_room(4.0).walls  # walls at x = +-2 (parallel to y) and y = +-2
    points, beams = scan_of(room, noise=0.01)
    segments = split_and_merge(points, beams)
    # from the centre facing +x the laser (-2..2 rad) sees the wall x = 2 and the walls y = +-2
    # back to x = 2 / tan(2 rad) = -0.915 m
    directions = [abs(float(s.line.direction[0])) for s in segments]
    assert len(segments) == 3
    walls_seen = sorted(round(float(abs(s.line.point @ s.line.normal)), 2) for s in segments)
    assert walls_seen == pytest.approx([2.0] * 3, abs=0.01)
    assert sum(d < 0.01 for d in directions) == 1  # x = 2 is parallel to the robot's y axis
    ends = sorted(float(p[0]) for s in segments for p in (s.start, s.end))
    assert ends[0] == pytest.approx(2 / math.tan(2.0), abs=0.02)


def test_jumps_and_gaps_break_segments_and_short_ones_are_dropped():
    near = [[1.0, -0.5, 1.0, 0.5]]  # a wall 1 m ahead, 1 m wide
    far = [[3.0, -3.0, 3.0, 3.0]]  # another 3 m ahead, seen on both sides of it
    points, beams = scan_of(near + far)
    segments = split_and_merge(points, beams)
    offsets = sorted(round(float(abs(s.line.point @ s.line.normal)), 2) for s in segments)
    assert offsets == [1.0, 3.0, 3.0]
    params = FeatureParams(min_points=10_000)
    assert split_and_merge(points, beams, params) == []


def test_corners_of_a_room_are_concave_and_an_entrance_jamb_is_convex():
    points, beams = scan_of(square_room(4.0).walls)
    corners, edges = corners_and_edges(split_and_merge(points, beams))
    found = sorted((round(float(c.point[0]), 2), round(float(c.point[1]), 2)) for c in corners)
    assert found == [(2.0, -2.0), (2.0, 2.0)]
    assert {c.kind for c in corners} == {"concave"}
    assert sorted(round(float(e.point[1])) for e in edges) == [-2, 2]  # the scan's two ends
    # a jamb: the wall turns away from the robot
    assert (
        corner_kind(np.array([1.0, 0.0]), np.array([1.0, -1.0]), np.array([2.0, 0.0])) == "convex"
    )
    assert (
        corner_kind(np.array([2.0, 2.0]), np.array([2.0, 0.0]), np.array([0.0, 2.0])) == "concave"
    )


def test_intersect_of_two_fitted_lines_and_parallel_lines():
    a = fit_line(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))
    b = fit_line(np.array([[0.0, 2.0], [2.0, 0.0]]))
    np.testing.assert_allclose(intersect(a, b), [1.0, 1.0], atol=1e-12)
    assert intersect(a, fit_line(np.array([[0.0, 1.0], [1.0, 2.0]]))) is None


@given(seed=st.integers(0, 10_000))
@settings(max_examples=50)
def test_the_running_sums_fit_the_same_line_as_a_direct_fit(seed):
    rng = np.random.default_rng(seed)
    points = rng.uniform(-8, 8, size=(2, 2)).mean(axis=0) + rng.normal(0, [1.0, 0.05], (60, 2))
    first, last = sorted(rng.choice(60, size=2, replace=False).tolist())
    direct = fit_line(points[first : last + 1])
    summed = _PrefixSums(points).fit(first, last)
    np.testing.assert_allclose(summed.point, direct.point, atol=1e-9)
    assert abs(float(summed.direction @ direct.direction)) == pytest.approx(1.0, abs=1e-9)


def test_the_seeds_y_ax_b_fit_is_ordinary_least_squares_and_fails_on_a_wall_ahead():
    rng = np.random.default_rng(4)
    x = np.linspace(0.5, 3.0, 40)
    y = 0.5 * x + 1.0 + rng.normal(0.0, 0.01, len(x))
    line = fit_line(np.column_stack([x, y]), "y_ax_b")
    a, b = np.polyfit(x, y, 1)  # the textbook least-squares line, computed independently
    assert line.direction[1] / line.direction[0] == pytest.approx(a, rel=1e-9)
    assert line.point[1] - a * line.point[0] == pytest.approx(b, abs=1e-9)
    # a wall straight ahead, x = 2, with 1 cm of noise: y = ax + b has no slope for it
    wall = np.column_stack([2.0 + rng.normal(0.0, 0.01, 40), np.linspace(-1.0, 1.0, 40)])
    tls, ols = fit_line(wall), fit_line(wall, "y_ax_b")
    assert abs(tls.direction[0]) < math.sin(math.radians(2))  # within 2 degrees of the wall
    assert abs(ols.direction[0]) > math.sin(math.radians(5))  # the seed's fit is off


def test_split_and_merge_fits_each_segment_as_asked():
    x = np.linspace(1.0, 3.0, 30)
    points = np.column_stack([x, 0.3 * x - 0.5])
    beams = np.arange(len(points))
    for fit in ("total_least_squares", "y_ax_b"):
        (segment,) = split_and_merge(points, beams, FeatureParams(fit=fit))
        assert segment.line.direction[1] / segment.line.direction[0] == pytest.approx(0.3)
