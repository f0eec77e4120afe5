"""The escape's small parts (services.supervisor.escape) on hand-worked geometry: a mouth's
middle, width, tangent and frames, looking through it, the seed's slopes and cases, the tilt a
mouth allows, the entry point and the carrot, the look sectors, and the look heading."""

import math
from dataclasses import replace

import numpy as np
import pytest

from common.features import FeatureParams, Line, Segment, split_and_merge
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, RANGE_MAX, RANGE_MIN, SimCore
from services.supervisor.escape import (
    Beams,
    EscapeFSM,
    EscapeParams,
    ExitParams,
    Mouth,
    Target,
    bin_bearings,
    corridor_middle,
    decide,
    escape_target,
    find_exits,
    look_heading,
    look_into,
    look_through,
    looked_along,
    max_tilt,
    mouth_blocked,
    open_edge_side,
    perceive,
    seed_case,
    sees_through,
    slope,
    walls_ahead,
)
from worlds import load_world

# a mouth 1 m wide, 2 m ahead of the robot, facing away from it (+x)
MOUTH = Mouth(np.array([2.0, -0.5]), np.array([2.0, 0.5]), np.array([1.0, 0.0]))


def test_a_mouths_middle_width_and_tangent():
    assert MOUTH.mid.tolist() == [2.0, 0.0]
    assert MOUTH.width == 1.0
    assert MOUTH.tangent.tolist() == [0.0, 1.0]
    slanted = Mouth(np.array([0.0, 0.0]), np.array([3.0, 4.0]), np.array([0.8, -0.6]))
    assert slanted.width == 5.0 and slanted.tangent.tolist() == pytest.approx([0.6, 0.8])
    assert slanted.mid.tolist() == [1.5, 2.0]


def test_a_mouth_from_a_frame_and_back():
    pose = (1.0, 2.0, math.pi / 2)
    world = MOUTH.from_frame(pose)
    # 2 m ahead of a robot at (1, 2) facing +y: (1, 4); the jambs at (1.5, 4) and (0.5, 4)
    np.testing.assert_allclose(world.near, [1.5, 4.0], atol=1e-12)
    np.testing.assert_allclose(world.far, [0.5, 4.0], atol=1e-12)
    np.testing.assert_allclose(world.normal, [0.0, 1.0], atol=1e-12)
    assert world.verdict == MOUTH.verdict and world.depth == MOUTH.depth
    back = world.into_frame(pose)
    np.testing.assert_allclose(back.near, MOUTH.near, atol=1e-12)
    np.testing.assert_allclose(back.far, MOUTH.far, atol=1e-12)
    np.testing.assert_allclose(back.normal, MOUTH.normal, atol=1e-12)


def test_the_laser_sees_through_a_mouth_when_its_middle_beams_reach_beyond_it():
    # beams within 0.01 rad of the middle's bearing (0): their ranges against 2 + 0.2 m
    through = np.array([[3.0, 0.0], [2.5, 0.02], [1.0, 1.0]])
    assert sees_through(through, MOUTH)
    blocked = np.array([[2.1, 0.0], [1.0, 1.0]])  # 2.1 < 2.2: something in the mouth
    assert not sees_through(blocked, MOUTH)
    assert sees_through(np.array([[1.0, 1.0]]), MOUTH)  # no beam towards it: nothing seen
    # a beam 0.02 rad off the middle does not count
    aside = np.array([[2.1, 0.0], [3.0, 3.0 * math.tan(0.02)]])
    assert not sees_through(aside, MOUTH)
    assert sees_through(np.array([[2.21, 0.0]]), MOUTH)
    assert not sees_through(np.array([[2.1, 0.0]]), MOUTH, beyond=0.1 + 1e-9)


def test_slopes_by_hand_and_along_the_y_axis():
    assert slope(Line(np.zeros(2), np.array([0.6, 0.8]))) == pytest.approx(4 / 3)
    assert slope(Line(np.zeros(2), np.array([-0.6, 0.8]))) == pytest.approx(-4 / 3)
    assert slope(Line(np.zeros(2), np.array([0.0, 1.0]))) == math.inf
    assert slope(Line(np.zeros(2), np.array([0.0, -1.0]))) == -math.inf
    assert slope(Line(np.zeros(2), np.array([1.0, 0.0]))) == 0.0


def test_the_seeds_two_cases():
    def line(dx: float, dy: float) -> Line:
        n = math.hypot(dx, dy)
        return Line(np.zeros(2), np.array([dx, dy]) / n)

    # equal slopes within the tolerance (inclusive): case 1
    assert seed_case(line(1.0, 0.5), line(1.0, 0.5), 0.2) == 1
    assert seed_case(line(1.0, 0.5), line(1.0, 0.75), 0.25) == 1
    # a_j = -1 / a_k: case 2, either way round
    assert seed_case(line(1.0, 2.0), line(2.0, -1.0), 0.01) == 2
    assert seed_case(line(2.0, -1.0), line(1.0, 2.0), 0.01) == 2
    # a horizontal line and a vertical one: slopes 0 and inf, -1 / 0 is inf
    assert seed_case(line(1.0, 0.0), line(0.0, 1.0), 0.01) == 2
    assert seed_case(line(0.0, 1.0), line(1.0, 0.0), 0.01) == 2
    # neither
    assert seed_case(line(1.0, 0.5), line(1.0, 1.5), 0.2) is None


def test_a_mouth_wide_enough_to_turn_in_allows_any_tilt():
    params = EscapeParams(turn_room=0.1, narrow_tilt=0.3)
    # the footprint's half diagonal is sqrt(0.1^2 + 0.2^2) = 0.2236: a half width of 0.3236
    wide = 2 * (math.hypot(0.1, 0.2) + 0.1)
    assert max_tilt(wide, params) == math.pi
    assert max_tilt(wide - 1e-6, params) == 0.3


def test_the_entry_point_then_the_carrot_on_the_centre_line():
    params = EscapeParams(approach=0.35, side_margin=0.3, lookahead=1.0, deep=4.0)
    # far off to the side: the entry point 0.35 m before the mouth, lateral clipped to
    # 0.5 - 0.3 = 0.2 m off the middle, facing the corridor
    target, facing, entering = escape_target((0.0, 3.0, 0.0), MOUTH, False, params)
    np.testing.assert_allclose(target, [1.65, 0.2])
    assert facing == 0.0 and not entering
    # lined up 1 m before it, facing it: the carrot 1 m ahead of the entry depth
    target, facing, entering = escape_target((1.0, 0.0, 0.0), MOUTH, False, params)
    np.testing.assert_allclose(target, [2.0 - 0.35 + 1.0, 0.0])
    assert entering
    # inside the corridor (0.5 m in): 1 m ahead of where it is, along the centre line
    target, _, entering = escape_target((2.5, 0.1, 0.0), MOUTH, True, params)
    np.testing.assert_allclose(target, [3.5, 0.0])
    assert entering
    # deep in: no further than `deep`
    target, _, _ = escape_target((5.5, 0.0, 0.0), MOUTH, True, params)
    np.testing.assert_allclose(target, [6.0, 0.0])
    # an approach given overrides the params'
    target, _, _ = escape_target((0.0, 3.0, 0.0), MOUTH, False, params, approach=1.0)
    np.testing.assert_allclose(target, [1.0, 0.2])


def test_the_look_sectors_and_what_a_scan_covers():
    bearings = bin_bearings(4)
    np.testing.assert_allclose(
        bearings, [-3 * math.pi / 4, -math.pi / 4, math.pi / 4, 3 * math.pi / 4]
    )
    seen = np.zeros(4, dtype=bool)
    looked_along(seen, 0.0, math.pi / 4)  # exactly to the bearings at +-pi / 4
    assert seen.tolist() == [False, True, True, False]
    looked_along(seen, math.pi, 0.5)
    assert seen.tolist() == [False, True, True, False]  # 3 pi / 4 is pi / 4 away from pi
    looked_along(seen, math.pi, math.pi / 4 + 1e-9)
    assert seen.tolist() == [True, True, True, True]


def test_the_look_heading_shows_the_most_unseen_nearest_the_travel():
    seen = np.zeros(8, dtype=bool)
    bearings = bin_bearings(8)  # -7 pi / 8 .. 7 pi / 8
    looked_along(seen, 0.0, 2.0)  # the front 6 of 8 seen: the two at +-7 pi / 8 not
    assert seen.tolist() == [False, True, True, True, True, True, True, False]
    # headings are tried at 65 offsets from -1.8 to 1.8 (steps of 0.05625), nearest the
    # travel first and the right one (negative) first of two as near. The two unseen lie at
    # +-2.749 rad; a heading h <= -0.749 shows the one on the right, and it shows the other
    # too, round the back, when 2.749 - h >= 2 pi - 2, h <= -1.534: the first such offset is
    # 28 steps, -1.575
    heading = look_heading(0.0, seen, 1.8, 2.0)
    assert heading == pytest.approx(-28 * 3.6 / 64)
    assert abs(wrap_to(bearings[0] - heading)) <= 2.0 and abs(wrap_to(bearings[7] - heading)) <= 2.0
    # with a reach of 1.5 (steps of 0.046875) none shows both: the nearest that shows one,
    # 16 steps (-0.75, the first at least 0.749 off)
    assert look_heading(0.0, seen, 1.5, 2.0) == pytest.approx(-16 * 3.0 / 64)
    # travelling at pi / 2 the unseen 7 pi / 8 is 3 pi / 8 off: the travel itself shows it
    assert look_heading(math.pi / 2, seen, 1.8, 2.0) == pytest.approx(math.pi / 2)
    # a look heading in reach that still shows something is kept
    assert look_heading(0.0, seen, 1.8, 2.0, current=-1.5) == -1.5
    # out of reach: not kept
    assert look_heading(0.0, seen, 1.0, 2.0, current=-1.5) != -1.5
    # everything seen: nothing to look for
    assert look_heading(0.0, np.ones(8, dtype=bool), 1.8, 2.0) is None
    # nothing within reach shows the unseen: None
    only_back = np.ones(8, dtype=bool)
    only_back[0] = False  # -7 pi / 8 only
    assert look_heading(math.pi / 2, only_back, 0.1, 0.5) is None


def wrap_to(angle: float) -> float:
    return math.remainder(angle, 2 * math.pi)


def test_beams_of_a_scan_beam_by_beam():

    beams = Beams.of(np.array([0.0, 1.0, 20.0, 0.5, 10.0]), -1.0, 0.5, 0.01, 10.0)
    assert beams.reach.tolist() == [10.0, 1.0, 10.0, 0.5, 10.0]  # no return: the range's end
    assert beams.valid.tolist() == [False, True, False, True, True]  # 10.0 itself returns
    np.testing.assert_allclose(beams.angles, [-1.0, -0.5, 0.0, 0.5, 1.0])
    assert beams.indices.tolist() == [1, 3, 4]
    np.testing.assert_allclose(
        beams.points,
        [[math.cos(-0.5), math.sin(-0.5)], [0.5 * math.cos(0.5), 0.5 * math.sin(0.5)],
         [10 * math.cos(1.0), 10 * math.sin(1.0)]],
    )  # fmt: skip
    # just under range_min is no return
    assert Beams.of(np.array([0.009, 0.01]), 0.0, 0.1, 0.01, 10.0).valid.tolist() == [False, True]


def test_walls_ahead_are_segments_reaching_in_front():

    def seg(x0: float, x1: float) -> Segment:
        start, end = np.array([x0, 1.0]), np.array([x1, 1.0])
        return Segment(0, 1, Line(start, np.array([1.0, 0.0])), start, end)

    assert walls_ahead([seg(-2.0, 0.1)]) and walls_ahead([seg(0.1, -2.0)])
    assert not walls_ahead([seg(-2.0, 0.0), seg(-1.0, -0.5)])
    assert not walls_ahead([])


def test_the_corridors_middle_from_the_walls_on_either_side():

    # 0.5 m into a corridor behind a mouth 1 m wide: the mouth's middle 0.5 m behind the
    # robot, the walls at y = 0.45 and y = -0.55 beside it
    inside = Mouth(np.array([-0.5, -0.5]), np.array([-0.5, 0.5]), np.array([1.0, 0.0]))
    xs = np.linspace(-0.6, 1.2, 10)
    walls = np.vstack(
        [np.column_stack([xs, np.full(10, 0.45)]), np.column_stack([xs, np.full(10, -0.55)])]
    )
    assert corridor_middle(walls, inside) == pytest.approx(-0.05)
    # only between 0.2 m behind and 1 m ahead count: the points at x = -0.6 .. -0.3 and past
    # 1.0 do not; with two on a side left, nothing
    near = np.vstack([np.column_stack([xs, np.full(10, 0.45)]), [[0.0, -0.55], [0.5, -0.55]]])
    assert corridor_middle(near, inside) is None
    # more than 1.5 m sideways is not the corridor's wall
    far = walls.copy()
    far[10:, 1] = -1.6
    assert corridor_middle(far, inside) is None


def test_a_mouth_is_blocked_by_a_point_in_front_of_its_middle():

    assert mouth_blocked(np.array([[1.0, 0.0]]), MOUTH)
    assert not mouth_blocked(np.array([[1.9, 0.0]]), MOUTH)  # within 0.15 m of the mouth
    assert mouth_blocked(np.array([[1.84, 0.0]]), MOUTH)
    assert not mouth_blocked(np.array([[1.0, 0.1]]), MOUTH)  # 0.1 rad off its bearing
    assert not mouth_blocked(np.zeros((0, 2)), MOUTH)
    # between the jambs' lines, 0.12 m inside them: a point on the line towards a jamb-side
    # spot does not count; towards the middle of a wide mouth it does
    wide = Mouth(np.array([2.0, -1.0]), np.array([2.0, 1.0]), np.array([1.0, 0.0]))
    assert mouth_blocked(np.array([[1.0, 0.0]]), wide)
    # out of view (more than 1.9 rad off) or farther than `within`: never blocked
    behind = Mouth(np.array([-2.0, 0.5]), np.array([-2.0, -0.5]), np.array([-1.0, 0.0]))
    assert not mouth_blocked(np.array([[-1.0, 0.0]]), behind)
    assert not mouth_blocked(np.array([[1.0, 0.0]]), MOUTH, within=1.9)
    assert mouth_blocked(np.array([[1.0, 0.0]]), MOUTH, within=2.0)


def test_perceive_heads_for_the_far_part_of_the_points():

    points = np.column_stack([np.arange(1.0, 11.0), np.zeros(10)])
    mouths, centroid = perceive(points, np.arange(10), (1.0, 2.0, math.pi / 2), segments=[])
    # the 70th percentile of 1 .. 10 is 7.3: the points at 8, 9, 10, their mean (9, 0),
    # turned by pi / 2 and moved to (1, 2)
    assert mouths == [] and centroid is not None
    np.testing.assert_allclose(centroid, [1.0, 11.0], atol=1e-12)
    assert perceive(
        np.zeros((0, 2)), np.zeros(0, dtype=np.int64), (0.0, 0.0, 0.0), segments=[]
    ) == (
        [],
        None,
    )


def executing_fsm(**params: float) -> EscapeFSM:
    fsm = EscapeFSM(EscapeParams(**params))
    fsm.seen = np.ones(fsm.params.look_bins, dtype=bool)
    fsm._choose(0.0, MOUTH)
    assert fsm.state == "EXECUTING"
    return fsm


def test_the_chosen_mouth_is_dropped_after_enough_scans_seeing_it_closed():
    fsm = executing_fsm(blocked_scans=2, stall_s=100.0)
    fsm._check(1.0, np.array([0.0, 0.0]), "unknown", True)
    assert fsm.blocked_scans == 1 and fsm.mouth is not None
    fsm._check(1.1, np.array([0.0, 0.0]), "unknown", False)  # open again: counted afresh
    assert fsm.blocked_scans == 0
    fsm._check(1.2, np.array([0.0, 0.0]), "unknown", True)
    fsm._check(1.3, np.array([0.0, 0.0]), "unknown", True)
    assert fsm.mouth is None and fsm.state == "EXPLORING"
    assert fsm.changes == [(1.3, "a wall stands in the mouth")]
    assert len(fsm.rejected) == 1 and fsm.rejected[0][0] == 1.3
    np.testing.assert_array_equal(fsm.rejected[0][1], MOUTH.mid)
    assert fsm.dead_ends == [] and not fsm.seen.any()
    assert (fsm.blocked_scans, fsm.dead_end_scans, fsm.entering) == (0, 0, False)
    assert fsm.transitions[-1] == (1.3, "EXECUTING", "EXPLORING")


def test_a_look_through_the_mouth_overrules_a_wall_seen_in_front_of_its_middle():
    fsm = executing_fsm(blocked_scans=2, stall_s=100.0)
    for k in range(4):  # seen running on in each of these scans: never counted as closed
        fsm._check(1.0 + 0.1 * k, np.array([0.0, 0.0]), "exit", True)
        assert fsm.blocked_scans == 0 and fsm.mouth is not None
    # a scan that does not see through it counts again, and two in a row drop it
    fsm._check(1.4, np.array([0.0, 0.0]), "unknown", True)
    assert fsm.blocked_scans == 1
    fsm._check(1.5, np.array([0.0, 0.0]), "unknown", True)
    assert fsm.mouth is None and fsm.changes == [(1.5, "a wall stands in the mouth")]


def test_the_chosen_mouth_is_dropped_as_a_dead_end_after_enough_scans():
    fsm = executing_fsm(dead_end_scans=2, stall_s=100.0)
    fsm._check(1.0, np.array([0.0, 0.0]), "dead_end", False)
    assert fsm.dead_end_scans == 1 and fsm.mouth is not None
    fsm._check(1.1, np.array([0.0, 0.0]), "unknown", False)
    assert fsm.dead_end_scans == 0
    fsm._check(1.2, np.array([0.0, 0.0]), "dead_end", False)
    fsm._check(1.3, np.array([0.0, 0.0]), "dead_end", False)
    assert fsm.mouth is None and fsm.dead_ends == [MOUTH] and fsm.rejected == []
    assert fsm.changes == [(1.3, "a dead end: a wall across it within the exit depth")]


def test_a_mouth_seen_to_run_on_is_not_dropped_as_a_dead_end_later_from_the_side():
    fsm = executing_fsm(dead_end_scans=2, stall_s=100.0, head_on=0.5)
    fsm._check(1.0, np.array([0.0, 0.0]), "exit", False)
    # MOUTH's middle (2, 0) faces +x; from (1, -1.07) it is seen 47 degrees off its axis
    # (atan(1.07) = 0.819 rad, beyond 0.5): a look from the side that calls its own walls a
    # wall across
    side = np.array([1.0, -1.07])
    for k in range(5):
        fsm._check(1.1 + 0.1 * k, side, "dead_end", False)
    assert fsm.dead_end_scans == 0 and fsm.mouth is not None and fsm.mouth.verdict == "exit"
    assert fsm.state == "EXECUTING" and fsm.dead_ends == [] and fsm.changes == []


def test_a_mouth_seen_to_run_on_is_dropped_as_a_dead_end_seen_head_on():
    fsm = executing_fsm(dead_end_scans=2, stall_s=100.0, head_on=0.5)
    fsm._check(1.0, np.array([0.0, 0.0]), "exit", False)
    # from (1, -0.54) the middle is atan(0.54) = 0.495 rad off the axis, within 0.5: the back
    # wall seen straight on; 0.55 m (0.503 rad) off is not
    fsm._check(1.1, np.array([1.0, -0.55]), "dead_end", False)
    assert fsm.dead_end_scans == 0
    fsm._check(1.2, np.array([1.0, -0.54]), "dead_end", False)
    assert fsm.dead_end_scans == 1
    fsm._check(1.3, np.array([1.5, 0.0]), "dead_end", False)
    assert fsm.mouth is None and fsm.state == "EXPLORING" and len(fsm.dead_ends) == 1
    assert fsm.changes == [(1.3, "a dead end: a wall across it within the exit depth")]


def test_a_look_exactly_along_the_axis_is_head_on_with_a_head_on_of_zero():
    fsm = executing_fsm(dead_end_scans=1, stall_s=100.0, head_on=0.0)
    fsm._check(1.0, np.array([0.0, 0.0]), "exit", False)
    # from (1, 0) the middle (2, 0) lies exactly along the normal: cos of 0 rad off, 1.0
    fsm._check(1.1, np.array([1.0, 0.0]), "dead_end", False)
    assert fsm.mouth is None and len(fsm.dead_ends) == 1


def test_an_exit_verdict_settles_the_mouth_and_progress_is_timed_towards_its_goal():
    fsm = executing_fsm(stall_s=1.0, progress_m=0.125, deep=4.0)
    fsm._check(0.5, np.array([0.0, 0.0]), "exit", False)
    assert fsm.mouth is not None and fsm.mouth.verdict == "exit"
    # the goal is 4 m beyond the mouth's middle, (6, 0): 6 m away, the first progress
    assert fsm._progress == (0.5, 6.0)
    fsm._check(1.0, np.array([0.0625, 0.0]), "unknown", False)  # 0.0625 m nearer: not enough
    assert fsm._progress == (0.5, 6.0)
    fsm._check(1.4, np.array([0.125, 0.0]), "unknown", False)  # 0.125 m: still not more
    assert fsm._progress == (0.5, 6.0)
    fsm._check(1.5, np.array([0.25, 0.0]), "unknown", False)  # exactly stall_s since: kept
    assert fsm._progress == (1.5, 5.75) and fsm.mouth is not None
    fsm._check(2.5, np.array([0.25, 0.0]), "unknown", False)  # 1.0 s without: not yet
    assert fsm.mouth is not None
    fsm._check(2.75, np.array([0.25, 0.0]), "unknown", False)
    assert fsm.mouth is None and fsm.changes == [(2.75, "no progress for 1 s")]
    assert len(fsm.rejected) == 1 and fsm.dead_ends == []


def test_a_rejected_mouth_is_forgotten_after_a_while_and_near_ones_count_as_it():
    fsm = EscapeFSM(EscapeParams(forget_after=6.0, same_mouth=0.5))
    fsm.rejected = [(1.0, np.array([2.0, 0.0]))]
    near = Mouth(np.array([2.4, -0.5]), np.array([2.4, 0.5]), np.array([1.0, 0.0]))
    far = Mouth(np.array([2.5, -0.5]), np.array([2.5, 0.5]), np.array([1.0, 0.0]))
    assert fsm._rejected(6.9, near) and not fsm._rejected(6.9, far)
    assert not fsm._rejected(7.0, near) and fsm.rejected == []


def test_which_mouth_refines_another_and_how_mouths_rank():
    fsm = EscapeFSM(EscapeParams(same_mouth=0.5, same_width=0.25, same_normal=0.35))
    turned = Mouth(MOUTH.near, MOUTH.far, np.array([math.cos(0.3), math.sin(0.3)]))
    assert fsm._refines(turned, MOUTH)
    too_turned = Mouth(MOUTH.near, MOUTH.far, np.array([math.cos(0.4), math.sin(0.4)]))
    assert not fsm._refines(too_turned, MOUTH)
    wider = Mouth(np.array([2.0, -0.6]), np.array([2.0, 0.6]), MOUTH.normal)  # 0.2 m wider
    assert fsm._refines(wider, MOUTH)
    much_wider = Mouth(np.array([2.0, -0.65]), np.array([2.0, 0.65]), MOUTH.normal)
    assert not fsm._refines(much_wider, MOUTH)
    shift = np.array([0.5, 0.0])
    moved = Mouth(MOUTH.near + shift, MOUTH.far + shift, MOUTH.normal)
    assert not fsm._refines(moved, MOUTH) and not fsm._same(moved, MOUTH)
    # exits first, then those seen deeper than a pocket can be (1 m)
    exit_ = Mouth(MOUTH.near, MOUTH.far, MOUTH.normal, verdict="exit")
    deep = Mouth(MOUTH.near, MOUTH.far, MOUTH.normal, depth=1.5)
    exactly = Mouth(MOUTH.near, MOUTH.far, MOUTH.normal, depth=1.0)
    assert fsm._rank(exit_) < fsm._rank(deep) < fsm._rank(exactly) == fsm._rank(MOUTH)
    # a dead end rules out a mouth near it and as wide, not a much wider one
    fsm.dead_ends = [MOUTH]
    assert fsm._dead(wider) and not fsm._dead(much_wider) and not fsm._dead(moved)


def exploring(**params: object) -> EscapeFSM:
    fsm = EscapeFSM(EscapeParams.model_validate(params))
    fsm.state = "EXPLORING"
    fsm.seen = np.ones(fsm.params.look_bins, dtype=bool)
    return fsm


def test_exploring_without_a_far_part_to_head_for_turns_on_the_spot():
    fsm = exploring(scan_turn=2.4)
    assert fsm._explore(0.0, (1.0, 2.0, 0.5), None) == Target(1.0, 2.0, pytest.approx(2.9))
    # a centroid within 0.3 m is no place to head for either; scan_turn is capped below pi
    fsm = exploring(scan_turn=2 * math.pi)
    target = fsm._explore(0.0, (1.0, 2.0, 0.5), np.array([1.2, 2.2]))
    assert target == Target(1.0, 2.0, pytest.approx(0.5 + math.pi - 0.1 - 2 * math.pi))
    assert fsm.explore is None


def test_exploring_heads_for_the_far_part_and_keeps_to_it_until_there_or_for_explore_s():
    fsm = exploring(explore_s=8.0, explore_reached=0.5)
    target = fsm._explore(0.0, (0.0, 0.0, 0.0), np.array([3.0, 4.0]))
    assert target == Target(3.0, 4.0, pytest.approx(math.atan2(4.0, 3.0)))
    assert fsm.explore is not None and fsm.explore[0] == 0.0
    # on the way a new centroid does not change the place; the travel is from here
    target = fsm._explore(2.0, (3.0, 0.0, 0.0), np.array([-5.0, 0.0]))
    assert target == Target(3.0, 4.0, pytest.approx(math.pi / 2))
    # within explore_reached (0.5 m, inclusive): a new place
    target = fsm._explore(3.0, (3.0, 3.5, 0.0), np.array([-5.0, 3.5]))
    assert target == Target(-5.0, 3.5, pytest.approx(math.pi))
    # after explore_s (exactly 8 s on): a new place too
    target = fsm._explore(11.0, (0.0, 3.5, 0.0), np.array([0.0, 0.0]))
    assert target == Target(0.0, 0.0, pytest.approx(-math.pi / 2))
    target = fsm._explore(18.9, (0.0, 2.0, 0.0), np.array([9.0, 9.0]))
    assert target == Target(0.0, 0.0, pytest.approx(-math.pi / 2))


def test_exploring_with_sectors_unseen_looks_round_before_setting_off():
    fsm = exploring()
    fsm.seen[:] = False
    target = fsm._explore(0.0, (0.0, 0.0, 0.0), np.array([3.0, 0.0]))
    assert (target.x, target.y) == (0.0, 0.0) and target.a == fsm.look is not None
    assert fsm.explore is None
    # without looking around it sets off at once
    blind = exploring(look_around=False)
    blind.seen[:] = False
    assert blind._explore(0.0, (0.0, 0.0, 0.0), np.array([3.0, 0.0])) == Target(3.0, 0.0, 0.0)


def test_initializing_turns_its_scan_turn_in_all_then_explores():
    fsm = EscapeFSM(EscapeParams(scan_turn=2.4))
    # more than MAX_TURN_AHEAD left would be reached backwards: 1.5 rad at a time
    big = EscapeFSM(EscapeParams(scan_turn=5.0))
    assert big._not_executing(0.0, (1.0, 2.0, 0.5), None) == Target(1.0, 2.0, pytest.approx(2.0))
    # 2.4 rad left: aim at the turn's end, kept while turning
    assert fsm._not_executing(0.0, (1.0, 2.0, 0.5), None) == Target(1.0, 2.0, pytest.approx(2.9))
    fsm.turned = 1.0
    assert fsm._not_executing(0.1, (1.0, 2.0, 1.5), None) == Target(1.0, 2.0, pytest.approx(2.9))
    fsm.turned = 2.31  # less than 0.1 left: explore
    fsm.seen = np.ones(fsm.params.look_bins, dtype=bool)
    fsm._not_executing(0.2, (1.0, 2.0, 2.8), None)
    assert fsm.state == "EXPLORING" and fsm.transitions == [(0.2, "INITIALIZING", "EXPLORING")]
    # reached: stand
    fsm.state = "REACHED"
    assert fsm._not_executing(0.3, (1.0, 2.0, 2.8), np.array([5.0, 5.0])) == Target(1.0, 2.0, 2.8)


def test_the_first_turn_takes_the_edge_of_the_view_the_room_goes_on_past():
    # 1001 beams from -2 to +2 rad, 0.004 rad apart: 76 within 0.3 rad of either edge
    angles = np.linspace(-2.0, 2.0, 1001)

    def beams(left: float, right: float) -> Beams:
        reach = np.full(len(angles), 2.0)
        reach[angles >= 1.7] = left
        reach[angles <= -1.7] = right
        return Beams(reach, angles, np.ones(len(angles), dtype=bool), np.zeros((0, 2)), None)

    assert open_edge_side(beams(2.0, 5.0), 0.3, 1.0) == -1  # the right edge reaches 3 m further
    assert open_edge_side(beams(5.0, 2.0), 0.3, 1.0) == 1
    assert open_edge_side(beams(3.0, 2.0), 0.3, 1.0) == 1  # exactly the margin further
    assert open_edge_side(beams(2.99, 2.0), 0.3, 1.0) == 0  # less: neither
    assert open_edge_side(beams(2.0, 5.0), 0.3, 0.0) == 0  # margin 0: no choice
    # a window of 0.2 rad sees only the far beams on the right; one of 1 rad takes in 0.7 rad
    # of 2 m beams more on either side (medians 2 m): neither edge
    assert open_edge_side(beams(2.0, 5.0), 0.2, 1.0) == -1
    assert open_edge_side(beams(2.0, 5.0), 1.0, 1.0) == 0
    # the state machine turns the way the first scan says, all its scan_turn, then explores
    fsm = EscapeFSM(EscapeParams(scan_turn=2.4))
    target = fsm.update(0.0, (1.0, 2.0, 0.5), [], None, open_side=-1)
    assert fsm.turn_side == -1 and target == Target(1.0, 2.0, pytest.approx(0.5 - 2.4))
    fsm.update(0.1, (1.0, 2.0, -0.5), [], None, open_side=1)  # later scans do not change it
    assert fsm.turn_side == -1 and fsm.turned == pytest.approx(1.0)
    # a scan with no open edge leaves the left
    assert EscapeFSM().update(0.0, (0.0, 0.0, 0.0), [], None).a == pytest.approx(2.4)


def small_exit_scan() -> Beams:
    core = SimCore(load_world("escape_small_exit"), seed=0)
    tick = core.observe()
    return Beams.of(tick.ranges, ANGLE_MIN, ANGLE_INCREMENT, RANGE_MIN, RANGE_MAX)


def test_perceive_gives_each_mouth_what_a_look_through_it_shows_in_the_poses_frame():
    scan = small_exit_scan()
    pose = (1.0, -2.0, 0.3)
    segments = split_and_merge(scan.points, scan.indices, FeatureParams())
    seen = find_exits(segments, ExitParams(), scan.points)
    assert len(seen) >= 1
    mouths, _ = perceive(scan.points, scan.indices, pose, scan=scan)
    assert len(mouths) == len(seen)
    for mouth, robot in zip(mouths, seen, strict=True):
        verdict, depth = look_into(scan.reach, scan.angles, scan.valid, robot)
        assert (mouth.verdict, mouth.depth) == (verdict, depth)
        np.testing.assert_allclose(mouth.mid, robot.from_frame(pose).mid)
    assert mouths[0].verdict == "exit" and mouths[0].depth > 1.5
    # without the scan the verdicts stay unknown
    bare, _ = perceive(scan.points, scan.indices, pose)
    assert [m.verdict for m in bare] == ["unknown"] * len(seen)


def test_decide_is_perception_then_the_state_machine():
    scan = small_exit_scan()
    pose = (0.5, 0.25, 0.1)
    segments = split_and_merge(scan.points, scan.indices, FeatureParams())
    mouths, centroid = perceive(scan.points, scan.indices, pose, scan=scan, segments=segments)
    # no mouth chosen yet
    fsm, manual = EscapeFSM(), EscapeFSM()
    target = decide(fsm, 1.0, pose, scan)
    assert target == manual.update(1.0, pose, mouths, centroid, False, "unknown", None, True)
    assert fsm.state == manual.state and fsm.transitions == manual.transitions
    # a mouth chosen (odometry frame): checked in the robot's frame, blocked and looked through
    for chosen in (mouths[0], replace(mouths[0], near=mouths[0].near * 0.5)):
        fsm, manual = EscapeFSM(), EscapeFSM()
        for machine in (fsm, manual):
            machine.seen = np.ones(machine.params.look_bins, dtype=bool)
            machine._choose(0.0, chosen)
        target = decide(fsm, 1.0, pose, scan)
        local = chosen.into_frame(pose)
        expected = manual.update(
            1.0,
            pose,
            mouths,
            centroid,
            mouth_blocked(scan.points, local),
            look_through(scan.reach, scan.angles, scan.valid, local),
            None,
            True,
        )
        assert target == expected
        assert (fsm.mouth is None) == (manual.mouth is None)
        if fsm.mouth is not None and manual.mouth is not None:
            np.testing.assert_array_equal(fsm.mouth.mid, manual.mouth.mid)
            assert fsm.mouth.verdict == manual.mouth.verdict
        assert fsm.state == manual.state and fsm.blocked_scans == manual.blocked_scans


def fan(ranges: list[float], angles: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = np.array(ranges)
    return r, np.array(angles), r < 9.9  # 10 m: no return


def test_a_look_through_a_mouth_beam_by_beam():
    # MOUTH at x = 2, 1 m wide: beams count that cross it 0.12 m inside the jambs (|y| < 0.38
    # at x = 2: |angle| < 0.19 rad) and, for "exit", still within that band at x = 3.5
    # (|angle| < 0.108): five beams at 0, +-0.05, +-0.1
    angles = [-0.1, -0.05, 0.0, 0.05, 0.1]
    assert look_through(*fan([10.0] * 5, angles), MOUTH) == "exit"
    # three of them are enough (settle_beams), two are not
    assert look_through(*fan([10.0, 10.0, 10.0, 1.0, 1.0], angles), MOUTH) == "exit"
    assert look_through(*fan([10.0, 10.0, 1.0, 1.0, 1.0], angles), MOUTH) == "unknown"
    # a wall across it within the exit depth (hit at 3 m): a dead end, from three beams
    assert look_through(*fan([3.0, 3.0, 3.0, 1.0, 1.0], angles), MOUTH) == "dead_end"
    assert look_through(*fan([3.0, 3.0, 1.0, 1.0, 1.0], angles), MOUTH) == "unknown"
    # exactly at the exit depth (3.5 m straight ahead) the beam runs on: it counts as deep
    assert look_through(*fan([3.5, 3.6, 3.6, 1.0, 1.0], [0.0, 0.01, -0.01, 1.0, -1.0]), MOUTH) == (
        "exit"
    )
    # beams stopped in the room (before x = 2) see nothing of it
    assert look_through(*fan([1.5] * 5, angles), MOUTH) == "unknown"
    # beams outside the band (0.3 rad: y = 0.62 at x = 2) do not count
    assert look_through(*fan([10.0] * 3, [0.3, 0.35, -0.3]), MOUTH) == "unknown"
    # a mouth no wider than twice the band margin: nothing can be told
    slim = Mouth(np.array([2.0, -0.12]), np.array([2.0, 0.12]), np.array([1.0, 0.0]))
    assert look_through(*fan([10.0] * 5, angles), slim) == "unknown"
    # a mouth behind the robot (facing away, along -x): no beam crosses it ahead
    assert look_through(*fan([10.0] * 5, angles), MOUTH.from_frame((0.0, 0.0, math.pi))) == (
        "unknown"
    )


def test_the_depth_seen_inside_a_mouth():
    # hits inside the mouth's band (within jamb_slack 0.1 of its lines) beyond its line: their
    # depth beyond it; the deepest is what was seen
    r, a, valid = fan([2.5, 3.0, 10.0, 1.5], [0.0, 0.1, 0.0, 0.0])
    _, depth = look_into(r, a, valid, MOUTH)
    assert depth == pytest.approx(3.0 * math.cos(0.1) - 2.0)
    # a side hit at y = 0.59 (0.09 past the jamb's line) counts, at 0.61 it does not
    angles = np.arctan2([0.59, 0.61], [2.5, 2.75])
    ranges = np.hypot([0.59, 0.61], [2.5, 2.75])
    _, depth = look_into(ranges, angles, np.array([True, True]), MOUTH)
    assert depth == pytest.approx(0.5)
    assert look_into(np.array([1.0]), np.array([0.0]), np.array([True]), MOUTH)[1] == 0.0


def test_the_seeds_targeting_heads_for_the_mouth_most_nearly_ahead():
    fsm = EscapeFSM(EscapeParams(targeting="detected", reached="no_walls", reached_radius=0.3))
    fsm.seen = np.ones(fsm.params.look_bins, dtype=bool)
    ahead = Mouth(np.array([3.0, -0.5]), np.array([3.0, 0.5]), np.array([1.0, 0.0]))
    aside = Mouth(np.array([1.0, 1.5]), np.array([2.0, 1.5]), np.array([0.0, 1.0]))
    farther = Mouth(np.array([5.0, -0.5]), np.array([5.0, 0.5]), np.array([1.0, 0.0]))
    target = fsm.update(0.0, (0.0, 0.0, 0.0), [aside, farther, ahead], None)
    assert fsm.state == "EXECUTING" and fsm.mouth is ahead
    assert target == Target(3.0, 0.0, 0.0)
    # no mouth seen now: the last one; from (1, 1) the heading to (3, 0)
    target = fsm.update(0.1, (1.0, 1.0, 0.0), [], None)
    assert target == Target(3.0, 0.0, pytest.approx(math.atan2(-1.0, 2.0)))
    # within reached_radius and no wall ahead: out
    fsm.update(0.2, (2.8, 0.0, 0.0), [], None, walls=False)
    assert fsm.state == "REACHED"
    assert fsm.update(0.3, (2.8, 0.0, 0.0), [ahead], None) == Target(2.8, 0.0, 0.0)
    # with a wall still ahead it is not out
    other = EscapeFSM(EscapeParams(targeting="detected", reached="no_walls"))
    other.seen = np.ones(other.params.look_bins, dtype=bool)
    other.update(0.0, (2.8, 0.0, 0.0), [ahead], None, walls=True)
    assert other.state == "EXECUTING"


def test_the_seeds_exploring_heads_ahead_along_the_way_it_moved():
    fsm = EscapeFSM(EscapeParams(explore="straight", explore_ahead=1.0, look_around=False))
    fsm.state = "EXPLORING"
    # standing: along its heading
    fsm.trail = [np.array([1.0, 1.0])]
    assert fsm._explore_straight((1.0, 1.0, math.pi / 2)) == Target(1.0, 2.0, math.pi / 2, None)
    # moved from (0, 0) to (0.3, 0.4): 1 m further along (0.6, 0.8)
    fsm.trail = [np.array([0.0, 0.0]), np.array([0.3, 0.4])]
    target = fsm._explore_straight((0.3, 0.4, 0.0))
    assert (target.x, target.y) == pytest.approx((0.9, 1.2))
    assert target.a == pytest.approx(math.atan2(0.8, 0.6))
    # a move of 2 cm or less is standing
    fsm.trail = [np.array([0.0, 0.0])]
    assert fsm._explore_straight((0.01, 0.01, 0.0)).a == 0.0


def test_a_chosen_mouth_not_settled_is_swapped_for_an_exit_seen_elsewhere():
    fsm = executing_fsm()
    exit_ = Mouth(np.array([0.0, 3.0]), np.array([1.0, 3.0]), np.array([0.0, 1.0]), "exit")
    fsm._prefer(1.0, [exit_])
    assert fsm.mouth is exit_ and fsm.changes == [(1.0, "a corridor that runs on, seen elsewhere")]
    deep = Mouth(np.array([0.0, -3.0]), np.array([1.0, -3.0]), np.array([0.0, -1.0]), depth=1.5)
    fsm = executing_fsm()
    fsm._prefer(1.0, [deep])
    assert fsm.mouth is deep
    assert fsm.changes == [(1.0, "a mouth seen deeper than a pocket can be, elsewhere")]
    # a refined estimate of the chosen one raises its depth and is no swap
    fsm = executing_fsm()
    seen_deeper = replace(MOUTH, depth=2.0)
    fsm._prefer(1.0, [seen_deeper])
    assert fsm.mouth is not None and fsm.mouth.depth == 2.0 and fsm.changes == []
    np.testing.assert_array_equal(fsm.mouth.mid, MOUTH.mid)


def test_the_chosen_mouth_is_refined_from_the_room_and_recentred_inside():
    fsm = executing_fsm(update_until=-0.6, in_mouth=0.1)
    better = Mouth(np.array([2.1, -0.45]), np.array([2.1, 0.55]), np.array([1.0, 0.0]))
    # 1 m before the mouth: a refined estimate replaces it
    fsm._refine_mouth(np.array([1.0, 0.0]), [better], None)
    assert fsm.mouth is better
    # an exit stays one when refined
    fsm.mouth = replace(MOUTH, verdict="exit")
    fsm._refine_mouth(np.array([1.0, 0.0]), [better], None)
    assert fsm.mouth is not None and fsm.mouth.verdict == "exit"
    np.testing.assert_array_equal(fsm.mouth.mid, better.mid)
    # 0.5 m before it (past update_until): kept as it is
    fsm.mouth = MOUTH
    fsm._refine_mouth(np.array([1.5, 0.0]), [better], None)
    assert fsm.mouth is MOUTH
    # inside (0.3 m in): moved across by the corridor's middle, 0.1 m along its tangent
    fsm._refine_mouth(np.array([2.3, 0.0]), [], 0.1)
    np.testing.assert_allclose(fsm.mouth.near, [2.0, -0.4])
    np.testing.assert_allclose(fsm.mouth.far, [2.0, 0.6])
    # exactly in_mouth deep (0.125 with in_mouth 0.125): not yet inside
    fsm = executing_fsm(in_mouth=0.125)
    fsm._refine_mouth(np.array([2.125, 0.0]), [], 0.1)
    assert fsm.mouth is MOUTH


class Spy(EscapeFSM):
    """A state machine that records what ``decide`` hands it."""

    def update(self, *args, **kwargs):  # type: ignore[no-untyped-def, override]
        self.args = (*args, *kwargs.values())
        return Target(0.0, 0.0, 0.0)


def corridor_scan() -> Beams:
    """Inside a corridor: its walls at y = 0.45 and y = -0.55 from x = -0.6 to 1.2."""
    xs = np.linspace(-0.6, 1.2, 19)
    points = np.vstack(
        [np.column_stack([xs, np.full(19, 0.45)]), np.column_stack([xs, np.full(19, -0.55)])]
    )
    angles = np.arctan2(points[:, 1], points[:, 0])
    order = np.argsort(angles)
    points, angles = points[order], angles[order]
    reach = np.hypot(points[:, 0], points[:, 1])
    return Beams(reach, angles, np.ones(len(reach), dtype=bool), points, np.arange(len(reach)))


def test_decide_hands_the_state_machine_what_it_perceives():
    scan = small_exit_scan()
    pose = (0.5, 0.25, 0.1)
    segments = split_and_merge(scan.points, scan.indices, FeatureParams())
    mouths, centroid = perceive(scan.points, scan.indices, pose, scan=scan, segments=segments)
    spy = Spy()
    decide(spy, 2.0, pose, scan)
    stamp, got_pose, got_mouths, got_centroid, blocked, verdict, middle, walls, side = spy.args
    assert (stamp, got_pose, blocked, verdict, middle, walls) == (
        2.0,
        pose,
        False,
        "unknown",
        None,
        True,
    )
    # the open edge: the medians of the beams within 0.3 rad of either edge (+-2 rad), worked
    # out here beam by beam from the ranges
    left = np.median([r for r, a in zip(scan.reach, scan.angles, strict=True) if a >= 2.0 - 0.3])
    right = np.median([r for r, a in zip(scan.reach, scan.angles, strict=True) if a <= -1.7])
    assert side == (1 if left >= right + 1.0 else -1 if right >= left + 1.0 else 0) != 0
    # after the first scan the side is picked: none handed on
    spy.heading = 0.1
    decide(spy, 2.1, pose, scan)
    assert spy.args[8] == 0
    assert [m.verdict for m in got_mouths] == [m.verdict for m in mouths]
    np.testing.assert_allclose(got_centroid, centroid)
    # a mouth chosen ahead: whether it is blocked and what a look through it shows, in the
    # robot's frame
    spy = Spy()
    spy.mouth = replace(mouths[0], verdict="unknown")
    decide(spy, 2.0, pose, scan)
    local = spy.mouth.into_frame(pose)
    assert spy.args[4] == mouth_blocked(scan.points, local)
    assert spy.args[5] == look_through(scan.reach, scan.angles, scan.valid, local) == "exit"
    assert spy.args[6] is None  # not inside it yet
    # the exit parameters passed on: with settle_beams above the beams there, no verdict
    strict = ExitParams(settle_beams=10_000)
    decide(spy, 2.0, pose, scan, exits=strict)
    assert spy.args[5] == "unknown"
    assert all(m.verdict == "unknown" for m in spy.args[2])
    # the feature parameters passed on: no segment of a million points, so no mouth
    decide(spy, 2.0, pose, scan, features=FeatureParams(min_points=1_000_000))
    assert spy.args[2] == []


def test_decide_inside_a_corridor_hands_on_its_middle_and_the_walls_ahead():
    scan = corridor_scan()
    inside = Mouth(np.array([-0.5, -0.5]), np.array([-0.5, 0.5]), np.array([1.0, 0.0]))
    spy = Spy(EscapeParams(in_mouth=0.1))
    spy.mouth = inside
    decide(spy, 1.0, (0.0, 0.0, 0.0), scan)
    assert spy.args[6] == pytest.approx(-0.05) == corridor_middle(scan.points, inside)
    assert spy.args[7] is True  # the default `reached` does not ask
    # 0.5 m in with in_mouth 0.5: not inside yet
    shallow = Spy(EscapeParams(in_mouth=0.5))
    shallow.mouth = inside
    decide(shallow, 1.0, (0.0, 0.0, 0.0), scan)
    assert shallow.args[6] is None
    # the seed's `reached`: whether walls are seen ahead (here they are)
    seed = Spy(EscapeParams(reached="no_walls"))
    decide(seed, 1.0, (0.0, 0.0, 0.0), scan)
    assert seed.args[7] is True
    behind = Beams(
        scan.reach, scan.angles, scan.valid, scan.points * [-1, 1] - [1.3, 0], scan.indices
    )
    decide(seed, 1.0, (0.0, 0.0, 0.0), behind)
    assert seed.args[7] is False
