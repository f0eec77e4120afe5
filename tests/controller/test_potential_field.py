import math

import numpy as np
import pytest

from common.geometry import FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH, wrap_angle
from services.controller.potential_field import (
    MAX_VA,
    MAX_VX,
    FieldParams,
    PotentialField,
    combine,
    diagonal_error,
    envelope_velocity,
    flank_side,
    flanks,
    look_error,
    repulsive_field,
    strip_half_width,
    summed_repulsion,
    travel_offset,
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
    (vx, vy, va), _ = controller.step(0.1, (1.0, 3.0, 0.0), (1.0, 3.0, 0.1), np.zeros((0, 2)))
    assert (vx, vy) == (0.0, 0.0) and va == pytest.approx(controller.params.heading_gain * 0.1)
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


@pytest.mark.parametrize(
    ("direction", "speed"),
    [
        ((1.0, 0.0), 0.5),  # along an axis: that axis' cap
        ((0.0, -1.0), 0.5),
        ((1.0, 1.0), 0.5 * math.sqrt(2)),  # the diagonal: both caps, 0.7071 m/s
        ((-1.0, 1.0), 0.5 * math.sqrt(2)),
        ((2.0, 1.0), 0.5 * math.hypot(1.0, 0.5)),  # vx at its cap, vy half of it: 0.559 m/s
    ],
)
def test_the_box_envelope_goes_as_fast_as_the_caps_allow_in_each_direction(direction, speed):
    unit = np.array(direction) / math.hypot(*direction)
    vx, vy = envelope_velocity(unit, "box")
    assert math.hypot(vx, vy) == pytest.approx(speed)
    assert (vx, vy) == pytest.approx(tuple(speed * unit))  # the direction kept
    assert max(abs(vx), abs(vy)) == pytest.approx(0.5)  # one component at its cap
    half = envelope_velocity(unit * 0.5, "box")  # half the field's length: half the speed
    assert math.hypot(*half) == pytest.approx(speed / 2)
    disc = envelope_velocity(unit, "disc")  # the seed's: 0.5 m/s in every direction
    assert math.hypot(*disc) == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("travel", "side", "error", "new_side"),
    [
        (0.0, 1, -math.pi / 4, 1),  # straight ahead: turn right by 45 degrees, travel on the left
        (0.0, -1, math.pi / 4, -1),  # ... or left, the side it already had
        (0.0, 0, -math.pi / 4, 1),  # no side yet: the shorter turn (a tie: the left side)
        (1.0, -1, 1.0 - math.pi / 4, 1),  # the left side's turn is 1.57 rad shorter: taken
        (0.2, -1, 0.2 + math.pi / 4, -1),  # the left is shorter by 0.4 rad only (< 0.45): kept
        (math.pi, 1, 3 * math.pi / 4, 1),  # behind: 135 degrees round
    ],
)
def test_the_diagonal_heading_puts_the_travel_45_degrees_off_and_keeps_its_side(
    travel, side, error, new_side
):
    got, got_side = diagonal_error(travel, side, switch=0.45)
    assert got == pytest.approx(error) and got_side == new_side
    # after the turn, the travel is 45 degrees off the heading, to the side's side
    assert wrap_angle(travel - got) == pytest.approx(new_side * math.pi / 4)


def test_the_strip_is_narrowest_sideways():
    # half-extents 0.1 m (x) and 0.2 m (y): across the travel 0.2 m ahead, 0.1 m sideways, and
    # (0.1 + 0.2) / sqrt(2) = 0.2121 m on the diagonal
    assert strip_half_width(0.0) == pytest.approx(FOOTPRINT_HALF_WIDTH)
    assert strip_half_width(math.pi / 2) == pytest.approx(FOOTPRINT_HALF_LENGTH)
    assert strip_half_width(math.pi / 4) == pytest.approx(0.3 / math.sqrt(2))


def corridor(half_width, length=3.0, start=-0.5):
    """Two walls along x, ``half_width`` either side of the robot, as laser points."""
    x = np.arange(start, length, 0.02)
    return np.vstack([np.column_stack([x, np.full_like(x, s * half_width)]) for s in (1, -1)])


def test_the_flanks_are_the_nearest_points_beside_the_line_of_travel():
    points = np.array(
        [
            [0.3, 0.4],  # ahead, 0.4 m to the left
            [0.5, 0.6],  # ahead, farther left
            [-0.2, -0.25],  # beside the robot, 0.25 m right: its corners reach 0.2236 m back
            [-0.3, -0.1],  # behind that: not a flank
            [0.9, -0.05],  # beyond the 0.8 m reach
        ]
    )
    assert flanks(points, AHEAD, 0.8) == pytest.approx((0.4, 0.25))
    # travelling left (+y), the same points: (0.5, 0.6) is 0.5 m to the right of the line x = 0
    # travelling left (+y) instead: the line is x = 0; (0.3, 0.4) is 0.3 m to its right,
    # (-0.3, -0.1) 0.3 m to its left (0.1 m back: beside the robot now)
    assert flanks(points, np.array([0.0, 1.0]), 0.8) == pytest.approx((0.3, 0.3))
    assert flanks(np.zeros((0, 2)), AHEAD, 0.8) == (math.inf, math.inf)


def test_a_narrow_passage_turns_the_robot_to_face_its_travel():
    params = FieldParams()  # the diagonal's strip 0.2121 m and a margin of 5 cm

    def offset(points):
        return travel_offset(*flanks(points, AHEAD, params.narrow_reach), params)

    def wall(y):
        x = np.arange(-0.5, 3.0, 0.02)
        return np.column_stack([x, np.full_like(x, y)])

    # open space, a corridor 0.6 m wide (0.3 + 0.3 m), or one wall 0.27 m to the left: diagonal
    assert offset(np.zeros((0, 2))) == pytest.approx(math.pi / 4)
    assert offset(corridor(0.3)) == pytest.approx(math.pi / 4)
    assert offset(wall(0.27)) == pytest.approx(math.pi / 4)
    # 0.5 m wide, or a wall 0.25 m to the right: within 0.2121 + 0.05 m, so it faces the travel
    assert offset(corridor(0.25)) == 0.0
    assert offset(wall(-0.25)) == 0.0
    # 0.256 m: wider than the facing strip plus margin (0.25 m), narrower than the diagonal's
    assert offset(wall(0.256)) == 0.0
    # the narrow corridor starting 1 m ahead is beyond the 0.8 m reach: still the diagonal
    assert offset(corridor(0.25, start=1.0)) == pytest.approx(math.pi / 4)
    # a wall straight across the way: facing it, both flanks in view
    assert offset(np.column_stack([np.full(50, 0.5), np.linspace(-1, 1, 50)])) == 0.0


def test_travel_behind_the_lasers_view_is_slowed_down():
    nothing = np.zeros((0, 2))
    # a goal straight behind: the travel is pi off the heading, beyond the laser's 2 rad
    (vx, vy, _), _ = PotentialField().step(0.0, (0.0, 0.0, 0.0), (-5.0, 0.0, 0.0), nothing)
    assert math.hypot(vx, vy) == pytest.approx(0.6 * 0.5)  # blind_scale of 0.5 m/s along -x
    # ahead: full speed (0.5 m/s along x, the diagonal comes with the turn)
    (vx, vy, _), _ = PotentialField().step(0.0, (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), nothing)
    assert math.hypot(vx, vy) == pytest.approx(0.5)
    seed = FieldParams(blind_scale=1.0)  # the seed's: no slow down
    (vx, vy, _), _ = PotentialField(params=seed).step(
        0.0, (0.0, 0.0, 0.0), (-5.0, 0.0, 0.0), nothing
    )
    assert math.hypot(vx, vy) == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("left", "right", "side"),
    [
        (0.3, math.inf, -1),  # a wall on the left: travel to the robot's right, the left in view
        (math.inf, 0.3, 1),
        (0.3, 0.5, -1),  # nearer by 0.2 m
        (0.3, 0.35, 0),  # nearer by only 0.05 m: either side
        (0.7, math.inf, 0),  # beyond 0.6 m: free
    ],
)
def test_the_side_keeps_the_nearer_flank_in_the_lasers_view(left, right, side):
    # the flank rule with its reach at 0.6 m (the default, 0, leaves it to the memory)
    assert flank_side(left, right, FieldParams(flank_near=0.6)) == side
    assert flank_side(left, right, FieldParams()) == 0
    if side:  # the heading that side gives leaves the near flank within the laser's +-2 rad
        error, _ = diagonal_error(0.0, -side, 0.35, prefer=side)
        near_flank = math.pi / 2 if side == -1 else -math.pi / 2  # abeam, robot frame now
        assert abs(wrap_angle(near_flank - error)) < 2.0


def test_in_the_open_the_default_field_travels_on_the_diagonal_at_071():
    controller, goal = PotentialField(), (10.0, 0.0, 0.0)
    pose, nothing = (0.0, 0.0, 0.0), np.zeros((0, 2))
    speeds = []
    for k in range(90):  # 3 s at 30 Hz, each command held for a tick (straight chords)
        (vx, vy, va), _ = controller.step(k / 30, pose, goal, nothing)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose = (
            pose[0] + (c * vx - s * vy) / 30,
            pose[1] + (s * vx + c * vy) / 30,
            pose[2] + va / 30,
        )
        speeds.append(math.hypot(vx, vy))
    assert pose[2] == pytest.approx(-math.pi / 4, abs=0.02)  # 45 degrees right of the travel
    # the heading error decays by the gain, exp(-2.5 t): 4e-4 rad left, 0.7071 * (1 - 4e-4)
    assert speeds[-1] == pytest.approx(0.5 * math.sqrt(2), abs=1e-3)
    assert abs(pose[1]) < 0.02  # and on the line to the goal


def test_the_horizon_of_what_is_in_the_way_grows_with_the_speed():
    # a point 0.5 m before the footprint along the diagonal: beyond the 0.4 m horizon at
    # 0.5 m/s, within 0.4 * 1.414 = 0.566 m at 0.71 m/s
    diagonal = np.array([1.0, 1.0]) / math.sqrt(2)
    front = FOOTPRINT_HALF_LENGTH * diagonal[0] + FOOTPRINT_HALF_WIDTH * diagonal[1]
    point = ((front + 0.5) * diagonal)[None, :]
    goal = (3.0, 3.0, 0.0)
    _, box = PotentialField().step(0.0, (0.0, 0.0, 0.0), goal, point)
    _, disc = PotentialField(params=FieldParams(envelope="disc")).step(
        0.0, (0.0, 0.0, 0.0), goal, point
    )
    assert math.isfinite(box.d_min) and not math.isfinite(disc.d_min)
