"""The localizer's measurements (services.localizer.observations) on hand-built segments: the
polar covariance against finite differences, a line's (rho, alpha) and covariance from its
fit's model, every case of a wall's end, and an empty scan's shapes."""

import math

import numpy as np
import pytest

from common.features import FeatureParams, Line, Segment
from services.localizer.observations import (
    ObservationParams,
    line_measurement,
    observe,
    polar_covariance,
    wall_end,
)


def test_the_polar_covariance_is_the_jacobian_of_range_and_bearing():
    point = np.array([3.0, 4.0])
    cartesian = np.array([[0.01, 0.002], [0.002, 0.04]])
    z, q = polar_covariance(point, cartesian)
    assert z.tolist() == pytest.approx([5.0, math.atan2(4.0, 3.0)])
    eps = 1e-6
    columns = []
    for k in range(2):
        step = np.zeros(2)
        step[k] = eps
        hi, lo = point + step, point - step
        f = lambda p: np.array([math.hypot(*p), math.atan2(p[1], p[0])])  # noqa: E731
        columns.append((f(hi) - f(lo)) / (2 * eps))
    j = np.column_stack(columns)
    np.testing.assert_allclose(q, j @ cartesian @ j.T, rtol=1e-6)


def wall_x2(direction: tuple[float, float]) -> tuple[Segment, np.ndarray]:
    """11 points of the wall x = 2 from y = -0.2 to 0.8, the fitted line through (2, 0.3)."""
    points = np.column_stack([np.full(11, 2.0), np.linspace(-0.2, 0.8, 11)])
    line = Line(np.array([2.0, 0.3]), np.array(direction))
    return Segment(0, 10, line, points[0], points[-1]), points


def test_a_lines_measurement_and_its_covariance_from_the_fits_model():
    params = ObservationParams(point_sigma=0.02, line_alpha_floor=0.003, line_offset_floor=0.005)
    # along the wall the points lie -0.5 .. 0.5 from the centroid; the lever is 0.3
    along = np.linspace(-0.5, 0.5, 11)
    var_alpha = 0.02**2 / float(along @ along) + 0.003**2
    var_offset = 0.02**2 / 11 + 0.005**2
    expected_q = np.array(
        [[var_offset + 0.3**2 * var_alpha, 0.3 * var_alpha], [0.3 * var_alpha, var_alpha]]
    )
    for direction in [(0.0, 1.0), (0.0, -1.0)]:  # either way along it: the same measurement
        segment, points = wall_x2(direction)
        z, q = line_measurement(segment, points, params)
        np.testing.assert_allclose(z, [2.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(q, expected_q, rtol=1e-9)
    # only the segment's own points count: a stray point outside first..last changes nothing
    segment, points = wall_x2((0.0, 1.0))
    padded = np.vstack([[[9.0, 9.0]], points, [[9.0, -9.0]]])
    shifted = Segment(1, 11, segment.line, segment.start, segment.end)
    np.testing.assert_allclose(line_measurement(shifted, padded, params)[1], expected_q, rtol=1e-9)


ANGLE_MIN, INCREMENT = 1.0, 0.1


def wall_y1(beams: list[int]) -> tuple[Segment, np.ndarray, np.ndarray]:
    """The wall y = 1 seen by the given beams (angles 1.0 + 0.1 k) from the origin."""
    angles = ANGLE_MIN + INCREMENT * np.array(beams)
    points = np.column_stack([np.cos(angles) / np.sin(angles), np.ones(len(beams))])
    line = Line(np.array([0.0, 1.0]), np.array([1.0, 0.0]))
    return Segment(0, len(beams) - 1, line, points[0], points[-1]), points, np.array(beams)


def expected_end(end: np.ndarray, beam: int, sigma: float):
    angle = ANGLE_MIN + INCREMENT * beam
    beyond = np.array([math.cos(angle) / math.sin(angle), 1.0])  # the next ray meets y = 1
    gap = float(np.linalg.norm(beyond - end))
    u, n = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    cov = (gap**2 / 12 + sigma**2) * np.outer(u, u) + sigma**2 * np.outer(n, n)
    return (end + beyond) / 2, cov


def test_a_wall_end_is_midway_to_where_the_next_beam_would_have_hit_it():
    params = ObservationParams(end_sigma=0.02)
    segment, points, beams = wall_y1([2, 3, 4, 5])
    middle, cov = wall_end(segment, "end", points, beams, 10, ANGLE_MIN, INCREMENT, params)
    want_middle, want_cov = expected_end(points[-1], 6, 0.02)
    np.testing.assert_allclose(middle, want_middle, atol=1e-12)
    np.testing.assert_allclose(cov, want_cov, atol=1e-12)
    middle, cov = wall_end(segment, "start", points, beams, 10, ANGLE_MIN, INCREMENT, params)
    want_middle, want_cov = expected_end(points[0], 1, 0.02)
    np.testing.assert_allclose(middle, want_middle, atol=1e-12)
    np.testing.assert_allclose(cov, want_cov, atol=1e-12)


def test_no_wall_end_where_the_scan_ends():
    params = ObservationParams()
    segment, points, beams = wall_y1([6, 7, 8, 9])
    assert wall_end(segment, "end", points, beams, 10, ANGLE_MIN, INCREMENT, params) is None
    assert wall_end(segment, "end", points, beams, 11, ANGLE_MIN, INCREMENT, params) is not None
    segment, points, beams = wall_y1([0, 1, 2])
    assert wall_end(segment, "start", points, beams, 10, ANGLE_MIN, INCREMENT, params) is None


def test_the_next_point_decides_whether_the_wall_goes_on_or_is_hidden():
    params = ObservationParams(end_jump=0.3)
    segment, points, beams = wall_y1([2, 3, 4, 5])
    end_range = float(np.hypot(*points[-1]))
    ray = np.array([math.cos(1.6), math.sin(1.6)])

    def with_next(distance: float) -> np.ndarray:
        return np.vstack([points, [ray * distance]])

    beams6 = np.append(beams, 6)
    # nearer than the end (something in front hides the wall): no end
    assert wall_end(segment, "end", with_next(0.5), beams6, 10, 1.0, 0.1, params) is None
    # farther, but by no more than end_jump: no end
    at_jump = end_range + 0.3
    assert wall_end(segment, "end", with_next(at_jump), beams6, 10, 1.0, 0.1, params) is None
    # farther than end_jump and off the wall's line: the end
    assert wall_end(segment, "end", with_next(3.0), beams6, 10, 1.0, 0.1, params) is not None
    # a next point in the list that is not the next beam (beam 7) does not count
    beams7 = np.append(beams, 7)
    assert wall_end(segment, "end", with_next(0.5), beams7, 10, 1.0, 0.1, params) is not None
    # farther than end_jump but on the wall's line (within 0.1 m of it): the wall goes on
    on_line = np.vstack([points, [[-5.0, 1.05]]])
    assert np.hypot(-5.0, 1.05) > end_range + 0.3
    assert wall_end(segment, "end", on_line, beams6, 10, 1.0, 0.1, params) is None
    off_line = np.vstack([points, [[-5.0, 1.15]]])
    assert wall_end(segment, "end", off_line, beams6, 10, 1.0, 0.1, params) is not None


def test_no_end_when_the_next_ray_misses_the_wall_or_meets_it_too_far_off():
    params = ObservationParams()
    segment, points, beams = wall_y1([2, 3, 4, 5])  # the end at beam 5; the next is beam 6
    # the next ray at angle 0 (angle_min -0.6) runs along y = 1: it never meets the wall
    assert wall_end(segment, "end", points, beams, 10, -0.6, 0.1, params) is None
    # at -0.1 rad it points away from the wall (t < 0)
    assert wall_end(segment, "end", points, beams, 10, -0.7, 0.1, params) is None
    # the end is at cot 1.5 = 0.07 m along the wall: at 0.8 rad the next ray meets the wall
    # 0.97 m along (a gap of 0.9 m, more than 0.5), at 1.1 rad 0.51 m along (0.44 m: an end)
    assert wall_end(segment, "end", points, beams, 10, 0.8 - 0.6, 0.1, params) is None
    assert wall_end(segment, "end", points, beams, 10, 1.1 - 0.6, 0.1, params) is not None


def test_an_empty_scan_has_empty_measurements_of_the_right_shapes():
    obs = observe(
        np.zeros((0, 2)), np.zeros(0, dtype=np.int64), 1000, -2.0, 0.004, FeatureParams(),
        ObservationParams(),
    )  # fmt: skip
    assert obs.points.shape == (0, 2) and obs.point_z.shape == (0, 2)
    assert obs.point_q.shape == (0, 2, 2) and obs.line_z.shape == (0, 2)
    assert obs.line_q.shape == (0, 2, 2) and obs.line_segments.shape == (0, 4)
    assert obs.kinds.shape == (0,) and obs.segments == []


def test_a_line_half_a_metre_away_keeps_its_normal():
    points = np.column_stack([np.full(5, 0.5), np.linspace(-0.2, 0.2, 5)])
    # drawn downwards: the normal (1, 0) already points away, rho = 0.5 as it comes
    line = Line(np.array([0.5, 0.0]), np.array([0.0, -1.0]))
    segment = Segment(0, 4, line, points[0], points[-1])
    z, _ = line_measurement(segment, points, ObservationParams())
    np.testing.assert_allclose(z, [0.5, 0.0], atol=1e-12)


def test_a_wall_end_next_to_the_first_beam_and_a_nearer_point_at_index_0():
    params = ObservationParams()
    # the wall seen by beams 1..4: the start's next beam is beam 0, still in the scan
    segment, points, beams = wall_y1([1, 2, 3, 4])
    found = wall_end(segment, "start", points, beams, 10, ANGLE_MIN, INCREMENT, params)
    assert found is not None
    np.testing.assert_allclose(found[0], expected_end(points[0], 0, params.end_sigma)[0])
    # a nearer point of beam 0 at index 0 hides the start: no end
    ray = np.array([math.cos(ANGLE_MIN), math.sin(ANGLE_MIN)])
    with_first = np.vstack([[ray * 0.5], points])
    shifted = Segment(1, 4, segment.line, segment.start, segment.end)
    beams0 = np.concatenate([[0], beams])
    assert wall_end(shifted, "start", with_first, beams0, 10, ANGLE_MIN, INCREMENT, params) is None


def test_a_wall_end_within_a_metre():
    # the wall y = 0.5: the next ray meets it 0.5 / sin(1.6) = 0.5 m away
    params = ObservationParams()
    _, points, beams = wall_y1([2, 3, 4, 5])
    half = points * 0.5
    near = Segment(0, 3, Line(np.array([0.0, 0.5]), np.array([1.0, 0.0])), half[0], half[-1])
    found = wall_end(near, "end", half, beams, 10, ANGLE_MIN, INCREMENT, params)
    assert found is not None
    beyond = np.array([math.cos(1.6), math.sin(1.6)]) * 0.5 / math.sin(1.6)
    np.testing.assert_allclose(found[0], (half[-1] + beyond) / 2, atol=1e-12)


def corner_scan() -> tuple[np.ndarray, np.ndarray, float]:
    """A room's corner: the walls x = 2 and y = 1.5 seen from the origin, a beam every 0.01
    rad from -0.5 to 1.3 rad."""
    angles = np.arange(-0.5, 1.3, 0.01)
    c, s = np.cos(angles), np.sin(angles)
    r = np.minimum(np.where(c > 0, 2.0 / np.maximum(c, 1e-9), np.inf), 1.5 / np.maximum(s, 1e-9))
    r = np.where(s > 0, r, 2.0 / c)
    return np.column_stack([r * c, r * s]), np.arange(len(angles)), float(angles[0])


def test_a_corners_covariance_and_the_feature_parameters_are_used():
    points, beams, start = corner_scan()
    params = ObservationParams(corner_sigma=0.03)
    obs = observe(points, beams, len(beams), start, 0.01, FeatureParams(), params)
    concave = np.flatnonzero(obs.kinds == "concave")
    assert len(concave) == 1
    k = concave[0]
    np.testing.assert_allclose(obs.points[k], [2.0, 1.5], atol=0.01)
    _, q = polar_covariance(obs.points[k], 0.03**2 * np.eye(2))
    np.testing.assert_allclose(obs.point_q[k], q, rtol=1e-9)
    assert len(obs.line_z) == 2
    # the segments' ends 2.5 cm apart are no corner within 1 mm
    apart = observe(
        points, beams, len(beams), start, 0.01, FeatureParams(corner_distance=0.001), params
    )
    assert "concave" not in apart.kinds.tolist() and len(apart.line_z) == 2
    # segments need more points than the scan has: nothing found
    strict = FeatureParams(min_points=len(beams) + 1)
    none = observe(points, beams, len(beams), start, 0.01, strict, params)
    assert none.segments == [] and len(none.line_z) == 0 and len(none.points) == 0
