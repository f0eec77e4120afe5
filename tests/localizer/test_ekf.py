import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.geometry import compose, wrap_angle
from services.localizer.ekf import (
    MotionNoise,
    apply_motion,
    associate,
    expected_measurement,
    innovation,
    odometry_motion,
    predict,
    update,
)

pose_st = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi))


def numeric_jacobian(f, x, eps=1e-6):
    x = np.asarray(x, dtype=float)
    columns = []
    for i in range(len(x)):
        step = np.zeros_like(x)
        step[i] = eps
        diff = (np.asarray(f(x + step)) - np.asarray(f(x - step))) / (2 * eps)
        if len(diff) == 3:
            diff[2] = wrap_angle(diff[2] * 2 * eps) / (2 * eps)
        columns.append(diff)
    return np.column_stack(columns)


@given(odom0=pose_st, delta=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-3, 3)))
@settings(max_examples=200)
def test_rot_trans_rot_reproduces_the_odometry(odom0, delta):
    odom1 = compose(odom0, delta)
    rot1, trans, rot2 = odometry_motion(odom0, odom1)
    moved = apply_motion(np.array(odom0), rot1, trans, rot2)
    assert moved[:2] == pytest.approx(odom1[:2], abs=1e-9)
    assert wrap_angle(moved[2] - odom1[2]) == pytest.approx(0.0, abs=1e-9)


def test_predict_moves_the_estimate_by_the_odometry_in_its_own_frame():
    # the odometry frame is rotated against the world: 1 m forward in odometry is 1 m
    # forward for the estimate too, whatever the estimate's heading
    mu, sigma = predict(
        np.array([1.0, 2.0, math.pi / 2]), np.zeros((3, 3)), (3.0, 3.0, 0.0), (4.0, 3.0, 0.0)
    )
    np.testing.assert_allclose(mu, [1.0, 3.0, math.pi / 2], atol=1e-12)
    assert np.all(np.linalg.eigvalsh(sigma) >= -1e-15) and np.trace(sigma) > 0


def test_standing_still_changes_nothing_and_more_motion_means_more_noise():
    sigma0 = np.diag([0.01, 0.02, 0.003])
    mu, sigma = predict(np.array([0.0, 0.0, 0.3]), sigma0, (1.0, 1.0, 0.2), (1.0, 1.0, 0.2))
    np.testing.assert_allclose(sigma, sigma0)
    np.testing.assert_allclose(mu, [0.0, 0.0, 0.3])
    _, short = predict(np.zeros(3), sigma0, (0.0, 0.0, 0.0), (0.1, 0.0, 0.0))
    _, long = predict(np.zeros(3), sigma0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert np.trace(long) > np.trace(short) > np.trace(sigma0)


@given(mu=pose_st, motion=st.tuples(st.floats(-2, 2), st.floats(0.05, 1), st.floats(-2, 2)))
@settings(max_examples=100)
def test_motion_jacobian_matches_finite_differences(mu, motion):
    rot1, trans, rot2 = motion
    odom0 = (0.0, 0.0, 0.0)
    odom1 = tuple(apply_motion(np.array(odom0), rot1, trans, rot2))
    # G: the covariance a tiny state uncertainty maps to must equal G Sigma G^T
    tiny = np.eye(3) * 1e-12
    _, sigma = predict(
        np.array(mu),
        tiny,
        odom0,
        odom1,
        MotionNoise(rot_rot=0, rot_trans=0, trans_trans=0, trans_rot=0),
    )
    g = numeric_jacobian(lambda m: apply_motion(m, *odometry_motion(odom0, odom1)), mu)
    np.testing.assert_allclose(sigma, g @ tiny @ g.T, atol=1e-15)


@given(mu=pose_st, landmark=st.tuples(st.floats(-5, 5), st.floats(-5, 5)))
@settings(max_examples=100)
def test_measurement_jacobian_matches_finite_differences(mu, landmark):
    landmark = np.array(landmark)
    if np.hypot(*(landmark - np.array(mu[:2]))) < 0.2:
        return
    _, h = expected_measurement(np.array(mu), landmark)

    def z_of(m):
        z, _ = expected_measurement(m, landmark)
        return z

    numeric = numeric_jacobian(z_of, mu)
    numeric[1] = [wrap_angle(v * 2e-6) / 2e-6 for v in numeric[1]]
    np.testing.assert_allclose(h, numeric, atol=1e-5)


def test_bearing_innovation_wraps_across_pi():
    nu = innovation(np.array([1.0, math.pi - 0.01]), np.array([1.0, -math.pi + 0.01]))
    assert nu[1] == pytest.approx(-0.02)


def test_update_pulls_a_wrong_estimate_towards_the_truth_and_shrinks_the_covariance():
    truth = np.array([1.0, 1.0, 0.0])
    landmarks = np.array([[3.0, 1.0], [1.0, 4.0], [-1.0, -1.0]])
    q = np.diag([0.01**2, 0.01**2])
    mu, sigma = np.array([1.2, 0.9, 0.05]), np.diag([0.1, 0.1, 0.05])
    for _ in range(3):
        for landmark in landmarks:
            z, _ = expected_measurement(truth, landmark)
            mu, sigma = update(mu, sigma, z, landmark, q)
    np.testing.assert_allclose(mu, truth, atol=2e-3)
    assert np.trace(sigma) < 1e-3
    np.testing.assert_allclose(sigma, sigma.T)


def test_association_takes_the_nearest_landmark_of_the_same_kind_within_the_gate():
    # a confident pose (1 cm, 0.01 rad): 0.28 m off at 2 m is then some 6 sigma
    mu, sigma = np.zeros(3), np.diag([1e-4, 1e-4, 1e-4])
    landmarks = np.array([[2.0, 0.0], [2.0, 0.3], [0.0, 2.0]])
    kinds = ["convex", "concave", "convex"]
    q = np.diag([0.05**2, 0.02**2])
    z, _ = expected_measurement(mu, np.array([2.02, 0.28]))
    assert associate(mu, sigma, z, "concave", landmarks, kinds, q, gate=9.0) == 1
    assert associate(mu, sigma, z, "convex", landmarks, kinds, q, gate=9.0) is None  # 0.28 m off
    z, _ = expected_measurement(mu, np.array([0.0, 2.05]))
    assert associate(mu, sigma, z, "convex", landmarks, kinds, q, gate=9.0) == 2


@given(mu=pose_st, motion=st.tuples(st.floats(-2, 2), st.floats(0.05, 1), st.floats(-2, 2)))
@settings(max_examples=100)
def test_motion_noise_enters_through_the_jacobian_in_rot1_trans_rot2(mu, motion):
    rot1, trans, rot2 = motion
    odom1 = tuple(apply_motion(np.zeros(3), rot1, trans, rot2))
    noise = MotionNoise()
    _, sigma = predict(np.array(mu), np.zeros((3, 3)), (0.0, 0.0, 0.0), odom1, noise)
    v = numeric_jacobian(
        lambda u: apply_motion(np.array(mu), *u), odometry_motion((0.0, 0.0, 0.0), odom1)
    )
    r1, t, r2 = odometry_motion((0.0, 0.0, 0.0), odom1)
    m = np.diag([
        noise.rot_rot**2 * r1**2 + noise.rot_trans**2 * t**2,
        noise.trans_trans**2 * t**2 + noise.trans_rot**2 * (r1**2 + r2**2),
        noise.rot_rot**2 * r2**2 + noise.rot_trans**2 * t**2,
    ])  # fmt: skip
    np.testing.assert_allclose(sigma, v @ m @ v.T, atol=1e-9)
