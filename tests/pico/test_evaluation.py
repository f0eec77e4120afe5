import math

import numpy as np
import pytest

from common.geometry import segment_distances
from common.world import world_from_dict
from pico.evaluation import (
    StandStill,
    cabinet_legs,
    escape_lower_bound,
    escape_path_length,
    finish_line,
    hospital_lower_bound,
    hospital_path_length,
    past_finish,
    pocket_depth_reached,
    recovery_s,
    shortest_path,
)
from worlds.escape import Pocket, escape_room, pocket_openings


def corridor_world(start):
    """A 1 m wide corridor along +x from x = 0 to 6, closed at x = 0; finish at x = 4."""
    points = [
        {"x": 0.0, "y": -0.5},
        {"x": 6.0, "y": -0.5},
        {"x": 6.0, "y": 0.5},
        {"x": 0.0, "y": 0.5},
    ]
    return world_from_dict(
        {
            "points": points,
            "walls": [[0, 1], [2, 3], [3, 0]],
            "sim": {
                "start": {"x": start[0], "y": start[1], "a": 0.0},
                "finish": [[4.0, -0.5], [4.0, 0.5]],
            },
        }
    )


def test_past_finish_needs_the_whole_footprint_beyond_the_line():
    world = corridor_world((1.0, 0.0))
    assert not past_finish(world, (4.05, 0.0, 0.0))  # the back is 0.05 m short
    assert past_finish(world, (4.11, 0.0, 0.0))
    assert not past_finish(world, (4.15, 0.0, math.pi / 2))  # sideways it is 0.4 m long
    assert past_finish(world, (4.21, 0.0, math.pi / 2))


def test_lower_bound_of_a_straight_run_is_distance_at_the_diagonal_speed():
    world = corridor_world((1.0, 0.0))
    # straight ahead to the line moved 0.1 m on: 3.1 m, at best at 0.5 m/s on each axis at once,
    # sqrt(0.5^2 + 0.5^2) = 0.70711 m/s along the robot's diagonal
    assert escape_lower_bound(world) == pytest.approx(3.1 / 0.70710678, abs=1e-6)
    assert escape_lower_bound(world, speed=0.5) == pytest.approx(3.1 / 0.5, abs=1e-6)


def test_shortest_path_goes_round_a_wall_with_clearance():
    walls = np.array([[1.0, -1.0, 1.0, 1.0]])  # a wall between start and goal
    length = shortest_path(
        np.array([0.0, 0.0]), (np.array([2.0, 0.0]), np.array([2.0, 0.0])), walls, 0.1
    )
    # exact: tangent, arc round the disc of 0.1 m at the wall's end (1, 1), tangent
    d, r = math.sqrt(2.0), 0.1
    tangent = math.sqrt(d * d - r * r)
    arc = r * (2 * math.pi - math.pi / 2 - 2 * math.acos(r / d))
    exact = 2 * tangent + arc
    assert exact - 1e-9 <= length <= exact * 1.01  # corners are polygons of 8 points


def test_segment_distances_hand_cases():
    a = np.array([[0.0, 0.0, 2.0, 0.0]])
    b = np.array(
        [[1.0, -1.0, 1.0, 1.0], [0.0, 1.0, 2.0, 1.0], [3.0, 0.0, 4.0, 0.0], [2.0, 0.0, 3.0, 1.0]]
    )
    np.testing.assert_allclose(segment_distances(a, b), [[0.0, 1.0, 1.0, 0.0]])


def test_how_far_a_run_got_into_a_pocket_is_measured_past_its_mouth_line():
    square = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    pocket = Pocket(side=0, start=1.5, width=0.8, depth=0.7)  # x 1.5-2.3 at y = 0, out is -y
    room = escape_room("t", square, 2, 1.5, 1.0, 4.0, (2.0, 2.0, 0.0), pockets=[pocket])
    [(p0, p1, normal, depth)] = pocket_openings(room["_room"])
    np.testing.assert_allclose([p0, p1, normal], [[1.5, 0.0], [2.3, 0.0], [0.0, -1.0]])
    assert depth == pytest.approx(0.7)
    stays_out = np.array([[2.0, 2.0], [1.9, 0.3], [1.9, 0.01]])
    assert pocket_depth_reached([(p0, p1, normal, depth)], stays_out) == 0.0
    goes_in = np.vstack([stays_out, [[1.9, -0.25], [1.9, -0.1]]])
    assert pocket_depth_reached([(p0, p1, normal, depth)], goes_in) == pytest.approx(0.25)
    beside = np.array([[1.2, -0.5], [2.6, -0.5]])  # past the line, but outside the mouth's ends
    assert pocket_depth_reached([(p0, p1, normal, depth)], beside) == 0.0


def open_world(sim, walls=(), cabinets=(), doors=(), points=(), source="<world>"):
    """A world of the given points, wall / cabinet / door index pairs and sim block."""
    return world_from_dict(
        {
            "points": [{"x": x, "y": y} for x, y in points],
            "walls": [list(w) for w in walls],
            "cabinets": [[list(s) for s in c] for c in cabinets],
            "doors": [[list(s) for s in d] for d in doors],
            "sim": sim,
        },
        source,
    )


def test_finish_line_needs_both_the_finish_and_the_start():
    message = "room.json: an escape world needs sim.finish and sim.start"
    no_start = open_world({"finish": [[4.0, -0.5], [4.0, 0.5]]}, source="room.json")
    with pytest.raises(ValueError) as caught:
        finish_line(no_start)
    assert str(caught.value) == message
    no_finish = open_world({"start": {"x": 0.0, "y": 0.0, "a": 0.0}}, source="room.json")
    with pytest.raises(ValueError) as caught:
        finish_line(no_finish)
    assert str(caught.value) == message


def test_finish_line_of_a_slanted_line_turns_its_normal_away_from_a_near_start():
    # a 2 m line from (0, 0) to (sqrt 2, sqrt 2): d = (1, 1) / sqrt 2, the right-hand normal
    # (d_y, -d_x) = (1, -1) / sqrt 2 points at the start (0.5, 0), which is
    # 0.5 / sqrt 2 = 0.354 m before the line, so the normal must be flipped to (-1, 1) / sqrt 2
    s = math.sqrt(2.0)
    world = open_world({"start": {"x": 0.5, "y": 0.0, "a": 0.0}, "finish": [[0.0, 0.0], [s, s]]})
    a, b, n, start = finish_line(world)
    np.testing.assert_allclose(a, [0.0, 0.0])
    np.testing.assert_allclose(b, [s, s])
    np.testing.assert_allclose(n, [-1 / s, 1 / s], atol=1e-12)
    np.testing.assert_allclose(start, [0.5, 0.0])
    # past it at heading 0: the trailing corner (+0.1, -0.2) of the box is
    # (0.1 + 0.2) / sqrt 2 = 0.212 m behind the centre along n, so a centre 0.2 m along n from
    # the line is not past, one 0.25 m along it is
    assert not past_finish(world, (-0.2 / s, 0.2 / s, 0.0))
    assert past_finish(world, (-0.25 / s, 0.25 / s, 0.0))


def test_escape_path_length_is_the_straight_run_past_the_line():
    # from x = 1 to the line at x = 4 moved on by the disc's radius, 0.1 m: 3.1 m
    assert escape_path_length(corridor_world((1.0, 0.0))) == pytest.approx(3.1, abs=1e-9)


FAR_WALL = np.array([[10.0, 10.0, 11.0, 10.0]])  # out of the way of every move below


def path_to(start, a, b, walls=FAR_WALL, radius=0.1):
    return shortest_path(np.array(start), (np.array(a), np.array(b)), walls, radius)


def test_shortest_path_to_a_segment_stops_at_its_ends():
    # goal from (2, 0) to (2, 1): from (0, 1.5) the nearest point is the end (2, 1),
    # sqrt(2^2 + 0.5^2) = sqrt(4.25) m; from (0, -0.5) the end (2, 0), the same
    assert path_to((0.0, 1.5), (2.0, 0.0), (2.0, 1.0)) == pytest.approx(math.sqrt(4.25), abs=1e-9)
    assert path_to((0.0, -0.5), (2.0, 0.0), (2.0, 1.0)) == pytest.approx(math.sqrt(4.25), abs=1e-9)
    # in between, straight across: 2 m
    assert path_to((0.0, 0.25), (2.0, 0.0), (2.0, 1.0)) == pytest.approx(2.0, abs=1e-9)


def test_shortest_path_to_a_long_or_a_short_segment_is_square_to_it():
    # a 2 m goal from (2, 0) to (2, 2) and a 0.5 m one from (2, 0) to (2, 0.5): from a start
    # level with their middles, straight across, 2 m
    assert path_to((0.0, 1.0), (2.0, 0.0), (2.0, 2.0)) == pytest.approx(2.0, abs=1e-9)
    assert path_to((0.0, 0.25), (2.0, 0.0), (2.0, 0.5)) == pytest.approx(2.0, abs=1e-9)
    # a goal of 1 mm, from (2, 0) to (2, 0.001): square to it from (0, 0.0005)
    assert path_to((0.0, 0.0005), (2.0, 0.0), (2.0, 0.001)) == pytest.approx(2.0, abs=1e-12)


def test_shortest_path_may_move_along_a_wall_at_exactly_the_radius():
    # the wall y = 0 from x = -1 to 3 and a start 0.1 m above it: straight along it, 2 m
    walls = np.array([[-1.0, 0.0, 3.0, 0.0]])
    assert path_to((0.0, 0.1), (2.0, 0.1), (2.0, 1.0), walls) == pytest.approx(2.0, abs=1e-12)


def test_shortest_path_round_an_asymmetric_wall_end_through_one_ring_point():
    # the wall x = 1 from y = -2 to 0, the start (0, 0), the goal (2, 0): the path goes over
    # the ring point straight above the end (1, 0), at R = 0.1 / cos(pi / 8) * 1.01 m; the line
    # from (0, 0) to (1, R) passes R / sqrt(1 + R^2) = 0.109 m >= 0.1 m from the end, so the
    # length is 2 sqrt(1 + R^2) (the ring's neighbours at 45 degrees are both farther)
    walls = np.array([[1.0, -2.0, 1.0, 0.0]])
    ring = 0.1 / math.cos(math.pi / 8) * 1.01
    exact = 2 * math.sqrt(1 + ring * ring)
    assert path_to((0.0, 0.0), (2.0, 0.0), (2.0, 0.0), walls) == pytest.approx(exact, abs=1e-9)


def test_how_deep_into_a_pocket_off_the_origin():
    # a mouth from (1.5, 4) to (2.3, 4) on the room's top side, the pocket beyond, +y
    opening = (np.array([1.5, 4.0]), np.array([2.3, 4.0]), np.array([0.0, 1.0]), 0.7)
    positions = np.array([[1.9, 3.5], [1.9, 4.25], [1.9, 4.1], [2.4, 4.5]])
    assert pocket_depth_reached([opening], positions) == pytest.approx(0.25, abs=1e-12)


def test_recovery_counts_from_the_fault_to_the_first_move_under_way():
    rate = 10.0  # Hz: a tick is 0.1 s
    still = (1.0, 2.0, 0.0)
    states = {11: "EXECUTING", 12: "EXECUTING", 13: "EXECUTING", 10: "EXECUTING"}
    # along y only: 0.01 m at tick 11 is not a move, 0.03 m at tick 12 is: 0.2 s
    poses = {10: still, 11: (1.0, 2.01, 0.0), 12: (1.0, 2.03, 0.0), 13: (1.0, 2.5, 0.0)}
    assert recovery_s(10, states, poses, rate) == pytest.approx(0.2)
    # along x: 0.03 m at tick 13
    poses = {10: still, 11: still, 12: (1.01, 2.0, 0.0), 13: (1.03, 2.0, 0.0)}
    assert recovery_s(10, states, poses, rate) == pytest.approx(0.3)
    # turned 0.06 rad at tick 12 (0.04 rad at tick 11 is not a turn)
    poses = {10: still, 11: (1.0, 2.0, 0.04), 12: (1.0, 2.0, 0.06), 13: still}
    assert recovery_s(10, states, poses, rate) == pytest.approx(0.2)
    # a turn across +-pi: from 3.1 to -3.15 rad is 0.033 rad (not a turn), to -3.1 0.083 rad
    poses = {10: (1.0, 2.0, 3.1), 11: (1.0, 2.0, -3.15), 12: (1.0, 2.0, -3.1)}
    assert recovery_s(10, states, poses, rate) == pytest.approx(0.2)
    # a missing pose after the fault is no move
    poses = {10: still, 12: (1.0, 2.5, 0.0)}
    assert recovery_s(10, states, poses, rate) == pytest.approx(0.2)
    # never moved: None
    assert recovery_s(10, states, dict.fromkeys(range(10, 14), still), rate) is None


def test_recovery_needs_the_supervisor_under_way_or_the_mission_finished():
    rate = 30.0  # Hz: a tick is 1/30 s, rounded to the ms
    gone = {t: (0.5 * t, 0.0, 0.0) for t in range(5, 10)}  # moves 0.5 m a tick
    states = {6: "IDLE", 7: "POSITIONING", 8: "EXECUTING"}
    assert recovery_s(5, states, gone, rate) == pytest.approx(0.067, abs=1e-12)  # 2/30 s
    states = {6: "IDLE", 7: "WAITING", 8: "EXECUTING"}
    assert recovery_s(5, states, gone, rate) == pytest.approx(0.1, abs=1e-12)  # 3/30 s
    # finished counts even standing still
    states = {6: "IDLE", 7: "FINISHED"}
    assert recovery_s(5, states, dict.fromkeys(range(5, 9), (0.0, 0.0, 0.0)), rate) == (
        pytest.approx(0.067, abs=1e-12)
    )
    assert recovery_s(5, {6: "IDLE", 7: "WAITING"}, gone, rate) is None


def test_recovery_from_a_fault_with_no_pose_logged_starts_after_the_fault():
    # no pose at the fault's own tick: the first tick after it under way counts, 1 tick = 0.5 s;
    # the fault's own tick, even under way or finished, does not
    poses = {4: (0.0, 0.0, 0.0), 5: (0.0, 0.0, 0.0)}
    assert recovery_s(3, {3: "EXECUTING", 4: "EXECUTING"}, poses, 2.0) == pytest.approx(0.5)
    assert recovery_s(3, {3: "FINISHED", 5: "FINISHED"}, poses, 2.0) == pytest.approx(1.0)


def test_stand_still_is_seconds_without_a_move_or_a_turn():
    still = StandStill(seconds=1.0)  # default: 0.1 m, 0.2 rad
    assert not still.update(0.0, (0.0, 0.0, 0.0))
    assert not still.update(0.5, (0.05, 0.05, 0.1))  # 0.071 m, 0.1 rad: still
    assert still.update(1.0, (0.06, 0.06, 0.15))  # 1 s since t = 0
    assert not still.update(1.5, (0.0, 0.15, 0.0))  # 0.15 m along y: it moved, from here
    assert not still.update(2.0, (0.0, 0.15, 0.0))
    assert still.update(2.5, (0.0, 0.15, 0.0))  # 1 s since t = 1.5
    assert not still.update(3.0, (0.15, 0.15, 0.0))  # 0.15 m along x
    assert not still.update(3.5, (0.15, 0.15, 0.25))  # turned 0.25 rad
    assert not still.update(4.0, (0.15, 0.15, -0.1))  # turned 0.35 rad the other way
    assert still.update(5.0, (0.15, 0.15, -0.1))


def test_stand_still_with_its_own_limits_and_a_turn_across_pi():
    still = StandStill(seconds=2.0, move_m=0.5, turn_rad=0.5)
    assert not still.update(10.0, (0.0, 0.0, 3.0))
    assert not still.update(11.0, (0.3, 0.3, -3.0))  # 0.42 m, 0.28 rad across pi: still
    assert still.update(12.0, (0.3, 0.3, -3.0))
    assert not still.update(13.0, (0.0, 0.6, 2.9))  # 0.6 m: moved
    assert not still.update(14.0, (0.0, 0.6, 2.9 + 0.6))  # turned 0.6 rad
    assert not still.update(15.5, (0.0, 0.6, 2.9 + 0.6))  # 1.5 s since t = 14


def hospital_world(doors_closed):
    """Cabinets 0 at x 3-4 (front x = 3, target (2.5, 0)), 1 at y 3-4 (front y = 3, target
    (0.5, 2.5)) and 2 at x -4 to -3 (front x = -3, target (-2.5, 0)), cabinet 2 closed in by
    walls y = +-0.6 from x = -4 to -2 and a door x = -2; the start at the origin."""
    points = [
        (3.0, -0.5), (3.0, 0.5), (4.0, 0.5), (4.0, -0.5),
        (0.0, 3.0), (1.0, 3.0), (1.0, 4.0), (0.0, 4.0),
        (-3.0, -0.5), (-3.0, 0.5), (-4.0, 0.5), (-4.0, -0.5),
        (-4.0, 0.6), (-2.0, 0.6), (-4.0, -0.6), (-2.0, -0.6),
    ]  # fmt: skip
    square = [[0, 1], [1, 2], [2, 3], [3, 0]]
    cabinets = [[[a + k, b + k] for a, b in square] for k in (0, 4, 8)]
    return open_world(
        {"start": {"x": 0.0, "y": 0.0, "a": 0.0}, "doors_closed": doors_closed},
        walls=[[12, 13], [14, 15]],
        cabinets=cabinets,
        doors=[[[13, 15]]],
        points=points,
    )


def test_cabinet_legs_with_the_door_open_and_closed():
    # open: (0, 0) to (2.5, 0), 2.5 m; on along y = 0 through the door to (-2.5, 0), 5 m; out
    # to (0.5, 2.5): sqrt(3^2 + 2.5^2) m, passing the door's end (-2, 0.6) 0.14 m off
    legs = cabinet_legs(hospital_world([]), [0, 2, 1])
    np.testing.assert_allclose(legs, [2.5, 5.0, math.sqrt(15.25)], atol=1e-9)
    # closed: cabinet 2 is out of reach, and the next leg starts from (2.5, 0): sqrt(2^2 + 2.5^2)
    closed = hospital_world([0])
    legs = cabinet_legs(closed, [0, 2, 1])
    assert legs[1] == math.inf
    np.testing.assert_allclose(legs[::2], [2.5, math.sqrt(10.25)], atol=1e-9)
    length = 2.5 + math.sqrt(10.25)
    assert hospital_path_length(closed, [0, 2, 1]) == pytest.approx(length, abs=1e-9)
    bound = hospital_lower_bound(closed, [0, 2, 1])
    assert bound == pytest.approx(length / 0.70710678, abs=1e-6)
    assert hospital_lower_bound(closed, [0, 2, 1], speed=0.5) == pytest.approx(length / 0.5)


def test_shortest_path_through_a_zigzag_keeps_searching_past_a_node_queued_twice():
    # walls x = 1 and x = 3 from y = -1 to 1 and x = 2 from y = -3 to 0.5, start (0, 0), goal
    # (4, 0): over the tops, round the disc of 0.1 m at (1, 1), along y = 1.1 (2 m, clear of
    # (2, 0.5)) and round (3, 1). Exact: two tangents sqrt(2 - r^2) and two arcs of
    # pi / 4 + asin(r / sqrt 2) each
    walls = np.array([[1.0, -1.0, 1.0, 1.0], [2.0, -3.0, 2.0, 0.5], [3.0, -1.0, 3.0, 1.0]])
    r = 0.1
    exact = 2 * math.sqrt(2 - r * r) + 2 * r * (math.pi / 4 + math.asin(r / math.sqrt(2))) + 2
    length = path_to((0.0, 0.0), (4.0, 0.0), (4.0, 0.0), walls)
    assert exact - 1e-9 <= length <= exact * 1.01  # corners are polygons of 8 points


def test_shortest_path_improves_a_node_first_reached_the_long_way():
    # a wall x = 1 from y = -0.5 to 1.5 drawn as two overlapping walls (a map may join walls
    # so), and a wall y = -1 from x = 0.5 to 1.5 below it: from (0, 0) to (4, 0) through the
    # 0.5 m gap, round the disc of 0.1 m at C = (1, -0.5). Exact: tangents from (0, 0)
    # (|C| = sqrt 1.25) and to (4, 0) (sqrt 9.25), and the arc of the turn at C,
    # atan(0.5 / 1) + atan(0.5 / 3), plus asin(r / |C|) and asin(r / sqrt 9.25)
    walls = np.array([[1.0, 0.0, 1.0, 1.5], [1.0, -0.5, 1.0, 1.5], [0.5, -1.0, 1.5, -1.0]])
    r, d1, d2 = 0.1, math.sqrt(1.25), math.sqrt(9.25)
    turn = math.atan(0.5) + math.atan(0.5 / 3) + math.asin(r / d1) + math.asin(r / d2)
    exact = math.sqrt(d1 * d1 - r * r) + math.sqrt(d2 * d2 - r * r) + r * turn
    length = path_to((0.0, 0.0), (4.0, 0.0), (4.0, 0.0), walls)
    assert exact - 1e-9 <= length <= exact * 1.01


def test_shortest_path_through_the_first_ring_point():
    # a wall y = 0 from x = 0.5 to 3 and a wall x = 3 from y = -1 to 0.5, the start (0, 0) on
    # the first one's line: the disc of 0.1 m must pass over (3, 0.5) at y >= 0.6, so the path
    # is at least |(0, 0) - (3, 0.6)| + |(3, 0.6) - (4, 0)| = sqrt 9.36 + sqrt 1.36 m; it goes
    # over the ring point above (0.5, 0) (the first wall end's first ring point off the walls)
    walls = np.array([[3.0, -1.0, 3.0, 0.5], [0.5, 0.0, 3.0, 0.0]])
    bound = math.sqrt(9.36) + math.sqrt(1.36)
    length = path_to((0.0, 0.0), (4.0, 0.0), (4.0, 0.0), walls)
    assert bound <= length <= bound * 1.01
