import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from common.geometry import point_segment_distance
from common.raycast import cast, cast_all_pairs
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS
from tests.conftest import square_room

BEAM_ANGLES = ANGLE_MIN + np.arange(BEAMS) * ANGLE_INCREMENT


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
@settings(max_examples=60, deadline=None)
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
@settings(max_examples=150, deadline=None)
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
