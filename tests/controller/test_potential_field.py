import math

import numpy as np
import pytest

from common.geometry import FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH
from services.controller.potential_field import (
    MAX_VA,
    MAX_VX,
    FieldParams,
    PotentialField,
    combine,
    look_error,
    repulsive_field,
    summed_repulsion,
)

AHEAD = np.array([1.0, 0.0])


def wall(x0, y0, x1, y1, n=200):
    return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n)])


def test_a_wall_in_the_way_pushes_back_and_its_distance_is_d_min():
    params = FieldParams()
    rep, d_min = repulsive_field(wall(0.3, -1.0, 0.3, 1.0), AHEAD, params)
    assert d_min == pytest.approx(0.2, abs=1e-9)  # footprint front at x = 0.1
    assert rep[0] < -0.5  # mostly backwards
    assert np.hypot(*rep) <= 1.0 + 1e-9


def test_walls_on_both_sides_cancel_and_one_side_pushes_sideways_only():
    params = FieldParams()
    left, right = wall(-1, 0.25, 2, 0.25), wall(-1, -0.25, 2, -0.25)  # a 0.5 m corridor
    rep, d_min = repulsive_field(np.vstack([left, right]), AHEAD, params)
    assert np.hypot(*rep) < 1e-9 and math.isinf(d_min)  # nothing in the way
    rep, _ = repulsive_field(left, AHEAD, params)
    assert rep[0] == pytest.approx(0.0, abs=1e-12) and rep[1] < 0  # pushed right, not slowed


def test_nothing_near_means_no_push_and_points_beyond_the_goal_are_not_in_the_way():
    params = FieldParams()
    far = wall(3.0, -1.0, 3.0, 1.0)
    rep, d_min = repulsive_field(far, AHEAD, params)
    assert np.all(rep == 0) and d_min == pytest.approx(2.9)
    _, d_min = repulsive_field(wall(0.3, -1, 0.3, 1), AHEAD, params, reach=0.05)
    assert math.isinf(d_min)


def test_seed_weighting_below_d_min_t_and_magnitude_cap():
    params = FieldParams(d_min_t=0.25)
    a, r = np.array([1.0, 0.0]), np.array([-0.5, 0.0])
    # d_min = 0.1: (a * 0.1/0.25 + r * 0.25/0.1) / 2 = (0.4 - 1.25) / 2
    np.testing.assert_allclose(combine(a, r, 0.1, params), [-0.425, 0.0])
    # beyond d_min_t they add; the sum is capped at length 1
    np.testing.assert_allclose(
        combine(a, np.array([0.0, 1.0]), 1.0, params), [1 / math.sqrt(2)] * 2
    )


def test_commands_respect_the_caps_and_turn_towards_the_goal():
    controller = PotentialField()
    (vx, vy, va), fields = controller.step(0.0, (0.0, 0.0, 0.0), (0.0, 5.0, 0.0), np.zeros((0, 2)))
    assert vx == pytest.approx(0.0, abs=1e-12) and vy == pytest.approx(
        MAX_VX
    )  # holonomic: sideways
    assert va == pytest.approx(MAX_VA)  # turning left, towards the goal, capped
    np.testing.assert_allclose(fields.attractive, [0.0, 1.0])


def test_goal_is_held_in_the_odometry_frame():
    controller = PotentialField(params=FieldParams(heading="travel"))
    # the robot has moved to (1, 1) facing +y; the goal (1, 3) is 2 m straight ahead of it
    (vx, vy, va), _ = controller.step(
        0.0, (1.0, 1.0, math.pi / 2), (1.0, 3.0, 0.0), np.zeros((0, 2))
    )
    assert (vx, vy, va) == pytest.approx((MAX_VX, 0.0, 0.0), abs=1e-9)
    # at the goal it only turns to the goal's heading
    (vx, vy, va), _ = controller.step(0.1, (1.0, 3.0, 0.0), (1.0, 3.0, 0.3), np.zeros((0, 2)))
    assert (vx, vy) == (0.0, 0.0) and va == pytest.approx(controller.params.heading_gain * 0.3)
    assert controller.step(0.2, (0.0, 0.0, 0.0), None, np.zeros((0, 2)))[0] == (0.0, 0.0, 0.0)


def test_rapidly_switching_goals_get_the_slow_filter():
    params = FieldParams()
    controller = PotentialField(params=params)
    controller.step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), np.zeros((0, 2)))
    goals = [(0.0, 5.0), (5.0, 0.0), (0.0, 5.0), (5.0, 0.0)]
    for k, goal in enumerate(goals):
        controller.step(0.1 * (k + 1), (0.0, 0.0, 0.0), (*goal, 0.0), np.zeros((0, 2)))
    assert len(controller.switches) >= params.switch_count
    before = controller.filtered.copy()
    controller.step(0.6, (0.0, 0.0, 0.0), (0.0, 5.0, 0.0), np.zeros((0, 2)))
    moved = controller.filtered - before
    np.testing.assert_allclose(moved, params.slow_alpha * (np.array([0.0, 1.0]) - before))


def test_a_look_heading_is_turned_to_but_the_travel_stays_in_the_lasers_view():
    assert look_error(0.5, 2.5, 1.8) == pytest.approx(0.5 + 1.8)  # clamped: travel 1.8 off
    assert look_error(0.5, 1.0, 1.8) == pytest.approx(1.0)  # within reach: the look itself
    assert look_error(0.5, None, 1.8) == 0.5  # no look: face the travel
    assert look_error(3.0, -3.0, 1.8) == pytest.approx(3.0 + (2 * math.pi - 6.0))  # wraps


def test_looking_aside_on_the_way_keeps_the_translation_towards_the_goal():
    goal, nothing = (5.0, 0.0, 0.0), np.zeros((0, 2))
    facing = FieldParams(heading="travel")
    plain, _ = PotentialField(params=facing).step(0.0, (0.0, 0.0, 0.0), goal, nothing)
    looking, _ = PotentialField(params=facing).step(0.0, (0.0, 0.0, 0.0), goal, nothing, look=1.0)
    assert plain[2] == pytest.approx(0.0) and looking[2] > 0  # turns left to look
    assert looking[:2] == pytest.approx(plain[:2])  # and still drives straight at the goal


def test_the_seeds_summed_repulsion_is_the_sum_of_inverse_square_pushes_scaled_to_1():
    side = FOOTPRINT_HALF_WIDTH + 0.1  # 0.1 m left of the footprint ...
    front = FOOTPRINT_HALF_LENGTH + 0.2  # ... and 0.2 m ahead of it
    rep, d_min = summed_repulsion(np.array([[0.0, side], [front, 0.0]]), influence=1.5)
    # pushes (0, -1) / 0.1^2 and (-1, 0) / 0.2^2: (-25, -100), scaled to length 1
    np.testing.assert_allclose(rep, np.array([-25.0, -100.0]) / math.hypot(25.0, 100.0))
    assert d_min == pytest.approx(0.1)
    # a wall 1 m away pushes as hard as one 0.1 m away: the sum is always scaled to 1
    far, _ = summed_repulsion(np.array([[front + 0.8, 0.0]]), influence=1.5)
    np.testing.assert_allclose(far, [-1.0, 0.0])


def test_the_seeds_repulsion_ignores_points_beyond_its_reach_and_cancels_between_twins():
    behind = -(FOOTPRINT_HALF_LENGTH + 0.3)
    rep, d_min = summed_repulsion(np.array([[behind, 0.0]]), influence=0.2)
    assert rep.tolist() == [0.0, 0.0] and d_min == pytest.approx(0.3)  # Dmin in any direction
    side = FOOTPRINT_HALF_WIDTH + 0.2
    rep, _ = summed_repulsion(np.array([[0.0, side], [0.0, -side]]), influence=1.5)
    assert rep.tolist() == [0.0, 0.0]


def test_the_seed_field_drives_at_the_goal_until_the_walls_repulsion_cancels_it():
    params = FieldParams(repulsion="seed_sum", influence=1.5)
    wall = np.column_stack([np.full(41, 1.2), np.linspace(-2, 2, 41)])  # 1.2 m ahead
    (vx, vy, _), fields = PotentialField(params=params).step(
        0.0, (0.0, 0.0, 0.0), (3.0, 0.0, 0.0), wall
    )
    # a wall straight ahead within reach pushes straight back with length 1: a + r = 0
    np.testing.assert_allclose(fields.repulsive, [-1.0, 0.0], atol=1e-9)
    assert abs(vx) < 1e-9 and abs(vy) < 1e-9
