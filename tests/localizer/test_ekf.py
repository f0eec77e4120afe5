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
    expected_lines,
    expected_points,
    innovation_covariance,
    innovations,
    mahalanobis,
    motion_covariance,
    odometry_motion,
    predict,
    update,
)
from services.localizer.landmarks import segment_lines

pose_st = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi))
NO_NOISE = MotionNoise(rot_rot=0, rot_trans=0, trans_trans=0, trans_rot=0)


def numeric_jacobian(f, x, eps=1e-6, angles=()):
    """Central differences; rows listed in ``angles`` are differenced with wrapping."""
    x = np.asarray(x, dtype=float)
    columns = []
    for i in range(len(x)):
        step = np.zeros_like(x)
        step[i] = eps
        hi, lo = np.asarray(f(x + step), dtype=float), np.asarray(f(x - step), dtype=float)
        diff = hi - lo
        for row in angles:
            diff[row] = wrap_angle(diff[row])
        columns.append(diff / (2 * eps))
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


def test_a_sideways_step_adds_no_more_heading_noise_than_a_forward_step():
    # holonomic base: 0.1 m to the left is rot1 = pi/2, rot2 = -pi/2 and no net turn
    noise = MotionNoise()
    _, forward = predict(np.zeros(3), np.zeros((3, 3)), (0.0, 0.0, 0.0), (0.1, 0.0, 0.0), noise)
    _, sideways = predict(np.zeros(3), np.zeros((3, 3)), (0.0, 0.0, 0.0), (0.0, 0.1, 0.0), noise)
    assert sideways[2, 2] == pytest.approx(forward[2, 2])
    assert sideways[2, 2] == pytest.approx((noise.rot_trans * 0.1) ** 2 * 2)


@given(mu=pose_st, motion=st.tuples(st.floats(-2, 2), st.floats(0.05, 1), st.floats(-2, 2)))
@settings(max_examples=100)
def test_motion_jacobian_matches_finite_differences(mu, motion):
    odom0 = (0.0, 0.0, 0.0)
    odom1 = tuple(apply_motion(np.array(odom0), *motion))
    # G: the covariance a tiny state uncertainty maps to must equal G Sigma G^T
    tiny = np.eye(3) * 1e-12
    _, sigma = predict(np.array(mu), tiny, odom0, odom1, NO_NOISE)
    g = numeric_jacobian(lambda m: apply_motion(m, *odometry_motion(odom0, odom1)), mu, angles=(2,))
    np.testing.assert_allclose(sigma, g @ tiny @ g.T, atol=1e-15)


@given(mu=pose_st, motion=st.tuples(st.floats(-2, 2), st.floats(0.05, 1), st.floats(-2, 2)))
@settings(max_examples=100)
def test_motion_noise_enters_through_the_jacobian_in_rot1_trans_rot2(mu, motion):
    odom1 = tuple(apply_motion(np.zeros(3), *motion))
    noise = MotionNoise()
    _, sigma = predict(np.array(mu), np.zeros((3, 3)), (0.0, 0.0, 0.0), odom1, noise)
    u = odometry_motion((0.0, 0.0, 0.0), odom1)
    v = numeric_jacobian(lambda w: apply_motion(np.array(mu), *w), u, angles=(2,))
    np.testing.assert_allclose(sigma, v @ motion_covariance(*u, noise) @ v.T, atol=1e-9)


@given(mu=pose_st, landmark=st.tuples(st.floats(-5, 5), st.floats(-5, 5)))
@settings(max_examples=100)
def test_point_measurement_jacobian_matches_finite_differences(mu, landmark):
    landmark = np.array([landmark])
    if np.hypot(*(landmark[0] - np.array(mu[:2]))) < 0.2:
        return
    _, h = expected_points(np.array(mu), landmark)
    numeric = numeric_jacobian(lambda m: expected_points(m, landmark)[0][0], mu, angles=(1,))
    np.testing.assert_allclose(h[0], numeric, atol=1e-5)


@given(mu=pose_st, phi=st.floats(-math.pi, math.pi), d=st.floats(0.0, 6.0))
@settings(max_examples=100)
def test_line_measurement_jacobian_matches_finite_differences(mu, phi, d):
    line = np.array([[phi, d]])
    z, h = expected_lines(np.array(mu), line)
    if z[0, 0] < 1e-3:  # on the line: rho's normal flips there
        return
    numeric = numeric_jacobian(lambda m: expected_lines(m, line)[0][0], mu, angles=(1,))
    np.testing.assert_allclose(h[0], numeric, atol=1e-5)


def test_expected_line_of_a_hand_worked_wall():
    # the wall x = 3 seen from (1, 0) heading pi/2: 2 m away, its normal (away from the
    # robot) points along world +x, i.e. -pi/2 in the robot frame
    line = segment_lines(np.array([[3.0, -1.0, 3.0, 1.0]]))
    z, _ = expected_lines(np.array([1.0, 0.0, math.pi / 2]), line)
    np.testing.assert_allclose(z[0], [2.0, -math.pi / 2], atol=1e-12)
    # from the other side, x = 5: 2 m away, the normal now along world -x
    z, _ = expected_lines(np.array([5.0, 0.0, 0.0]), line)
    assert z[0, 0] == pytest.approx(2.0)
    assert abs(wrap_angle(z[0, 1] - math.pi)) < 1e-12


def test_bearing_innovation_wraps_across_pi():
    nu = innovations(np.array([1.0, math.pi - 0.01]), np.array([1.0, -math.pi + 0.01]))
    assert nu[1] == pytest.approx(-0.02)


def test_mahalanobis_matches_the_explicit_inverse():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(20, 2, 2))
    s = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(2)
    nu = rng.normal(size=(20, 2))
    explicit = [n @ np.linalg.inv(m) @ n for n, m in zip(nu, s, strict=True)]
    np.testing.assert_allclose(mahalanobis(nu, s), explicit, rtol=1e-10)


def test_update_pulls_a_wrong_estimate_towards_the_truth_and_shrinks_the_covariance():
    truth = np.array([1.0, 1.0, 0.0])
    landmarks = np.array([[3.0, 1.0], [1.0, 4.0], [-1.0, -1.0]])
    q = np.repeat(np.diag([0.01**2, 0.01**2])[None], 3, axis=0)
    mu, sigma = np.array([1.2, 0.9, 0.05]), np.diag([0.1, 0.1, 0.05])
    for _ in range(3):
        z, _ = expected_points(truth, landmarks)
        z_hat, h = expected_points(mu, landmarks)
        mu, sigma = update(mu, sigma, innovations(z, z_hat), h, q)
    np.testing.assert_allclose(mu, truth, atol=2e-3)
    assert np.trace(sigma) < 1e-3
    np.testing.assert_allclose(sigma, sigma.T)


def test_batch_update_equals_sequential_kalman_updates_for_lines():
    # line measurements are linear in the pose (away from the flip), so the information-form
    # batch must equal the textbook K = Sigma H^T S^-1 update applied one after the other
    lines = segment_lines(np.array([[3.0, -1, 3.0, 1.0], [-1.0, 2.0, 1.0, 2.5], [0, -2, 1, -2.0]]))
    mu0, sigma0 = np.array([0.2, 0.1, 0.05]), np.diag([0.04, 0.02, 0.01])
    z = expected_lines(np.array([0.0, 0.0, 0.0]), lines)[0] + [[0.01, 0.002]] * 3
    q = np.repeat(np.diag([0.02**2, 0.01**2])[None], 3, axis=0)
    z_hat, h = expected_lines(mu0, lines)
    batch_mu, batch_sigma = update(mu0, sigma0, innovations(z, z_hat), h, q)
    mu, sigma = mu0.copy(), sigma0.copy()
    for i in range(3):
        z_hat_i, h_i = expected_lines(mu, lines[i : i + 1])
        s = h_i[0] @ sigma @ h_i[0].T + q[i]
        k = sigma @ h_i[0].T @ np.linalg.inv(s)
        mu = mu + k @ innovations(z[i], z_hat_i[0])
        sigma = (np.eye(3) - k @ h_i[0]) @ sigma
    np.testing.assert_allclose(batch_mu, mu, atol=1e-12)
    np.testing.assert_allclose(batch_sigma, sigma, atol=1e-12)


def _distances(mu, sigma, z, landmarks, q):
    z_hat, h = expected_points(mu, landmarks)
    nu = innovations(np.atleast_2d(z)[:, None, :], z_hat[None])
    return mahalanobis(nu, innovation_covariance(h[None], sigma, q[None, None]))


@given(seed=st.integers(0, 10_000))
@settings(max_examples=50)
def test_association_picks_the_right_landmark_under_noise_and_rejects_outliers(seed):
    rng = np.random.default_rng(seed)
    # landmarks 0.5 m or more apart, a robot estimate 2 cm and 0.01 rad off
    landmarks = np.array([[2.0, 0.0], [2.0, 0.5], [0.0, 2.0], [-1.5, 1.0], [3.0, -2.0]])
    truth = np.array([0.0, 0.0, 0.0])
    mu = truth + rng.normal(0, [0.02, 0.02, 0.01])
    sigma = np.diag([0.02**2, 0.02**2, 0.01**2])
    q = np.diag([0.02**2, 0.01**2])
    z_true, _ = expected_points(truth, landmarks)
    z = z_true + rng.normal(0, [0.02, 0.01], size=z_true.shape)
    outlier = expected_points(truth, np.array([[1.0, -1.0]]))[0]  # nothing on the map there
    d2 = _distances(mu, sigma, np.vstack([z, outlier]), landmarks, q)
    allowed = np.ones_like(d2, dtype=bool)
    matched = associate(d2, allowed, gate=13.8)  # 99.9 %, 2 dof
    np.testing.assert_array_equal(matched, [0, 1, 2, 3, 4, -1])


def test_association_respects_the_signature_and_gives_each_corner_one_observation():
    mu, sigma = np.zeros(3), np.diag([1e-4, 1e-4, 1e-4])
    landmarks = np.array([[2.0, 0.0], [2.0, 0.3]])
    q = np.diag([0.05**2, 0.02**2])
    z = expected_points(mu, np.array([[2.02, 0.28], [2.0, 0.31]]))[0]
    d2 = _distances(mu, sigma, z, landmarks, q)
    kinds_allowed = np.array([[False, True], [False, True]])  # both seen as concave
    # both observations fit landmark 1; only the nearer keeps it, the other has none left
    np.testing.assert_array_equal(associate(d2, kinds_allowed, gate=9.21), [-1, 1])
    np.testing.assert_array_equal(associate(d2, kinds_allowed, gate=9.21, exclusive=False), [1, 1])
    # 0.28 m off the convex landmark 0 at 2 m is some 6 sigma: outside the gate
    convex_only = np.array([[True, False], [True, False]])
    np.testing.assert_array_equal(associate(d2, convex_only, gate=9.21), [-1, -1])
