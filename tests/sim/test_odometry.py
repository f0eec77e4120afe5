"""The drifting odometry (services.sim.odometry) tick by tick, with the random draws fixed by a
stub generator so that each tick's measurement can be worked out by hand."""

import math
from typing import Any

import numpy as np
import pytest

from common.world import Noise
from services.sim.odometry import BIAS_CORRELATION_M, DriftingOdometry


class Draws:
    """A stand-in for ``np.random.Generator``: ``normal`` takes the next of the given standard
    normal values (one per call, or as many as ``size`` asks) as ``loc + scale * z``, and
    records what was asked."""

    def __init__(self, *values: float) -> None:
        self.values = list(values)
        self.calls: list[tuple[float, float, int | None]] = []

    def normal(self, loc: float = 0.0, scale: float = 1.0, size: int | None = None) -> Any:
        self.calls.append((loc, scale, size))
        if size is None:
            return loc + scale * self.values.pop(0)
        taken, self.values = self.values[:size], self.values[size:]
        return loc + scale * np.array(taken)


def odometry(noise: Noise, *draws: float) -> tuple[DriftingOdometry, Draws]:
    rng = Draws(*draws)
    return DriftingOdometry(noise, rng), rng  # type: ignore[arg-type]


def test_the_bias_starts_as_one_draw_of_its_spread():
    odo, rng = odometry(Noise(odom_bias=0.004), 0.5)
    assert odo.bias == pytest.approx(0.002) and rng.calls == [(0.0, 0.004, None)]
    assert odo.pose == (0.0, 0.0, 0.0)


def test_standing_still_draws_nothing_and_keeps_the_pose():
    odo, rng = odometry(Noise(), 0.0)
    assert odo.update(0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)
    assert len(rng.calls) == 1  # the bias only


def test_translation_is_scaled_by_its_error_and_the_pose_integrates_in_the_robots_frame():
    noise = Noise(odom_trans=0.1, odom_rot=0.0, odom_bias=0.0)
    # bias draw 0; tick 1: n_trans = 0.5, n_rot = 0, then the bias's own draw
    odo, rng = odometry(noise, 0.0, 0.5, 0.0, 0.0, -1.0, 0.0, 0.0)
    assert odo.update(0.2, 0.0, 0.0) == pytest.approx((0.2 * 1.05, 0.0, 0.0))
    assert rng.calls[1] == (0.0, 1.0, 2)
    # tick 2: n_trans = -1: scale 0.9, sideways 0.1 m
    x, y, a = odo.update(0.0, 0.1, 0.0)
    assert (x, y, a) == pytest.approx((0.21, 0.09, 0.0))


def test_rotation_is_scaled_by_its_error_and_turns_the_next_step():
    noise = Noise(odom_trans=0.0, odom_rot=0.2, odom_bias=0.0)
    odo, _ = odometry(noise, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0)
    # a turn on the spot of 0.5 rad measured 0.5 * 1.1 = 0.55 rad
    assert odo.update(0.0, 0.0, 0.5) == pytest.approx((0.0, 0.0, 0.55))
    # then 1 m ahead in the turned frame
    assert odo.update(1.0, 0.0, 0.0) == pytest.approx((math.cos(0.55), math.sin(0.55), 0.55))


def test_the_bias_turns_the_heading_per_metre_and_wanders_over_distance():
    noise = Noise(odom_trans=0.0, odom_rot=0.0, odom_bias=0.01)
    # bias 0.02 rad/m; a 0.3 m step along x and 0.4 along y: 0.5 m driven
    odo, _ = odometry(noise, 2.0, 0.0, 0.0, 1.5)
    x, y, a = odo.update(0.3, 0.4, 0.0)
    assert (x, y) == pytest.approx((0.3, 0.4)) and a == pytest.approx(0.02 * 0.5)
    # the bias decays by 0.5 / 20 and takes a draw of 0.01 * sqrt(2 * 0.5 / 20) * 1.5
    decay = 0.5 / BIAS_CORRELATION_M
    assert BIAS_CORRELATION_M == 20.0
    assert odo.bias == pytest.approx(0.02 - 0.02 * decay + 0.01 * math.sqrt(2 * decay) * 1.5)


def test_a_turn_on_the_spot_is_not_biased_and_the_bias_does_not_wander():
    noise = Noise(odom_trans=0.0, odom_rot=0.0, odom_bias=0.01)
    odo, _ = odometry(noise, 3.0, 0.0, 0.0, 7.0)
    assert odo.update(0.0, 0.0, 0.25) == pytest.approx((0.0, 0.0, 0.25))
    assert odo.bias == pytest.approx(0.03)  # no distance: no decay, no wander


def test_the_pose_is_kept_between_ticks_and_returned_each_time():
    noise = Noise(odom_trans=0.0, odom_rot=0.0, odom_bias=0.0)
    odo, _ = odometry(noise, *([0.0] * 10))
    odo.update(0.5, 0.0, 0.0)
    second = odo.update(0.5, 0.0, 0.0)
    assert second == pytest.approx((1.0, 0.0, 0.0)) and odo.pose == second
    assert odo.update(0.0, 0.0, 0.0) == second


def test_with_a_real_generator_the_draws_are_reproducible():
    noise = Noise()
    a = DriftingOdometry(noise, np.random.default_rng(4))
    b = DriftingOdometry(noise, np.random.default_rng(4))
    for _ in range(20):
        assert a.update(0.01, 0.002, 0.003) == b.update(0.01, 0.002, 0.003)
    assert a.pose != (0.01 * 20, 0.002 * 20, 0.003 * 20)
