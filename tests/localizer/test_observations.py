"""Scan measurements against geometry worked out by hand, on ray-cast scans."""

import math

import numpy as np
import pytest

from common.features import FeatureParams, scan_points, split_and_merge
from common.geometry import relative
from common.raycast import cast
from services.localizer.observations import ObservationParams, line_measurement, observe
from tests.conftest import inner_wall_room

ANGLE_MIN, BEAMS = -2.0, 1000
INCREMENT = 4.0 / (BEAMS - 1)
ROOM = inner_wall_room()


def scan_from(pose, noise=0.01, seed=0):
    ranges = cast(pose, ROOM.walls, ANGLE_MIN, INCREMENT, BEAMS)
    ranges = ranges + np.random.default_rng(seed).uniform(-noise, noise, BEAMS)
    ranges[~np.isfinite(ranges)] = 0.0
    return scan_points(ranges, ANGLE_MIN, INCREMENT, 0.01, 10.0)


def measure(pose, seed=0):
    points, beams = scan_from(pose, seed=seed)
    return observe(points, beams, BEAMS, ANGLE_MIN, INCREMENT, FeatureParams(), ObservationParams())


def test_lines_corners_and_the_wall_end_are_where_the_map_puts_them():
    pose = (-1.0, 0.5, 0.0)
    obs = measure(pose)
    # east wall x = 2: 3 m ahead, normal along +x; north wall y = 2: 1.5 m, normal +y
    lines = {(round(r, 2), round(math.degrees(a))) for r, a in obs.line_z}
    assert (3.0, 0) in lines and (1.5, 90) in lines
    # the inner wall's free end (0, 0) and the room's corner (2, 2), in the robot frame
    for world_point, kind in [((0.0, 0.0), "convex"), ((2.0, 2.0), "concave")]:
        local = np.array(relative(pose, (*world_point, 0.0))[:2])
        near = np.hypot(*(obs.points - local).T)
        k = int(np.argmin(near))
        assert near[k] < 0.02 and obs.kinds[k] == kind
    # every measured range and bearing matches its Cartesian point
    np.testing.assert_allclose(obs.point_z[:, 0], np.hypot(*obs.points.T))
    np.testing.assert_allclose(obs.point_z[:, 1], np.arctan2(obs.points[:, 1], obs.points[:, 0]))


def test_a_wall_hidden_by_a_nearer_one_has_no_end():
    # from (1, -1) the inner wall x = 0 is seen from the east; its top end (0, 0) is a true
    # end, its bottom meets the outer wall: no other convex point may be reported
    obs = measure((1.0, -1.0, math.pi))
    convex = obs.points[obs.kinds == "convex"]
    expected = np.array(relative((1.0, -1.0, math.pi), (0.0, 0.0, 0.0))[:2])
    assert len(convex) == 1 and np.linalg.norm(convex[0] - expected) < 0.03


def test_line_covariance_matches_the_scatter_of_repeated_fits():
    # 300 noisy scans of one wall: the spread of (rho, alpha) is what line_measurement predicts
    params = ObservationParams(
        line_alpha_floor=0.0, line_offset_floor=0.0, point_sigma=0.01 / math.sqrt(3)
    )
    pose = (-1.0, 0.5, 0.3)
    fits, predicted = [], None
    for seed in range(300):
        points, beams = scan_from(pose, seed=seed)
        segments = split_and_merge(points, beams, FeatureParams())
        east = max(segments, key=lambda s: np.mean(s.line.point[0]))
        z, q = line_measurement(east, points, params)
        fits.append(z)
        predicted = q
    empirical = np.cov(np.array(fits).T)
    np.testing.assert_allclose(np.sqrt(np.diag(empirical)), np.sqrt(np.diag(predicted)), rtol=0.25)
    correlation = empirical[0, 1] / np.sqrt(empirical[0, 0] * empirical[1, 1])
    predicted_correlation = predicted[0, 1] / np.sqrt(predicted[0, 0] * predicted[1, 1])
    assert correlation == pytest.approx(predicted_correlation, abs=0.15)
