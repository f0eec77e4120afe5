"""Geometry helpers against hand-worked cases and an independent dense-sampling reference."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.geometry import (
    box_hits,
    box_polygon,
    compose,
    footprint_clearance,
    footprint_extent,
    point_in_polygon,
    point_segment_distance,
    polygon_segments,
    relative,
    segment_distances,
    segments_cross,
    segments_touch,
    wrap_angle,
    wrap_angles,
)

HL, HW = 0.10, 0.20  # the contract's footprint: 0.2 m along x, 0.4 m along y
MAX_STEP = 5e-4  # spacing of the reference's samples along a segment (m)
ZERO_BAND = 1e-3  # reference distances in (0, ZERO_BAND] are too close to call

# ---------------------------------------------------------------------------------------------
# independent reference: dense sampling, written without the module's helpers


def _to_robot(xs, ys, pose):
    """World points into the robot frame (rotation by -yaw after translation)."""
    x, y, a = pose
    dx, dy = xs - x, ys - y
    return math.cos(a) * dx + math.sin(a) * dy, -math.sin(a) * dx + math.cos(a) * dy


def _dist_points_to_segment(px, py, x1, y1, x2, y2):
    vx, vy = x2 - x1, y2 - y1
    length2 = vx * vx + vy * vy
    if length2 == 0.0:
        return np.hypot(px - x1, py - y1)
    t = np.clip(((px - x1) * vx + (py - y1) * vy) / length2, 0.0, 1.0)
    return np.hypot(px - (x1 + t * vx), py - (y1 + t * vy))


def reference_clearance(pose, segment, hl=HL, hw=HW):
    """(distance, step): sampled distance between the footprint box and one world segment.

    The true distance lies in [distance - step / 2, distance]: every sample is a point of the
    segment (or of the box), and the closest point of the segment is within step / 2 of a sample.
    """
    x1, y1, x2, y2 = segment
    length = math.hypot(x2 - x1, y2 - y1)
    n = max(2000, math.ceil(length / MAX_STEP) + 1)
    step = length / (n - 1)
    t = np.linspace(0.0, 1.0, n)
    lx, ly = _to_robot(x1 + t * (x2 - x1), y1 + t * (y2 - y1), pose)
    outside_x = np.maximum(np.abs(lx) - hl, 0.0)
    outside_y = np.maximum(np.abs(ly) - hw, 0.0)
    from_segment = float(np.min(np.hypot(outside_x, outside_y)))
    # points along the box edges, distance to the segment (also in the robot frame)
    (ax, bx), (ay, by) = _to_robot(np.array([x1, x2]), np.array([y1, y2]), pose)
    s = np.linspace(-1.0, 1.0, 2000)
    edge_x = np.concatenate([s * hl, s * hl, np.full_like(s, hl), np.full_like(s, -hl)])
    edge_y = np.concatenate([np.full_like(s, hw), np.full_like(s, -hw), s * hw, s * hw])
    from_box = float(np.min(_dist_points_to_segment(edge_x, edge_y, ax, ay, bx, by)))
    return min(from_segment, from_box), step


coord = st.floats(-1.5, 1.5, allow_nan=False)
segment_st = st.tuples(coord, coord, coord, coord)
pose_st = st.tuples(
    st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-math.pi, math.pi, allow_nan=False)
)


@settings(max_examples=300, deadline=None)
@given(pose=pose_st, segments=st.lists(segment_st, min_size=1, max_size=3))
def test_footprint_clearance_matches_dense_sampling(pose, segments):
    refs = [reference_clearance(pose, seg) for seg in segments]
    ref = min(r for r, _ in refs)
    step = max(s for _, s in refs)
    got = footprint_clearance(pose, np.array(segments, dtype=float))
    assert got <= ref + 1e-9
    assert got >= ref - step / 2 - 1e-9
    if ref == 0.0:
        assert got == 0.0
    elif ref > ZERO_BAND:
        assert got > 0.0


@settings(max_examples=300, deadline=None)
@given(
    segment=segment_st,
    hl=st.floats(0.05, 0.5),
    hw=st.floats(0.05, 0.5),
)
def test_box_hits_matches_dense_sampling(segment, hl, hw):
    ref, _ = reference_clearance((0.0, 0.0, 0.0), segment, hl, hw)
    hit = bool(box_hits(np.array([segment], dtype=float), hl, hw)[0])
    if ref == 0.0:
        assert hit
    elif ref > ZERO_BAND:
        assert not hit


@settings(max_examples=150, deadline=None)
@given(
    pose=pose_st,
    segment=segment_st,
    hl=st.floats(0.05, 0.5),
    hw=st.floats(0.05, 0.5),
)
def test_footprint_clearance_other_box_sizes(pose, segment, hl, hw):
    ref, step = reference_clearance(pose, segment, hl, hw)
    got = footprint_clearance(pose, np.array([segment], dtype=float), hl, hw)
    assert ref - step / 2 - 1e-9 <= got <= ref + 1e-9


WALL_X1 = np.array([[1.0, -1.0, 1.0, 1.0]])  # a wall at x = 1 from y = -1 to 1


def test_clearance_hand_cases():
    # facing the wall the box reaches 0.1 m forward; turned by 90 degrees it reaches 0.2 m
    assert footprint_clearance((0.0, 0.0, 0.0), WALL_X1) == pytest.approx(0.9, abs=1e-12)
    assert footprint_clearance((0.0, 0.0, math.pi / 2), WALL_X1) == pytest.approx(0.8, abs=1e-12)
    assert footprint_clearance((0.0, 0.0, math.pi), WALL_X1) == pytest.approx(0.9, abs=1e-12)
    # beyond the end of the wall the closest features are the wall end and a box corner
    far = footprint_clearance((0.0, 3.0, 0.0), WALL_X1)
    assert far == pytest.approx(math.hypot(1.0 - 0.1, 3.0 - 0.2 - 1.0), abs=1e-12)


def test_clearance_overlap_touch_and_empty():
    assert footprint_clearance((0.95, 0.0, 0.0), WALL_X1) == 0.0  # wall through the box
    assert footprint_clearance((1.0, 0.0, 0.0), WALL_X1) == 0.0  # wall through the centre
    # exactly touching (binary-exact numbers): counts as contact
    assert footprint_clearance((0.875, 0.0, 0.0), WALL_X1, 0.125, 0.25) == 0.0
    # a segment wholly inside the box
    inside = np.array([[-0.05, -0.1, 0.05, 0.1]])
    assert footprint_clearance((0.0, 0.0, 0.0), inside) == 0.0
    assert footprint_clearance((0.0, 0.0, 0.0), np.zeros((0, 4))) == math.inf


def test_box_hits_hand_cases():
    local = np.array(
        [
            [0.5, -1.0, 0.5, 1.0],  # beside the box
            [0.05, -1.0, 0.05, 1.0],  # through the box
            [-0.05, 0.0, 0.05, 0.0],  # inside
            [0.1, 0.3, 0.3, 0.1],  # diagonal past the corner (0.1, 0.2): misses by 0.1/sqrt2
            [0.0, 0.25, 0.25, 0.0],  # diagonal clipping the corner
        ]
    )
    assert box_hits(local, HL, HW).tolist() == [False, True, True, False, True]


def test_box_hits_counts_a_segment_ending_exactly_on_each_edge():
    """A segment that stops exactly on an edge hits the box: "touch or cross" is the contract.

    The box is 0.25 m by 0.5 m (|x| <= 0.125, |y| <= 0.25) so that every edge and every end
    below is a binary-exact number; each segment comes from outside, straight at one edge, and
    ends on it (given both ways round). The last two stop 0.125 m short of the front and the
    back edge.
    """
    local = np.array(
        [
            [0.5, 0.0, 0.125, 0.0],  # ends on the front edge x = 0.125
            [-0.5, 0.0, -0.125, 0.0],  # ends on the back edge x = -0.125
            [0.0, 0.5, 0.0, 0.25],  # ends on the left edge y = 0.25
            [0.0, -0.5, 0.0, -0.25],  # ends on the right edge y = -0.25
            [0.5, 0.0, 0.25, 0.0],  # 0.125 m ahead of the front edge
            [-0.5, 0.0, -0.25, 0.0],  # 0.125 m behind the back edge
        ]
    )
    expected = [True, True, True, True, False, False]
    assert box_hits(local, 0.125, 0.25).tolist() == expected
    reversed_ends = local[:, [2, 3, 0, 1]]
    assert box_hits(reversed_ends, 0.125, 0.25).tolist() == expected


# ---------------------------------------------------------------------------------------------
# angles and poses

angle_st = st.floats(-100.0, 100.0, allow_nan=False)


@given(angle=angle_st)
def test_wrap_angle_range_and_equivalence(angle):
    w = wrap_angle(angle)
    assert -math.pi < w <= math.pi
    turns = (angle - w) / (2 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9)
    v = float(wrap_angles(np.array([angle]))[0])
    assert -math.pi < v <= math.pi
    assert math.cos(v - w) == pytest.approx(1.0, abs=1e-12)


def test_wrap_angles_works_in_double_precision_for_float32_input():
    """A float32 array is wrapped in float64 (the declared ``FloatArray``), not in float32.

    100.0 and 3.0 are exact in float32. 100 rad wraps to 100 - 16 turns = 100 - 32 pi
    = -0.53096... rad; float32 arithmetic would be about 2e-6 rad off, and would nudge 3.0
    (already inside (-pi, pi]) by one float32 step.
    """
    got = wrap_angles(np.array([100.0, 3.0], dtype=np.float32))
    assert got.dtype == np.float64
    assert got[0] == pytest.approx(100.0 - 32.0 * math.pi, abs=1e-12)
    assert got[1] == pytest.approx(3.0, abs=1e-12)


def test_wrap_angle_hand_cases():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(0.5 + 2 * math.pi) == pytest.approx(0.5)
    assert wrap_angle(-0.5 - 4 * math.pi) == pytest.approx(-0.5)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angles(np.array([-math.pi, math.pi, 3 * math.pi / 2])).tolist() == pytest.approx(
        [math.pi, math.pi, -math.pi / 2]
    )


pose3 = st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-10, 10))


def _same_pose(p, q):
    assert p[0] == pytest.approx(q[0], abs=1e-9)
    assert p[1] == pytest.approx(q[1], abs=1e-9)
    assert abs(wrap_angle(p[2] - q[2])) < 1e-9


@given(base=pose3, delta=pose3)
def test_compose_and_relative_are_inverses(base, delta):
    _same_pose(relative(base, compose(base, delta)), delta)
    _same_pose(compose(base, relative(base, delta)), delta)
    assert -math.pi < compose(base, delta)[2] <= math.pi


def test_compose_hand_case():
    # one metre forward while facing +y from (1, 2)
    _same_pose(compose((1.0, 2.0, math.pi / 2), (1.0, 0.0, 0.0)), (1.0, 3.0, math.pi / 2))
    _same_pose(relative((1.0, 2.0, math.pi / 2), (1.0, 3.0, 0.0)), (1.0, 0.0, -math.pi / 2))


# ---------------------------------------------------------------------------------------------
# points, segments, polygons


def test_point_segment_distance_hand_case():
    points = np.array([[0.0, 1.0], [2.0, 1.0], [-3.0, 0.0]])
    segments = np.array([[-1.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 2.0]])
    expected = [[1.0, 0.0], [math.sqrt(2.0), 2.0], [2.0, 3.0]]
    got = point_segment_distance(points, segments)
    assert got.shape == (3, 2)
    np.testing.assert_allclose(got, expected, atol=1e-12)
    # a zero-length segment is a point
    assert point_segment_distance(np.array([[3.0, 4.0]]), np.zeros((1, 4)))[0, 0] == 5.0


@pytest.mark.parametrize(
    ("first", "second", "cross"),
    [
        ([0, 0, 2, 2], [0, 2, 2, 0], True),  # an X
        ([0, 0, 2, 0], [1, -1, 1, 1], True),  # a plus
        ([0, 0, 1, 0], [1, 0, 1, 1], False),  # shared endpoint
        ([0, 0, 2, 0], [1, 0, 1, 1], False),  # T: an endpoint on the other's interior
        ([0, 0, 1, 0], [0, 1, 1, 1], False),  # parallel
        ([0, 0, 2, 0], [1, 0, 3, 0], False),  # collinear overlap
        ([0, 0, 1, 0], [2, -1, 2, 1], False),  # would cross if extended
        # short segments: 0.5 m each at right angles, a cross product of 0.25 (not ~1)
        ([0, 0, 0.5, 0], [0.25, -0.25, 0.25, 0.25], True),
        ([0, 0, 2, 0], [1, 1, 1, 0], False),  # T: an endpoint *ending* on the other's middle
        ([0, 0, 1, 0], [1.5, -1, 1.5, 1], False),  # would cross if extended by half (t = 1.5)
    ],
)
def test_segments_cross(first, second, cross):
    a, b = np.array(first, dtype=float), np.array(second, dtype=float)
    assert segments_cross(a, b) is cross
    assert segments_cross(b, a) is cross


U_SHAPE = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]], dtype=float)


@pytest.mark.parametrize(
    ("point", "inside"),
    [
        ((0.5, 0.5), True),
        ((0.5, 2.5), True),  # left arm
        ((2.5, 2.5), True),  # right arm
        ((1.5, 2.0), False),  # in the notch
        ((1.5, 0.5), True),  # below the notch
        ((-0.5, 1.0), False),
        ((3.5, 1.0), False),
        ((1.5, 3.5), False),
    ],
)
def test_point_in_polygon(point, inside):
    assert point_in_polygon(point, U_SHAPE) is inside
    assert point_in_polygon(point, U_SHAPE[::-1]) is inside  # orientation does not matter


# a right triangle away from the axes; its slanted edge is the line x + y = 6 (m)
TRIANGLE = np.array([[1, 1], [5, 1], [1, 5]], dtype=float)


@pytest.mark.parametrize(
    ("point", "inside"),
    [
        ((2.9, 3.0), True),  # x + y = 5.9: 0.1 m inside the slanted edge (along x)
        ((3.1, 3.0), False),  # x + y = 6.1: 0.1 m outside it
        ((2.0, 3.9), True),  # x + y = 5.9 again, 0.1 m below the edge (along y)
        ((2.0, 4.1), False),  # 0.1 m above it
        ((1.5, 1.5), True),  # near the right-angle corner (1, 1)
        ((0.9, 3.0), False),  # left of the vertical edge x = 1
    ],
)
def test_point_in_polygon_slanted_edge(point, inside):
    """The U shape has only axis-parallel edges; a slanted one checks where a crossing lies."""
    assert point_in_polygon(point, TRIANGLE) is inside
    assert point_in_polygon(point, TRIANGLE[::-1]) is inside


def test_polygon_segments_closes_the_outline():
    """Each corner to the next and the last back to the first, as floats (m) from integers."""
    got = polygon_segments([[0, 0], [2, 0], [0, 1]])
    assert got.dtype == np.float64
    assert got.tolist() == [[0, 0, 2, 0], [2, 0, 0, 1], [0, 1, 0, 0]]


def test_box_polygon_hand_cases():
    """Corners front-left, rear-left, rear-right, front-right (counter-clockwise), in metres."""
    # facing +y (a = pi/2) from (1, 2), 4 m long and 2 m wide: the front is at y = 2 + 2 = 4,
    # the rear at y = 0; the box's left (+y in its frame) is world -x, at x = 1 - 1 = 0
    np.testing.assert_allclose(
        box_polygon(1.0, 2.0, math.pi / 2, 4.0, 2.0),
        [[0.0, 4.0], [0.0, 0.0], [2.0, 0.0], [2.0, 4.0]],
        atol=1e-12,
    )
    # a 3-4-5 heading, cos a = 0.8 and sin a = 0.6, 10 m by 5 m at (1, -2): the box-frame corner
    # (hl, hw) = (5, 2.5) turns to (5 * 0.8 - 2.5 * 0.6, 5 * 0.6 + 2.5 * 0.8) = (2.5, 5), and
    # (-5, 2.5) to (-5.5, -1); the other two are their opposites through the centre
    np.testing.assert_allclose(
        box_polygon(1.0, -2.0, math.atan2(0.6, 0.8), 10.0, 5.0),
        [[3.5, 3.0], [-4.5, -3.0], [-1.5, -7.0], [6.5, -1.0]],
        atol=1e-12,
    )


# ---------------------------------------------------------------------------------------------
# segment pairs: touch and distance


def _orientation(ax, ay, bx, by, cx, cy):
    """The turn a -> b -> c: +1 left, -1 right, 0 collinear (exact for integers)."""
    cross = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    return (cross > 0) - (cross < 0)


def _reference_touch(f, g):
    """Orientation test: two non-parallel segments meet iff neither has both ends strictly on
    one side of the other's line. Parallel pairs (and points) never count, as documented."""
    if (f[2] - f[0]) * (g[3] - g[1]) - (f[3] - f[1]) * (g[2] - g[0]) == 0:
        return False
    g_sides = _orientation(*f, *g[:2]) * _orientation(*f, *g[2:])
    f_sides = _orientation(*g, *f[:2]) * _orientation(*g, *f[2:])
    return g_sides <= 0 and f_sides <= 0


int_segment_st = st.tuples(*[st.integers(-3, 3)] * 4)


@settings(max_examples=300, deadline=None)
@given(
    first=st.lists(int_segment_st, min_size=1, max_size=3),
    second=st.lists(int_segment_st, min_size=1, max_size=3),
)
def test_segments_touch_matches_orientation_test(first, second):
    """Integer ends (m) on a small grid: touches at ends and T junctions come up often, and
    every product is exact, so the orientation reference has no rounding to allow for."""
    got = segments_touch(np.array(first, dtype=float), np.array(second, dtype=float))
    expected = [[_reference_touch(f, g) for g in second] for f in first]
    assert got.tolist() == expected


def test_segments_touch_hand_cases():
    """Each of the four ends touching exactly counts; a miss, an extension, parallels do not."""
    first = np.array([[0, 0, 2, 0]], dtype=float)  # along x, 2 m
    second = np.array(
        [
            [1, -1, 1, 1],  # a plus: both at their middles
            [1, 0, 1, 1],  # starts on first's middle (u = 0)
            [1, 1, 1, 0],  # ends on first's middle (u = 1)
            [2, 0, 3, 1],  # starts at first's end (t = 1, u = 0)
            [-1, -1, 0, 0],  # ends at first's start (t = 0, u = 1)
            [1, 0.5, 1, 1.5],  # above first: would reach it if extended back (u = -0.5)
            [3, -1, 3, 1],  # beyond first's end: first would reach it if extended (t = 1.5)
            [0, 1, 2, 1],  # parallel, 1 m away
            [1, 0, 3, 0],  # collinear and overlapping: parallel, so not counted
        ],
        dtype=float,
    )
    expected = [True, True, True, True, True, False, False, False, False]
    assert segments_touch(first, second).tolist() == [expected]
    assert segments_touch(second, first).tolist() == [[e] for e in expected]


def test_segments_touch_is_quiet_for_parallel_pairs():
    """A parallel pair divides by zero (x / 0, and 0 / 0 when collinear); the answer is False
    without a RuntimeWarning (it runs on every landmark sight line, every scan)."""
    first = np.array([[0, 0, 2, 0]], dtype=float)
    parallel = np.array([[0, 1, 2, 1], [1, 0, 3, 0]], dtype=float)  # 1 m apart; collinear
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert segments_touch(first, parallel).tolist() == [[False, False]]


def test_segment_distances_hand_cases():
    """Each of the four end-to-segment distances is the unique nearest in one pair (m).

    F0 runs along x from (0, 0) to (4, 0); F1 up x = 0 from y = 2 to 5.
    S0 (x = 2, y 1..3): its start (2, 1) is 1 above F0; F1 and S0 overlap in y by 1, 2 apart.
    S1 from (1, -1) to (3, 1) crosses F0 at (2, 0); from F1's start (0, 2) to S1's line
    y = x - 2 the foot is (2, 0), on S1, at |0 - 2 - 2| / sqrt 2 = 2 sqrt 2.
    S2 (x = 6, y -3..3): 2 from F0's end (4, 0); 6 from F1 (overlap in y).
    S3 from (3, 5) down to (3, 1): its end is 1 above F0; 3 from F1 (overlap in y).
    """
    first = np.array([[0, 0, 4, 0], [0, 2, 0, 5]], dtype=float)
    second = np.array([[2, 1, 2, 3], [1, -1, 3, 1], [6, -3, 6, 3], [3, 5, 3, 1]], dtype=float)
    expected = [[1.0, 0.0, 2.0, 1.0], [2.0, 2.0 * math.sqrt(2.0), 6.0, 3.0]]
    got = segment_distances(first, second)
    assert got.shape == (2, 4)
    np.testing.assert_allclose(got, expected, atol=1e-12)
    np.testing.assert_allclose(segment_distances(second, first), np.transpose(expected), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    first=st.lists(segment_st, min_size=1, max_size=3),
    second=st.lists(segment_st, min_size=1, max_size=3),
)
def test_segment_distances_match_dense_sampling(first, second):
    """Sampling ``f`` densely, the nearest sample's exact distance to ``g`` is at least the
    true distance and at most half a sample step (m) more (distance to g is 1-Lipschitz)."""
    got = segment_distances(np.array(first, dtype=float), np.array(second, dtype=float))
    assert got.shape == (len(first), len(second))
    n = 4001
    t = np.linspace(0.0, 1.0, n)
    for i, (x1, y1, x2, y2) in enumerate(first):
        step = math.hypot(x2 - x1, y2 - y1) / (n - 1)
        xs, ys = x1 + t * (x2 - x1), y1 + t * (y2 - y1)
        for j, g in enumerate(second):
            ref = float(np.min(_dist_points_to_segment(xs, ys, *g)))
            assert ref - step / 2 - 1e-9 <= got[i, j] <= ref + 1e-9


def test_the_footprints_extent_across_a_line_turned_off_it() -> None:
    # 0.4 x 0.2 m: 0.2 m across facing the corridor, 0.1 m turned a quarter, the half
    # diagonal sqrt(0.05) at atan(1/2), 0.3 / sqrt 2 on the diagonal; backwards as forwards
    assert footprint_extent(0.0, 0.2, 0.1) == pytest.approx(0.2)
    assert footprint_extent(math.pi / 2, 0.2, 0.1) == pytest.approx(0.1)
    assert footprint_extent(math.atan2(1.0, 2.0), 0.2, 0.1) == pytest.approx(math.sqrt(0.05))
    assert footprint_extent(math.pi / 4, 0.2, 0.1) == pytest.approx(0.3 / math.sqrt(2.0))
    assert footprint_extent(math.pi, 0.2, 0.1) == pytest.approx(0.2)
    # sideways
    assert footprint_extent(-math.pi / 4, 0.1, 0.2) == pytest.approx(0.3 / math.sqrt(2.0))
    # the defaults are facing the travel
    assert footprint_extent(0.3) == footprint_extent(0.3, 0.2, 0.1)
