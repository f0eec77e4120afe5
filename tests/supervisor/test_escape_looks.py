"""How the escape looks (services.supervisor.escape), at the limits of its rules, on hand-worked
geometry: the beams towards a mouth, seeing through it, the hits inside it and how deep, the
verdict of a look beam by beam, a scan beam by beam, perception, the walls ahead, a corridor's
middle and a mouth blocked."""

import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from common.features import FeatureParams, Line, Segment
from common.geometry import FloatArray
from services.supervisor.escape import (
    Beams,
    ExitParams,
    Mouth,
    _inside_depths,
    _ranges_towards,
    _verdict,
    corridor_middle,
    look_into,
    look_through,
    mouth_blocked,
    perceive,
    seen_depth,
    sees_through,
    walls_ahead,
)

Fan = tuple[FloatArray, FloatArray, NDArray[np.bool_]]
NO_RETURN = 10.0  # the laser's maximum range, given to a beam that did not return


def mouth(
    near: tuple[float, float], far: tuple[float, float], normal: tuple[float, float]
) -> Mouth:
    return Mouth(np.array(near), np.array(far), np.array(normal))


def fan(ranges: list[float], angles: list[float], valid: list[bool] | None = None) -> Fan:
    """Beams by hand; without ``valid``, those at NO_RETURN did not return."""
    r = np.array(ranges, dtype=float)
    returned = r < NO_RETURN if valid is None else np.array(valid, dtype=bool)
    return r, np.array(angles, dtype=float), returned


def points_at(xs: list[float], y: float) -> FloatArray:
    return np.column_stack([np.array(xs), np.full(len(xs), y)])


# a mouth 1 m wide, 2 m ahead of the robot, facing away from it (+x)
MOUTH = mouth((2.0, -0.5), (2.0, 0.5), (1.0, 0.0))
NO_WALLS = np.zeros(0)
# the look's parameters, as the cases below work them out: beams count 0.12 m inside the jambs'
# lines, a corridor runs on 1.5 m beyond its mouth, three beams settle it, hits count inside a
# mouth up to 0.1 m beyond its jambs' lines
LOOK = ExitParams(band_margin=0.12, exit_depth=1.5, settle_beams=3, jamb_slack=0.1)
ONE = LOOK.model_copy(update={"settle_beams": 1})  # one beam settles it


def test_the_beams_towards_a_target_lie_on_its_bearing_within_the_window() -> None:
    # a target at (2, 1): bearing atan2(1, 2) = 0.464 rad; the points at (2, 1) and (4, 2) lie
    # on it (ranges sqrt(5), sqrt(20)), the one at (1, 1) is 45 degrees (0.32 rad) off
    points = np.array([[2.0, 1.0], [4.0, 2.0], [1.0, 1.0]])
    ranges = _ranges_towards(points, np.array([2.0, 1.0]), 0.01)
    np.testing.assert_allclose(ranges, [math.sqrt(5.0), math.sqrt(20.0)])
    # a point 45 degrees off a target straight ahead: exactly pi / 4 off is outside a window of
    # pi / 4, a hair inside it is within
    diagonal = np.array([[1.0, 1.0]])
    assert _ranges_towards(diagonal, np.array([1.0, 0.0]), math.pi / 4).tolist() == []
    within = _ranges_towards(diagonal, np.array([1.0, 0.0]), math.pi / 4 + 1e-9)
    np.testing.assert_allclose(within, [math.sqrt(2.0)])


def test_seeing_through_a_mouth_takes_a_range_beyond_its_middle_by_more_than_beyond() -> None:
    # the middle 2 m ahead and beyond = 0.5: a return at exactly 2.5 m is not beyond it
    assert not sees_through(np.array([[2.5, 0.0]]), MOUTH, beyond=0.5)
    assert sees_through(np.array([[2.51, 0.0]]), MOUTH, beyond=0.5)
    # a mouth off to the left, its middle at (2, 1) (bearing 0.464 rad, sqrt(5) = 2.236 m away):
    # a post at (1, 0.5) on the line of sight stands in it; the post at (1, 1) is 0.32 rad off
    left = mouth((2.0, 0.5), (2.0, 1.5), (1.0, 0.0))
    assert not sees_through(np.array([[1.0, 0.5]]), left)
    assert sees_through(np.array([[1.0, 1.0], [3.0, 1.5]]), left)


def test_a_hit_counts_inside_a_mouth_only_past_its_line() -> None:
    # straight ahead (angle 0) at 2 m: on the mouth line (depth 0), not inside; at 2.5 m: 0.5 in
    hits = _inside_depths(np.array([2.0, 2.5]), np.array([0.0, 0.0]), MOUTH, 0.1)
    assert hits.tolist() == [0.5]


def test_a_hit_exactly_slack_beyond_a_jambs_line_still_counts_inside_the_mouth() -> None:
    # the robot 1 m inside a corridor that runs along +y, its mouth behind it at y = -1 between
    # x = -0.5 and 0.5: a hit straight to the right (angle 0) at 0.75 m lies 1 m deep and 0.25 m
    # beyond the jamb's line x = 0.5 (a recess in the wall, say), exactly the slack of 0.25
    inside = mouth((-0.5, -1.0), (0.5, -1.0), (0.0, 1.0))
    angle = np.array([0.0])
    assert _inside_depths(np.array([0.75]), angle, inside, 0.25).tolist() == [1.0]
    assert _inside_depths(np.array([0.76]), angle, inside, 0.25).tolist() == []


def test_a_beam_without_a_return_hits_nothing_inside_a_mouth() -> None:
    # a mouth 0.5 m ahead: a beam straight at it that did not return counts nowhere, not even
    # 1 m along it (0.5 m inside); a hit at 0.9 m straight ahead is 0.4 m inside
    near_mouth = mouth((0.5, -0.5), (0.5, 0.5), (1.0, 0.0))
    assert look_into(*fan([NO_RETURN], [0.0]), near_mouth, LOOK)[1] == 0.0
    _, depth = look_into(*fan([NO_RETURN, 0.9], [0.0, 0.0]), near_mouth, LOOK)
    assert depth == pytest.approx(0.4)


def test_the_depth_seen_takes_the_jamb_slack_given() -> None:
    # a hit at (3, 0.55): 1 m deep, 0.05 m beyond the jamb's line y = 0.5; inside with a slack
    # of 0.06, not with none
    r, a, valid = fan([math.hypot(3.0, 0.55)], [math.atan2(0.55, 3.0)])
    none, some = (LOOK.model_copy(update={"jamb_slack": slack}) for slack in (0.0, 0.06))
    assert seen_depth(r, a, valid, MOUTH, none) == 0.0
    assert seen_depth(r, a, valid, MOUTH, some) == pytest.approx(1.0)


def test_a_mouth_whose_band_margins_meet_tells_nothing_even_from_deep_side_walls() -> None:
    # a 1 m mouth with band margins of 0.5 m: no band left between them; hits on the jambs'
    # lines (0.05 m beyond, within the slack) 2, 2.5 and 3 m deep would otherwise be an exit
    ends = np.array([[4.0, 0.55], [4.5, 0.55], [5.0, -0.55]])
    r = np.hypot(ends[:, 0], ends[:, 1])
    a = np.arctan2(ends[:, 1], ends[:, 0])
    valid = np.ones(3, dtype=bool)
    meet, apart = (LOOK.model_copy(update={"band_margin": margin}) for margin in (0.5, 0.49))
    assert look_through(r, a, valid, MOUTH, meet) == "unknown"
    assert look_through(r, a, valid, MOUTH, apart) == "exit"


def test_a_beam_along_the_mouths_line_does_not_go_out_through_it() -> None:
    # a mouth 1 m wide along the x axis, its middle at (2, 0), its normal (1e-6, ~1): the beam
    # straight ahead gains 1e-6 m of depth per metre, the limit below which a beam does not go
    # out (else it would cross the mouth line 2e-6 / 1e-6 = 2 m along, at the middle, and the
    # hit at 2.3 m, 0.3 m across, within the band of 0.38, would be a wall across it)
    normal = np.array([1e-6, math.sqrt(1.0 - 1e-12)])
    along = np.array([normal[1], -normal[0]])
    grazing = Mouth(np.array([2.0, 0.0]) - along / 2, np.array([2.0, 0.0]) + along / 2, normal)
    assert _verdict(*fan([2.3], [0.0]), grazing, ONE, NO_WALLS) == "unknown"


def test_a_slanted_beam_stopped_in_the_room_sees_nothing_of_the_mouth() -> None:
    # a mouth 6 m wide 1 m ahead (band |y| < 2.88): a beam at 60 degrees gains 0.5 m of depth per
    # metre and reaches the mouth line 2 m along, at y = 1.73. A hit 1.5 m along stops in the
    # room; one 2.5 m along, 0.25 m past the line at y = 2.17, is a wall across it
    wide = mouth((1.0, -3.0), (1.0, 3.0), (1.0, 0.0))
    assert _verdict(*fan([1.5], [math.pi / 3]), wide, ONE, NO_WALLS) == "unknown"
    assert _verdict(*fan([2.5], [math.pi / 3]), wide, ONE, NO_WALLS) == "dead_end"


def test_a_mouth_behind_the_robot_or_through_it_is_not_looked_through() -> None:
    # beams straight ahead that run on (no return), at 0 and +-0.05 rad
    angles = [-0.05, 0.0, 0.05]
    ahead = fan([NO_RETURN] * 3, angles)
    # 0.5 m ahead: crossed 0.5 m along (under 1 m), still within the band 2 m along (y = 0.1)
    assert look_through(*ahead, mouth((0.5, -0.5), (0.5, 0.5), (1.0, 0.0)), LOOK) == "exit"
    # the robot exactly on the mouth line (crossed 0 m along) and 1 m past it: nothing ahead
    assert look_through(*ahead, mouth((0.0, -0.5), (0.0, 0.5), (1.0, 0.0)), LOOK) == "unknown"
    assert look_through(*ahead, mouth((-1.0, -0.5), (-1.0, 0.5), (1.0, 0.0)), LOOK) == "unknown"


def test_a_hit_exactly_on_the_mouth_line_is_in_the_room() -> None:
    # straight ahead at 2 m: on MOUTH's line, not past it; at 2.01 m a wall across it
    assert _verdict(*fan([2.0], [0.0]), MOUTH, ONE, NO_WALLS) == "unknown"
    assert _verdict(*fan([2.01], [0.0]), MOUTH, ONE, NO_WALLS) == "dead_end"


def test_a_beam_running_out_exactly_at_the_exit_depth_sees_the_corridor_run_on() -> None:
    # a laser whose range ends at 3.5 m: straight ahead, no return, it ran 1.5 m past MOUTH
    assert look_through(*fan([3.5], [0.0], [False]), MOUTH, ONE) == "exit"
    assert look_through(*fan([3.49], [0.0], [False]), MOUTH, ONE) == "unknown"


def test_a_hit_exactly_at_the_exit_depth_is_no_wall_across() -> None:
    # two hits 3 m along at +-0.05 rad: 1 m past MOUTH, 0.15 m across, walls across it; a third
    # straight ahead at 3.5 m, exactly 1.5 m past it, runs on: two walls are not three
    beams = fan([3.0, 3.5, 3.0], [-0.05, 0.0, 0.05])
    assert look_through(*beams, MOUTH, LOOK) == "unknown"
    # a third wall at 3.4 m is
    walls = fan([3.0, 3.4, 3.0], [-0.05, 0.0, 0.05])
    assert look_through(*walls, MOUTH, LOOK) == "dead_end"


def test_beams_leaving_the_band_before_the_exit_depth_do_not_see_the_corridor_run_on() -> None:
    # at 0.15 .. 0.17 rad, no return: MOUTH's line crossed at y = 2 tan(a) = 0.30 .. 0.34,
    # within the band of 0.38; 1.5 m past it y = 3.5 tan(a) = 0.53 .. 0.60, outside
    assert look_through(*fan([NO_RETURN] * 3, [0.15, 0.16, 0.17]), MOUTH, LOOK) == "unknown"


def test_side_walls_exactly_the_exit_depth_in_on_settle_beams_beams_are_an_exit() -> None:
    # no beam crosses the mouth (none given); the hits inside it on its jambs' lines decide
    r, a, valid = fan([], [])
    assert _verdict(r, a, valid, MOUTH, LOOK, np.array([1.5, 1.5, 1.5])) == "exit"
    assert _verdict(r, a, valid, MOUTH, LOOK, np.array([1.5, 1.5, 1.49])) == "unknown"
    assert _verdict(r, a, valid, MOUTH, LOOK, np.array([2.0, 2.0, 2.0])) == "exit"
    assert _verdict(r, a, valid, MOUTH, LOOK, np.array([2.0, 2.0])) == "unknown"


def test_a_float32_scan_is_taken_in_float64() -> None:
    # ranges come off the wire as float32 (common.messages.Scan): 0.01 is 0.0099999998 there,
    # below a range_min of 0.01: no return (as scan_points says); the reach is in float64
    wire: NDArray[Any] = np.array([0.01, 1.0, 10.0], dtype=np.float32)
    assert float(wire[0]) < 0.01
    beams = Beams.of(wire, 0.0, 0.5, 0.01, 10.0)
    assert beams.valid.tolist() == [False, True, True]
    assert beams.indices.tolist() == [1, 2]
    assert beams.reach.dtype == np.float64 and beams.reach.tolist() == [10.0, 1.0, 10.0]


def test_whole_number_angles_of_a_scan_are_floats() -> None:
    beams = Beams.of(np.array([1.0, 2.0, 3.0]), 0, 1, 0.01, 10.0)
    assert beams.angles.dtype == np.float64 and beams.angles.tolist() == [0.0, 1.0, 2.0]


def wall_with_a_gap() -> tuple[FloatArray, NDArray[np.int64]]:
    """A wall at x = 2 from y = -2 to 2, every 0.1 m, with a gap 1 m wide in its middle."""
    ys = np.concatenate([np.linspace(-2.0, -0.5, 16), np.linspace(0.5, 2.0, 16)])
    return np.column_stack([np.full(32, 2.0), ys]), np.arange(32)


def test_perceive_segments_the_points_with_the_feature_parameters_given() -> None:
    points, beams = wall_with_a_gap()
    # the gap between (2, -0.5) and (2, 0.5) is a mouth 1 m wide at (2, 0)
    mouths, _ = perceive(points, beams, (0.0, 0.0, 0.0))
    assert len(mouths) == 1
    np.testing.assert_allclose(mouths[0].mid, [2.0, 0.0], atol=1e-9)
    # with segments of at least a million points there is no wall, and no mouth
    none, _ = perceive(points, beams, (0.0, 0.0, 0.0), FeatureParams(min_points=1_000_000))
    assert none == []


def wall(y0: float, y1: float) -> tuple[FloatArray, FloatArray]:
    return np.array([2.0, y0]), np.array([2.0, y1])


def test_perceive_drops_a_mouth_the_laser_does_not_see_through() -> None:
    # the two walls beside the gap by hand; a post 0.1 m inside its middle (2.1 m away, nearer
    # than 2 + 0.2): no exit there
    low = Segment(0, 15, Line(np.array([2.0, -2.0]), np.array([0.0, 1.0])), *wall(-2.0, -0.5))
    high = Segment(16, 31, Line(np.array([2.0, 0.5]), np.array([0.0, 1.0])), *wall(0.5, 2.0))
    points, beams = wall_with_a_gap()
    post = np.vstack([points[:16], [[2.1, 0.0]], points[16:]])
    mouths, _ = perceive(post, np.arange(33), (0.0, 0.0, 0.0), segments=[low, high])
    assert mouths == []
    mouths, _ = perceive(points, beams, (0.0, 0.0, 0.0), segments=[low, high])
    assert len(mouths) == 1


def test_perceive_heads_for_the_far_points_from_the_70th_percentile_on() -> None:
    # points at 1 .. 11 m along the robot's y axis: the 70th percentile of 1 .. 11 is 8 (7 of
    # the 10 steps), so 8, 9, 10, 11 are far, their mean (0, 9.5); turned by pi / 2, (-9.5, 0),
    # and moved to (1, 2)
    points = np.column_stack([np.zeros(11), np.arange(1.0, 12.0)])
    _, centroid = perceive(points, np.arange(11), (1.0, 2.0, math.pi / 2), segments=[])
    assert centroid is not None
    np.testing.assert_allclose(centroid, [-8.5, 2.0], atol=1e-12)


def test_a_wall_starting_exactly_beside_the_robot_and_running_behind_is_not_ahead() -> None:
    start, end = np.array([0.0, 1.0]), np.array([-2.0, 1.0])
    beside = Segment(0, 1, Line(start, np.array([-1.0, 0.0])), start, end)
    assert not walls_ahead([beside])


# 1.5 m inside a corridor behind a mouth 1 m wide: the mouth's middle 1.5 m behind the robot;
# counted are points from 0.2 m behind the robot (x > -0.2) to 1 m ahead (x < 1.0)
DEEP_IN = mouth((-1.5, -0.5), (-1.5, 0.5), (1.0, 0.0))
BESIDE = [-0.1, 0.3, 0.7]
WINDOW = {"behind": 0.2, "ahead": 1.0, "reach": 1.5}  # the defaults, where a case needs them


def corridor(left: float, right: float) -> FloatArray:
    return np.vstack([points_at(BESIDE, left), points_at(BESIDE, right)])


def test_the_corridors_middle_from_exactly_three_points_on_each_side() -> None:
    walls = np.vstack([points_at(BESIDE, 0.45), points_at(BESIDE, -0.55)])
    assert corridor_middle(walls, DEEP_IN, **WINDOW) == pytest.approx(-0.05)
    # two on a side are not enough
    assert corridor_middle(walls[:5], DEEP_IN, **WINDOW) is None
    assert corridor_middle(walls[1:], DEEP_IN, **WINDOW) is None


def test_the_corridors_middle_leaves_out_walls_behind_and_ahead_of_the_window() -> None:
    left = points_at(BESIDE, 0.45)
    # by default 0.2 m behind to 1 m ahead: the right wall seen only 0.3 .. 0.5 m behind the
    # robot, or 1.1 .. 1.5 m ahead of it, is not seen beside it
    behind = np.vstack([left, points_at([-0.5, -0.4, -0.3], -0.55)])
    assert corridor_middle(behind, DEEP_IN) is None
    ahead = np.vstack([left, points_at([1.1, 1.3, 1.5], -0.55)])
    assert corridor_middle(ahead, DEEP_IN) is None
    # just beside the robot (within 0.2 m either way) it counts
    beside = np.vstack([left, points_at([-0.1, 0.0, 0.1], -0.55)])
    assert corridor_middle(beside, DEEP_IN) == pytest.approx(-0.05)


def test_the_corridors_middle_leaves_out_points_exactly_at_the_windows_ends() -> None:
    left = points_at(BESIDE, 0.45)
    # behind 0.25 and ahead 1.0: points at exactly x = -0.25 and x = 1.0 do not count
    right = points_at([-0.25, 0.0, 0.5, 1.0], -0.55)
    walls = np.vstack([left, right])
    assert corridor_middle(walls, DEEP_IN, behind=0.25, ahead=1.0) is None
    inner = np.vstack([left, points_at([-0.24, 0.0, 0.5], -0.55)])
    assert corridor_middle(inner, DEEP_IN, behind=0.25, ahead=1.0) == pytest.approx(-0.05)


def test_a_point_straight_ahead_in_the_corridor_is_on_neither_side() -> None:
    walls = np.vstack([points_at(BESIDE, 0.45), points_at(BESIDE, -0.55), [[0.5, 0.0]]])
    assert corridor_middle(walls, DEEP_IN, **WINDOW) == pytest.approx(-0.05)


def test_a_wall_exactly_reach_away_is_not_beside_the_robot() -> None:
    # reach 1.0: a wall at y = 1.0 or y = -1.0 is out; at 0.99 it is in, the middle halfway
    # between it and the other wall: (0.99 - 0.55) / 2 = 0.22, (0.45 - 0.99) / 2 = -0.27
    assert corridor_middle(corridor(1.0, -0.55), DEEP_IN, reach=1.0) is None
    assert corridor_middle(corridor(0.45, -1.0), DEEP_IN, reach=1.0) is None
    assert corridor_middle(corridor(0.99, -0.55), DEEP_IN, reach=1.0) == pytest.approx(0.22)
    assert corridor_middle(corridor(0.45, -0.99), DEEP_IN, reach=1.0) == pytest.approx(-0.27)


def test_the_corridors_middle_from_a_mouth_estimate_off_to_the_side() -> None:
    # the mouth estimated 0.25 m off: its middle at y = -0.45 while the walls are at y = 0.3 and
    # y = -0.7 (middle y = -0.2). Across the mouth from its middle the robot is at +0.45, the
    # walls at +0.75 and -0.25, both on their own side of it: the middle at +0.25
    off = mouth((-1.5, -0.95), (-1.5, 0.05), (1.0, 0.0))
    assert corridor_middle(corridor(0.3, -0.7), off, **WINDOW) == pytest.approx(0.25)


def test_a_mouth_further_than_within_is_never_blocked() -> None:
    # by default within 4 m: a mouth 4.5 m ahead with a point on the way is not blocked
    far = mouth((4.5, -0.5), (4.5, 0.5), (1.0, 0.0))
    assert not mouth_blocked(np.array([[1.0, 0.0]]), far)
    assert mouth_blocked(np.array([[1.0, 0.0]]), far, within=4.5)


def test_a_mouth_off_to_the_side_is_blocked_by_a_point_on_its_bearing() -> None:
    # a mouth at 45 degrees, its middle at (1.5, 1.5), across the line of sight and facing away
    # from the robot: a point at (0.75, 0.75) on the way blocks it
    root2 = math.sqrt(2.0)
    across, away = np.array([1.0, -1.0]) / root2, np.array([1.0, 1.0]) / root2
    diagonal = Mouth(np.array([1.5, 1.5]) - across / 2, np.array([1.5, 1.5]) + across / 2, away)
    assert mouth_blocked(np.array([[0.75, 0.75]]), diagonal)
    # behind to the left, its middle at (-1, 1): 3 pi / 4 = 2.36 rad off the heading, more than
    # 1.9: out of view, never blocked
    behind = Mouth(np.array([-1.0, 1.0]) - away / 2, np.array([-1.0, 1.0]) + away / 2, -across)
    assert not mouth_blocked(np.array([[-0.5, 0.5]]), behind)


def test_a_point_exactly_0_15_m_before_the_mouths_middle_does_not_block_it() -> None:
    assert not mouth_blocked(np.array([[2.0 - 0.15, 0.0]]), MOUTH)
    assert mouth_blocked(np.array([[2.0 - 0.16, 0.0]]), MOUTH)


def test_a_mouth_seen_obliquely_is_blocked_only_between_its_jambs_lines() -> None:
    # jambs at (2, 0) and (2, 1), the middle at (2, 0.5); on the line of sight to it, k of the
    # way, a point lies (k - 1) * 0.5 across the mouth from the middle
    oblique = mouth((2.0, 0.0), (2.0, 1.0), (1.0, 0.0))
    band, wide_margin = LOOK, LOOK.model_copy(update={"band_margin": 0.25})
    # half way, 0.25 across: inside the band (0.5 - 0.12 = 0.38), not inside one of 0.5 - 0.25
    assert mouth_blocked(np.array([[1.0, 0.25]]), oblique, params=band)
    assert not mouth_blocked(np.array([[1.0, 0.25]]), oblique, params=wide_margin)
    # a fifth of the way, 0.4 across: beyond the band (0.1 m from the jamb's line y = 0)
    assert not mouth_blocked(np.array([[0.4, 0.1]]), oblique, params=band)


def test_a_wall_across_a_mouth_seen_far_off_its_axis_does_not_settle_it() -> None:
    # a mouth 1 m wide at x = 0.5 facing +x, its middle at (0.5, 2): from the robot, 76 degrees
    # off its axis (cos = 0.5 / sqrt(4.25) = 0.243). One beam crosses the mouth line at its
    # middle and hits (0.55, 2.2), 0.05 m past the line, 0.2 m across (within the band of
    # 0.38): a wall across it, but seen beyond dead_end_view (1.2 rad, cos 0.362) of its axis
    side = mouth((0.5, 2.5), (0.5, 1.5), (1.0, 0.0))
    hit = fan([math.hypot(0.55, 2.2)], [math.atan2(2.2, 0.55)])
    assert _verdict(*hit, side, ONE, NO_WALLS) == "unknown"
    wider = ONE.model_copy(update={"dead_end_view": 1.4})  # 80 degrees: within it
    assert _verdict(*hit, side, wider, NO_WALLS) == "dead_end"
