import math

import numpy as np
import pytest

from services.controller.rope import RopeParams, turn_on_spot


def test_a_turn_on_the_spot_needs_no_pose_and_steps_away_from_anything_too_near_first():
    params = RopeParams(turn_speed=0.6, turn_clearance=0.3, repel_speed=0.25)
    far = np.array([[1.0, 0.0], [0.0, 1.5], [-0.2, -2.0]])
    assert turn_on_spot(far, params) == (0.0, 0.0, 0.6)
    assert turn_on_spot(np.zeros((0, 2)), params) == (0.0, 0.0, 0.6)
    # a wall 0.25 m to the left (nearer than a corner of the footprint sweeps, 0.22 m, plus
    # a margin): step right, straight away from it, without turning
    near = np.vstack([far, [[0.0, 0.25]]])
    vx, vy, va = turn_on_spot(near, params)
    assert va == 0.0
    assert (vx, vy) == pytest.approx((0.0, -0.25))
    assert math.hypot(vx, vy) == pytest.approx(0.25)
