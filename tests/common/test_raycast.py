"""Ray casting against hand-worked ranges and an independent reference (each beam's own frame)."""

import math
import warnings

import numpy as np
from hypothesis import Phase, assume, given, settings
from hypothesis import strategies as st

from common.geometry import point_segment_distance
from common.raycast import cast, cast_all_pairs
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS
from tests.conftest import square_room

BEAM_ANGLES = ANGLE_MIN + np.arange(BEAMS) * ANGLE_INCREMENT
# No shrinking: a failing example is reported as drawn. Shrinking one of 40 segments against
# 1000 beams takes minutes (under the mutation bench, a timeout instead of a quick fail).
NO_SHRINK = (Phase.explicit, Phase.generate)


def square_range(angle: float, half: float, x: float = 0.0, y: float = 0.0) -> float:
    """Distance from (x, y) along world angle ``angle`` to the square |x|, |y| <= half."""
    c, s = math.cos(angle), math.sin(angle)
    candidates = []
    if c > 1e-12:
        candidates.append((half - x) / c)
    if c < -1e-12:
        candidates.append((-half - x) / c)
    if s > 1e-12:
        candidates.append((half - y) / s)
    if s < -1e-12:
        candidates.append((-half - y) / s)
    return min(candidates)


def test_centre_of_a_4_by_4_room_matches_hand_computed_ranges():
    walls = square_room(4.0).walls
    ranges = cast((0.0, 0.0, 0.0), walls, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    # straight ahead is 2 m, at 45 degrees the corner at 2*sqrt(2), at +-2 rad the side walls
    middle = BEAMS // 2  # beams 499 and 500 straddle 0 rad
    assert math.isclose(ranges[middle], 2.0 / math.cos(BEAM_ANGLES[middle]), rel_tol=1e-12)
    expected = [square_range(a, 2.0) for a in BEAM_ANGLES]
    np.testing.assert_allclose(ranges, expected, rtol=1e-12)
    assert math.isclose(ranges[0], 2.0 / math.sin(2.0), rel_tol=1e-12)


@given(
    x=st.floats(-1.5, 1.5),
    y=st.floats(-1.5, 1.5),
    yaw=st.floats(-math.pi, math.pi),
)
@settings(max_examples=60, deadline=None, phases=NO_SHRINK)
def test_off_centre_and_rotated_poses_match_the_formula(x, y, yaw):
    walls = square_room(4.0).walls
    ranges = cast((x, y, yaw), walls, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    expected = [square_range(yaw + a, 2.0, x, y) for a in BEAM_ANGLES]
    np.testing.assert_allclose(ranges, expected, rtol=1e-9)


segment = st.tuples(*[st.floats(-6, 6, allow_nan=False)] * 4).filter(
    lambda s: math.hypot(s[2] - s[0], s[3] - s[1]) > 1e-3
)


@given(
    segments=st.lists(segment, min_size=1, max_size=40),
    pose=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-4, 4)),
)
@settings(max_examples=150, deadline=None, phases=NO_SHRINK)
def test_interval_cast_equals_the_all_pairs_cast(segments, pose):
    segs = np.array(segments, dtype=float)
    # the laser sits inside the footprint, never on a wall's line
    assume(point_segment_distance(np.array(pose[:2]), segs).min() > 1e-3)
    fast = cast(pose, segs, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    reference = cast_all_pairs(pose, segs, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    # a beam grazing a segment's end may count as hit by one method only
    both = np.isfinite(fast) & np.isfinite(reference)
    np.testing.assert_allclose(fast[both], reference[both], rtol=1e-7, atol=1e-9)
    assert np.count_nonzero(np.isfinite(fast) != np.isfinite(reference)) <= 2 * len(segs)


def test_segment_behind_the_laser_is_not_seen():
    wall_behind = np.array([[-1.0, -1.0, -1.0, 1.0]])
    assert np.all(np.isinf(cast((0.0, 0.0, 0.0), wall_behind, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)))


def test_no_segments_means_no_returns():
    assert np.all(np.isinf(cast((0.0, 0.0, 0.0), np.zeros((0, 4)), ANGLE_MIN, ANGLE_INCREMENT, 10)))


# ---------------------------------------------------------------------------------------------
# independent reference: each beam in its own frame (the beam along +x), where a segment is hit
# if its ends lie on the two sides of the x axis, at the x where it crosses the axis


GRAZE = 1e-6  # rad: a beam this close to a segment's end may count as hit or not


def reference_ranges(pose, segments, angle_min, angle_increment, beams):
    """(ranges, unsure): the range (m) along each beam, inf if none; ``unsure`` marks the beams
    that pass within GRAZE of a segment's end, where either answer is right."""
    x, y, yaw = pose
    phi = yaw + angle_min + np.arange(beams)[:, None] * angle_increment
    c, s = np.cos(phi), np.sin(phi)
    ends = []
    for ex, ey in (
        (segments[:, 0] - x, segments[:, 1] - y),
        (segments[:, 2] - x, segments[:, 3] - y),
    ):
        ends.append((c * ex + s * ey, -s * ex + c * ey))  # (along the beam, to its left)
    (ax, ay), (bx, by) = ends
    crosses = (ay > 0) != (by > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        at = ax + (bx - ax) * ay / (ay - by)
    ranges = np.where(crosses & (at > 0), at, np.inf).min(axis=1)
    unsure = np.zeros(beams, dtype=bool)
    for qx, qy in ends:
        unsure |= ((qx > 0) & (np.abs(qy) <= GRAZE * np.hypot(qx, qy))).any(axis=1)
    return ranges, unsure


def assert_matches_reference(pose, segments, laser):
    expected, unsure = reference_ranges(pose, segments, *laser)
    for method in (cast, cast_all_pairs):
        got = method(pose, segments, *laser)
        sure = ~unsure
        assert np.array_equal(np.isfinite(got[sure]), np.isfinite(expected[sure])), method
        hit = sure & np.isfinite(expected)
        np.testing.assert_allclose(got[hit], expected[hit], rtol=1e-8, atol=1e-9)


FULL_CIRCLE = (-math.pi, 2 * math.pi / 360, 360)  # 1 degree apart, beam 0 straight behind
SIM_LASER = (ANGLE_MIN, ANGLE_INCREMENT, BEAMS)  # -2 .. 2 rad
LEFT_FAN = (0.5, 0.01, 150)  # 0.5 .. 1.99 rad, none straight ahead


@given(
    segments=st.lists(segment, min_size=1, max_size=12),
    pose=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-4, 4)),
    laser=st.sampled_from([FULL_CIRCLE, SIM_LASER, LEFT_FAN]),
)
@settings(max_examples=120, deadline=None, phases=NO_SHRINK)
def test_both_casts_match_the_per_beam_reference(segments, pose, laser):
    segs = np.array(segments, dtype=float)
    assume(point_segment_distance(np.array(pose[:2]), segs).min() > 1e-3)
    assert_matches_reference(pose, segs, laser)


# ---------------------------------------------------------------------------------------------
# hand-worked casts, for both methods

BOTH = (cast, cast_all_pairs)


def test_near_wall_across_the_whole_fan():
    # a wall 0.5 m ahead, x = 0.5 for |y| <= 3; beams at -60, -30, 0, 30, 60 degrees all hit
    # it, at 0.5 / cos(angle): 1.0, 0.5 / cos(30 deg) = 0.57735, 0.5 m. The wall is seen
    # wider than the fan, so the first and the last beam are hit too.
    laser = (-math.pi / 3, math.pi / 6, 5)
    expected = [1.0, 1 / math.sqrt(3), 0.5, 1 / math.sqrt(3), 1.0]
    wall = np.array([[0.5, -3.0, 0.5, 3.0]])
    # the same wall for a robot at (1, 2) facing +y: 0.5 m ahead is y = 2.5, and the robot's
    # right (-y in its frame) is +x in the world
    turned = np.array([[4.0, 2.5, -2.0, 2.5]])
    for method in BOTH:
        np.testing.assert_allclose(method((0.0, 0.0, 0.0), wall, *laser), expected, rtol=1e-12)
        got = method((1.0, 2.0, math.pi / 2), turned, *laser)
        np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_short_wall_is_seen_by_one_beam_only():
    # 0.2 m of wall 1 m ahead (x = 1, |y| <= 0.1): it spans +-atan(0.1) = +-0.0997 rad, so of
    # the beams at -90, -45, 0, 45, 90 degrees only the one straight ahead meets it, at 1 m.
    # The beams at +-45 degrees would meet the wall's line at sqrt(2) m, beside the wall.
    laser = (-math.pi / 2, math.pi / 4, 5)
    wall = np.array([[1.0, -0.1, 1.0, 0.1]])
    for method in BOTH:
        ranges = method((0.0, 0.0, 0.0), wall, *laser)
        assert ranges.tolist() == [math.inf, math.inf, 1.0, math.inf, math.inf]


# A wall behind the robot, x = -1 for |y| <= 1: seen from the origin it spans 135 .. 225 degrees,
# across the +-180 degree seam. A full-circle laser of 12 beams 30 degrees apart from -180:
# beam 0 (180 deg) meets it at 1 m, beams 1 (-150 deg) and 11 (150 deg) at 1 / cos(30 deg)
# = 1.1547 m (y = -+0.577); beams 2 and 10 (-+120 deg) would meet the line at y = -+1.73, past
# its ends.
SEAM_LASER = (-math.pi, math.pi / 6, 12)
SEAM_RANGES = [1.0, 2 / math.sqrt(3)] + [math.inf] * 9 + [2 / math.sqrt(3)]


def test_wall_behind_across_the_seam_either_way_round():
    upward = np.array([[-1.0, -1.0, -1.0, 1.0]])
    downward = upward[:, [2, 3, 0, 1]]
    for method in BOTH:
        for wall in (upward, downward):
            ranges = method((0.0, 0.0, 0.0), wall, *SEAM_LASER)
            np.testing.assert_allclose(ranges, SEAM_RANGES, rtol=1e-12)


def test_wall_behind_across_the_seam_for_a_turned_robot():
    # the robot at (2, 1) facing +y: 1 m behind it is y = 0, its left is -x; the wall
    # (3, 0) -> (1, 0) is the one above in the robot's frame
    wall = np.array([[3.0, 0.0, 1.0, 0.0]])
    for method in BOTH:
        ranges = method((2.0, 1.0, math.pi / 2), wall, *SEAM_LASER)
        np.testing.assert_allclose(ranges, SEAM_RANGES, rtol=1e-12)


def test_beam_along_a_wall_misses_it_without_a_warning():
    # beams at 0, 90 and 180 degrees; the wall y = 1, |x| <= 1 is parallel to the first (an
    # exact zero denominator), 1 m away along the second, and the third runs along y = 0
    laser = (0.0, math.pi / 2, 3)
    wall = np.array([[-1.0, 1.0, 1.0, 1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for method in BOTH:
            ranges = method((0.0, 0.0, 0.0), wall, *laser)
            assert ranges[0] == math.inf and ranges[2] == math.inf
            assert math.isclose(ranges[1], 1.0, rel_tol=1e-12)


def test_nearest_of_several_walls_along_a_beam():
    # straight ahead: walls at x = 3, 1.5 and 2 (|y| <= 1): the beam's range is 1.5 m;
    # a wall behind (x = -0.5) does not count
    walls = np.array(
        [[3.0, -1.0, 3.0, 1.0], [1.5, -1.0, 1.5, 1.0], [2.0, 1.0, 2.0, -1.0], [-0.5, -1, -0.5, 1]]
    )
    for method in BOTH:
        assert method((0.0, 0.0, 0.0), walls, 0.0, 0.1, 1).tolist() == [1.5]


def test_beam_exactly_through_a_wall_end_hits_it():
    # beams at -45, 0 and 45 degrees; the middle one (0 rad to the last bit) ends exactly on
    # the end (1, 0) of a wall x = 1 going up or down from it: a segment includes its ends, so
    # that beam's range is 1 m. The other two meet the wall's line at y = -+1, past its ends.
    laser = (-math.pi / 4, math.pi / 4, 3)
    walls = [
        [1.0, 0.0, 1.0, 0.5],  # the beam ends on the wall's first end (the cast's low angle)
        [1.0, 0.5, 1.0, 0.0],  # ... on its second end
        [1.0, -0.5, 1.0, 0.0],  # the same below: the end is the cast's high angle
        [1.0, 0.0, 1.0, -0.5],
    ]
    for method in BOTH:
        for wall in walls:
            ranges = method((0.0, 0.0, 0.0), np.array([wall]), *laser)
            assert ranges.tolist() == [math.inf, 1.0, math.inf], (method, wall)


def test_laser_on_a_wall_line_casts_without_a_warning():
    # the wall y = 0, 1 <= x <= 2 lies on the line of the beam at 0 rad: cross products and
    # denominator are exactly 0 (0 / 0). The contract keeps the laser off every wall's line, so
    # only this is checked: no numpy warning, and the beam at 90 degrees misses the wall.
    wall = np.array([[1.0, 0.0, 2.0, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for method in BOTH:
            ranges = method((0.0, 0.0, 0.0), wall, 0.0, math.pi / 2, 2)
            assert ranges[1] == math.inf
