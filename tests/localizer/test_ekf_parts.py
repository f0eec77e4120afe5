"""The EKF's parts (services.localizer.ekf) on hand-worked numbers: a turn without
translation, the motion covariance term by term, a line seen from on it and from near it,
the innovation covariance of one batch axis, and the association's empty, gate and
exclusivity cases; a single measurement's update."""

import math

import numpy as np
import pytest

from services.localizer.ekf import (
    MotionNoise,
    associate,
    expected_lines,
    innovation_covariance,
    motion_covariance,
    odometry_motion,
    update,
)


def test_a_turn_without_translation_is_all_rot2_whatever_the_start_heading():
    assert odometry_motion((1.0, 2.0, 0.5), (1.0, 2.0, 0.8)) == pytest.approx((0.0, 0.0, 0.3))
    rot1, trans, rot2 = odometry_motion((1.0, 2.0, -2.0), (1.0, 2.0, -2.5))
    assert rot1 == 0.0 and trans == 0.0 and rot2 == pytest.approx(-0.5)


def test_the_motion_covariance_term_by_term():
    noise = MotionNoise(rot_rot=0.3, rot_trans=0.2, trans_trans=0.5, trans_rot=0.7)
    # rot1 0.4, trans 3, rot2 0.2: the net turn 0.6
    got = motion_covariance(0.4, 3.0, 0.2, noise)
    expected = np.diag(
        [
            0.2**2 * 3.0**2,
            0.5**2 * 3.0**2 + 0.7**2 * 0.6**2,
            0.3**2 * 0.6**2 + 0.2**2 * 3.0**2,
        ]
    )
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_a_line_seen_from_on_it_and_from_half_a_metre_off_it():
    line = np.array([[0.0, 3.0]])  # x = 3
    z, h = expected_lines(np.array([3.0, 0.0, 0.0]), line)  # on the line
    np.testing.assert_allclose(z, [[0.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(h[0], [[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]], atol=1e-12)
    z, h = expected_lines(np.array([2.5, 1.0, 0.25]), line)  # 0.5 m before it
    np.testing.assert_allclose(z, [[0.5, -0.25]], atol=1e-12)
    np.testing.assert_allclose(h[0], [[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]], atol=1e-12)
    z, h = expected_lines(np.array([3.5, 1.0, 0.25]), line)  # 0.5 m past it: flipped
    np.testing.assert_allclose(z, [[0.5, math.pi - 0.25]], atol=1e-12)
    np.testing.assert_allclose(h[0], [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]], atol=1e-12)


def test_the_innovation_covariance_of_a_plain_batch():
    rng = np.random.default_rng(2)
    h = rng.normal(size=(4, 2, 3))
    a = rng.normal(size=(3, 3))
    sigma = a @ a.T
    q = np.repeat(np.diag([0.1, 0.2])[None], 4, axis=0)
    got = innovation_covariance(h, sigma, q)
    for k in range(4):
        np.testing.assert_allclose(got[k], h[k] @ sigma @ h[k].T + q[k], rtol=1e-12)


def test_association_with_nothing_to_choose_from():
    none = associate(np.zeros((3, 0)), np.zeros((3, 0), dtype=bool), 9.0)
    assert none.dtype == np.int64 and none.tolist() == [-1, -1, -1]
    assert associate(np.zeros((0, 4)), np.zeros((0, 4), dtype=bool), 9.0).tolist() == []


def test_the_gate_is_inclusive_and_candidate_0_goes_to_one_observation_only():
    d2 = np.array([[9.0, 20.0], [9.5, 20.0]])
    allowed = np.ones_like(d2, dtype=bool)
    assert associate(d2, allowed, 9.0).tolist() == [0, -1]  # exactly the gate: in
    d2 = np.array([[1.0, 5.0], [2.0, 5.0], [3.0, 0.5]])
    assert associate(np.asarray(d2), np.ones((3, 2), dtype=bool), 9.0).tolist() == [0, -1, 1]
    shared = associate(d2, np.ones((3, 2), dtype=bool), 9.0, exclusive=False)
    assert shared.dtype == np.int64 and shared.tolist() == [0, 0, 1]


def test_one_measurement_updates_the_estimate():
    # a range of 2.1 to a point straight ahead that the estimate puts at 2.0; H = (-1, 0, 0)
    mu, sigma = np.array([0.0, 0.0, 0.0]), np.diag([0.04, 0.04, 0.01])
    h = np.array([[[-1.0, 0.0, 0.0], [0.0, 0.5, -1.0]]])
    q = np.array([np.diag([0.04, 0.01])])
    nu = np.array([[0.1, 0.0]])
    new_mu, new_sigma = update(mu, sigma, nu, h, q)
    # the textbook Kalman update, one step
    k = sigma @ h[0].T @ np.linalg.inv(h[0] @ sigma @ h[0].T + q[0])
    np.testing.assert_allclose(new_mu, mu + k @ nu[0], atol=1e-12)
    np.testing.assert_allclose(new_sigma, (np.eye(3) - k @ h[0]) @ sigma, atol=1e-12)
    assert new_mu[0] == pytest.approx(-0.05)  # half way: equal variances along x
