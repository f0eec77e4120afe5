import math

import numpy as np
import pytest
from hypothesis import Phase, assume, given, settings
from hypothesis import strategies as st

from common.features import (
    FeatureParams,
    Line,
    Segment,
    _collinear,
    _PrefixSums,
    _runs,
    _split,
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


# ---------------------------------------------------------------------------------------------
# hand-worked cases for each step (lines, runs, splits, merges, corners, edges)

# No shrinking: a failing example is reported as drawn (under the mutation bench a quick fail,
# not minutes of shrinking).
NO_SHRINK = (Phase.explicit, Phase.generate)


def segment_between(start, end, first=0, last=9):
    """A segment from ``start`` to ``end`` on its own line (the line through both ends)."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    direction = (end - start) / np.linalg.norm(end - start)
    return Segment(first, last, Line(start, direction), start, end)


def test_a_line_has_a_left_normal_an_unsigned_distance_and_a_projection():
    # the line through (1, 1) along (0.6, 0.8): its normal is the direction turned +90 degrees,
    # (-0.8, 0.6). (4, 5) = (1, 1) + 5 * (0.6, 0.8) is on it; (2.6, -0.2) = (1, 1) - 2 * normal
    # is 2 m to its right, and projects back onto (1, 1)
    line = Line(np.array([1.0, 1.0]), np.array([0.6, 0.8]))
    np.testing.assert_allclose(line.normal, [-0.8, 0.6])
    points = np.array([[4.0, 5.0], [2.6, -0.2], [1.0 - 1.6, 1.0 + 1.2]])  # the last 2 m left
    np.testing.assert_allclose(line.distance(points), [0.0, 2.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(line.project(points), [[4.0, 5.0], [1.0, 1.0], [1.0, 1.0]])


def test_a_segment_counts_its_points_inclusively_and_measures_its_ends():
    # points 3 .. 7 are five points; from (0, 0) to (3, 4) is 5 m
    segment = segment_between([0.0, 0.0], [3.0, 4.0], first=3, last=7)
    assert segment.count == 5
    assert segment.length == pytest.approx(5.0, abs=1e-12)


def test_scan_points_keeps_ranges_on_both_limits_and_gives_integer_beam_indices():
    # beams at 0.1 + 0.25 k rad; range limits 1 .. 3 m, both valid (a reading of exactly
    # range_min or range_max is a measurement); 0.5 m and 3.5 m are not
    ranges = np.array([0.5, 1.0, 2.0, 3.0, 3.5])
    points, beams = scan_points(ranges, 0.1, 0.25, 1.0, 3.0)
    assert beams.tolist() == [1, 2, 3]
    assert beams.dtype == np.int64
    # beams 1, 2, 3 at 0.35, 0.6, 0.85 rad, 1, 2 and 3 m away
    expected = [[r * math.cos(a), r * math.sin(a)] for r, a in ((1, 0.35), (2, 0.6), (3, 0.85))]
    np.testing.assert_allclose(points, expected, rtol=1e-12)


def test_the_y_ax_b_fit_of_a_wall_straight_ahead_gives_a_unit_near_vertical_direction():
    # x = 2 exactly: cxx = 0, so OLS has no slope; the fit falls back to a slope of +1e12,
    # a direction within 1e-12 of +y (and of unit length, like every direction)
    wall = np.column_stack([np.full(11, 2.0), np.linspace(-1.0, 1.0, 11)])
    line = fit_line(wall, "y_ax_b")
    assert abs(line.direction[0]) < 1e-11 and line.direction[1] == pytest.approx(1.0)
    np.testing.assert_allclose(line.point, [2.0, 0.0], atol=1e-12)
    # x = 2 - 1e-8 y: cxx = 1e-16 * sum(y^2) = 4.4e-16 (below the 1e-12 guard) and
    # cxy = -1e-8 * 4.4 < 0, so the stand-in slope is -1e12: the direction is -y
    leaning = np.column_stack([2.0 - 1e-8 * wall[:, 1], wall[:, 1]])
    assert fit_line(leaning, "y_ax_b").direction[1] == pytest.approx(-1.0)


@pytest.mark.parametrize("slope", [0.3, -2.0, 0.01])
def test_the_y_ax_b_direction_has_unit_length_and_the_ols_slope(slope):
    # a short (0.5 m) noisy line: cxx = sum((x - 0.25)^2) is about 0.04 m^2, far above the
    # 1e-12 guard, so the slope is cxy / cxx, which np.polyfit computes independently
    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 0.5, 12)
    y = slope * x + 0.2 + rng.normal(0.0, 0.005, len(x))
    line = fit_line(np.column_stack([x, y]), "y_ax_b")
    assert float(np.linalg.norm(line.direction)) == pytest.approx(1.0, abs=1e-12)
    assert line.direction[1] / line.direction[0] == pytest.approx(np.polyfit(x, y, 1)[0])


@pytest.mark.parametrize("fit", ["total_least_squares", "y_ax_b"])
@given(seed=st.integers(0, 10_000))
@settings(max_examples=30, deadline=None, phases=NO_SHRINK)
def test_the_running_sums_fit_the_same_line_as_a_direct_fit_of_either_kind(fit, seed):
    # noisy points along a random direction: OLS and TLS differ there, so a range fitted with
    # the other kind of fit would not match
    rng = np.random.default_rng(seed)
    angle = rng.uniform(-1.5, 1.5)
    t = rng.uniform(-2, 2, 40)
    points = np.column_stack([t * math.cos(angle), t * math.sin(angle)])
    points += rng.normal(0, 0.05, (40, 2))
    first, last = sorted(rng.choice(40, size=2, replace=False).tolist())
    direct = fit_line(points[first : last + 1], fit)
    summed = _PrefixSums(points, fit).fit(first, last)
    np.testing.assert_allclose(summed.point, direct.point, atol=1e-9)
    assert abs(float(summed.direction @ direct.direction)) == pytest.approx(1.0, abs=1e-9)


def test_runs_break_at_jumps_and_missing_beams_and_cover_every_point():
    # a wall 1 m ahead, points 0.1 m apart but a 0.2 m step between the third and the
    # fourth (> the 0.15 m jump); beam 7 is missing between the fifth and the sixth points,
    # which are only 0.1 m apart
    points = np.array([[1.0, y] for y in (0.0, 0.1, 0.2, 0.4, 0.5, 0.6, 0.7)])
    beams = np.array([0, 1, 2, 3, 4, 6, 7])
    assert _runs(points, beams, FeatureParams()) == [(0, 2), (3, 4), (5, 6)]
    assert _runs(points[:1], beams[:1], FeatureParams()) == [(0, 0)]  # one point, one run
    assert _runs(np.zeros((0, 2)), np.zeros(0, np.int64), FeatureParams()) == []


def test_a_far_wall_allows_a_wider_step_measured_at_the_nearer_point():
    # the jump is max(0.15 m, 0.05 * range) with the range of the nearer of the two points:
    # at 4 m that is 0.2 m. A step of 0.19 m along the beam is no break (both along x and
    # along y), one of 0.21 m is (from 4 m to 4.21 m: 0.05 * 4.21 = 0.2105 would allow it)
    beams = np.arange(2)
    assert _runs(np.array([[4.0, 0.0], [4.19, 0.0]]), beams, FeatureParams()) == [(0, 1)]
    assert _runs(np.array([[0.0, 4.0], [0.0, 4.19]]), beams, FeatureParams()) == [(0, 1)]
    assert _runs(np.array([[4.0, 0.0], [4.21, 0.0]]), beams, FeatureParams()) == [(0, 0), (1, 1)]
    # each pair's own nearer point: from 4.19 m to 4.395 m (0.205 m) is no break, since
    # 0.05 * 4.19 = 0.2095 m, though it would be at the first point's 4 m (0.2 m)
    three = [0, 1, 2]
    along_x = np.array([[4.0, 0.0], [4.19, 0.0], [4.395, 0.0]])
    assert _runs(along_x, np.array(three), FeatureParams()) == [(0, 2)]
    assert _runs(along_x[:, ::-1], np.array(three), FeatureParams()) == [(0, 2)]  # along y
    # near (1 m) the 0.15 m floor holds: 0.14 m is no break, though 0.05 * 1 m is smaller
    assert _runs(np.array([[1.0, 0.0], [1.0, 0.14]]), beams, FeatureParams()) == [(0, 1)]


def test_split_cuts_a_roof_at_its_ridge_on_either_side_of_the_chord():
    # (0,0) (1,0.1) (2,0.2) (3,0.1) (4,0): the ridge (2, 0.2) is 0.2 m off the chord (the x
    # axis), the other points are on the chords of the two halves. The same mirrored (ridge
    # below the chord) splits the same way
    roof = np.array([[0.0, 0.0], [1.0, 0.1], [2.0, 0.2], [3.0, 0.1], [4.0, 0.0]])
    assert _split(roof, 0, 4, 0.04) == [(0, 2), (2, 4)]
    assert _split(roof * [1.0, -1.0], 0, 4, 0.04) == [(0, 2), (2, 4)]
    # at a threshold of 0.25 m the 0.2 m ridge stays in one piece (0.2 is the distance, not
    # 0.2 times the 4 m chord)
    assert _split(roof, 0, 4, 0.25) == [(0, 4)]
    # a split is for a point *above* the threshold: the ridge at exactly 0.2 m (0.2 * 4 / 4,
    # exact in binary) at a threshold of 0.2 m is no split
    assert _split(roof, 0, 4, 0.2) == [(0, 4)]
    # in a longer run the split falls on the ridge's own index: points 3 .. 7
    padded = np.vstack([np.full((3, 2), 9.0), roof])
    assert _split(padded, 3, 7, 0.04) == [(3, 5), (5, 7)]


def test_split_of_three_points_makes_two_pieces_of_two():
    # the middle point is 0.1 m off the 2 m chord, more than 0.04 m: two pieces of two points
    points = np.array([[0.0, 0.0], [1.0, 0.1], [2.0, 0.0]])
    assert _split(points, 0, 2, 0.04) == [(0, 1), (1, 2)]


def test_split_of_a_run_that_returns_to_its_start_measures_from_that_point():
    # the ends coincide at (1, 0), so there is no chord: the distance is from (1, 0). The
    # inner points are 0.3, hypot(0.2, 0.25) = 0.32 and 0.3 m from it, so the split is at the
    # second one (index 2), not at the largest x (index 1) or the largest y (index 3).
    # Its halves have chords of 0.32 m: (1.3, 0) is 0.075 / 0.32 = 0.23 m off the first and
    # (1.0, 0.3) is 0.06 / 0.32 = 0.19 m off the second, both within 0.25 m
    loop = np.array([[1.0, 0.0], [1.3, 0.0], [1.2, 0.25], [1.0, 0.3], [1.0, 0.0]])
    assert _split(loop, 0, 4, 0.25) == [(0, 2), (2, 4)]


def test_a_slightly_bent_wall_is_split_at_the_bend_and_merged_back():
    # a wall 2 m ahead bent by 2 * atan(0.05 / 2) = 2.9 degrees at y = 0 (41 points, 0.1 m
    # apart): the bend is 0.05 m off the chord, so split_and_merge cuts it there, but the two
    # halves are within merge_angle (4 degrees) and the line fitted to all points (SVD,
    # computed independently here) is within split_threshold of every point: one segment
    y = np.arange(-20, 21) * 0.1
    points = np.column_stack([2.0 + 0.05 * (1 - np.abs(y) / 2), y])
    assert _split(points, 0, 40, 0.04) == [(0, 20), (20, 40)]
    centred = points - points.mean(axis=0)
    normal = np.linalg.svd(centred)[2][1]
    assert np.abs(centred @ normal).max() < 0.04
    (segment,) = split_and_merge(points, np.arange(41))
    assert (segment.first, segment.last) == (0, 40)
    np.testing.assert_allclose(segment.start, [2.0, -2.0], atol=0.03)
    np.testing.assert_allclose(segment.end, [2.0, 2.0], atol=0.03)


def test_segments_of_exactly_min_points_are_kept_and_one_fewer_dropped():
    # two walls, broken by a missing beam: 6 points (indices 0 .. 5) on x = 1, then 5 points
    # (indices 6 .. 10) on x = 2. min_points = 6 keeps the first and drops the second
    first = np.column_stack([np.full(6, 1.0), np.arange(6) * 0.1])
    second = np.column_stack([np.full(5, 2.0), 1.0 + np.arange(5) * 0.1])
    points = np.vstack([first, second])
    beams = np.concatenate([np.arange(6), 10 + np.arange(5)])
    segments = split_and_merge(points, beams, FeatureParams(min_points=6))
    assert [(s.first, s.last, s.count) for s in segments] == [(0, 5, 6)]
    # the segment's ends are its first and last points projected on its line
    np.testing.assert_allclose(segments[0].start, [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(segments[0].end, [1.0, 0.5], atol=1e-12)


def test_split_and_merge_fits_noisy_segments_as_asked():
    # 1 cm of noise about y = 0.3 x - 0.5: OLS (np.polyfit) and TLS (the principal axis, SVD)
    # differ in the 4th digit of the slope, so each fit must be the one asked for
    rng = np.random.default_rng(7)
    x = np.linspace(1.0, 3.0, 30)
    points = np.column_stack([x, 0.3 * x - 0.5 + rng.normal(0.0, 0.01, len(x))])
    beams = np.arange(len(points))
    (ols,) = split_and_merge(points, beams, FeatureParams(fit="y_ax_b"))
    assert ols.line.direction[1] / ols.line.direction[0] == pytest.approx(
        np.polyfit(points[:, 0], points[:, 1], 1)[0], rel=1e-9
    )
    (tls,) = split_and_merge(points, beams)
    axis = np.linalg.svd(points - points.mean(axis=0))[2][0]
    assert tls.line.direction[1] / tls.line.direction[0] == pytest.approx(axis[1] / axis[0])


def test_split_and_merge_of_no_points_is_no_segments():
    assert split_and_merge(np.zeros((0, 2)), np.zeros(0, np.int64)) == []


def test_collinear_needs_two_points_in_each_piece():
    # points on the x axis 0.1 m apart: every piece is on one line. A piece of two points has a
    # direction and merges; a piece of one point (here index 3, and index 0) has none and
    # does not
    points = np.column_stack([np.arange(10) * 0.1, np.zeros(10)])
    sums, params = _PrefixSums(points), FeatureParams()
    assert _collinear(points, (0, 1), (1, 9), params, sums)
    assert _collinear(points, (1, 8), (8, 9), params, sums)
    assert not _collinear(points, (3, 3), (3, 9), params, sums)
    assert not _collinear(points, (0, 3), (3, 3), params, sums)
    assert not _collinear(points, (0, 0), (0, 9), params, sums)


def test_collinear_limits_are_inclusive():
    # pieces on the x axis: directions exactly (1, 0), angle acos(1) = 0 and every point 0 m off
    # the joined line, so they merge even with both limits at 0 ("this collinear are merged")
    points = np.column_stack([np.arange(10) * 0.1, np.zeros(10)])
    params = FeatureParams(merge_angle=0.0, split_threshold=0.0)
    assert _collinear(points, (0, 4), (4, 9), params, _PrefixSums(points))


def test_collinear_needs_both_a_small_angle_and_a_close_joined_line():
    params = FeatureParams()  # 4 degrees, 0.04 m
    # two 2 cm pieces meeting at 30 degrees: every point is within 1 cm of any line through
    # them, but the angle is too large
    t = np.arange(3) * 0.01
    bent = np.vstack([np.column_stack([t, 0 * t]), [[0.02 + 0.01 * math.cos(0.5236), 0.005]]])
    bent = np.vstack([bent, [[0.02 + 0.02 * math.cos(0.5236), 0.01]]])
    assert not _collinear(bent, (0, 2), (2, 4), params, _PrefixSums(bent))
    # two parallel pieces 0.2 m apart (a step in the wall): angle 0 but 0.1 m off the joined
    # line
    x = np.arange(5) * 0.1
    step = np.vstack([np.column_stack([x, 0 * x]), np.column_stack([0.5 + x, 0 * x + 0.2])])
    assert not _collinear(step, (0, 4), (5, 9), params, _PrefixSums(step))


def test_collinear_measures_every_point_of_both_pieces_and_no_other():
    # 40 + 40 points on the x axis (0.1 m apart); an outlier 0.1 m off at the first point of
    # piece a, at the last point of piece b, or just after b (index 80, not part of either).
    # It tilts a piece's line by well under a degree, so only the distance check can refuse
    x = np.arange(81) * 0.1
    params = FeatureParams()
    for index, expected in ((0, False), (79, False), (80, True)):
        points = np.column_stack([x, np.zeros(81)])
        points[index, 1] = 0.1
        sums = _PrefixSums(points)
        assert _collinear(points, (0, 39), (39, 79), params, sums) is expected, index


def test_collinear_measures_the_joined_line_over_both_pieces():
    # a long piece a (4 m) and a short piece b (0.5 m) at 3 degrees: the line fitted to all of
    # them lies along a, within 2 cm of every point; the line of b alone would leave a's far
    # end 4 m * sin(3 deg) = 0.21 m off
    a = np.column_stack([np.arange(41) * 0.1 - 4.0, np.zeros(41)])
    s = np.arange(1, 6) * 0.1
    b = np.column_stack([s * math.cos(math.radians(3)), s * math.sin(math.radians(3))])
    points = np.vstack([a, b])
    joined = fit_line(points)
    assert joined.distance(points).max() < 0.04
    assert _collinear(points, (0, 40), (40, 45), FeatureParams(), _PrefixSums(points))


def test_exactly_collinear_pieces_merge_though_their_dot_product_rounds_above_one():
    # along 5 degrees the two pieces' fitted directions are the same unit vector, whose dot
    # product with itself rounds to 1 + 2.2e-16 (acos of that is a domain error)
    t = np.arange(20) * 0.1
    along = math.radians(5.0)
    points = np.column_stack([1.0 + t * math.cos(along), t * math.sin(along)])
    sums = _PrefixSums(points)
    assert float(sums.fit(0, 9).direction @ sums.fit(9, 19).direction) > 1.0
    assert _collinear(points, (0, 9), (9, 19), FeatureParams(), sums)


def test_collinear_compares_directions_regardless_of_their_sign():
    # a wall along y bent by 1 degree at (2, 0): one half is fitted at +89.5 degrees, the other
    # at -89.5 degrees (the fit's angle is in -90 .. 90): their directions point opposite ways
    # but the halves are 1 degree apart
    up = math.radians(89.5)
    s = np.arange(11) * 0.1
    lower = np.column_stack([2.0 - s[::-1] * math.cos(-up), -s[::-1] * math.sin(-up)])
    upper = np.column_stack([2.0 + s[1:] * math.cos(-up), s[1:] * math.sin(up)])
    points = np.vstack([lower, upper])
    sums = _PrefixSums(points)
    assert float(sums.fit(0, 10).direction @ sums.fit(10, 20).direction) < 0
    assert _collinear(points, (0, 10), (10, 20), FeatureParams(), sums)


def test_intersect_of_hand_made_lines_in_either_order():
    # the x axis and the line through (2, 1) at 45 degrees (y = x - 1) meet at (1, 0); the
    # cross product of their directions is +-1/sqrt(2) depending on the order
    x_axis = Line(np.array([0.0, 0.0]), np.array([1.0, 0.0]))
    diagonal = Line(np.array([2.0, 1.0]), np.array([1.0, 1.0]) / math.sqrt(2))
    np.testing.assert_allclose(intersect(x_axis, diagonal), [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(intersect(diagonal, x_axis), [1.0, 0.0], atol=1e-12)
    # x = 4 and the line through (1, 1) at 30 degrees: y = 1 + 3 tan(30 deg) = 1 + sqrt(3)
    wall = Line(np.array([4.0, 0.0]), np.array([0.0, 1.0]))
    ray = Line(np.array([1.0, 1.0]), np.array([math.cos(math.pi / 6), math.sin(math.pi / 6)]))
    np.testing.assert_allclose(intersect(ray, wall), [4.0, 1.0 + math.sqrt(3)], atol=1e-12)
    # 1e-3 rad apart is not parallel (cross 1e-3 > 1e-6)
    tilted = Line(np.array([0.0, 1.0]), np.array([math.cos(1e-3), math.sin(1e-3)]))
    np.testing.assert_allclose(intersect(x_axis, tilted), [-1.0 / math.tan(1e-3), 0.0])


def test_a_room_corner_whose_wall_ends_line_up_with_the_robot_is_concave():
    # walls x = 1 and y = 1 meeting at (1, 1), their far ends (1, -1) and (-1, 1): the chord
    # between those ends passes through the robot at the origin (no side), and the corner is
    # a room's, seen from inside
    assert corner_kind(np.array([1.0, 1.0]), np.array([1.0, -1.0]), np.array([-1.0, 1.0])) == (
        "concave"
    )
    # the same with the walls given the other way round (the chord turned round)
    assert corner_kind(np.array([1.0, 1.0]), np.array([-1.0, 1.0]), np.array([1.0, -1.0])) == (
        "concave"
    )
    # a corner on its own chord (walls in line) does not stick out towards the robot
    assert corner_kind(np.array([1.0, 0.0]), np.array([1.0, -1.0]), np.array([1.0, 1.0])) == (
        "concave"
    )


def corner_kind_by_wedge(corner, before, after):
    """Reference: the robot (origin) as corner + a * (before - corner) + b * (after - corner);
    it stands within the walls' angle (concave) when a > 0 and b > 0."""
    a, b = np.linalg.solve(np.column_stack([before - corner, after - corner]), -corner)
    return "concave" if a > 0 and b > 0 else "convex"


point = st.tuples(st.floats(-3, 3), st.floats(-3, 3)).map(np.array)


@given(corner=point, before=point, after=point)
@settings(max_examples=200, deadline=None, phases=NO_SHRINK)
def test_corner_kind_matches_whether_the_robot_stands_within_the_walls_angle(corner, before, after):
    v, w = before - corner, after - corner
    assume(abs(v[0] * w[1] - v[1] * w[0]) > 1e-3)
    a, b = np.linalg.solve(np.column_stack([v, w]), -corner)
    assume(min(abs(a), abs(b)) > 1e-6)  # not on a wall's line
    assert corner_kind(corner, before, after) == corner_kind_by_wedge(corner, before, after)


def test_a_room_corner_seen_from_near_it_with_far_wall_ends_is_concave():
    # the robot at the origin, 1.41 m from the room's corner (-1, -1); the walls' seen ends far
    # off at the edges of the laser's view, (6, -1) and (-1, 1.19): the chord between them
    # passes the corner's side of the robot, yet the robot stands within the walls' right angle
    corner = np.array([-1.0, -1.0])
    assert corner_kind(corner, np.array([6.0, -1.0]), np.array([-1.0, 1.19])) == "concave"
    assert corner_kind(corner, np.array([-1.0, 1.19]), np.array([6.0, -1.0])) == "concave"
    # a box's corner at (-1, -1) whose sides run away from the robot: convex
    assert corner_kind(corner, np.array([-3.0, -1.0]), np.array([-1.0, -3.0])) == "convex"


def test_corners_where_neighbours_meet_and_edges_at_every_other_end():
    # a wall far to the right (x = 3), then a room corner: x = 2 up to y = 0.95 and y = 1 from
    # x = 1.95 leftwards. The corner is where their lines meet, (2, 1), 0.05 m from the ends
    segments = [
        segment_between([3.0, -2.0], [3.0, -1.0]),
        segment_between([2.0, -0.5], [2.0, 0.95]),
        segment_between([1.95, 1.0], [0.0, 1.0]),
    ]
    corners, edges = corners_and_edges(segments)
    assert [(c.kind, c.segments) for c in corners] == [("concave", (1, 2))]
    np.testing.assert_allclose(corners[0].point, [2.0, 1.0], atol=1e-12)
    assert [(e.segment, e.side, e.point.tolist()) for e in edges] == [
        (0, "start", [3.0, -2.0]),
        (0, "end", [3.0, -1.0]),
        (1, "start", [2.0, -0.5]),
        (2, "end", [0.0, 1.0]),
    ]
    # the same room corner first: its end and the far wall's start are edges
    corners, edges = corners_and_edges(segments[1:] + segments[:1])
    assert [(c.kind, c.segments) for c in corners] == [("concave", (0, 1))]
    assert [(e.segment, e.side) for e in edges] == [(0, "start"), (1, "end"), (2, "start"),
                                                    (2, "end")]  # fmt: skip


def test_an_entrance_jamb_is_a_convex_corner():
    # the wall y = 1 up to x = 0.45, then the jamb x = 0.5 going away from the robot: the
    # corner (0.5, 1) sticks out towards the robot
    segments = [
        segment_between([-1.0, 1.0], [0.45, 1.0]),
        segment_between([0.5, 1.05], [0.5, 2.0]),
    ]
    corners, edges = corners_and_edges(segments)
    assert [(c.kind, c.segments) for c in corners] == [("convex", (0, 1))]
    np.testing.assert_allclose(corners[0].point, [0.5, 1.0], atol=1e-12)
    assert [(e.segment, e.side) for e in edges] == [(0, "start"), (1, "end")]


def test_ends_farther_apart_than_corner_distance_or_parallel_lines_make_no_corner():
    # x = 2 in two pieces with a 0.1 m gap: close ends, but parallel lines (no intersection)
    gap = [segment_between([2.0, -1.0], [2.0, -0.05]), segment_between([2.0, 0.05], [2.0, 1.0])]
    corners, edges = corners_and_edges(gap)
    assert corners == [] and len(edges) == 4
    # followed by a room corner (y = 1 from x = 1.95): that pair still meets at (2, 1)
    corners, edges = corners_and_edges([*gap, segment_between([1.95, 1.0], [0.0, 1.0])])
    assert [(c.kind, c.segments) for c in corners] == [("concave", (1, 2))]
    assert [(e.segment, e.side) for e in edges] == [(0, "start"), (0, "end"), (1, "start"),
                                                    (2, "end")]  # fmt: skip
    # ends exactly corner_distance apart meet ("this close"): (2, 0.75) and (2, 1), 0.25 m
    exact = [segment_between([2.0, -1.0], [2.0, 0.75]), segment_between([2.0, 1.0], [0.0, 1.0])]
    assert float(np.linalg.norm(exact[1].start - exact[0].end)) == 0.25
    assert len(corners_and_edges(exact, FeatureParams(corner_distance=0.25))[0]) == 1
    # a room corner whose ends are 0.15 m apart: more than 0.12 m, so no corner
    apart = [segment_between([2.0, -1.0], [2.0, 0.85]), segment_between([1.9, 1.0], [0.0, 1.0])]
    assert np.linalg.norm(apart[1].start - apart[0].end) == pytest.approx(math.hypot(0.1, 0.15))
    assert corners_and_edges(apart)[0] == []
    assert len(corners_and_edges(apart, FeatureParams(corner_distance=0.2))[0]) == 1


def test_a_corner_farther_than_three_corner_distances_from_the_wall_end_is_refused():
    # a ends at the origin along the x axis; b starts at (0.05, 0.05) (0.07 m away) and its
    # line meets the x axis 0.30 m (2.5 x 0.12 m) or 0.42 m (3.5 x 0.12 m) behind a's end
    a = segment_between([-1.0, 0.0], [0.0, 0.0])
    for behind, found in ((0.30, True), (0.42, False)):
        direction = np.array([0.05 + behind, 0.05])
        b = segment_between([0.05, 0.05], np.array([0.05, 0.05]) + 2 * direction)
        corners, edges = corners_and_edges([a, b])
        assert (len(corners), len(edges)) == ((1, 2) if found else (0, 4)), behind
        if found:
            np.testing.assert_allclose(corners[0].point, [-behind, 0.0], atol=1e-12)
