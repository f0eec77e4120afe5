"""The potential field's parts (services.controller.potential_field) on hand-worked points: the
repulsive weights, dodge and fade, the seed's sum with no points, the Dmin weighting at its
threshold, the swept strip off an axis, the flanks of a point on the line, the side rules'
edges, the filter's switch count and window, and what ``step`` returns at and near the goal."""

import math

import numpy as np
import pytest

from common.geometry import FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH
from services.controller.potential_field import (
    MAX_VA,
    MAX_VX,
    FieldParams,
    Fields,
    PotentialField,
    combine,
    flank_side,
    flanks,
    look_error,
    nearest_to_footprint,
    repulsive_field,
    side_strength,
    summed_repulsion,
    swept_half_widths,
    turn_gain,
    turn_guard,
)

AHEAD = np.array([1.0, 0.0])
NOTHING = np.zeros((0, 2))


def test_points_in_the_way_and_beside_it_push_by_their_weights():
    # A at (0.35, 0) is in the way, 0.25 m from the front: weight 1/0.25 - 1/0.5, pushing
    # back (-1, 0). B at (0, 0.25) is beside the strip (0.2 + 0.01 m), 0.05 m from the left
    # side: weight 1/0.05 - 1/0.07 (side_influence), pushing sideways (0, -1). The fade is 1
    # (the closest, 0.05 m, is within d_min_t); d_min counts only what is in the way
    params = FieldParams()
    points = np.array([[0.35, 0.0], [0.0, 0.25]])
    field, d_min = repulsive_field(points, AHEAD, params)
    wa, wb = 1 / 0.25 - 1 / 0.5, 1 / 0.05 - 1 / 0.07
    np.testing.assert_allclose(field, [-wa / (wa + wb), -wb / (wa + wb)], rtol=1e-12)
    assert d_min == pytest.approx(0.25)


def test_the_repulsion_fades_in_between_influence_and_d_min_t():
    # one point in the way 0.4 m off the front: (0.5 - 0.4) / (0.5 - 0.25) = 0.4 of a push
    field, d_min = repulsive_field(np.array([[0.5, 0.0]]), AHEAD, FieldParams())
    np.testing.assert_allclose(field, [-0.4, 0.0], atol=1e-12)
    assert d_min == pytest.approx(0.4)


def test_a_point_in_the_way_off_centre_also_pushes_to_the_side_it_is_not_on():
    # (0.35, 0.205): inside the strip with its margin (0.21), just beside the footprint's
    # left side; its push (-0.25, -0.005) / d is dodged by -(0, 1) and scaled to length 1
    point = np.array([[0.35, 0.205]])
    field, _ = repulsive_field(point, AHEAD, FieldParams())
    offset = np.array([0.25, 0.005])
    d = float(np.hypot(*offset))
    dodge = -offset / d - np.array([0.0, 1.0])
    fade = min(1.0, (0.5 - d) / 0.25)
    np.testing.assert_allclose(field, dodge / np.hypot(*dodge) * fade, rtol=1e-9)
    # on the right the dodge goes left
    mirrored, _ = repulsive_field(point * [1, -1], AHEAD, FieldParams())
    np.testing.assert_allclose(mirrored, field * [1, -1], rtol=1e-9)


def test_the_seed_sum_without_points_is_a_zero_vector_of_two():
    field, d_min = summed_repulsion(NOTHING, 0.5)
    assert field.shape == (2,) and not field.any() and d_min == math.inf


def test_the_dmin_weighting_starts_strictly_below_d_min_t():
    params = FieldParams(d_min_t=0.25)
    a, r = np.array([0.3, 0.0]), np.array([0.2, 0.0])
    np.testing.assert_allclose(combine(a, r, 0.25, params), [0.5, 0.0])  # added
    # below it: (a * 0.8 + r / 0.8) / 2
    np.testing.assert_allclose(combine(a, r, 0.2, params), [(0.24 + 0.25) / 2, 0.0])


def test_the_swept_strip_off_an_axis():
    # along (0.6, 0.8): half width 0.1 * 0.8 + 0.2 * 0.6, the front 0.1 * 0.6 + 0.2 * 0.8
    half, front = swept_half_widths(np.array([0.6, 0.8]))
    assert half == pytest.approx(0.2) and front == pytest.approx(0.22)
    half, front = swept_half_widths(np.array([-0.8, -0.6]))
    assert half == pytest.approx(0.22) and front == pytest.approx(0.2)


def test_a_point_on_the_line_of_travel_is_a_left_flank_at_zero():
    assert flanks(np.array([[0.5, 0.0]]), AHEAD, 1.0) == (0.0, math.inf)
    assert flanks(np.array([[0.5, -0.3], [0.2, 0.4]]), AHEAD, 1.0) == pytest.approx((0.4, 0.3))
    # travelling along +y, the left is -x: a point at (-0.3, 0.5) is 0.3 m on the left, one at
    # (0.4, 0.2) 0.4 m on the right
    along_y = np.array([0.0, 1.0])
    assert flanks(np.array([[-0.3, 0.5], [0.4, 0.2]]), along_y, 1.0) == pytest.approx((0.3, 0.4))


def test_a_flank_exactly_flank_near_away_counts_and_a_difference_of_the_margin_does_not():
    params = FieldParams(flank_near=0.5, flank_margin=0.125)
    assert flank_side(0.5, 1.0, params) == -1  # exactly flank_near: still near
    assert flank_side(1.0, 0.5, params) == 1
    assert flank_side(0.25, 0.375, params) == 0  # exactly the margin apart: leave it free
    assert flank_side(0.25, 0.5, params) == -1


def test_the_look_is_reached_for_within_reach_either_way():
    assert look_error(0.0, -3.0, 1.8) == pytest.approx(-1.8)
    assert look_error(0.0, 3.0, 1.8) == pytest.approx(1.8)
    assert look_error(0.5, 1.0, 1.8) == pytest.approx(1.0)


def test_the_filter_slows_down_after_the_switch_count_of_jumps_within_the_window():
    params = FieldParams(switch_jump=0.5, switch_window=1.0, switch_count=3)
    pf = PotentialField(params)
    fast, slow = params.fast_alpha, params.slow_alpha
    assert pf._alpha(0.0, (0.0, 0.0)) == fast
    assert pf._alpha(0.1, (0.5, 0.0)) == fast and pf.switches == []  # exactly 0.5: no jump
    assert pf._alpha(0.25, (1.5, 0.0)) == fast and pf.switches == [0.25]
    assert pf._alpha(0.5, (2.5, 0.0)) == fast
    assert pf._alpha(0.75, (3.5, 0.0)) == slow  # the third jump within 1 s
    assert pf._alpha(1.25, (3.5, 0.0)) == slow  # 1.25 - 0.25 = 1.0: still within the window
    assert pf.switches == [0.25, 0.5, 0.75]
    assert pf._alpha(1.3, (3.5, 0.0)) == fast and pf.switches == [0.5, 0.75]
    assert pf.last_goal == (3.5, 0.0)


def test_no_goal_or_the_goal_reached_stands_with_empty_fields():
    pf = PotentialField()
    for goal in (None, (0.01, 0.0, 0.0)):
        command, fields = pf.step(0.0, (0.0, 0.0, 0.0), goal, NOTHING)
        assert command == (0.0, 0.0, 0.0)
        for vector in (fields.attractive, fields.repulsive, fields.velocity):
            assert vector.shape == (2,) and not vector.any()
        assert fields.d_min == math.inf
    # at the goal it turns to the goal's heading, at most MAX_VA either way
    assert pf.step(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 3.0), NOTHING)[0] == (0.0, 0.0, MAX_VA)
    assert pf.step(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, -3.0), NOTHING)[0] == (0.0, 0.0, -MAX_VA)
    assert pf.step(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.1), NOTHING)[0] == pytest.approx(
        (0.0, 0.0, 0.6)
    )
    # in front of a cabinet 0.05 m away: the gentle gain, 2.5 * 0.1
    front = np.array([[FOOTPRINT_HALF_LENGTH + 0.05, 0.0]])
    assert pf.step(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.1), front)[0] == pytest.approx(
        (0.0, 0.0, 0.25)
    )


def test_exactly_the_goal_tolerance_away_is_not_there_yet_and_the_filter_starts_afresh():
    pf = PotentialField(FieldParams(goal_tolerance=0.125))
    command, _ = pf.step(0.0, (0.0, 0.0, 0.0), (0.125, 0.0, 0.0), NOTHING)
    assert command[0] > 0.0
    pf.step(0.1, (0.0, 0.0, 0.0), (0.0625, 0.0, 0.0), NOTHING)  # reached: filter dropped
    assert pf.filtered is None
    _, fields = pf.step(0.2, (0.0, 0.0, 0.0), (0.0, 5.0, 0.0), NOTHING)
    np.testing.assert_allclose(pf.filtered, [0.0, 1.0])  # the new direction, not a blend
    np.testing.assert_allclose(fields.attractive, [0.0, 1.0])
    assert pf.last_goal == (0.0, 5.0)


def test_near_the_goal_the_speed_shrinks_with_the_distance():
    # 0.03 m ahead, half of slow_down (0.06 m): half the speed along x, 0.25 m/s
    pf = PotentialField(FieldParams(heading="travel"))
    (vx, vy, _), fields = pf.step(0.0, (0.0, 0.0, 0.0), (0.03, 0.0, 0.0), NOTHING)
    assert (vx, vy) == pytest.approx((0.5 * MAX_VX, 0.0))
    assert isinstance(fields, Fields)
    np.testing.assert_allclose(fields.velocity, [vx, vy])


def test_the_disc_envelope_caps_each_axis_on_the_diagonal():
    pf = PotentialField(FieldParams(envelope="disc", heading="travel"))
    (vx, vy, _), fields = pf.step(0.0, (0.0, 0.0, 0.0), (3.0, 3.0, 0.0), NOTHING)
    assert (vx, vy) == pytest.approx((MAX_VX / math.sqrt(2), MAX_VX / math.sqrt(2)))
    np.testing.assert_allclose(fields.velocity, [vx, vy])
    box = PotentialField(FieldParams(heading="travel"))
    (bx, by, _), _ = box.step(0.0, (0.0, 0.0, 0.0), (3.0, 3.0, 0.0), NOTHING)
    assert (bx, by) == pytest.approx((MAX_VX, MAX_VX))


def test_a_far_look_is_turned_to_at_most_max_va_either_way():
    pf = PotentialField()
    # the pose faces pi / 2; a look at pi / 2 + 3 is 3 rad to the left: clipped to MAX_VA
    goal = (0.0, 5.0, 0.0)
    assert pf.step(0.0, (0.0, 0.0, math.pi / 2), goal, NOTHING, look=math.pi / 2 + 1.5)[0][
        2
    ] == pytest.approx(MAX_VA)
    assert pf.step(0.0, (0.0, 0.0, math.pi / 2), goal, NOTHING, look=math.pi / 2 - 1.5)[0][
        2
    ] == pytest.approx(-MAX_VA)
    # a look equal to the pose's heading: no turn, however the pose is turned
    assert pf.step(0.0, (0.0, 0.0, math.pi / 2), goal, NOTHING, look=math.pi / 2)[0][
        2
    ] == pytest.approx(0.0, abs=1e-12)


def test_exactly_slow_down_from_the_goal_the_diagonal_heading_still_turns():
    pf = PotentialField(FieldParams(slow_down=0.125))
    command, _ = pf.step(0.0, (0.0, 0.0, 0.0), (0.125, 0.0, 0.0), NOTHING)
    assert abs(command[2]) > 0.1  # turning 45 degrees off the travel
    nearer = PotentialField(FieldParams(slow_down=0.125))
    assert nearer.step(0.0, (0.0, 0.0, 0.0), (0.1, 0.0, 0.0), NOTHING)[0][2] == 0.0


def test_only_points_beside_the_strip_beyond_influence_push_nothing():
    # with side_influence (0.8) above influence (0.5), a point beside the strip 0.6 m off the
    # footprint is near, but farther than influence: the fade is 0, not negative
    params = FieldParams(influence=0.5, side_influence=0.8)
    field, d_min = repulsive_field(np.array([[0.0, 0.8]]), AHEAD, params)
    assert field.tolist() == [0.0, 0.0] and d_min == math.inf


def test_step_hands_the_field_the_unit_vector_of_a_blended_travel():
    # a goal ahead, then one to the left: the filter blends them to (0.4, 0.6), length 0.72;
    # the field is asked for the travel (0.4, 0.6) / 0.72, with the horizon its speed allows
    params = FieldParams(heading="travel")
    pf = PotentialField(params)
    pf.step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), NOTHING)
    unit = np.array([0.4, 0.6]) / math.hypot(0.4, 0.6)
    point = np.array([[0.35 * unit[0] + 0.1, 0.35 * unit[1] + 0.1]])
    _, fields = pf.step(0.1, (0.0, 0.0, 0.0), (0.0, 5.0, 0.0), point)
    np.testing.assert_allclose(pf.filtered, [0.4, 0.6])
    # along (0.555, 0.832) the box allows 0.5 / 0.832 m/s: fast = that / 0.5
    fast = (0.5 / unit[1]) / 0.5
    expected, d_min = repulsive_field(point, unit, params, min(5.0, params.horizon * fast))
    assert np.abs(expected).max() > 0.1
    np.testing.assert_allclose(fields.repulsive, expected, rtol=1e-9)
    assert fields.d_min == pytest.approx(d_min)


def test_the_diagonal_keeps_its_side_until_the_other_is_shorter_by_side_switch():
    # straight ahead both sides are pi / 4 off: the first (+1, the travel on the left) is
    # taken; turned 0.1 rad left the travel is at -0.1: the other side is 0.2 rad shorter,
    # less than side_switch (0.35): the side stays, a turn to the right of -0.885 rad
    pf = PotentialField(FieldParams(side_switch=0.35))
    pf.step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), NOTHING)
    assert pf.side == 1
    command, _ = pf.step(0.1, (0.0, 0.0, 0.1), (5.0, 0.0, 0.0), NOTHING)
    assert pf.side == 1 and command[2] == pytest.approx(-MAX_VA)
    # with no hysteresis the shorter side is taken at once
    quick = PotentialField(FieldParams(side_switch=0.0))
    quick.step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), NOTHING)
    command, _ = quick.step(0.1, (0.0, 0.0, 0.1), (5.0, 0.0, 0.0), NOTHING)
    assert quick.side == -1 and command[2] == pytest.approx(MAX_VA)  # 6 * 0.685, clipped


def test_a_near_flank_on_the_left_puts_the_travel_to_the_right_of_the_heading():
    # a wall 0.4 m to the left along the way (within flank_near 0.6, none on the right): the
    # side is -1, the heading turned left of the travel by pi / 4 (clipped to MAX_VA)
    wall = np.column_stack([np.linspace(-0.3, 1.0, 60), np.full(60, 0.4)])
    params = FieldParams(flank_near=0.6)
    pf = PotentialField(params)
    command, _ = pf.step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), wall)
    assert pf.side == -1 and command[2] == pytest.approx(MAX_VA)
    mirrored = PotentialField(params)
    command, _ = mirrored.step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), wall * [1, -1])
    assert mirrored.side == 1 and command[2] == pytest.approx(-MAX_VA)


def test_the_nearest_point_is_measured_from_the_footprints_edge():
    assert nearest_to_footprint(NOTHING) == math.inf
    # beside the footprint's long side 0.14 m away, and off its front corner by (0.06, 0.08)
    beside = np.array([[0.0, FOOTPRINT_HALF_WIDTH + 0.14], [0.0, FOOTPRINT_HALF_WIDTH + 0.5]])
    assert nearest_to_footprint(beside) == pytest.approx(0.14)
    corner = np.array([[FOOTPRINT_HALF_LENGTH + 0.06, -FOOTPRINT_HALF_WIDTH - 0.08]])
    assert nearest_to_footprint(corner) == pytest.approx(0.10)


def test_the_heading_gain_is_brisk_in_the_open_and_gentle_near_something():
    params = FieldParams(heading_gain=6.0, near_heading_gain=2.5, turn_clearance=0.15)
    assert turn_gain(math.inf, params) == 6.0
    assert turn_gain(0.14, params) == 2.5
    assert turn_gain(0.15, params) == 6.0  # exactly the clearance: the open
    assert turn_gain(0.16, params) == 6.0
    assert turn_gain(0.0, params) == 2.5
    assert turn_gain(0.14, params.model_copy(update={"near_heading_gain": None})) == 6.0


def test_step_turns_by_the_gain_that_fits_what_is_near():
    # facing 0.1 rad left of a goal straight along +x: the travel is 0.1 rad to the right
    params = FieldParams(heading="travel", heading_gain=6.0, near_heading_gain=2.5)
    open_va = PotentialField(params).step(0.0, (0.0, 0.0, 0.1), (5.0, 0.0, 0.0), NOTHING)[0][2]
    assert open_va == pytest.approx(-0.6)
    beside = np.array([[0.0, FOOTPRINT_HALF_WIDTH + 0.14]])  # beyond side_influence: no push
    near_va = PotentialField(params).step(0.0, (0.0, 0.0, 0.1), (5.0, 0.0, 0.0), beside)[0][2]
    assert near_va == pytest.approx(-0.25)


def test_no_turn_that_swings_a_corner_into_a_point_it_is_clear_of_now():
    params = FieldParams(turn_horizon=0.1, turn_margin=0.05)
    # 6 cm in front of the front-right corner (0.1, -0.2). Turning left 0.12 rad swings that
    # corner forward to (0.1 cos + 0.2 sin, 0.1 sin - 0.2 cos) = (0.1232, -0.1866): 3.9 cm
    # from the point, under the margin: no turn
    point = np.array([[0.16, -0.2]])
    assert turn_guard(point, 0.06, 1.2, params) == 0.0
    # at 1 rad/s, 0.1 rad: the corner to (0.1195, -0.1890), 4.2 cm from the point: no turn either
    assert turn_guard(point, 0.06, 1.0, params) == 0.0
    # turning right swings it back: the front edge is then 8.3 cm from the point
    assert turn_guard(point, 0.06, -1.2, params) == -1.2
    # 20 cm in front: still clear after the turn
    assert turn_guard(np.array([[0.3, -0.2]]), 0.2, 1.2, params) == 1.2
    # already 3 cm away, and the turn takes the corner off it: allowed
    assert turn_guard(np.array([[0.13, -0.2]]), 0.03, -1.2, params) == -1.2
    # a margin of 0 turns the guard off
    no_guard = params.model_copy(update={"turn_margin": 0.0})
    assert turn_guard(point, 0.06, 1.2, no_guard) == 1.2
    assert turn_guard(NOTHING, math.inf, 1.2, params) == 1.2
    # in a step: the turn to a look heading 1 rad to the left is held back, the travel goes on
    guarded = FieldParams(heading="travel", turn_horizon=0.1, turn_margin=0.05)
    command = PotentialField(guarded).step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), point, 1.0)[0]
    assert command[2] == 0.0 and command[0] != 0.0
    free = guarded.model_copy(update={"turn_margin": 0.0})
    assert PotentialField(free).step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), point, 1.0)[0][2] > 0


def test_midway_round_a_corner_the_paths_direction_holds_the_heading_the_travel_turns():
    # the travel straight ahead (goal along +x), the diagonal on side -1 (the travel to the
    # robot's right): against the travel, side -1 wants a 45 degree turn left and side +1 as
    # much to the right, so the side stays and the robot turns left at MAX_VA (6 rad/s per rad
    # * pi / 4, clipped); against the path's next leg, 45 degrees left (``way``), side +1 puts
    # it on the diagonal as the robot stands: no turn
    travel = PotentialField(FieldParams(diagonal_to="travel"), side=-1)
    va = travel.step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), NOTHING, way=math.pi / 4)[0][2]
    assert travel.side == -1 and va == pytest.approx(MAX_VA)
    path = PotentialField(FieldParams(diagonal_to="path"), side=-1)
    va = path.step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), NOTHING, way=math.pi / 4)[0][2]
    assert path.side == 1 and va == pytest.approx(0.0, abs=1e-9)
    # the way is in the pose's frame: the same corner seen from a robot turned by 1 rad
    turned = PotentialField(FieldParams(diagonal_to="path"), side=-1)
    pose, goal = (0.0, 0.0, 1.0), (5 * math.cos(1.0), 5 * math.sin(1.0), 0.0)
    va = turned.step(0.0, pose, goal, NOTHING, way=1.0 + math.pi / 4)[0][2]
    assert turned.side == 1 and va == pytest.approx(0.0, abs=1e-9)
    # no way given (the escape mission, or straight to the goal): the travel decides
    free = PotentialField(FieldParams(diagonal_to="path"), side=-1)
    assert free.step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), NOTHING)[0][2] == pytest.approx(MAX_VA)


def test_with_side_full_a_point_beside_the_strip_pushes_in_proportion():
    # side_full 0.04, side_influence 0.12: a point beside the strip 0.08 m off the left side
    # pushes (0.12 - 0.08) / (0.12 - 0.04) = 0.5 of the way to the right; one 0.03 m off, fully
    params = FieldParams(side_influence=0.12, side_full=0.04)
    half = FOOTPRINT_HALF_WIDTH
    field, _ = repulsive_field(np.array([[0.0, half + 0.08]]), AHEAD, params)
    np.testing.assert_allclose(field, [0.0, -0.5], atol=1e-12)
    field, _ = repulsive_field(np.array([[0.0, half + 0.03]]), AHEAD, params)
    np.testing.assert_allclose(field, [0.0, -1.0], atol=1e-12)


def test_with_side_full_two_flanks_push_by_their_weights_and_strengths():
    # 0.05 m off the left side (weight 1/0.05 - 1/0.12, strength 0.875) and 0.1 m off the
    # right (weight 1/0.1 - 1/0.12, strength 0.25): the weighted mean of +-(0, strength)
    params = FieldParams(side_influence=0.12, side_full=0.04)
    half = FOOTPRINT_HALF_WIDTH
    points = np.array([[0.0, half + 0.05], [0.0, -half - 0.1]])
    field, _ = repulsive_field(points, AHEAD, params)
    wl, wr = 1 / 0.05 - 1 / 0.12, 1 / 0.1 - 1 / 0.12
    expected = (-wl * 0.875 + wr * 0.25) / (wl + wr)
    np.testing.assert_allclose(field, [0.0, expected], atol=1e-12)


def test_side_strength_is_one_without_side_full():
    distance = np.array([0.0, 0.03, 0.069])
    assert side_strength(distance, FieldParams()).tolist() == [1.0, 1.0, 1.0]
    ramp = side_strength(distance, FieldParams(side_influence=0.07, side_full=0.03))
    np.testing.assert_allclose(ramp, [1.0, 1.0, 0.025], atol=1e-12)
