"""Where the escape looks round (services.supervisor.escape): the look heading's tie-breaks
and kept sweep, the look on the way to a goal, the look while standing, and what a dropped
mouth clears, on sectors set by hand."""

import math

import numpy as np
import pytest

from services.supervisor.escape import (
    EscapeFSM,
    EscapeParams,
    Mouth,
    Target,
    bin_bearings,
    look_heading,
)

STEP_PI = math.pi / 32  # the step between the 65 headings tried with a reach of pi


def unseen_only(bins: int, *sectors: int) -> np.ndarray:
    """Sectors all seen but ``sectors`` (indices into ``bin_bearings(bins)``)."""
    seen = np.ones(bins, dtype=bool)
    seen[list(sectors)] = False
    return seen


def test_a_tie_between_two_headings_as_near_goes_to_the_right_one() -> None:
    # unseen: the two sectors at +-7 pi / 8 (+-2.749 rad). A heading h > 0 shows the one at
    # +2.749 within 2.5 rad when h >= 0.249, and the one at -2.749 round the back when
    # 2 pi - 2.749 - h <= 2.5, h >= 1.034: both from step 11 (11 pi / 32 = 1.080; step 10
    # is 0.982), and on the right side as well, -11 pi / 32. The right one comes first
    seen = unseen_only(8, 0, 7)
    assert look_heading(0.0, seen, math.pi, 2.5) == pytest.approx(-11 * STEP_PI)


def test_a_single_unseen_sector_is_looked_for_and_a_look_that_shows_nothing_is_not_kept() -> None:
    seen = unseen_only(8, 7)  # only 7 pi / 8 (2.749 rad) unseen
    # from the travel 0: on the left, 2.749 - h <= 1.0 from h = 1.749, step 18 (1.767); on
    # the right round the back, 2 pi - 2.749 + h... from step 26 only: the left one
    assert look_heading(0.0, seen, math.pi, 1.0) == pytest.approx(18 * STEP_PI)
    # the current look 0.0 is in reach but shows nothing: chosen afresh
    assert look_heading(0.0, seen, math.pi, 1.0, current=0.0) == pytest.approx(18 * STEP_PI)


def test_the_current_look_is_kept_while_in_reach_of_the_travel() -> None:
    seen = unseen_only(8, 7)
    # the look 0.5 shows 2.749 (2.249 off, within 2.5) and is 0.5 from the travel 1.0,
    # within the reach 1.0: kept; the travel itself would show it too
    assert look_heading(1.0, seen, 1.0, 2.5, current=0.5) == 0.5
    # 0.5 from a travel of -1.0 is 1.5 off: kept within a reach of 2.0, not of 1.3
    assert look_heading(-1.0, seen, 2.0, 2.5, current=0.5) == 0.5
    # chosen afresh: the travel -1.0 sees 2.749 round the back 2 pi - 3.749 = 2.534 off, just
    # beyond 2.5; the first step to the right (2.6 / 64 = 0.041) brings it within 2.5
    assert look_heading(-1.0, seen, 1.3, 2.5, current=0.5) == pytest.approx(-1.0 - 2.6 / 64)


def test_a_sector_exactly_at_the_edge_of_the_field_counts_as_shown() -> None:
    # with a field of view of 0, only a heading exactly on a sector's bearing shows it: the
    # travel itself, the middle of the 65 offsets (exactly 0)
    bearing = float(bin_bearings(8)[2])
    assert look_heading(bearing, unseen_only(8, 2), 0.5, 0.0) == bearing


def standing(**params: object) -> EscapeFSM:
    """Exploring with 8 look sectors and a field of 1.0 rad (1.3 less the 0.3 margin)."""
    fsm = EscapeFSM(
        EscapeParams.model_validate(
            {"look_bins": 8, "field_of_view": 1.3, "look_margin": 0.3, **params}
        )
    )
    fsm.state = "EXPLORING"
    fsm.seen = np.ones(8, dtype=bool)
    return fsm


def test_standing_the_robot_looks_round_nearest_the_way_to_the_far_part() -> None:
    fsm = standing()
    fsm.seen = unseen_only(8, 2)  # only -3 pi / 8 (-1.178 rad) unseen
    # the far part is behind the robot (travel pi); any heading is in reach (pi off the
    # travel), steps of pi / 32, the right one (negative) first of two as near. A heading h
    # shows -1.178 within 1.0 for h in [-2.178, -0.178]: pi - x never is; pi + x wraps to
    # -pi + x, in range from x = 0.964, the 10th step (0.982; the 9th is 0.884)
    target = fsm._explore(0.0, (1.0, 2.0, 0.0), np.array([-2.0, 2.0]))
    expected = -math.pi + 10 * STEP_PI
    assert (target.x, target.y) == (1.0, 2.0) and target.a == pytest.approx(expected)
    assert fsm.look == target.a and fsm.explore is None
    # once everything is seen, it sets off for the far part
    fsm.seen[:] = True
    target = fsm._explore(0.5, (1.0, 2.0, expected), np.array([-2.0, 2.0]))
    assert (target.x, target.y) == (-2.0, 2.0) and target.a == pytest.approx(math.pi)


def test_exploring_turns_on_the_spot_with_the_far_part_within_0_3_m() -> None:
    fsm = standing(scan_turn=1.0)
    # exactly 0.3 m away is far enough to head for
    assert fsm._explore(0.0, (0.0, 0.0, 0.5), np.array([0.3, 0.0])) == Target(0.3, 0.0, 0.0)
    fsm = standing(scan_turn=1.0)
    target = fsm._explore(0.0, (1.0, 2.0, 0.5), np.array([1.0, 2.29]))
    assert (target.x, target.y) == (1.0, 2.0) and target.a == pytest.approx(1.5)


def test_on_the_way_the_look_is_off_the_travel_to_the_goal_within_its_reach() -> None:
    fsm = standing(look_reach=1.8)
    fsm.seen = unseen_only(8, 7)  # only 2.749 rad unseen
    position, goal = np.array([1.0, 2.0]), np.array([1.0, 5.0])  # travel pi / 2
    # 2.749 - h <= 1.0 from h = 1.749, 0.178 off the travel: steps of 3.6 / 64, the 4th
    look = fsm._look(position, goal)
    assert look == pytest.approx(math.pi / 2 + 4 * 3.6 / 64) and fsm.look == look
    # a sweep under way that still shows the sector is kept
    fsm.look = math.pi / 2 + 1.0
    assert fsm._look(position, goal) == math.pi / 2 + 1.0
    # a reach of 0.1 given: the sweep is out of reach, and nothing within it shows 2.749
    assert fsm._look(position, goal, 0.1) is None
    # without looking around, nothing
    blind = standing(look_around=False)
    blind.seen = unseen_only(8, 7)
    assert blind._look(position, goal) is None


def test_a_dropped_mouth_clears_what_was_seen_and_ends_its_sweep() -> None:
    fsm = standing()
    fsm._choose(2.0, Mouth(np.array([2.0, -0.5]), np.array([2.0, 0.5]), np.array([1.0, 0.0])))
    fsm.look = 1.0  # a sweep under way on the way to the mouth
    fsm._drop(3.0, "a wall stands in the mouth", dead=False)
    assert not fsm.seen.any() and fsm.state == "EXPLORING" and fsm.mouth is None
    assert fsm.look is None
