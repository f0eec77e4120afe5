"""Geometry helpers against hand-worked cases and an independent dense-sampling reference."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.geometry import (
    box_hits,
    compose,
    footprint_clearance,
    point_in_polygon,
    point_segment_distance,
    relative,
    segments_cross,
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
