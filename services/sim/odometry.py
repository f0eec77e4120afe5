"""Wheel odometry that drifts like real wheels do (pure, seeded).

Each tick the true body motion ``(dx, dy, da)`` (robot frame) is "measured" with a multiplicative
error on translation and on rotation, plus a heading bias (rad per metre driven, e.g. unequal
wheel radii) that wanders as an Ornstein-Uhlenbeck process over distance. Standing still adds no
drift. The measured motion is integrated from ``(0, 0, 0)`` at start, as on the real PICO.
"""

from __future__ import annotations

import math

import numpy as np

from common.geometry import compose
from common.world import Noise

BIAS_CORRELATION_M = 20.0


class DriftingOdometry:
    """Integrates noisy measurements of the true per-tick motion."""

    def __init__(self, noise: Noise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng
        self.pose = (0.0, 0.0, 0.0)
        self.bias = float(rng.normal(0.0, noise.odom_bias))

    def update(self, dx: float, dy: float, da: float) -> tuple[float, float, float]:
        """Measure one tick's true motion (robot frame, m and rad) and return the odometry pose."""
        distance = math.hypot(dx, dy)
        if distance == 0.0 and da == 0.0:
            return self.pose
        n_trans, n_rot = self.rng.normal(0.0, 1.0, size=2)
        scale = 1.0 + self.noise.odom_trans * n_trans
        measured_da = da * (1.0 + self.noise.odom_rot * n_rot) + self.bias * distance
        self.pose = compose(self.pose, (dx * scale, dy * scale, measured_da))
        decay = distance / BIAS_CORRELATION_M
        self.bias += -self.bias * decay + self.noise.odom_bias * math.sqrt(2.0 * decay) * float(
            self.rng.normal()
        )
        return self.pose
