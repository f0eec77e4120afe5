"""EKF localization on map features (pure numpy): the seed's odometry motion model, range-bearing
measurements of corner landmarks, ``(rho, alpha)`` measurements of wall lines, and
maximum-likelihood data association behind a Mahalanobis gate.

State ``mu = (x, y, a)`` in the world frame (metres, radians), covariance ``sigma`` (3 x 3). The
motion model splits the odometry between two readings into a rotation, a translation and a
second rotation (Thrun, Burgard and Fox, Probabilistic Robotics, table 5.6). Its noise follows
the *net* rotation ``rot1 + rot2`` rather than each rotation on its own: PICO is holonomic, and a
sideways step (``rot1 = pi/2``, ``rot2 = -pi/2``) turns the base by nothing, so it must not add
the heading noise of two quarter turns as the textbook's model would.

A measured line is ``(rho, alpha)``: the distance of the line from the robot and the direction
of its normal pointing away from the robot, in the robot frame. A map line is stored as
``(phi, d)``: the points ``p`` with ``(cos phi, sin phi) . p = d`` in the world frame.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from common.config import StrictModel
from common.geometry import XYA, FloatArray, wrap_angle, wrap_angles


class MotionNoise(StrictModel):
    """How the odometry's error grows: rotation from rotation (rot_rot, rad/rad), rotation from
    translation (rot_trans, rad/m), translation from translation (trans_trans, m/m) and
    translation from rotation (trans_rot, m/rad); the variances are these squared times the
    motion squared."""

    rot_rot: float = Field(0.05, ge=0)
    rot_trans: float = Field(0.01, ge=0)
    trans_trans: float = Field(0.05, ge=0)
    trans_rot: float = Field(0.01, ge=0)


def odometry_motion(odom0: XYA, odom1: XYA) -> tuple[float, float, float]:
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


def motion_covariance(rot1: float, trans: float, rot2: float, noise: MotionNoise) -> FloatArray:
    """Covariance of ``(rot1, trans, rot2)``: the direction of travel is uncertain by the
    translation, its length by itself and by the net turn, and the net turn by both."""
    turn = wrap_angle(rot1 + rot2)
    return np.diag(
        [
            noise.rot_trans**2 * trans**2,
            noise.trans_trans**2 * trans**2 + noise.trans_rot**2 * turn**2,
            noise.rot_rot**2 * turn**2 + noise.rot_trans**2 * trans**2,
        ]
    )


def predict(
    mu: FloatArray, sigma: FloatArray, odom0: XYA, odom1: XYA, noise: MotionNoise = MotionNoise()
) -> tuple[FloatArray, FloatArray]:
    """Motion update: the mean moved by the odometry's motion, the covariance grown by it."""
    rot1, trans, rot2 = odometry_motion(odom0, odom1)
    heading = mu[2] + rot1
    c, s = math.cos(heading), math.sin(heading)
    g = np.array([[1.0, 0.0, -trans * s], [0.0, 1.0, trans * c], [0.0, 0.0, 1.0]])
    v = np.array([[-trans * s, c, 0.0], [trans * c, s, 0.0], [1.0, 0.0, 1.0]])
    m = motion_covariance(rot1, trans, rot2, noise)
    return apply_motion(mu, rot1, trans, rot2), g @ sigma @ g.T + v @ m @ v.T


def expected_points(mu: FloatArray, landmarks: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Range and bearing ``(N, 2)`` of point landmarks ``(N, 2)`` seen from ``mu``, and their
    Jacobians ``(N, 2, 3)`` in ``mu``."""
    dx, dy = landmarks[:, 0] - mu[0], landmarks[:, 1] - mu[1]
    q = dx * dx + dy * dy
    r = np.sqrt(q)
    z = np.column_stack([r, wrap_angles(np.arctan2(dy, dx) - mu[2])])
    h = np.zeros((len(landmarks), 2, 3))
    h[:, 0, 0], h[:, 0, 1] = -dx / r, -dy / r
    h[:, 1, 0], h[:, 1, 1], h[:, 1, 2] = dy / q, -dx / q, -1.0
    return z, h


def expected_lines(mu: FloatArray, lines: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(rho, alpha)`` ``(N, 2)`` of map lines ``(N, 2)`` of ``(phi, d)`` seen from ``mu``, and
    their Jacobians ``(N, 2, 3)``. The normal is flipped where needed so that ``rho >= 0``."""
    phi, d = lines[:, 0], lines[:, 1]
    c, s = np.cos(phi), np.sin(phi)
    signed = d - (c * mu[0] + s * mu[1])
    flip = np.where(signed < 0, -1.0, 1.0)
    alpha = phi - mu[2] + np.where(signed < 0, math.pi, 0.0)
    z = np.column_stack([signed * flip, wrap_angles(alpha)])
    h = np.zeros((len(lines), 2, 3))
    h[:, 0, 0], h[:, 0, 1] = -c * flip, -s * flip
    h[:, 1, 2] = -1.0
    return z, h


def innovations(z: FloatArray, z_hat: FloatArray) -> FloatArray:
    """Measurement minus expectation, broadcast over leading axes (``(..., 2)``); the angle
    (last axis, second entry) wrapped to (-pi, pi]."""
    diff = np.asarray(z, dtype=float) - np.asarray(z_hat, dtype=float)
    return np.stack([diff[..., 0], wrap_angles(diff[..., 1])], axis=-1)


def innovation_covariance(h: FloatArray, sigma: FloatArray, q: FloatArray) -> FloatArray:
    """``H Sigma H^T + Q`` for Jacobians ``(..., 2, 3)`` and covariances ``q`` ``(..., 2, 2)``."""
    return np.asarray(h @ sigma @ np.swapaxes(h, -1, -2) + q)


def mahalanobis(nu: FloatArray, s: FloatArray) -> FloatArray:
    """Squared Mahalanobis distances ``nu^T S^-1 nu`` of innovations ``(..., 2)`` under
    innovation covariances ``(..., 2, 2)`` (closed-form 2 x 2 inverse)."""
    a, b = nu[..., 0], nu[..., 1]
    det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
    cross = s[..., 0, 1] + s[..., 1, 0]
    return np.asarray((a * a * s[..., 1, 1] + b * b * s[..., 0, 0] - a * b * cross) / det)


def associate(
    distances: FloatArray, allowed: NDArray[np.bool_], gate: float, *, exclusive: bool = True
) -> NDArray[np.int64]:
    """Maximum likelihood association of each observation (row) of squared Mahalanobis
    distances ``(N, M)`` to candidates (columns): the allowed candidate nearest to it, if that
    is within ``gate``; -1 otherwise. ``exclusive``: a candidate goes to its nearest
    observation only (a corner is seen once; a wall may be seen in several pieces)."""
    d2 = np.where(allowed, distances, np.inf)
    if d2.size == 0:
        return np.full(len(d2), -1, dtype=np.int64)
    best = np.argmin(d2, axis=1)
    rows = np.arange(len(d2))
    chosen = np.where(d2[rows, best] <= gate, best, -1)
    if not exclusive:
        return chosen.astype(np.int64)
    for j in np.unique(chosen[chosen >= 0]):
        claims = np.flatnonzero(chosen == j)
        if len(claims) > 1:
            keep = claims[np.argmin(d2[claims, j])]
            chosen[claims[claims != keep]] = -1
    return chosen.astype(np.int64)


def update(
    mu: FloatArray, sigma: FloatArray, nu: FloatArray, h: FloatArray, q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Measurement update with ``m`` independent 2-D measurements at once: innovations
    ``(m, 2)``, Jacobians ``(m, 2, 3)``, covariances ``(m, 2, 2)``.

    In information form: ``Sigma' = (Sigma^-1 + sum H^T Q^-1 H)^-1`` and
    ``mu' = mu + Sigma' sum H^T Q^-1 nu``, which for a linear model equals the Kalman update
    applied one measurement after the other, at the cost of one 3 x 3 inverse.
    """
    if len(nu) == 0:
        return mu, sigma
    q_inv = np.linalg.inv(q)
    ht_qinv = np.swapaxes(h, -1, -2) @ q_inv  # (m, 3, 2)
    information = np.linalg.inv(sigma) + np.einsum("mij,mjk->ik", ht_qinv, h)
    sigma_new = np.linalg.inv(information)
    sigma_new = (sigma_new + sigma_new.T) / 2
    mu_new = mu + sigma_new @ np.einsum("mij,mj->i", ht_qinv, nu)
    mu_new[2] = wrap_angle(float(mu_new[2]))
    return mu_new, sigma_new
