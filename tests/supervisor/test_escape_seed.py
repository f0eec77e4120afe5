"""The seed's escape algorithms (``--profile seed``), against hand-worked cases from the wiki's
own descriptions: the two slope cases, the full turn, the point 1 m ahead, the detected target."""

import math

import numpy as np
import pytest

from common.features import Line, Segment
from services.supervisor.escape import (
    EscapeFSM,
    EscapeParams,
    ExitParams,
    Mouth,
    find_exits,
    find_exits_by_slopes,
    seed_case,
    slope,
    walls_ahead,
)

SEED = EscapeParams(
    scan_turn=2 * math.pi,
    explore="straight",
    targeting="detected",
    reached="no_walls",
    look_around=False,
)


def segment(start, end):
    """A segment on the exact line through ``start`` and ``end`` (robot frame)."""
    a, b = np.array(start, float), np.array(end, float)
    return Segment(0, 10, Line(a, (b - a) / np.linalg.norm(b - a)), a, b)


def test_slopes_of_lines_in_every_direction():
    assert slope(Line(np.zeros(2), np.array([0.8, 0.6]))) == pytest.approx(0.75)
    assert slope(Line(np.zeros(2), np.array([0.0, 1.0]))) == math.inf  # y = ax + b cannot


def test_equal_slopes_are_case_1_and_minus_inverse_slopes_case_2():
    flat, steep = Line(np.zeros(2), np.array([1.0, 0.0])), Line(np.zeros(2), np.array([0, 1.0]))
    diagonal, anti = (Line(np.zeros(2), np.array(d) / math.sqrt(2)) for d in ([1, 1], [1, -1]))
    assert seed_case(flat, flat, 0.2) == 1
    assert seed_case(diagonal, anti, 0.2) == 2  # 1 = -1 / -1
    assert seed_case(flat, steep, 0.2) == 2  # 0 = -1 / inf, either way round
    assert seed_case(steep, flat, 0.2) == 2
    assert seed_case(flat, diagonal, 0.2) is None


def test_case_1_both_corridor_walls_the_furthest_edge_joined_across():
    # looking into a corridor 1 m wide along +x: its right wall y = -0.5 seen from x = 2 to 5,
    # then no return (the corridor's open end), then its left wall y = 0.5 from x = 4 back to 2
    right, left = segment((2, -0.5), (5, -0.5)), segment((4, 0.5), (2, 0.5))
    (mouth,) = find_exits_by_slopes([right, left], ExitParams())
    # the furthest edge is (5, -0.5); the line through it perpendicular to the left wall meets
    # it at (5, 0.5): the target is the middle, (5, 0), the normal along the corridor
    np.testing.assert_allclose(mouth.near, [5, -0.5])
    np.testing.assert_allclose(mouth.far, [5, 0.5])
    np.testing.assert_allclose(mouth.mid, [5, 0])
    np.testing.assert_allclose(mouth.normal, [1, 0])


def test_case_2_a_corridor_wall_and_the_entrance_the_nearest_edge_joined_across():
    # the room wall y = 1 ends at a jamb (2, 1); a corridor 1 m wide leaves in +y, and through
    # the entrance the laser sees its far wall x = 3 from y = 1 to 1.5 (beams before the jamb)
    far_wall, room_wall = segment((3, 1), (3, 1.5)), segment((2, 1), (-1, 1))
    (mouth,) = find_exits_by_slopes([far_wall, room_wall], ExitParams())
    # the nearer edge is the jamb (2, 1); perpendicular to x = 3 it meets (3, 1): the target
    # is the middle of the entrance, (2.5, 1), and the corridor runs along +y
    np.testing.assert_allclose(mouth.near, [2, 1])
    np.testing.assert_allclose(mouth.far, [3, 1])
    np.testing.assert_allclose(mouth.mid, [2.5, 1])
    np.testing.assert_allclose(mouth.normal, [0, 1])


def test_a_gap_narrower_than_the_minimal_exit_and_a_corner_are_no_exits():
    blocks = [segment((2, -1), (2.1, -0.2)), segment((2.1, -0.1), (2.2, 1))]  # 0.1 m apart
    assert find_exits_by_slopes(blocks, ExitParams()) == []
    corner = [segment((2, -1), (2, 0)), segment((2, 0), (1, 1))]  # ends meet: a corner
    assert find_exits_by_slopes(corner, ExitParams()) == []


def test_find_exits_uses_the_seed_detector_when_asked():
    right, left = segment((2, -0.5), (5, -0.5)), segment((4, 0.5), (2, 0.5))
    seeds = find_exits([right, left], ExitParams(detector="slopes"))
    assert [m.mid.tolist() for m in seeds] == [[5.0, 0.0]]


def test_the_seed_turns_a_whole_circle_before_exploring():
    fsm = EscapeFSM(params=SEED)
    heading, turned = 0.0, 0.0
    for k in range(200):
        target = fsm.update(k * 0.1, (0.0, 0.0, heading), [], None)
        if fsm.state != "INITIALIZING":
            break
        step = math.radians(10)  # the robot turns 10 degrees per scan towards the goal heading
        ahead = math.remainder(target.a - heading, 2 * math.pi)
        assert 0 < ahead <= math.pi  # always ahead, the short way round: no turning back
        heading, turned = math.remainder(heading + step, 2 * math.pi), turned + step
    assert fsm.state == "EXPLORING"
    assert 2 * math.pi - 0.1 <= turned <= 2 * math.pi + math.radians(10)


def test_the_seed_explores_towards_a_point_1_m_ahead_along_its_motion():
    fsm = EscapeFSM(params=SEED, state="EXPLORING")
    target = fsm.update(0.0, (0.0, 0.0, 0.0), [], None)  # standing: along its heading
    assert (target.x, target.y) == pytest.approx((1.0, 0.0))
    for k in range(1, 11):  # pushed sideways by a wall: moving along (1, 1)
        target = fsm.update(k * 0.03, (0.01 * k, 0.01 * k, 0.0), [], None)
    assert (target.x - 0.1, target.y - 0.1) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    assert target.a == pytest.approx(math.pi / 4)


def test_the_seed_heads_for_the_target_detected_now_and_remembers_the_last():
    fsm = EscapeFSM(params=SEED, state="EXPLORING")
    near = Mouth(np.array([2.0, -0.5]), np.array([2.0, 0.5]), np.array([1.0, 0.0]))
    far = Mouth(np.array([5.0, -0.5]), np.array([5.0, 0.5]), np.array([1.0, 0.0]))
    target = fsm.update(0.0, (0.0, 0.0, 0.0), [far, near], None)
    assert fsm.state == "EXECUTING" and (target.x, target.y) == (2.0, 0.0)  # the nearest
    target = fsm.update(0.1, (0.5, 0.0, 0.0), [], None)  # none seen now: the last one
    assert (target.x, target.y) == (2.0, 0.0)
    target = fsm.update(0.2, (1.8, 0.0, 0.0), [far], None)  # in front: the corridor's end
    assert (target.x, target.y) == (5.0, 0.0)


def test_the_seed_is_out_at_its_final_target_with_no_wall_ahead():
    fsm = EscapeFSM(params=SEED, state="EXPLORING")
    end = Mouth(np.array([5.0, -0.5]), np.array([5.0, 0.5]), np.array([1.0, 0.0]))
    fsm.update(0.0, (4.0, 0.0, 0.0), [end], None)
    fsm.update(0.1, (4.9, 0.0, 0.0), [], None, walls=True)  # there, but a wall still ahead
    assert fsm.state == "EXECUTING"
    fsm.update(0.2, (4.9, 0.0, 0.0), [], None, walls=False)
    assert fsm.state == "REACHED"


def test_walls_ahead_counts_only_segments_in_front():
    assert walls_ahead([segment((1, -1), (1, 1))])
    assert not walls_ahead([segment((-1, -0.5), (-3, -0.5)), segment((-3, 0.5), (-1, 0.5))])
