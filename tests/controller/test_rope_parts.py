"""The rope and the hospital controller's small decisions (services.controller.rope) on
hand-worked cases: the projection onto the path and the target along it, the footprint's
distance, what is ahead, the turn, the repel and the boundaries of each rule."""

import math

import numpy as np
import pytest

from services.controller.potential_field import summed_repulsion
from services.controller.rope import (
    RopeParams,
    away_from_nearest,
    blocked_ahead,
    clear_rope,
    face_goal,
    follow_target,
    footprint_distance,
    hospital_mode,
    line_gap,
    on_rope,
    repel_command,
    rope_target,
    turn_on_spot,
)

L_PATH = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])  # east 2 m, then north 2 m


def test_the_target_lies_the_ropes_length_beyond_the_projection():
    # projected onto the first leg at x = 0.5 (0.25 m off it): 0.5 m further, heading east
    assert rope_target(L_PATH, np.array([0.5, 0.25]), 0.5) == (1.0, 0.0, 0.0)
    # 0.75 m before the corner, a rope of 1.25 m: 0.5 m up the second leg, heading north
    assert rope_target(L_PATH, np.array([1.25, -0.5]), 1.25) == (2.0, 0.5, math.pi / 2)
    # on the second leg: projected there, not onto the first leg's end
    assert rope_target(L_PATH, np.array([2.25, 1.0]), 0.5) == (2.0, 1.5, math.pi / 2)
    # a rope longer than what is left: the end, with the last leg's heading
    assert rope_target(L_PATH, np.array([1.0, 0.0]), 10.0) == (2.0, 2.0, math.pi / 2)
    # behind the start: projected onto the start itself
    assert rope_target(L_PATH, np.array([-1.0, 0.0]), 0.5) == (0.5, 0.0, 0.0)
    # past the end: the end
    assert rope_target(L_PATH, np.array([2.0, 3.0]), 0.5) == (2.0, 2.0, math.pi / 2)


def test_a_rope_ending_exactly_at_a_corner_keeps_the_legs_heading():
    # remaining exactly the first leg's length: its end, heading east (not the next leg's)
    assert rope_target(L_PATH, np.array([0.0, 0.0]), 2.0) == (2.0, 0.0, 0.0)
    assert rope_target(L_PATH, np.array([1.0, 0.0]), 1.0) == (2.0, 0.0, 0.0)


def test_a_path_going_west_or_south_and_one_with_a_repeated_point():
    west = np.array([[4.0, 1.0], [0.0, 1.0]])
    assert rope_target(west, np.array([3.0, 2.0]), 1.0) == (2.0, 1.0, math.pi)
    south = np.array([[0.0, 0.0], [0.0, -3.0]])
    assert rope_target(south, np.array([0.5, -1.0]), 0.5) == (0.0, -1.5, -math.pi / 2)
    # a repeated point is a segment of length 0: skipped without dividing by 0
    repeated = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert rope_target(repeated, np.array([0.5, 0.0]), 1.0) == (1.0, 0.5, math.pi / 2)
    # the projection onto the nearer of two legs: near the second leg's start, a diagonal
    zig = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
    x, y, heading = rope_target(zig, np.array([3.0, 2.0]), 1.0)
    assert (x, y) == pytest.approx((4.0, 3.0)) and heading == pytest.approx(math.pi / 2)


def test_the_projection_is_onto_the_nearest_segment_measured_from_its_start():
    # a U: out along y = 0, back along y = 1; from (1, 0.9) the nearest leg is the way back
    u = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0], [0.0, 1.0]])
    assert rope_target(u, np.array([1.0, 0.9]), 0.5) == (0.5, 1.0, math.pi)
    assert rope_target(u, np.array([1.0, 0.1]), 0.5) == (1.5, 0.0, 0.0)


def test_footprint_distance_by_hand():
    # the box is 0.1 m to each side along x and 0.2 m along y
    points = np.array(
        [[0.3, 0.0], [-0.3, 0.0], [0.0, 0.5], [0.0, -0.5], [0.4, 0.6], [-0.4, -0.6], [0.05, 0.1]]
    )
    got = footprint_distance(points)
    np.testing.assert_allclose(got, [0.2, 0.2, 0.3, 0.3, 0.5, 0.5, 0.0], atol=1e-15)


def test_what_is_ahead_is_on_the_side_of_motion_and_strictly_within_the_distance():
    front = np.array([[0.125, 0.0]])  # 0.025 m from the front face
    gap = 0.125 - 0.1
    assert blocked_ahead(front, (0.5, 0.0), 0.03)
    assert blocked_ahead(front, (0.5, 0.0), float(np.nextafter(gap, 1.0)))
    assert not blocked_ahead(front, (0.5, 0.0), gap)  # exactly at the distance: not within
    assert not blocked_ahead(front, (-0.5, 0.0), 0.03)  # behind the motion
    side = np.array([[0.0, 0.225]])  # beside the robot, perpendicular to the motion
    assert not blocked_ahead(side, (0.3, 0.0), 0.05)
    assert blocked_ahead(side, (0.0, 0.3), 0.05)
    assert not blocked_ahead(np.zeros((0, 2)), (0.5, 0.0), 0.05)
    assert not blocked_ahead(front, (0.0, 0.0), 0.05)  # standing still
    assert not blocked_ahead(front, (1e-7, 0.0), 0.05)
    assert blocked_ahead(front, (2e-6, 0.0), 0.05)
    # a diagonal motion sees a point ahead-left
    assert blocked_ahead(np.array([[0.12, 0.21]]), (0.3, 0.3), 0.03)


def test_a_turn_on_the_spot_steps_away_only_from_what_is_nearer_than_the_clearance():
    params = RopeParams(turn_clearance=0.25, turn_speed=0.5, repel_speed=0.2)
    assert turn_on_spot(np.array([[0.25, 0.0]]), params) == (0.0, 0.0, 0.5)  # exactly at it
    assert turn_on_spot(np.array([[0.0, -0.24]]), params) == pytest.approx((0.0, 0.2, 0.0))
    assert turn_on_spot(np.zeros((0, 2)), params) == (0.0, 0.0, 0.5)


def test_away_from_the_point_nearest_the_footprint_not_the_centre():
    # (0.35, 0) is 0.35 m from the centre and 0.25 m from the box; (0, 0.42) is farther from
    # the centre (0.42 m) but nearer the box (0.22 m): away from it
    points = np.array([[0.35, 0.0], [0.0, 0.42]])
    assert away_from_nearest(points, 0.3) == pytest.approx((0.0, -0.3))
    assert away_from_nearest(np.array([[-0.3, 0.4]]), 0.5) == pytest.approx((0.3, -0.4))
    assert away_from_nearest(np.zeros((0, 2)), 0.5) == (0.0, 0.0)
    assert away_from_nearest(np.array([[0.0, 0.0]]), 0.5) == (0.0, 0.0)


def test_the_seed_repel_is_the_summed_field_times_the_repel_speed():
    params = RopeParams(recovery="field_gradient", repel_speed=0.4)
    points = np.array([[0.3, 0.1], [0.1, 0.35], [-0.5, -0.2]])
    field, _ = summed_repulsion(points, 0.5)
    vx, vy = repel_command(points, params, 0.5)
    assert (vx, vy) == pytest.approx((0.4 * field[0], 0.4 * field[1]))
    assert math.hypot(vx, vy) == pytest.approx(0.4)
    nearest = repel_command(points, RopeParams(repel_speed=0.4), 0.5)
    assert nearest == pytest.approx(away_from_nearest(points, 0.4))


def test_each_mode_ends_at_its_time():
    assert hospital_mode(2.0, False, 2.0, 0.0, True) == "stand"  # the turn is over at 2.0
    assert hospital_mode(1.999, False, 2.0, 0.0, True) == "turn"
    assert hospital_mode(2.0, True, 0.0, 2.0, True) == "follow"  # the repel is over at 2.0
    assert hospital_mode(1.999, True, 0.0, 2.0, False) == "repel"


def test_the_goal_itself_within_the_direct_radius_including_its_edge():
    params = RopeParams(direct_radius=0.5, coarse_length=1.0, fine_length=0.25)
    goal = (3.0, 0.0, 1.0)
    path = np.array([[0.0, 0.0], [3.0, 0.0]])
    assert follow_target(np.array([2.5, 0.0]), goal, path, False, params) == goal
    assert follow_target(np.array([2.0, 0.0]), goal, path, False, params) == (3.0, 0.0, 0.0)
    assert follow_target(np.array([1.0, 0.0]), goal, path, True, params) == (1.25, 0.0, 0.0)
    assert follow_target(np.array([1.0, 0.0]), goal, path[:1], True, params) is None
    # measured in both axes: (3, 0.5) is 0.5 m from the goal, (2.7, 0.41) more
    assert follow_target(np.array([3.0, 0.5]), goal, None, True, params) == goal
    assert follow_target(np.array([2.7, 0.41]), goal, None, True, params) is None
    # on the rope exactly where the goal is not the target: its heading is the path's
    assert not on_rope(np.array([2.5, 0.0]), goal, params)
    assert not on_rope(np.array([3.0, 0.5]), goal, params)
    assert on_rope(np.array([2.7, 0.41]), goal, params)


def test_the_goals_heading_is_held_on_the_face_radius_too():
    params = RopeParams(face_radius=0.5)
    goal = (3.0, 0.0, 1.5)
    assert face_goal(np.array([2.5, 0.0]), goal, params) == 1.5  # 0.5 m: on the edge
    assert face_goal(np.array([3.0, -0.5]), goal, params) == 1.5
    assert face_goal(np.array([2.7, 0.41]), goal, params) is None


def test_a_short_segment_is_measured_by_its_own_length():
    # legs of 0.5 m: from (0.2, 0.1) the projection is at x = 0.2, 0.25 m on is x = 0.45
    short = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.5]])
    assert rope_target(short, np.array([0.2, 0.1]), 0.25) == pytest.approx((0.45, 0.0, 0.0))
    assert rope_target(short, np.array([0.6, 0.2]), 0.25) == pytest.approx((0.5, 0.45, math.pi / 2))


def test_a_point_beyond_a_legs_end_projects_onto_the_end_not_the_legs_extension():
    # (3, 0) lies on the first leg's line 1 m past its end: its projection is the corner (2, 0)
    # (1 m away, on both legs): 0.5 m on is 0.5 m up the second leg
    assert rope_target(L_PATH, np.array([3.0, 0.0]), 0.5) == (2.0, 0.5, math.pi / 2)


def test_the_smallest_speed_that_counts_as_moving():
    front = np.array([[0.125, 0.0]])
    assert blocked_ahead(front, (1e-6, 0.0), 0.05)
    assert not blocked_ahead(front, (float(np.nextafter(1e-6, 0.0)), 0.0), 0.05)


def test_the_goals_distance_counts_both_axes():
    params = RopeParams(face_radius=0.5, direct_radius=0.5)
    goal = (3.0, 1.0, 1.5)
    assert face_goal(np.array([3.0, 0.5]), goal, params) == 1.5
    assert face_goal(np.array([3.0, 0.4]), goal, params) is None
    assert face_goal(np.array([2.5, 1.0]), goal, params) == 1.5
    assert follow_target(np.array([3.0, 0.5]), goal, None, True, params) == goal
    assert follow_target(np.array([3.0, 0.4]), goal, None, True, params) is None


# south 1 m to the corner (0, 0), then east: a door's jamb at (0.3, 0.3) inside the bend
BEND = np.array([[0.0, 1.0], [0.0, 0.0], [2.0, 0.0]])
JAMB = np.array([[0.3, 0.3]])
DIAGONAL_STRIP = 0.1 * math.sqrt(0.5) + 0.2 * math.sqrt(0.5)  # half width at 45 degrees


def test_the_line_gap_counts_points_beside_the_line_beyond_the_diagonal_strip():
    line = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert line_gap(np.array([[0.5, 0.3]]), line) == pytest.approx(0.3 - DIAGONAL_STRIP)
    # behind the start and past the end: not beside it
    assert line_gap(np.array([[0.0, -1.0], [2.0, 0.1]]), line) == math.inf
    assert line_gap(np.zeros((0, 2)), line) == math.inf
    # the bend's outer corner (1, 0) -> (1, 1) counts from the corner point
    bent = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert line_gap(np.array([[1.3, -0.4]]), bent) == pytest.approx(0.5 - DIAGONAL_STRIP)


def test_a_rope_whose_line_cuts_the_bend_by_a_jamb_is_halved():
    # from (0, 0.5) the 0.7 m rope ends at (0.2, 0): the jamb is |(0.2, -0.5) x (0.3, -0.2)|
    # / |(0.2, -0.5)| = 0.11 / sqrt(0.29) = 0.204 m off that line, 8 mm inside the strip. At
    # 0.35 m the target is (0, 0.15), on the path: the jamb is 0.3 m off both the way there
    # and the way on to (0.2, 0), 0.088 m beyond the strip
    params = RopeParams(rope_clearance=0.06)
    position = np.array([0.0, 0.5])
    assert rope_target(BEND, position, 0.7) == pytest.approx((0.2, 0.0, 0.0))
    cut = line_gap(JAMB, np.array([position, [0.2, 0.0]]))
    assert cut == pytest.approx(0.11 / math.sqrt(0.29) - DIAGONAL_STRIP)
    assert clear_rope(BEND, position, 0.7, JAMB, params) == pytest.approx((0.0, 0.15, -math.pi / 2))
    # no clearance asked for: the rope's length, jamb or not
    off = RopeParams(rope_clearance=0.0)
    assert clear_rope(BEND, position, 0.7, JAMB, off) == pytest.approx((0.2, 0.0, 0.0))


def test_something_on_the_path_itself_keeps_the_full_rope():
    # a person at (0, 0.3) on the path: every way on to (0.2, 0) passes them nearer than the
    # straight line does (0.074 m off it), so the rope keeps its length and the field dodges
    params = RopeParams(rope_clearance=0.06)
    person = np.array([[0.0, 0.3]])
    position = np.array([0.0, 0.5])
    assert line_gap(person, np.array([position, [0.2, 0.0]])) == pytest.approx(
        0.04 / math.sqrt(0.29) - DIAGONAL_STRIP
    )
    assert clear_rope(BEND, position, 0.7, person, params) == pytest.approx((0.2, 0.0, 0.0))


def test_follow_target_pulls_the_rope_in_only_when_given_the_points():
    params = RopeParams(rope_clearance=0.06, direct_radius=0.4)
    goal = (2.0, 0.0, 0.0)
    position = np.array([0.0, 0.5])
    full = follow_target(position, goal, BEND, False, params)
    assert full == pytest.approx((0.2, 0.0, 0.0))
    pulled = follow_target(position, goal, BEND, False, params, JAMB)
    assert pulled == pytest.approx((0.0, 0.15, -math.pi / 2))
