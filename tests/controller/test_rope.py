import math

import numpy as np
import pytest

from services.controller.rope import (
    RopeParams,
    away_from_nearest,
    blocked_ahead,
    face_goal,
    follow_target,
    hospital_mode,
    repel_command,
    stop_distance,
    turn_on_spot,
)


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


# the footprint is 0.2 m long (x) and 0.4 m wide (y): its edges are at x = +-0.1, y = +-0.2
SEED = RopeParams(recovery="field_gradient", repel_speed=0.25)


def test_the_default_repel_is_straight_away_from_the_nearest_point():
    points = np.array([[0.2, 0.0], [0.0, 0.4]])
    assert RopeParams().recovery == "nearest_point"
    assert repel_command(points, RopeParams(repel_speed=0.25), 0.5) == away_from_nearest(
        points, 0.25
    )
    assert repel_command(points, RopeParams(repel_speed=0.25), 0.5) == pytest.approx((-0.25, 0.0))


def test_the_seed_repel_pushes_straight_away_from_a_wall_on_one_side():
    # a wall 0.3 m left of the footprint's side (y = 0.5), from x = -0.3 to 0.3: the points left
    # and right of x = 0 push as much forward as backward, so only the -y push remains
    wall = np.array([[x / 10, 0.5] for x in range(-3, 4)])
    assert repel_command(wall, SEED, 0.5) == pytest.approx((0.0, -0.25), abs=1e-9)


def test_the_seed_repel_follows_the_sum_of_two_walls():
    # a point 0.2 m ahead of the front (x = 0.3) and one 0.2 m left of the side (y = 0.4):
    # pushes of 1/0.2^2 along -x and -y, their sum along (-1, -1)
    corner = np.array([[0.3, 0.0], [0.0, 0.4]])
    s = 0.25 / math.sqrt(2)
    assert repel_command(corner, SEED, 0.5) == pytest.approx((-s, -s))
    # 0.1 m ahead (1/0.01 = 100) and 0.2 m left (1/0.04 = 25): along (-4, -1), not just away
    # from the nearer one as the default does
    uneven = np.array([[0.2, 0.0], [0.0, 0.4]])
    assert repel_command(uneven, SEED, 0.5) == pytest.approx(
        (-0.25 * 4 / math.sqrt(17), -0.25 / math.sqrt(17))
    )


def test_the_seed_repel_stands_still_with_nothing_within_reach():
    # 0.6 m ahead of the front and 0.6 m right of the side: beyond an influence of 0.5 m ...
    far = np.array([[0.7, 0.0], [0.0, -0.8]])
    assert repel_command(far, SEED, 0.5) == (0.0, 0.0)
    assert repel_command(np.zeros((0, 2)), SEED, 0.5) == (0.0, 0.0)
    # ... but within the seed's 1.5 m: equal pushes along -x and +y
    s = 0.25 / math.sqrt(2)
    assert repel_command(far, SEED, 1.5) == pytest.approx((-s, s))


@pytest.mark.parametrize(
    "stamp, tracked, has_goal, mode",
    [
        (1.0, False, True, "turn"),  # asked to turn, the localizer searching
        (3.0, False, True, "stand"),  # the turn is over, still no pose: stand
        (1.0, True, True, "repel"),  # tracking again: a recovery's repel goes before the turn
        (2.5, True, True, "follow"),
        (2.5, True, False, "stand"),  # no goal: stand
        (1.0, True, False, "repel"),  # a repel needs no goal
    ],
)
def test_the_hospital_controller_puts_safety_first(stamp, tracked, has_goal, mode):
    assert hospital_mode(stamp, tracked, turn_until=2.0, repel_until=2.0, has_goal=has_goal) == mode


def test_the_field_pulls_at_the_goal_near_it_else_at_the_ropes_target_on_the_path():
    params = RopeParams()
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    goal = (2.0, 2.0, 1.0)
    # on the first leg at x = 0.5: the rope's length further along the path
    assert follow_target(np.array([0.5, 0.1]), goal, path, False, params) == pytest.approx(
        (0.5 + params.coarse_length, 0.0, 0.0)
    )
    # 1.9 m along: a fine rope of 0.35 m turns the corner, 0.25 m up the second leg
    fine = follow_target(np.array([1.9, 0.0]), goal, path, True, params)
    assert fine == pytest.approx((2.0, 0.25, math.pi / 2))
    # within direct_radius of the goal: the goal itself, with its heading, path or not
    assert follow_target(np.array([2.0, 1.7]), goal, None, False, params) == goal


def test_without_a_path_of_its_own_goal_the_robot_stands():
    params = RopeParams()
    goal = (3.0, 0.0, 0.0)
    assert follow_target(np.zeros(2), goal, None, False, params) is None
    assert follow_target(np.zeros(2), goal, np.array([[0.0, 0.0]]), False, params) is None


def test_the_stop_distance_grows_with_the_speed_beyond_one_axis_cap():
    params = RopeParams()  # 0.04 m up to 0.5 m/s
    assert stop_distance((0.3, 0.0), params) == pytest.approx(0.04)
    assert stop_distance((0.0, -0.5), params) == pytest.approx(0.04)
    # 0.71 m/s on the diagonal: 0.04 * 0.7071 / 0.5 = 0.0566 m, the same scans to stop
    assert stop_distance((0.5, 0.5), params) == pytest.approx(0.04 * math.sqrt(2))
    # a point 0.05 m ahead of the footprint's front stops the fast robot, not the slow one
    point = np.array([[0.1 + 0.05, 0.0]])
    assert blocked_ahead(point, (0.5, 0.5), stop_distance((0.5, 0.5), params))
    assert not blocked_ahead(point, (0.5, 0.0), stop_distance((0.5, 0.0), params))


def test_the_goals_heading_is_held_within_the_face_radius():
    params = RopeParams()  # 1 m
    goal = (2.0, 0.0, 1.5)
    assert face_goal(np.array([1.1, 0.0]), goal, params) == 1.5  # 0.9 m away: face it
    assert face_goal(np.array([0.9, 0.0]), goal, params) is None  # 1.1 m: free
    assert face_goal(np.array([1.1, 0.0]), goal, RopeParams(face_radius=0.0)) is None
