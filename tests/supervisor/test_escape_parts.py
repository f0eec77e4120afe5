"""The escape's small parts (services.supervisor.escape) on hand-worked geometry: a mouth's
middle, width, tangent and frames, looking through it, the seed's slopes and cases, the tilt a
mouth allows, the entry point and the carrot, the look sectors, and the look heading."""

import math

import numpy as np
import pytest

from common.features import Line
from services.supervisor.escape import (
    EscapeParams,
    Mouth,
    bin_bearings,
    escape_target,
    look_heading,
    looked_along,
    max_tilt,
    seed_case,
    sees_through,
    slope,
)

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
