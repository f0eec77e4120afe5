"""EKF localization on landmarks (pure numpy): the seed's odometry motion model and range-bearing
measurement model, with maximum-likelihood data association behind a Mahalanobis gate.

State ``mu = (x, y, a)`` in the world frame (metres, radians), covariance ``sigma`` (3 x 3). The
motion model splits the odometry between two readings into a rotation, a translation and a
second rotation (Thrun, Burgard and Fox, Probabilistic Robotics, table 5.6), with noise that
grows with the motion. A landmark's signature (convex or concave corner) is matched exactly
instead of being a third, continuous measurement dimension.

This is the filter's core only; the localizer service (map landmarks, regions, initialisation
in the start area, the Zenoh shell) is still to come.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from common.config import StrictModel
from common.geometry import wrap_angle

FloatArray = NDArray[np.float64]
Pose = tuple[float, float, float]


class MotionNoise(StrictModel):
    """How the odometry's error grows: rotation from rotation (rot_rot, rad/rad), rotation from
    translation (rot_trans, rad/m), translation from translation (trans_trans, m/m) and
    translation from rotation (trans_rot, m/rad); the variances are these squared times the
    motion squared."""

    rot_rot: float = Field(0.05, ge=0)
    rot_trans: float = Field(0.01, ge=0)
    trans_trans: float = Field(0.05, ge=0)
    trans_rot: float = Field(0.01, ge=0)


def odometry_motion(odom0: Pose, odom1: Pose) -> tuple[float, float, float]:
    """``(rot1, trans, rot2)`` taking ``odom0`` to ``odom1``. Without translation the whole turn
    is ``rot2`` (the direction of a zero-length move is undefined)."""
    dx, dy = odom1[0] - odom0[0], odom1[1] - odom0[1]
    trans = math.hypot(dx, dy)
    rot1 = wrap_angle(math.atan2(dy, dx) - odom0[2]) if trans > 0.0 else 0.0
    rot2 = wrap_angle(odom1[2] - odom0[2] - rot1)
    return rot1, trans, rot2


def apply_motion(mu: FloatArray, rot1: float, trans: float, rot2: float) -> FloatArray:
    """The pose after the motion ``(rot1, trans, rot2)`` from ``mu``."""
    heading = mu[2] + rot1
    return np.array(
        [
            mu[0] + trans * math.cos(heading),
            mu[1] + trans * math.sin(heading),
            wrap_angle(mu[2] + rot1 + rot2),
        ]
    )


def predict(
    mu: FloatArray, sigma: FloatArray, odom0: Pose, odom1: Pose, noise: MotionNoise = MotionNoise()
) -> tuple[FloatArray, FloatArray]:
    """Motion update: the mean moved by the odometry's motion, the covariance grown by it."""
    rot1, trans, rot2 = odometry_motion(odom0, odom1)
    heading = mu[2] + rot1
    c, s = math.cos(heading), math.sin(heading)
    g = np.array([[1.0, 0.0, -trans * s], [0.0, 1.0, trans * c], [0.0, 0.0, 1.0]])
    v = np.array([[-trans * s, c, 0.0], [trans * c, s, 0.0], [1.0, 0.0, 1.0]])
    m = np.diag(
        [
            noise.rot_rot**2 * rot1**2 + noise.rot_trans**2 * trans**2,
            noise.trans_trans**2 * trans**2 + noise.trans_rot**2 * (rot1**2 + rot2**2),
            noise.rot_rot**2 * rot2**2 + noise.rot_trans**2 * trans**2,
        ]
    )
    return apply_motion(mu, rot1, trans, rot2), g @ sigma @ g.T + v @ m @ v.T


def expected_measurement(mu: FloatArray, landmark: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Range and bearing of ``landmark`` seen from ``mu``, and their Jacobian (2 x 3) in ``mu``."""
    dx, dy = landmark[0] - mu[0], landmark[1] - mu[1]
    q = dx * dx + dy * dy
    r = math.sqrt(q)
    z = np.array([r, wrap_angle(math.atan2(dy, dx) - mu[2])])
    h = np.array([[-dx / r, -dy / r, 0.0], [dy / q, -dx / q, -1.0]])
    return z, h


def innovation(z: FloatArray, z_hat: FloatArray) -> FloatArray:
    """Measurement minus expectation, the bearing wrapped to (-pi, pi]."""
    return np.array([z[0] - z_hat[0], wrap_angle(z[1] - z_hat[1])])


def associate(
    mu: FloatArray,
    sigma: FloatArray,
    z: FloatArray,
    kind: str,
    landmarks: FloatArray,
    kinds: list[str],
    q: FloatArray,
    gate: float,
) -> int | None:
    """The landmark of the same kind whose expected measurement is nearest to ``z`` in
    Mahalanobis distance, if that distance squared is within ``gate``; else None."""
    best, best_d2 = None, gate
    for j, (landmark, landmark_kind) in enumerate(zip(landmarks, kinds, strict=True)):
        if landmark_kind != kind:
            continue
        z_hat, h = expected_measurement(mu, landmark)
        nu = innovation(z, z_hat)
        d2 = float(nu @ np.linalg.solve(h @ sigma @ h.T + q, nu))
        if d2 <= best_d2:
            best, best_d2 = j, d2
    return best


def update(
    mu: FloatArray, sigma: FloatArray, z: FloatArray, landmark: FloatArray, q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Measurement update with one range-bearing observation of a known landmark."""
    z_hat, h = expected_measurement(mu, landmark)
    s = h @ sigma @ h.T + q
    k = sigma @ h.T @ np.linalg.inv(s)
    mu_new = mu + k @ innovation(z, z_hat)
    mu_new[2] = wrap_angle(float(mu_new[2]))
    identity = np.eye(3)
    # Joseph form: stays symmetric and positive definite despite rounding
    sigma_new = (identity - k @ h) @ sigma @ (identity - k @ h).T + k @ q @ k.T
    return mu_new, sigma_new
