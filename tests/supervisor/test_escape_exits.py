"""Exit detection (services.supervisor.escape) on hand-built segments, each parameter's limit
met exactly and just missed: the other jamb (``_other_jamb``), two walls side by side
(``_corridors``), the jambs' detector (``find_exits``), and the seed's slopes and cases
(``slope``, ``seed_case``, ``find_exits_by_slopes``)."""

import math

import numpy as np
import pytest

from common.features import Line, Segment
from common.geometry import FloatArray
from services.supervisor.escape import (
    ExitParams,
    Mouth,
    _collinear_run,
    _corridors,
    _other_jamb,
    _trimmed,
    find_exits,
    find_exits_by_slopes,
    seed_case,
    slope,
)

Point = tuple[float, float]
DEFAULT = ExitParams()


def wall(start: Point, end: Point, direction: Point | None = None) -> Segment:
    # a segment on the exact line through its ends; the line's direction the way the total
    # least squares fit gives it (its x component positive, up the y axis when vertical)
    # unless given
    a, b = np.array(start, dtype=float), np.array(end, dtype=float)
    if direction is None:
        d = (b - a) / np.linalg.norm(b - a)
        if d[0] < 0 or (d[0] == 0 and d[1] < 0):
            d = -d
    else:
        d = np.array(direction, dtype=float)
    return Segment(0, 10, Line(a, d), a, b)


def tilted(start: Point, angle: float, length: float) -> Segment:
    # a segment from ``start`` at ``angle`` (rad) to the x axis, its direction (cos, sin)
    a = np.array(start, dtype=float)
    d = np.array([math.cos(angle), math.sin(angle)])
    return Segment(0, 10, Line(a, d), a, a + length * d)


def xy(x: float, y: float) -> FloatArray:
    return np.array([x, y], dtype=float)


def assert_mouths(found: list[Mouth], expected: list[tuple[Point, Point, Point]]) -> None:
    assert len(found) == len(expected)
    for mouth, (near, far, normal) in zip(found, expected, strict=True):
        np.testing.assert_allclose(mouth.near, near, atol=1e-9)
        np.testing.assert_allclose(mouth.far, far, atol=1e-9)
        np.testing.assert_allclose(mouth.normal, normal, atol=1e-9)


EAST = xy(1.0, 0.0)  # outward along +x
# the room wall y = 1 ending at the jamb (2, 1) (its normal +y, away from the robot), and the
# far wall x = 3 of a corridor leaving +y, seen from y = 1 to 1.5
ROOM = wall((2.0, 1.0), (-1.0, 1.0))
FAR = wall((3.0, 1.0), (3.0, 1.5))


# _other_jamb


def test_the_wall_across_the_break_meets_the_jambs_line_at_the_other_jamb() -> None:
    # x = 3 meets y = 1 at (3, 1): 1 m on from the jamb along +x, at the far wall's seen
    # start, and the far wall reaches 0.5 m out of the room (> corridor_reach 0.3)
    assert _other_jamb([FAR, ROOM], 1, xy(2.0, 1.0), EAST, 0, DEFAULT) == 1.0


def test_the_wall_across_counts_on_a_wall_whose_normal_faces_the_robot() -> None:
    # mirrored in y: the room wall y = -1 (its normal +y, towards the robot), a corridor
    # leaving -y, its far wall x = 3 seen from y = -1.5 to -1: out of the room is -y
    room, far = wall((-1.0, -1.0), (2.0, -1.0)), wall((3.0, -1.5), (3.0, -1.0))
    assert _other_jamb([room, far], 0, xy(2.0, -1.0), EAST, 1, DEFAULT) == 1.0
    # a wall across that reaches into the room (+y) instead is a side wall: none
    side = wall((3.0, -1.0), (3.0, -0.5))
    assert _other_jamb([room, side], 0, xy(2.0, -1.0), EAST, 1, DEFAULT) is None


def test_a_jambs_wall_in_line_with_the_robot_looks_against_its_normal() -> None:
    # the wall y = 0 runs through the robot: normal (0, 1) @ jamb (2, 0) = 0 is not > 0, so
    # out of the room counts as -y; a wall across reaching 1 m to -y is a corridor wall,
    # one reaching 1 m to +y is not
    room = wall((2.0, 0.0), (1.0, 0.0))
    down, up = wall((3.0, 0.0), (3.0, -1.0)), wall((3.0, 0.0), (3.0, 1.0))
    assert _other_jamb([down, room], 1, xy(2.0, 0.0), EAST, 0, DEFAULT) == 1.0
    assert _other_jamb([up, room], 1, xy(2.0, 0.0), EAST, 0, DEFAULT) is None


def test_the_wall_resuming_in_line_is_the_other_jamb_the_nearest_of_two() -> None:
    near, further = wall((3.0, 1.0), (3.5, 1.0)), wall((4.0, 1.0), (5.0, 1.0))
    # y = 1 starts again 1 m and 2 m on from the jamb (2, 1): the nearer counts, listed first
    # or last
    assert _other_jamb([ROOM, near, further], 0, xy(2.0, 1.0), EAST, -1, DEFAULT) == 1.0
    assert _other_jamb([ROOM, further, near], 0, xy(2.0, 1.0), EAST, -1, DEFAULT) == 1.0
    assert _other_jamb([ROOM, further], 0, xy(2.0, 1.0), EAST, -1, DEFAULT) == 2.0


def test_a_piece_in_line_within_the_collinear_angle_and_offset_exactly_resumes_the_wall() -> None:
    angle = math.radians(8.0)
    # 0.5 m long from (3, 1) at exactly collinear_angle to the wall: its far end
    # 0.5 sin 8 deg = 0.07 m off the line (< 0.08); resumes the wall 1 m on
    piece = tilted((3.0, 1.0), angle, 0.5)
    at_limit = ExitParams(collinear_angle=angle)
    assert _other_jamb([ROOM, piece], 0, xy(2.0, 1.0), EAST, 1, at_limit) == 1.0
    inside = ExitParams(collinear_angle=angle - 0.01)
    assert _other_jamb([ROOM, piece], 0, xy(2.0, 1.0), EAST, 1, inside) is None
    # parallel, 0.125 m off the line: exactly collinear_offset 0.125 resumes it, 0.12 not
    offset = wall((3.0, 1.125), (5.0, 1.125))
    on = ExitParams(collinear_offset=0.125)
    assert _other_jamb([ROOM, offset], 0, xy(2.0, 1.0), EAST, 1, on) == 1.0
    off = ExitParams(collinear_offset=0.12)
    assert _other_jamb([ROOM, offset], 0, xy(2.0, 1.0), EAST, 1, off) is None


def test_a_parallel_wall_further_out_is_no_other_jamb() -> None:
    # y = 3 is parallel to the wall y = 1 but 2 m off it, and across the break it meets
    # nowhere
    beyond = wall((3.0, 3.0), (5.0, 3.0))
    assert _other_jamb([ROOM, beyond], 0, xy(2.0, 1.0), EAST, 1, DEFAULT) is None


def test_the_wall_resuming_within_2_cm_is_no_gap() -> None:
    # the jamb at (0, 1): the wall resuming 0.02 m on is not beyond 0.02 m, 0.03 m is
    room = wall((0.0, 1.0), (-3.0, 1.0))
    at = wall((0.02, 1.0), (2.0, 1.0))
    assert _other_jamb([room, at], 0, xy(0.0, 1.0), EAST, -1, DEFAULT) is None
    past = wall((0.03, 1.0), (2.0, 1.0))
    assert _other_jamb([room, past], 0, xy(0.0, 1.0), EAST, -1, DEFAULT) == pytest.approx(0.03)


def test_a_wall_across_meeting_within_2_cm_of_the_jamb_is_no_gap() -> None:
    # x = 0.02 meets y = 1 at (0.02, 1): 0.02 m from the jamb (0, 1), not beyond it
    room = wall((0.0, 1.0), (-3.0, 1.0))
    at = wall((0.02, 1.0), (0.02, 2.0))
    assert _other_jamb([at, room], 1, xy(0.0, 1.0), EAST, 0, DEFAULT) is None
    past = wall((0.03, 1.0), (0.03, 2.0))
    assert _other_jamb([past, room], 1, xy(0.0, 1.0), EAST, 0, DEFAULT) == pytest.approx(0.03)


def test_the_wall_across_is_seen_within_meet_tolerance_of_where_it_meets() -> None:
    p = xy(2.0, 1.0)
    # x = 3 seen from y = 1.25 up: it meets y = 1 at (3, 1), 0.25 m before its seen start
    above = wall((3.0, 1.25), (3.0, 2.0))
    assert _other_jamb([above, ROOM], 1, p, EAST, 0, ExitParams(meet_tolerance=0.25)) == 1.0
    assert _other_jamb([above, ROOM], 1, p, EAST, 0, ExitParams(meet_tolerance=0.24)) is None
    # the same wall with its line pointing down (-y) from (3, 2): 1 m along it to the meeting,
    # its seen end 0.75 m along
    downwards = wall((3.0, 2.0), (3.0, 1.25), direction=(0.0, -1.0))
    assert _other_jamb([downwards, ROOM], 1, p, EAST, 0, ExitParams(meet_tolerance=0.25)) == 1.0
    assert _other_jamb([downwards, ROOM], 1, p, EAST, 0, ExitParams(meet_tolerance=0.24)) is None
    # seen from y = 2 up only: 1 m short of the meeting, beyond the default 0.3
    high = wall((3.0, 2.0), (3.0, 3.0))
    assert _other_jamb([high, ROOM], 1, p, EAST, 0, DEFAULT) is None


def test_a_side_wall_that_does_not_reach_out_of_the_room_is_no_jamb() -> None:
    p = xy(2.0, 1.0)
    # the room's side wall x = 3 from the corner (3, 1) into the room (-y): nothing out of it
    side = wall((3.0, 1.0), (3.0, -2.0))
    assert _other_jamb([side, ROOM], 1, p, EAST, 0, DEFAULT) is None
    # a wall across reaching 0.25 m out of the room: beyond corridor_reach 0.24, not 0.25
    short = wall((3.0, 1.0), (3.0, 1.25))
    assert _other_jamb([short, ROOM], 1, p, EAST, 0, ExitParams(corridor_reach=0.25)) is None
    assert _other_jamb([short, ROOM], 1, p, EAST, 0, ExitParams(corridor_reach=0.24)) == 1.0


def test_only_the_segment_across_the_break_meets_the_jambs_line() -> None:
    # across the break a slanted wall (45 deg to the wall: not perpendicular enough, cos 45 >
    # cos 60); the perpendicular far wall x = 3 elsewhere in the scan does not count
    slanted = wall((2.5, 0.5), (2.9, 0.9))
    assert _other_jamb([FAR, ROOM, slanted], 1, xy(2.0, 1.0), EAST, 2, DEFAULT) is None
    assert _other_jamb([FAR, ROOM, slanted], 1, xy(2.0, 1.0), EAST, 0, DEFAULT) == 1.0


def test_a_wall_across_at_exactly_the_perpendicular_angle_is_met() -> None:
    angle = math.radians(60.0)
    # from (3, 1) at 60 deg to the wall y = 1 (0.8 m long: 0.69 m out of the room): it meets
    # the wall's line at (3, 1), 1 m from the jamb
    across = tilted((3.0, 1.0), angle, 0.8)
    met = _other_jamb(
        [across, ROOM], 1, xy(2.0, 1.0), EAST, 0, ExitParams(perpendicular_angle=angle)
    )
    assert met == pytest.approx(1.0)
    steeper = ExitParams(perpendicular_angle=angle + 0.01)
    assert _other_jamb([across, ROOM], 1, xy(2.0, 1.0), EAST, 0, steeper) is None


def test_a_parallel_wall_across_meets_nowhere_and_the_rest_is_still_searched() -> None:
    # perpendicular_angle 0 lets any wall across through: the parallel y = 3 has no meeting;
    # the wall y = 1 resuming at x = 3.5 still ends the mouth 1.5 m on
    parallel, resumed = wall((3.0, 3.0), (5.0, 3.0)), wall((3.5, 1.0), (5.0, 1.0))
    params = ExitParams(perpendicular_angle=0.0)
    assert _other_jamb([ROOM, parallel, resumed], 0, xy(2.0, 1.0), EAST, 1, params) == 1.5


def test_the_nearer_of_a_resumed_wall_and_a_wall_across_is_the_other_jamb() -> None:
    # y = 1 resumes 1 m on; the wall across x = 4 meets it 2 m on: 1 m
    resumed, across = wall((3.0, 1.0), (5.0, 1.0)), wall((4.0, 1.0), (4.0, 2.0))
    assert _other_jamb([ROOM, resumed, across], 0, xy(2.0, 1.0), EAST, 2, DEFAULT) == 1.0


# _corridors

# a corridor 1 m wide along +x: its right wall y = -0.5 from x = 2 to 5, its left wall y = 0.5
# from x = 4 back to 2
RIGHT, LEFT = wall((2.0, -0.5), (5.0, -0.5)), wall((4.0, 0.5), (2.0, 0.5))
CORRIDOR_MOUTH = ((2.0, -0.5), (2.0, 0.5), (1.0, 0.0))


def test_two_parallel_walls_a_corridor_wide_are_a_mouth_where_the_later_starts() -> None:
    assert_mouths(_corridors([RIGHT, LEFT], DEFAULT), [CORRIDOR_MOUTH])
    # 1 m apart: exactly min_width or max_width 1 m is a corridor; 1.01 m or 0.99 m not
    assert_mouths(_corridors([RIGHT, LEFT], ExitParams(min_width=1.0)), [CORRIDOR_MOUTH])
    assert _corridors([RIGHT, LEFT], ExitParams(min_width=1.01)) == []
    assert_mouths(_corridors([RIGHT, LEFT], ExitParams(max_width=1.0)), [CORRIDOR_MOUTH])
    assert _corridors([RIGHT, LEFT], ExitParams(max_width=0.99)) == []


def test_walls_exactly_the_collinear_angle_apart_count_as_parallel() -> None:
    angle = math.radians(8.0)
    # the left wall from (2, 0.5), 3 m long at 8 deg to the right wall: its line 1 m off at
    # its start, overlapping it from x = 2 to 2 + 3 cos 8 deg = 4.97
    splayed = tilted((2.0, 0.5), angle, 3.0)
    assert_mouths(_corridors([RIGHT, splayed], ExitParams(collinear_angle=angle)), [CORRIDOR_MOUTH])
    assert _corridors([RIGHT, splayed], ExitParams(collinear_angle=angle - 0.01)) == []


def test_walls_reaching_as_far_behind_as_ahead_keep_the_first_walls_direction() -> None:
    # the robot between y = -0.5 (x from -1 to 3) and y = 0.5 (x from 2 to -4): the ends
    # along +x sum to -1 + 3 + 2 - 4 = 0, not below 0: +x stays; the later start is x = -1
    right, left = wall((-1.0, -0.5), (3.0, -0.5)), wall((2.0, 0.5), (-4.0, 0.5))
    assert_mouths(_corridors([right, left], DEFAULT), [((-1.0, -0.5), (-1.0, 0.5), (1.0, 0.0))])


def test_a_wall_line_pointing_back_along_the_corridor_is_turned_round() -> None:
    # a corridor along +y between x = 0.5 and -0.5 from y = 2 to 5, the first wall's fitted
    # line pointing -y: its ends along it sum below 0, so the corridor runs the other way, +y
    right = wall((0.5, 2.0), (0.5, 5.0), direction=(0.0, -1.0))
    left = wall((-0.5, 5.0), (-0.5, 2.0))
    assert_mouths(_corridors([right, left], DEFAULT), [((0.5, 2.0), (-0.5, 2.0), (0.0, 1.0))])


def test_walls_side_by_side_along_exactly_min_overlap_are_a_corridor() -> None:
    # the left wall from x = 4.5 to 5 beside the right one from 2 to 5: 0.5 m side by side
    left = wall((5.0, 0.5), (4.5, 0.5))
    mouth = ((4.5, -0.5), (4.5, 0.5), (1.0, 0.0))
    assert_mouths(_corridors([RIGHT, left], ExitParams(min_overlap=0.5)), [mouth])
    assert _corridors([RIGHT, left], ExitParams(min_overlap=0.51)) == []


def test_walls_that_pair_with_none_are_passed_over() -> None:
    # before the left wall: a parallel one that is not beside the right wall (x from 8 to 9)
    # and one beside it but 4.5 m off (> max_width 2.5); they pair with nothing either
    aside, wide = wall((8.0, 0.5), (9.0, 0.5)), wall((2.0, 4.0), (5.0, 4.0))
    assert_mouths(_corridors([RIGHT, aside, wide, LEFT], DEFAULT), [CORRIDOR_MOUTH])


def test_parallel_walls_on_one_side_ending_before_0_3_m_ahead_are_behind() -> None:
    # y = 0.5 and y = 1.5 (1 m apart, both to the left) from x = -0.1 to 0.25: behind
    behind = [wall((-0.1, 0.5), (0.25, 0.5)), wall((0.25, 1.5), (-0.1, 1.5))]
    assert _corridors(behind, DEFAULT) == []
    # one of them reaching exactly 0.3 m ahead does not end before it
    mouth = ((-0.1, 0.5), (-0.1, 1.5), (1.0, 0.0))
    first = [wall((-0.1, 0.5), (0.3, 0.5)), wall((0.25, 1.5), (-0.1, 1.5))]
    assert_mouths(_corridors(first, DEFAULT), [mouth])
    second = [wall((-0.1, 0.5), (0.25, 0.5)), wall((0.3, 1.5), (-0.1, 1.5))]
    assert_mouths(_corridors(second, DEFAULT), [mouth])
    # both to the left but from x = 1 to 4, ahead: a corridor
    ahead = [wall((1.0, 0.5), (4.0, 0.5)), wall((4.0, 1.5), (1.0, 1.5))]
    assert_mouths(_corridors(ahead, DEFAULT), [((1.0, 0.5), (1.0, 1.5), (1.0, 0.0))])
    # on either side of the robot, one ending 0.25 m ahead: not behind
    around = [wall((-0.1, -0.5), (3.0, -0.5)), wall((0.25, 0.5), (-0.1, 0.5))]
    assert_mouths(_corridors(around, DEFAULT), [((-0.1, -0.5), (-0.1, 0.5), (1.0, 0.0))])


def test_a_wall_on_the_robots_own_line_is_on_neither_side() -> None:
    # y = -1 from x = -0.1 to 0.25 and y = 0 from 0.1 to 0.25 (0.15 m side by side): the
    # offsets -1 and 0 multiply to 0, not above 0: not behind, though both end before 0.3 m
    walls = [wall((-0.1, -1.0), (0.25, -1.0)), wall((0.25, 0.0), (0.1, 0.0))]
    mouth = ((0.1, -1.0), (0.1, 0.0), (1.0, 0.0))
    assert_mouths(_corridors(walls, ExitParams(min_overlap=0.1)), [mouth])


# slope and seed_case


def test_a_line_within_1e_12_of_the_y_axis_has_an_infinite_slope() -> None:
    assert slope(Line(np.zeros(2), np.array([1e-12, 1.0]))) == math.inf
    assert slope(Line(np.zeros(2), np.array([2e-12, 1.0]))) == pytest.approx(5e11)


def unit(dx: float, dy: float) -> Line:
    # (dx, dy) / norm: with dy / dx a power of 2 both parts scale alike and the slope is exact
    return Line(np.zeros(2), np.array([dx, dy]) / math.hypot(dx, dy))


def test_slopes_exactly_the_tolerance_apart_are_case_1() -> None:
    # slopes 2 and 1: 1 apart; -1 / 1 = -1 and -1 / 2 = -0.5 are 3 and 1.5 off: not case 2
    assert seed_case(unit(1.0, 2.0), unit(1.0, 1.0), 1.0) == 1
    assert seed_case(unit(1.0, 2.0), unit(1.0, 1.0), 0.99) is None


def test_minus_inverse_slopes_exactly_the_tolerance_apart_are_case_2_either_way_round() -> None:
    # slopes 1 and -2: -1 / -2 = 0.5 is 0.5 from 1; the other way, -1 / 1 = -1 is 1 from -2
    assert seed_case(unit(1.0, 1.0), unit(1.0, -2.0), 0.5) == 2
    assert seed_case(unit(1.0, -2.0), unit(1.0, 1.0), 0.5) == 2
    assert seed_case(unit(1.0, 1.0), unit(1.0, -2.0), 0.49) is None
    assert seed_case(unit(1.0, -2.0), unit(1.0, 1.0), 0.49) is None


# find_exits_by_slopes

# the corridor along +x seen with both walls to x = 5: the seed's case 1, the furthest edge
# (5, -0.5) joined across to the left wall at (5, 0.5)
DEEP_LEFT = wall((5.0, 0.5), (2.0, 0.5))
SEED_MOUTH = ((5.0, -0.5), (5.0, 0.5), (1.0, 0.0))


def test_the_seed_goes_on_past_corners_pairs_without_a_case_and_narrow_gaps() -> None:
    # the room wall x = 2 on either side of the corridor, meeting its walls in corners
    before, after = wall((2.0, -3.0), (2.0, -0.5)), wall((2.0, 0.5), (2.0, 3.0))
    assert_mouths(find_exits_by_slopes([before, RIGHT, DEEP_LEFT, after], DEFAULT), [SEED_MOUTH])
    # a slanted wall (slope 1, against 0: neither case) across a jump before the corridor
    slanted = wall((1.0, -2.0), (1.5, -1.5))
    assert_mouths(find_exits_by_slopes([slanted, RIGHT, DEEP_LEFT], DEFAULT), [SEED_MOUTH])
    # a step: y = -0.7 up to x = 1.9, then the right wall from (2, -0.5): case 1, the further
    # edge (2, -0.5) 0.2 m from y = -0.7 (< min_width)
    step = wall((1.0, -0.7), (1.9, -0.7))
    assert_mouths(find_exits_by_slopes([step, RIGHT, DEEP_LEFT], DEFAULT), [SEED_MOUTH])


def test_the_seeds_ends_exactly_break_distance_apart_are_a_corner() -> None:
    # the right wall's end (5, -0.5) and the left wall's start (5, 0.5): 1 m apart
    pair = [RIGHT, DEEP_LEFT]
    assert find_exits_by_slopes(pair, ExitParams(break_distance=1.0)) == []
    assert_mouths(find_exits_by_slopes(pair, ExitParams(break_distance=0.99)), [SEED_MOUTH])


def test_the_seeds_mouth_exactly_min_or_max_width_is_an_exit() -> None:
    pair = [RIGHT, DEEP_LEFT]  # 1 m across
    assert_mouths(find_exits_by_slopes(pair, ExitParams(min_width=1.0)), [SEED_MOUTH])
    assert find_exits_by_slopes(pair, ExitParams(min_width=1.01)) == []
    assert_mouths(find_exits_by_slopes(pair, ExitParams(max_width=1.0)), [SEED_MOUTH])
    assert find_exits_by_slopes(pair, ExitParams(max_width=0.99)) == []


def test_the_seeds_mouth_through_the_robot_faces_along_the_walls() -> None:
    # standing where a corridor's walls y = -0.5 and 0.5 end beside it (x from -0.2 to 0): the
    # ends (0, -0.5) and (0, 0.5) lie on opposite sides, 1 m apart; equally far, the first is
    # the edge; the middle is the robot itself, (1, 0) @ (0, 0) = 0: the normal stays +x
    right, left = wall((-0.2, -0.5), (0.0, -0.5)), wall((0.0, 0.5), (-0.2, 0.5))
    assert_mouths(find_exits_by_slopes([right, left], DEFAULT), [((0, -0.5), (0, 0.5), (1, 0))])


def test_the_seeds_mouths_come_nearest_first() -> None:
    # a crossing: a corridor leaves -y between x = 2 and 3 (room wall y = -1 to the jamb
    # (2, -1), far wall x = 3 from y = -1.5 to -1) and one +y between x = 1 and 2 (far wall
    # x = 2 from y = 1 to 1.5, room wall y = 1 from the jamb (1, 1)); both case 2, the nearer
    # edge joined across. Middles (2.5, -1) 2.69 m and (1.5, 1) 1.80 m away
    scan = [
        wall((-1.0, -1.0), (2.0, -1.0)),
        wall((3.0, -1.5), (3.0, -1.0)),
        wall((2.0, 1.0), (2.0, 1.5)),
        wall((1.0, 1.0), (-1.0, 1.0)),
    ]
    expected = [((1.0, 1.0), (2.0, 1.0), (0.0, 1.0)), ((2.0, -1.0), (3.0, -1.0), (0.0, -1.0))]
    assert_mouths(find_exits_by_slopes(scan, DEFAULT), expected)


# find_exits

ENTRANCE = ((2.0, 1.0), (3.0, 1.0), (0.0, 1.0))  # of FAR and ROOM


def test_a_jamb_and_the_wall_across_the_break_are_a_mouth_whichever_end_the_jamb_is() -> None:
    # the jamb (2, 1) starts the segment after the break
    assert_mouths(find_exits([FAR, ROOM], DEFAULT), [ENTRANCE])
    # mirrored in y (the scan runs the other way round it): the jamb (2, -1) ends the
    # segment before the break; the normal points out of the room, -y
    mirrored = [wall((-1.0, -1.0), (2.0, -1.0)), wall((3.0, -1.5), (3.0, -1.0))]
    assert_mouths(find_exits(mirrored, DEFAULT), [((2.0, -1.0), (3.0, -1.0), (0.0, -1.0))])


def test_the_corner_at_the_far_jamb_is_no_jamb() -> None:
    # the room wall resumes from the corner (3, 1) on the right: the jamb is where the scan
    # jumps, (2, 1), and the mouth runs from it to the corner
    resumed = wall((6.0, 1.0), (3.0, 1.0))
    assert_mouths(find_exits([resumed, FAR, ROOM], DEFAULT), [ENTRANCE])


def test_the_other_jamb_is_looked_for_on_the_line_of_the_wall_the_jamb_ends() -> None:
    # a slanted wall on the right before the corridor (a jump from it to the far wall)
    slanted = wall((1.0, -2.0), (2.0, -1.0))
    assert_mouths(find_exits([slanted, FAR, ROOM], DEFAULT), [ENTRANCE])


def test_segment_ends_exactly_break_distance_apart_are_a_corner() -> None:
    # a gap from (3, 1) to (2, 1) in the wall y = 1: 1 m
    gap = [wall((6.0, 1.0), (3.0, 1.0)), ROOM]
    assert find_exits(gap, ExitParams(break_distance=1.0)) == []
    mouth = ((3.0, 1.0), (2.0, 1.0), (0.0, 1.0))
    assert_mouths(find_exits(gap, ExitParams(break_distance=0.99)), [mouth])


def test_a_jamb_beyond_max_jamb_range_is_where_the_laser_ends() -> None:
    # the far wall's end (3, 1.5) is 3.35 m away, the jamb (2, 1) 2.24 m: within 3 m only
    # the jamb counts, and it still makes the mouth
    assert_mouths(find_exits([FAR, ROOM], ExitParams(max_jamb_range=3.0)), [ENTRANCE])
    # the jamb (0, 5) exactly 5 m away is within max_jamb_range 5, not 4.99
    scan = [wall((1.0, 5.0), (1.0, 6.0)), wall((0.0, 5.0), (-2.0, 5.0))]
    mouth = ((0.0, 5.0), (1.0, 5.0), (0.0, 1.0))
    assert_mouths(find_exits(scan, ExitParams(max_jamb_range=5.0)), [mouth])
    assert find_exits(scan, ExitParams(max_jamb_range=4.99)) == []


def test_a_jamb_on_a_wall_shorter_than_1_m_makes_the_full_mouth() -> None:
    # the room wall only 0.5 m long, from (2, 1) to (1.5, 1): the mouth still 1 m, to (3, 1)
    assert_mouths(find_exits([FAR, wall((2.0, 1.0), (1.5, 1.0))], DEFAULT), [ENTRANCE])


def test_a_mouth_exactly_min_or_max_width_is_an_exit() -> None:
    assert_mouths(find_exits([FAR, ROOM], ExitParams(min_width=1.0)), [ENTRANCE])
    assert find_exits([FAR, ROOM], ExitParams(min_width=1.01)) == []
    assert_mouths(find_exits([FAR, ROOM], ExitParams(max_width=1.0)), [ENTRANCE])
    assert find_exits([FAR, ROOM], ExitParams(max_width=0.99)) == []


def test_the_mouths_normal_points_out_of_the_room_on_a_wall_near_the_robot() -> None:
    # a gap from x = 3 to 2 in the wall y = 0.5 (its normal +y, 0.5 along it to the jamb)
    near = [wall((6.0, 0.5), (3.0, 0.5)), wall((2.0, 0.5), (-1.0, 0.5))]
    assert_mouths(find_exits(near, DEFAULT), [((3.0, 0.5), (2.0, 0.5), (0.0, 1.0))])
    # and in the wall y = -0.5 (its normal +y again, towards the robot: turned round)
    below = [wall((-1.0, -0.5), (2.0, -0.5)), wall((3.0, -0.5), (6.0, -0.5))]
    assert_mouths(find_exits(below, DEFAULT), [((2.0, -0.5), (3.0, -0.5), (0.0, -1.0))])
    # in a wall whose line runs through the robot, y = 0: (0, 1) @ (3, 0) = 0 is not below 0,
    # so the normal stays as the line's
    level = [wall((6.0, 0.0), (3.0, 0.0)), wall((2.0, 0.0), (1.0, 0.0))]
    assert_mouths(find_exits(level, DEFAULT), [((3.0, 0.0), (2.0, 0.0), (0.0, 1.0))])


def test_both_jambs_of_one_gap_make_one_mouth_and_two_gaps_two_nearest_first() -> None:
    # a gap from (3, 1) to (2, 1): found from either jamb, kept once (from the first)
    gap = [wall((6.0, 1.0), (3.0, 1.0)), ROOM]
    assert_mouths(find_exits(gap, DEFAULT), [((3.0, 1.0), (2.0, 1.0), (0.0, 1.0))])
    # two gaps 0.5 m wide either side of a pillar from x = 3 to 2.5: middles (3.25, 1) and
    # (2.25, 1), 1 m apart, both kept; the nearer (2.25, 1), found second, first
    two = [wall((6.0, 1.0), (3.5, 1.0)), wall((3.0, 1.0), (2.5, 1.0)), ROOM]
    expected = [((2.5, 1.0), (2.0, 1.0), (0.0, 1.0)), ((3.5, 1.0), (3.0, 1.0), (0.0, 1.0))]
    assert_mouths(find_exits(two, DEFAULT), expected)


def test_a_mouth_exactly_0_2_m_from_one_found_before_is_another() -> None:
    # the corridor along +x between y = -0.5 and 0.3 from x = 2 (its mouth's middle (2, -0.1))
    # behind a gap in the room wall x = 2 from y = -0.3 to 0.5 (middle (2, 0.1)): 0.2 m
    # apart (0.5 - 0.3 and 0.1 + 0.1 are exact in binary), not under 0.2: both kept
    corridor = [wall((2.0, -0.5), (5.0, -0.5)), wall((5.0, 0.3), (2.0, 0.3))]
    gap = [wall((2.0, -3.0), (2.0, -0.3)), wall((2.0, 0.5), (2.0, 3.0))]
    expected = [((2.0, -0.5), (2.0, 0.3), (1.0, 0.0)), ((2.0, -0.3), (2.0, 0.5), (1.0, 0.0))]
    assert_mouths(find_exits(gap + corridor, DEFAULT), expected)
    # the gap in line with the corridor: its mouth is the corridor's, kept once
    in_line = [wall((2.0, -3.0), (2.0, -0.5)), wall((2.0, 0.3), (2.0, 3.0))]
    assert_mouths(find_exits(in_line + corridor, DEFAULT), expected[:1])


def test_find_exits_hands_its_params_to_the_seeds_detector() -> None:
    pair = [RIGHT, DEEP_LEFT]  # 1 m across
    assert find_exits(pair, ExitParams(detector="slopes", min_width=1.5)) == []
    assert_mouths(find_exits(pair, ExitParams(detector="slopes", min_width=0.5)), [SEED_MOUTH])


def test_a_room_wall_running_on_into_the_corridor_is_its_far_wall_however_little_is_seen() -> None:
    # an exit at the room's corner: the room's side wall x = 3 runs on past the jamb's line
    # y = 1 into the corridor. Seen from y = -1.0 (2 m inside the room) to y = 1.2, it reaches
    # only 0.2 m out of the room (less than corridor_reach 0.3), but more than corner_reach
    # 0.1 from more than room_wall 1.0 inside: the far jamb is where it meets y = 1, 1 m on
    params = ExitParams(corridor_reach=0.3, corner_reach=0.1, room_wall=1.0)
    side = wall((3.0, -1.0), (3.0, 1.2))
    assert _other_jamb([side, ROOM], 1, xy(2.0, 1.0), EAST, 0, params) == pytest.approx(1.0)
    # seen from y = 0.0 only (1.0 m inside, not more): no room wall, and 0.2 m is too little
    short = wall((3.0, 0.0), (3.0, 1.2))
    assert _other_jamb([short, ROOM], 1, xy(2.0, 1.0), EAST, 0, params) is None
    # reaching exactly corner_reach (0.125 m, exact in binary) out of the room: not enough
    exact = ExitParams(corridor_reach=0.3, corner_reach=0.125, room_wall=1.0)
    edge = wall((3.0, -1.0), (3.0, 1.125))
    assert _other_jamb([edge, ROOM], 1, xy(2.0, 1.0), EAST, 0, exact) is None
    # without the corner rule (a corner_reach as large as corridor_reach): none either
    off = ExitParams(corridor_reach=0.3, corner_reach=0.3, room_wall=1.0)
    assert _other_jamb([side, ROOM], 1, xy(2.0, 1.0), EAST, 0, off) is None


def test_a_room_wall_with_holes_in_it_runs_on_as_one_wall_for_the_corner_rule() -> None:
    # the corner exit above, but its side wall x = 3 broken by a 0.25 m hole at y -0.25..0:
    # the part seen past the hole (y 0 to 1.2) reaches only 1.0 m inside, the part before it
    # (y -1 to -0.25) carries on its line, so the wall runs on from 2 m inside the room
    params = ExitParams(corridor_reach=0.3, corner_reach=0.1, room_wall=1.0, min_width=0.5)
    low, high = wall((3.0, -1.0), (3.0, -0.25)), wall((3.0, 0.0), (3.0, 1.2))
    assert _other_jamb([low, high, ROOM], 2, xy(2.0, 1.0), EAST, 1, params) == pytest.approx(1.0)
    np.testing.assert_allclose(
        _collinear_run([low, high, ROOM], 1, params),
        np.array([[3.0, 0.0], [3.0, 1.2], [3.0, -1.0], [3.0, -0.25]]),
    )
    # a hole as wide as an exit can be (min_width, 0.5 m) parts two walls
    apart = wall((3.0, -1.0), (3.0, -0.5))
    assert _other_jamb([apart, high, ROOM], 2, xy(2.0, 1.0), EAST, 1, params) is None
    only = _collinear_run([apart, high, ROOM], 1, params)
    np.testing.assert_allclose(only, np.array([[3.0, 0.0], [3.0, 1.2]]))
    # a part off the line (0.1 m aside, beyond collinear_offset 0.08) or turned (10 degrees,
    # beyond collinear_angle 8) is another wall; so is one beyond another wall in scan order
    aside = wall((3.1, -1.0), (3.1, -0.25))
    turned = tilted((3.0, -0.25), math.radians(-80.0), 0.76)
    for other in (aside, turned):
        assert _other_jamb([other, high, ROOM], 2, xy(2.0, 1.0), EAST, 1, params) is None
    beyond = [low, wall((2.5, -0.25), (2.9, -0.25)), high, ROOM]
    assert _other_jamb(beyond, 3, xy(2.0, 1.0), EAST, 2, params) is None


def test_the_jambs_move_in_past_points_that_carry_the_wall_on() -> None:
    # the room wall y = 1, a mouth estimated from x = 2 to x = 3 (1 m): the scan's points at
    # x = 2.05, 2.1, 2.15 on the line carry the wall on from the near jamb (holes of 0.05 m,
    # under break_distance 0.12), and x = 2.9, 2.95 from the far one: the mouth is 2.15 to 2.9
    line = Line(xy(0.0, 1.0), xy(1.0, 0.0))
    near, far = xy(2.0, 1.0), xy(3.0, 1.0)
    on_wall = np.array([[2.05, 1.0], [2.1, 1.0], [2.15, 1.0], [2.9, 1.0], [2.95, 1.0]])
    got = _trimmed(on_wall, line, near, far, DEFAULT)
    np.testing.assert_allclose(got, [[2.15, 1.0], [2.9, 1.0]])
    # a hole wider than break_distance (0.125 m from the jamb; 0.12 exact enough here) parts
    # wall from mouth: a point beyond it stays in the mouth; so do points off the line by more
    # than collinear_offset (0.08: inside the corridor, say) and points outside the mouth
    params = ExitParams(break_distance=0.125, collinear_offset=0.08)
    beyond = np.array([[2.25, 1.0], [2.5, 1.09], [1.5, 1.0], [3.5, 1.0]])
    np.testing.assert_allclose(_trimmed(beyond, line, near, far, params), [near, far])
    exactly = np.array([[2.125, 1.0], [2.25, 1.0]])  # each hole exactly break_distance
    np.testing.assert_allclose(_trimmed(exactly, line, near, far, params), [[2.25, 1.0], far])


def test_find_exits_takes_a_mouth_only_as_wide_as_its_points_leave_it() -> None:
    # the wall y = 1 to x = 2 and from x = 3 on, segments; the points of a 0.2 m piece of wall
    # from x = 2.05 to 2.25 (too short to be a segment) leave a mouth 0.75 m wide; with a piece
    # 0.6 m long, 0.35 m: narrower than min_width (0.42), no mouth
    left, right = wall((2.0, 1.0), (-1.0, 1.0)), wall((3.0, 1.0), (5.0, 1.0))
    piece = np.column_stack([np.linspace(2.05, 2.25, 5), np.full(5, 1.0)])
    (found,) = find_exits([left, right], DEFAULT, piece)
    ends = sorted([found.near.tolist(), found.far.tolist()])  # (found from the jamb at x = 3)
    np.testing.assert_allclose(ends, [[2.25, 1.0], [3.0, 1.0]])
    assert find_exits([left, right], DEFAULT)[0].width == pytest.approx(1.0)  # without points
    longer = np.column_stack([np.linspace(2.05, 2.65, 13), np.full(13, 1.0)])
    assert find_exits([left, right], DEFAULT, longer) == []


def test_a_piece_seen_through_a_hole_beside_the_jamb_leaves_the_jamb_on_the_room_wall() -> None:
    # the room wall x = 2 up to (2, 0.7), a 0.28 m hole (break_distance 0.12 < 0.28 < min_width
    # 0.42), through it 0.2 m of the corridor's side wall y = 0.9, then the break to the room's
    # wall y = 2.2 running on into the corridor: the mouth is the room wall's, from its end
    # (2, 0.7) to where y = 2.2 meets x = 2, 1.5 m on
    room, piece = wall((2.0, -3.0), (2.0, 0.7)), wall((2.2, 0.9), (2.0, 0.9))
    across = wall((5.0, 2.2), (1.0, 2.2))
    assert_mouths(find_exits([room, piece, across], DEFAULT), [((2.0, 0.7), (2.0, 2.2), EAST)])
    # mirrored in y (the piece after the break in scan order): the same mouth from below
    mirrored = [wall((1.0, -2.2), (5.0, -2.2)), wall((2.0, -0.9), (2.2, -0.9))]
    mirrored.append(wall((2.0, -0.7), (2.0, 3.0)))
    assert_mouths(find_exits(mirrored, DEFAULT), [((2.0, -0.7), (2.0, -2.2), EAST)])
    # a piece as long as an exit is wide is a wall of its own: no mouth from the room wall's
    # end (the piece and y = 2.2 side by side would be a corridor: not with min_overlap 1 m)
    longer = wall((2.42, 0.9), (2.0, 0.9))
    assert find_exits([room, longer, across], ExitParams(min_overlap=1.0)) == []
    # the hole is sqrt(0.08) = 0.283 m: with break_distance 0.29 it is no hole, and with
    # min_width 0.28 it may be an exit itself; either way the piece's end is no jamb
    for params in (ExitParams(break_distance=0.29), ExitParams(min_width=0.28)):
        assert find_exits([room, piece, across], params) == []
