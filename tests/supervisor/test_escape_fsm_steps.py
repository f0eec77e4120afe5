"""The escape's state machine step by step (services.supervisor.escape.EscapeFSM) and the
entry point / carrot (``escape_target``) on their limits, with hand-built mouths: which mouth
is taken, kept, swapped or dropped, when the robot is out, what each scan's target is, and the
stamps the steps are recorded at."""

import math
from dataclasses import replace

import numpy as np
import pytest

from common.geometry import footprint_extent
from services.supervisor.escape import (
    EscapeFSM,
    EscapeParams,
    Mouth,
    State,
    Target,
    Verdict,
    escape_target,
    turning_extent,
)

# a mouth 1 m wide, 2 m ahead of the origin, facing away from it (+x): jambs at y = -0.5, 0.5
MOUTH = Mouth(np.array([2.0, -0.5]), np.array([2.0, 0.5]), np.array([1.0, 0.0]))
# the same, its middle at the origin (depths are then simply x)
AT_ORIGIN = Mouth(np.array([0.0, -0.5]), np.array([0.0, 0.5]), np.array([1.0, 0.0]))
# a mouth 0.5 m wide at x = 2: too narrow to turn in (half width 0.25 < 0.2236 + 0.1)
NARROW = Mouth(np.array([2.0, -0.25]), np.array([2.0, 0.25]), np.array([1.0, 0.0]))


def mouth_at(
    x: float,
    y: float,
    normal: tuple[float, float],
    width: float = 1.0,
    verdict: Verdict = "unknown",
    depth: float = 0.0,
) -> Mouth:
    """A mouth ``width`` wide with its middle at (x, y), facing along ``normal``."""
    n = np.array(normal, dtype=float)
    t = np.array([-n[1], n[0]])
    mid = np.array([x, y])
    return Mouth(mid - t * width / 2, mid + t * width / 2, n, verdict, depth)


def fsm_with(**params: object) -> EscapeFSM:
    fsm = EscapeFSM(EscapeParams.model_validate(params))
    fsm.seen = np.ones(fsm.params.look_bins, dtype=bool)  # all looked at: no look headings
    return fsm


def state(fsm: EscapeFSM) -> State:
    """The machine's state, read afresh (not narrowed by an earlier assert)."""
    return fsm.state


def executing(mouth: Mouth = MOUTH, **params: object) -> EscapeFSM:
    fsm = fsm_with(**params)
    fsm._choose(0.0, mouth)
    assert fsm.state == "EXECUTING"
    return fsm


# --- escape_target on its limits ------------------------------------------------------------


def test_a_narrow_mouth_leaves_the_slack_its_width_allows() -> None:
    # passed facing it (sideways_below 0)
    params = EscapeParams(line_up=0.05, min_gap=0.02, side_margin=0.3, sideways_below=0.0)
    # 0.5 m wide: 0.25 - 0.20 (footprint half width) - 0.02 = 0.03 m of slack, less than
    # line_up; no lateral allowance (0.25 - 0.3 < 0)
    _, _, entering = escape_target((1.0, 0.02, 0.0), NARROW, False, params)
    assert entering
    _, _, entering = escape_target((1.0, 0.035, 0.0), NARROW, False, params)
    assert not entering


def test_entering_triples_the_lateral_slack() -> None:
    params = EscapeParams(line_up=0.05, side_margin=0.3, approach=0.35, lookahead=1.0)
    # 1 m wide: 0.2 m allowed off the middle, slack 0.05 (0.15 once entering): 0.35 m
    target, _, entering = escape_target((1.0, 0.3, 0.0), MOUTH, True, params)
    assert entering
    # the carrot: 1 m ahead of max(-1, -0.35), on the centre line
    np.testing.assert_allclose(target, [2.65, 0.0])
    target, _, entering = escape_target((1.0, 0.375, 0.0), MOUTH, True, params)
    assert not entering
    np.testing.assert_allclose(target, [1.65, 0.2])  # the entry point, lateral clipped to 0.2
    # not entering yet, 0.3 m off is beyond 0.2 + 0.05
    _, _, entering = escape_target((1.0, 0.3, 0.0), MOUTH, False, params)
    assert not entering


def test_a_heading_error_exactly_the_narrow_tilt_is_still_aligned() -> None:
    params = EscapeParams(narrow_tilt=0.3, approach=0.35, lookahead=1.0, sideways_below=0.0)
    target, facing, entering = escape_target((1.0, 0.0, 0.3), NARROW, False, params)
    assert entering and facing == 0.0
    np.testing.assert_allclose(target, [2.65, 0.0])
    target, _, entering = escape_target((1.0, 0.0, 0.31), NARROW, False, params)
    assert not entering
    np.testing.assert_allclose(target, [1.65, 0.0])
    # the other way round too
    _, _, entering = escape_target((1.0, 0.0, -0.3), NARROW, False, params)
    assert entering


def test_the_most_extent_across_on_the_turn_to_the_pass_heading() -> None:
    # facing the corridor (0.2 across, 0.1 along): from 0.3 rad the extent only shrinks; from
    # the diagonal or a quarter turn it passes the half diagonal on the way, at atan(1/2)
    assert turning_extent(0.3, 0.2, 0.1) == pytest.approx(footprint_extent(0.3, 0.2, 0.1))
    assert turning_extent(math.pi / 4, 0.2, 0.1) == pytest.approx(math.sqrt(0.05))
    assert turning_extent(math.pi / 2, 0.2, 0.1) == pytest.approx(math.sqrt(0.05))
    # half round is the same footprint: from pi - 0.3 as from 0.3, and the same either way
    assert turning_extent(math.pi - 0.3, 0.2, 0.1) == pytest.approx(footprint_extent(0.3, 0.2, 0.1))
    assert turning_extent(-0.3, 0.2, 0.1) == pytest.approx(footprint_extent(0.3, 0.2, 0.1))
    # sideways (0.1 across, 0.2 along): it grows up to atan(2) = 1.107 rad
    assert turning_extent(1.0, 0.1, 0.2) == pytest.approx(footprint_extent(1.0, 0.1, 0.2))
    assert turning_extent(1.3, 0.1, 0.2) == pytest.approx(math.sqrt(0.05))


def test_a_robot_on_its_diagonal_goes_in_when_the_footprint_clears_the_jambs_so() -> None:
    # a 0.6 m mouth passed facing it: too narrow to turn in (0.3 < 0.2236 + 0.1), and 45
    # degrees is beyond narrow_tilt; but on the turn from its diagonal to the corridor the
    # footprint's half extent across is at most the half diagonal, 0.2236 m, which leaves
    # 0.0764 m a side when centred
    params = EscapeParams(narrow_tilt=0.3, sideways_below=0.0, line_up=0.05, min_gap=0.02)
    wide = mouth_at(2.0, 0.0, (1.0, 0.0), width=0.6)
    pose = (1.0, 0.0, math.pi / 4)
    for clear, goes_in in ((0.076, True), (0.077, False)):
        p = params.model_copy(update={"tilt_clear": clear})
        assert escape_target(pose, wide, False, p)[2] is goes_in
    # 0.02 m off the middle (within the slack) leaves 0.0564 m on the nearer side
    for clear, goes_in in ((0.056, True), (0.057, False)):
        p = params.model_copy(update={"tilt_clear": clear})
        assert escape_target((1.0, 0.02, math.pi / 4), wide, False, p)[2] is goes_in
    # the 0.5 m NARROW mouth leaves 0.0264 m: not at the default 0.06, the robot turns first
    assert not escape_target(pose, NARROW, False, params)[2]
    assert escape_target(pose, NARROW, False, params.model_copy(update={"tilt_clear": 0.02}))[2]


def test_exactly_in_mouth_deep_is_not_yet_in_the_corridor() -> None:
    params = EscapeParams(
        in_mouth=0.125, narrow_tilt=0.3, approach=0.35, lookahead=1.0, sideways_below=0.0
    )
    # turned 0.6 rad off a narrow mouth it passes facing: not aligned (its half extent across,
    # 0.2 cos 0.6 + 0.1 sin 0.6 = 0.2215 m, leaves 0.0285 m a side, less than tilt_clear), so
    # only the depth can make it enter
    target, _, entering = escape_target((2.125, 0.0, 0.6), NARROW, False, params)
    assert not entering
    np.testing.assert_allclose(target, [1.65, 0.0])
    target, _, entering = escape_target((2.135, 0.0, 0.6), NARROW, False, params)
    assert entering
    np.testing.assert_allclose(target, [3.135, 0.0])  # 1 m ahead of the robot's depth


def test_a_lateral_offset_exactly_the_allowance_plus_slack_lines_up() -> None:
    params = EscapeParams(side_margin=0.25, line_up=0.125, approach=0.35, lookahead=1.0)
    # allowed 0.5 - 0.25 = 0.25 off the middle, and 0.125 slack: 0.375 exactly
    _, _, entering = escape_target((1.0, 0.375, 0.0), MOUTH, False, params)
    assert entering
    _, _, entering = escape_target((1.0, -0.375, 0.0), MOUTH, False, params)
    assert entering
    _, _, entering = escape_target((1.0, 0.385, 0.0), MOUTH, False, params)
    assert not entering


def test_the_entry_point_is_clipped_on_both_sides_of_the_middle() -> None:
    params = EscapeParams(side_margin=0.3, approach=0.35)
    # 3 m to the right of the middle: clipped to -0.2 (0.5 - 0.3), 0.35 m before the mouth
    target, facing, entering = escape_target((0.0, -3.0, 0.0), MOUTH, False, params)
    np.testing.assert_allclose(target, [1.65, -0.2])
    assert facing == 0.0 and not entering
    # and to the left, 3 m off: +0.2
    target, _, _ = escape_target((0.0, 3.0, 0.0), MOUTH, False, params)
    np.testing.assert_allclose(target, [1.65, 0.2])


# --- the chosen mouth: choosing, checking, swapping, refining -----------------------------------


def test_choosing_a_mouth_starts_afresh_and_records_the_stamp_once() -> None:
    fsm = fsm_with()
    fsm.state = "EXPLORING"
    fsm._choose(1.5, MOUTH)
    assert fsm.transitions == [(1.5, "EXPLORING", "EXECUTING")]
    assert fsm._progress == (1.5, math.inf)
    # choosing another while executing: no new transition, and not entering it yet
    fsm.entering, fsm.blocked_scans, fsm.dead_end_scans = True, 3, 1
    other = mouth_at(0.0, 3.0, (0.0, 1.0))
    fsm._choose(2.5, other)
    assert fsm.mouth is other and fsm.transitions == [(1.5, "EXPLORING", "EXECUTING")]
    assert (fsm.entering, fsm.blocked_scans, fsm.dead_end_scans) == (False, 0, 0)
    assert fsm._progress == (2.5, math.inf)


def test_a_mouth_already_settled_is_kept_as_it_is_by_another_exit_look() -> None:
    settled = replace(MOUTH, verdict="exit")
    fsm = executing(settled, stall_s=100.0)
    fsm._check(1.0, np.array([0.0, 0.0]), "exit", False)
    assert fsm.mouth is settled


def test_a_dead_end_rules_out_a_mouth_only_less_than_same_width_wider() -> None:
    fsm = fsm_with(same_width=0.25, same_mouth=0.5)
    fsm.dead_ends = [MOUTH]
    # 1.25 m wide against 1 m: exactly same_width wider, not the same dead end
    assert not fsm._dead(mouth_at(2.0, 0.0, (1.0, 0.0), width=1.25))
    assert fsm._dead(mouth_at(2.0, 0.0, (1.0, 0.0), width=1.24))
    assert fsm._dead(mouth_at(2.0, 0.0, (1.0, 0.0), width=0.76))


def test_a_refinement_must_be_less_than_same_width_off_and_less_than_same_normal_turned() -> None:
    fsm = fsm_with(same_width=0.25, same_mouth=0.5, same_normal=math.acos(0.8))
    assert not fsm._refines(mouth_at(2.0, 0.0, (1.0, 0.0), width=1.25), MOUTH)
    assert fsm._refines(mouth_at(2.0, 0.0, (1.0, 0.0), width=1.24), MOUTH)
    # a normal (0.8, 0.6) against (1, 0): turned acos(0.8), exactly same_normal
    exactly = Mouth(MOUTH.near, MOUTH.far, np.array([0.8, 0.6]))
    assert not fsm._refines(exactly, MOUTH)
    wider_cone = fsm_with(same_normal=math.acos(0.8) + 0.01)
    assert wider_cone._refines(exactly, MOUTH)


def test_a_mouth_facing_the_other_way_is_no_refinement_even_when_rounding_overshoots() -> None:
    fsm = fsm_with()
    # (1, 5) / sqrt(26) against its reverse: the dot product rounds to just beyond -1, outside
    # acos's domain; the mouth is turned by pi
    n = np.array([1.0, 5.0]) / np.linalg.norm([1.0, 5.0])
    assert float(n @ -n) < -1.0
    old = Mouth(MOUTH.near, MOUTH.far, n)
    new = Mouth(MOUTH.near, MOUTH.far, -n)
    assert not fsm._refines(new, old)


def test_a_mouth_elsewhere_that_ranks_the_same_does_not_replace_the_chosen_one() -> None:
    fsm = executing()
    # unknown and no deeper than a pocket, like the chosen one: no swap
    fsm._prefer(1.0, [mouth_at(0.0, 3.0, (0.0, 1.0))])
    assert fsm.mouth is not None and fsm.changes == []
    np.testing.assert_array_equal(fsm.mouth.mid, MOUTH.mid)
    # a refined estimate of the chosen one seen to run on is not a swap either (it settles it
    # later, through the refinement)
    fsm._prefer(1.1, [replace(MOUTH, verdict="exit")])
    assert fsm.changes == [] and fsm.mouth.verdict == "unknown"


def test_a_swap_for_a_better_mouth_times_progress_from_the_swap() -> None:
    fsm = executing()
    exit_ = mouth_at(0.0, 3.0, (0.0, 1.0), verdict="exit")
    fsm._prefer(2.0, [exit_])
    assert fsm.mouth is exit_ and fsm._progress == (2.0, math.inf)
    assert fsm.transitions == [(0.0, "INITIALIZING", "EXECUTING")]


def test_refining_stops_exactly_at_update_until() -> None:
    better = mouth_at(0.1, 0.05, (1.0, 0.0))
    fsm = executing(AT_ORIGIN, update_until=-0.625)
    fsm._refine_mouth(np.array([-0.625, 0.0]), [better], None)  # exactly -0.625 deep: kept
    assert fsm.mouth is AT_ORIGIN
    fsm._refine_mouth(np.array([-0.635, 0.0]), [better], None)
    assert fsm.mouth is better


# --- when the robot is out ----------------------------------------------------------------------


def test_out_by_depth_at_exactly_deep_less_0_3_past_the_mouth() -> None:
    fsm = executing(AT_ORIGIN, deep=4.3)
    final = np.array([4.3, 0.0])
    assert fsm._reached(np.array([4.0, 0.0]), final, True)  # 4.3 - 0.3 = 4.0 deep
    assert fsm._reached(np.array([4.0, 3.0]), final, True)  # only the depth counts
    assert not fsm._reached(np.array([3.99, 0.0]), final, True)
    assert not fsm._reached(np.array([3.5, 0.0]), final, True)


def test_out_the_seeds_way_strictly_within_reached_radius_of_the_final_target() -> None:
    fsm = executing(MOUTH, reached="no_walls", reached_radius=0.25)
    final = np.array([6.0, 0.0])
    assert not fsm._reached(np.array([5.75, 0.0]), final, False)  # exactly 0.25 m off
    assert fsm._reached(np.array([5.76, 0.0]), final, False)
    assert not fsm._reached(np.array([5.76, 0.0]), final, True)  # a wall still ahead


def test_the_seeds_way_out_is_at_deep_past_the_mouth_with_no_wall_ahead() -> None:
    fsm = executing(MOUTH, reached="no_walls", reached_radius=0.3, deep=4.0)
    # the final target is 4 m past the mouth's middle, (6, 0); a wall is assumed ahead
    # unless the scan says otherwise
    fsm.update(1.0, (5.9, 0.0, 0.0), [], None)
    assert fsm.state == "EXECUTING"
    fsm.update(1.1, (5.9, 0.0, 0.0), [], None, walls=True)
    assert fsm.state == "EXECUTING"
    # 0.25 m past the mouth (where a wrong final target would be): not out
    fsm.update(1.2, (2.25, 0.0, 0.0), [], None, walls=False)
    assert fsm.state == "EXECUTING"
    fsm.update(1.3, (5.9, 0.0, 0.0), [], None, walls=False)
    assert state(fsm) == "REACHED"
    assert fsm.transitions[-1] == (1.3, "EXECUTING", "REACHED")


def test_once_out_the_robot_stands_whatever_the_scans_show() -> None:
    fsm = executing(MOUTH, deep=4.0)
    fsm.update(1.0, (6.0, 0.0, 0.0), [], None)
    assert fsm.state == "REACHED" and fsm.transitions[-1] == (1.0, "EXECUTING", "REACHED")
    transitions = list(fsm.transitions)
    elsewhere = mouth_at(0.0, 3.0, (0.0, 1.0), verdict="exit", depth=2.0)
    for k in range(6):  # more than blocked_scans (5) scans calling the mouth closed
        target = fsm.update(2.0 + k, (6.0, 0.0, 0.0), [elsewhere], None, blocked=True)
        assert target == Target(6.0, 0.0, 0.0)
    assert fsm.state == "REACHED" and fsm.transitions == transitions
    assert fsm.mouth is not None and fsm.changes == []
    np.testing.assert_array_equal(fsm.mouth.mid, MOUTH.mid)


# --- update: what it hands on -------------------------------------------------------------------


def test_an_update_without_blocked_leaves_the_mouth_open() -> None:
    fsm = executing(MOUTH, blocked_scans=5)
    for k in range(6):
        fsm.update(0.1 * (k + 1), (0.0, 0.0, 0.0), [MOUTH], None)
    assert fsm.state == "EXECUTING" and fsm.mouth is not None and fsm.blocked_scans == 0


def test_an_update_hands_the_look_through_the_chosen_mouth_on() -> None:
    fsm = executing(MOUTH)
    fsm.update(0.1, (0.0, 0.0, 0.0), [MOUTH], None, verdict="exit")
    assert fsm.mouth is not None and fsm.mouth.verdict == "exit"
    fsm = executing(MOUTH, dead_end_scans=2)
    fsm.update(0.1, (0.0, 0.0, 0.0), [], None, verdict="dead_end")
    fsm.update(0.2, (0.0, 0.0, 0.0), [], None, verdict="dead_end")
    assert fsm.mouth is None and fsm.dead_ends == [MOUTH]


def test_an_update_inside_the_corridor_recentres_the_mouth_on_its_middle() -> None:
    fsm = executing(MOUTH, in_mouth=0.1)
    # 0.3 m in: the middle seen 0.1 m along the tangent (+y)
    fsm.update(0.1, (2.3, 0.0, 0.0), [], None, middle=0.1)
    assert fsm.mouth is not None
    np.testing.assert_allclose(fsm.mouth.mid, [2.0, 0.1])


def test_an_update_while_exploring_heads_for_the_centroid() -> None:
    fsm = fsm_with()
    fsm.state = "EXPLORING"
    target = fsm.update(0.0, (0.0, 0.0, 0.0), [], np.array([3.0, 4.0]))
    assert (target.x, target.y) == (3.0, 4.0)


def test_the_stamps_of_each_step_are_recorded() -> None:
    fsm = fsm_with(scan_turn=0.5)
    fsm.update(1.0, (0.0, 0.0, 0.0), [], None)
    fsm.update(2.0, (0.0, 0.0, 0.5), [], None)  # 0.5 rad turned: the turn is done
    assert fsm.transitions == [(2.0, "INITIALIZING", "EXPLORING")]
    fsm.update(3.0, (0.0, 0.0, 0.0), [MOUTH], None)
    assert fsm.transitions[-1] == (3.0, "EXPLORING", "EXECUTING")
    assert fsm.mouth is MOUTH and fsm._progress[0] == 3.0
    exit_ = mouth_at(0.0, 3.0, (0.0, 1.0), verdict="exit")
    fsm.update(4.0, (0.0, 0.0, 0.0), [MOUTH, exit_], None)
    assert fsm.mouth is not None and fsm.mouth.verdict == "exit"
    np.testing.assert_array_equal(fsm.mouth.mid, exit_.mid)
    assert fsm.changes == [(4.0, "a corridor that runs on, seen elsewhere")]
    assert fsm.transitions[-1] == (3.0, "EXPLORING", "EXECUTING")


def test_a_mouth_seen_to_run_on_is_not_swapped_for_another() -> None:
    fsm = executing(replace(MOUTH, verdict="exit"))
    deeper = mouth_at(0.0, 3.0, (0.0, 1.0), verdict="exit", depth=2.0)
    fsm.update(1.0, (0.0, 0.0, 0.0), [deeper], None)
    assert fsm.mouth is not None and fsm.changes == []
    np.testing.assert_array_equal(fsm.mouth.mid, MOUTH.mid)


# --- the target on the way through the mouth ----------------------------------------------------


def test_an_exit_is_approached_from_approach_an_unsettled_mouth_from_view_from() -> None:
    fsm = executing(replace(MOUTH, verdict="exit"), approach=0.35, view_from=1.2)
    # 3 m to the left: the entry point clipped to 0.2 m off the middle, facing +x
    target = fsm._through_mouth((0.0, 3.0, 0.0), np.array([0.0, 3.0]))
    np.testing.assert_allclose([target.x, target.y], [1.65, 0.2])
    assert target.a == 0.0 and target.look is None
    fsm = executing(MOUTH, approach=0.35, view_from=1.2)
    target = fsm._through_mouth((0.0, 3.0, 0.0), np.array([0.0, 3.0]))
    np.testing.assert_allclose([target.x, target.y], [0.8, 0.2])
    assert target.a == 0.0


def test_the_target_through_a_mouth_faces_the_corridor() -> None:
    up = mouth_at(0.0, 2.0, (0.0, 1.0), verdict="exit")
    fsm = executing(up)
    target = fsm._through_mouth((0.0, 0.0, 0.0), np.array([0.0, 0.0]))
    assert target.a == pytest.approx(math.pi / 2)


def test_a_robot_entering_keeps_the_slack_of_entering() -> None:
    fsm = executing(replace(MOUTH, verdict="exit"), line_up=0.05, side_margin=0.3)
    fsm.entering = True
    # 0.3 m off: within 0.2 + 3 * 0.05 while entering; the carrot 1 m ahead of -0.35
    target = fsm._through_mouth((1.0, 0.3, 0.0), np.array([1.0, 0.3]))
    np.testing.assert_allclose([target.x, target.y], [2.65, 0.0], atol=1e-12)
    assert fsm.entering


def test_on_the_way_to_an_unsettled_mouth_it_looks_round_only_more_than_look_until_away() -> None:
    params: dict[str, object] = {"side_margin": 0.25, "view_from": 1.25, "look_until": 1.0}
    # the entry point is (0.75, 0.25): 2 - 1.25, lateral clipped to 0.5 - 0.25; from
    # (0.75, 1.25) exactly 1 m away
    fsm = executing(MOUTH, **params)
    fsm.seen = np.zeros(fsm.params.look_bins, dtype=bool)  # nothing looked at yet
    target = fsm._through_mouth((0.75, 1.25, 0.0), np.array([0.75, 1.25]))
    assert (target.x, target.y) == (0.75, 0.25) and target.look is None
    fsm = executing(MOUTH, **params)
    fsm.seen = np.zeros(fsm.params.look_bins, dtype=bool)
    target = fsm._through_mouth((0.75, 1.26, 0.0), np.array([0.75, 1.26]))
    assert (target.x, target.y) == (0.75, 0.25) and target.look is not None


# --- not executing: turning, exploring straight -------------------------------------------------


def test_initializing_keeps_turning_with_exactly_0_1_rad_left() -> None:
    fsm = fsm_with(scan_turn=0.1)
    target = fsm._not_executing(0.0, (1.0, 2.0, 0.5), None)
    assert fsm.state == "INITIALIZING" and (target.x, target.y) == (1.0, 2.0)
    assert target.a == pytest.approx(0.6)


def test_initializing_aims_at_the_turns_end_when_exactly_max_turn_ahead_is_left() -> None:
    fsm = fsm_with(scan_turn=math.pi - 0.1)  # MAX_TURN_AHEAD: pi - 0.1
    target = fsm._not_executing(0.0, (1.0, 2.0, 0.5), None)
    # 0.5 + pi - 0.1, wrapped: 0.4 - pi
    assert (target.x, target.y) == (1.0, 2.0) and target.a == pytest.approx(0.4 - math.pi)
    big = fsm_with(scan_turn=math.pi - 0.09)  # more than that left: 1.5 rad at a time
    assert big._not_executing(0.0, (1.0, 2.0, 0.5), None) == Target(1.0, 2.0, 2.0)


def test_the_trail_keeps_the_last_ten_positions() -> None:
    fsm = fsm_with()
    positions = [np.array([0.1 * k, 0.0]) for k in range(13)]
    for k, p in enumerate(positions):
        fsm._observe((float(p[0]), float(p[1]), 0.0), p)
        assert len(fsm.trail) == min(k + 1, 10)
    np.testing.assert_array_equal(fsm.trail[0], positions[3])
    np.testing.assert_array_equal(fsm.trail[-1], positions[12])


def test_exploring_straight_before_any_scan_heads_along_the_heading() -> None:
    fsm = fsm_with(explore="straight", explore_ahead=1.0, look_around=False)
    fsm.state = "EXPLORING"
    assert fsm.trail == []
    target = fsm._explore_straight((1.0, 1.0, math.pi / 2))
    np.testing.assert_allclose([target.x, target.y], [1.0, 2.0])
    assert target.a == math.pi / 2


def test_exploring_straight_a_move_of_exactly_2_cm_is_standing() -> None:
    fsm = fsm_with(explore="straight", explore_ahead=1.0, look_around=False)
    fsm.trail = [np.array([0.0, 0.0])]
    assert fsm._explore_straight((0.02, 0.0, math.pi / 2)).a == math.pi / 2
    assert fsm._explore_straight((0.021, 0.0, math.pi / 2)).a == 0.0  # moving along +x


def test_exploring_straight_looks_round_on_the_way_when_something_is_unseen() -> None:
    fsm = fsm_with(explore="straight", explore_ahead=1.0, look_around=True)
    fsm.seen = np.zeros(fsm.params.look_bins, dtype=bool)
    fsm.trail = [np.array([0.0, 0.0])]
    # moved from (0, 0) to (0.3, 0.4): 1 m further along (0.6, 0.8)
    target = fsm._explore_straight((0.3, 0.4, 0.0))
    np.testing.assert_allclose([target.x, target.y], [0.9, 1.2])
    assert target.a == pytest.approx(math.atan2(0.8, 0.6))
    assert target.look is not None and target.look == fsm.look


# --- the seed's targeting: the mouth detected now ------------------------------------------------


def seed_fsm() -> EscapeFSM:
    return fsm_with(targeting="detected", reached="no_walls", look_around=False)


def test_the_seeds_target_is_the_mouth_most_nearly_ahead_from_where_the_robot_stands() -> None:
    # at (0, 2) facing +x: (3, 2) is dead ahead, (3, -2) 0.93 rad off (as it would be from
    # the origin the other way round)
    fsm = seed_fsm()
    ahead, off = mouth_at(3.0, 2.0, (1.0, 0.0)), mouth_at(3.0, -2.0, (1.0, 0.0))
    fsm.update(0.0, (0.0, 2.0, 0.0), [off, ahead], None)
    assert fsm.mouth is ahead
    # facing +y: (0, 3) is ahead, (3, 0) pi / 2 to the right
    fsm = seed_fsm()
    up, right = mouth_at(0.0, 3.0, (0.0, 1.0)), mouth_at(3.0, 0.0, (1.0, 0.0))
    fsm.update(0.0, (0.0, 0.0, math.pi / 2), [right, up], None)
    assert fsm.mouth is up
    # facing +x: (3, -1) is atan2(1, 3) = 0.32 rad off, (1, 3) atan2(3, 1) = 1.25
    fsm = seed_fsm()
    low, high = mouth_at(3.0, -1.0, (1.0, 0.0)), mouth_at(1.0, 3.0, (0.0, 1.0))
    fsm.update(0.0, (0.0, 0.0, 0.0), [high, low], None)
    assert fsm.mouth is low


def test_the_seeds_bearings_count_to_the_hundredth_then_the_nearer_wins() -> None:
    # 0.3 rad off and 2 m away against dead ahead and 4 m away: the one ahead
    fsm = seed_fsm()
    aside = mouth_at(2 * math.cos(0.3), 2 * math.sin(0.3), (1.0, 0.0))
    ahead = mouth_at(4.0, 0.0, (1.0, 0.0))
    fsm.update(0.0, (0.0, 0.0, 0.0), [aside, ahead], None)
    assert fsm.mouth is ahead
    # 0.004 rad off rounds to 0.00: as nearly ahead, and the nearer wins
    fsm = seed_fsm()
    slightly = mouth_at(2 * math.cos(0.004), 2 * math.sin(0.004), (1.0, 0.0))
    fsm.update(0.0, (0.0, 0.0, 0.0), [ahead, slightly], None)
    assert fsm.mouth is slightly


def test_the_seeds_steps_are_recorded_once_at_their_stamps() -> None:
    fsm = seed_fsm()
    fsm.state = "EXPLORING"
    fsm.update(0.5, (0.0, 0.0, 0.0), [MOUTH], None)
    fsm.update(0.6, (0.0, 0.0, 0.0), [MOUTH], None)
    assert fsm.transitions == [(0.5, "EXPLORING", "EXECUTING")]
    fsm.update(2.0, (2.0, 0.0, 0.0), [], None, walls=False)  # at its middle, no wall ahead
    assert state(fsm) == "REACHED"
    assert fsm.transitions == [(0.5, "EXPLORING", "EXECUTING"), (2.0, "EXECUTING", "REACHED")]


def test_the_seeds_targeting_with_no_mouth_in_sight_turns_then_explores() -> None:
    fsm = fsm_with(targeting="detected", reached="no_walls", scan_turn=0.5)
    fsm.update(1.0, (0.0, 0.0, 0.0), [], None)
    fsm.update(2.0, (0.0, 0.0, 0.5), [], None)  # 0.5 rad turned: the turn is done
    assert fsm.transitions == [(2.0, "INITIALIZING", "EXPLORING")]
    # exploring (the farthest part of the points): heads for the centroid given
    target = fsm.update(3.0, (0.0, 0.0, 0.0), [], np.array([3.0, 4.0]))
    assert (target.x, target.y) == (3.0, 4.0)


def test_a_mouth_seen_to_run_on_is_dropped_as_closed_only_by_a_look_near_its_axis() -> None:
    # MOUTH (x = 2, facing +x) seen to run on. From (1, 1.5) its middle is 56 degrees off its
    # axis, beyond head_on (0.5 rad): a wall seen in front of it from there is the band of a
    # wrong estimate taking in a jamb's side wall, and never drops it; from (0, 0.5), 14
    # degrees off, blocked_scans (5) such scans do
    fsm = executing(replace(MOUTH, verdict="exit"), blocked_scans=5, head_on=0.5)
    for k in range(8):
        fsm.update(0.1 * (k + 1), (1.0, 1.5, 0.0), [], None, blocked=True)
    assert fsm.state == "EXECUTING" and fsm.blocked_scans == 0 and fsm.changes == []
    for k in range(5):
        fsm.update(1.0 + 0.1 * k, (0.0, 0.5, 0.0), [], None, blocked=True)
    assert fsm.state == "EXPLORING" and fsm.changes == [(1.4, "a wall stands in the mouth")]
    # not seen to run on, it is dropped from the side too
    unsettled = executing(MOUTH, blocked_scans=5, head_on=0.5)
    for k in range(5):
        unsettled.update(0.1 * (k + 1), (1.0, 1.5, 0.0), [], None, blocked=True)
    assert unsettled.state == "EXPLORING"
