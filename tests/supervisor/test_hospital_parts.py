"""The hospital FSM's parts (services.supervisor.hospital) on made-up cabinets and inputs: the
transitions with their stamps, the clocks' shift, the progress kept and resumed, the target
square on a slanted cabinet and on its edges, what counts as a new path, progress and the
boundaries of every timer."""

import math

import numpy as np
import pytest

from common.world import Cabinet
from services.supervisor.hospital import Actions, HospitalFSM, HospitalParams, PathNews

# a cabinet whose front runs from (0, 0) to (1, 0), the cabinet below it: its square is
# 0 <= x <= 1, 0 <= y <= 1, the target (0.5, 0.5) facing -y (heading -pi / 2)
LEVEL = Cabinet(1, np.array([[0.0, 0.0], [1.0, 0.0], [1.0, -0.5], [0.0, -0.5]]))
# a slanted one: front from (0, 0) to (0.6, 0.8), the normal (-0.8, 0.6) away from it, the
# target (-0.1, 0.7)
SLANTED = Cabinet(2, np.array([[0.0, 0.0], [0.6, 0.8], [1.0, 0.5], [0.4, -0.3]]))
# a second level cabinet far off, for a mission of two
OTHER = Cabinet(3, np.array([[10.0, 0.0], [11.0, 0.0], [11.0, -0.5], [10.0, -0.5]]))
CABINETS = {1: LEVEL, 2: SLANTED, 3: OTHER}
FAR = (5.0, 5.0, 0.0)
PATH = PathNews(1, False, 1)


def executing(queue: list[int], params: HospitalParams | None = None) -> HospitalFSM:
    """A machine that took I, II, III at 0.0 and IV at 0.1 (goal 1, path count 1, from FAR)."""
    fsm = HospitalFSM(CABINETS, list(queue), params or HospitalParams())
    fsm.update(0.0, FAR, True, None, False)
    fsm.update(0.1, FAR, True, PATH, False)
    assert fsm.state == "EXECUTING"
    return fsm


def test_the_targets_are_where_the_tests_say():
    assert LEVEL.target == (0.5, 0.5, -math.pi / 2)
    x, y, a = SLANTED.target
    assert (x, y) == pytest.approx((-0.1, 0.7)) and a == pytest.approx(math.atan2(-0.6, 0.8))


def test_every_transition_is_logged_with_its_stamp_and_states():
    params = HospitalParams(recovery_attempts=0, repel_s=1.0, positioning_timeout_s=2.0)
    fsm = executing([1, 3], params)
    fsm.update(1.0, FAR, True, PATH, True)  # VI: an emergency stop, straight to the field
    fsm.update(1.5, FAR, True, PATH, False)  # still repelling
    fsm.update(2.0, FAR, True, PATH, False)  # VII at exactly repel_until
    fsm.update(2.5, FAR, True, PathNews(1, False, 2), False)  # IV: a new path
    fsm.update(3.0, FAR, True, PathNews(1, True, 3), False)  # V: an empty one
    fsm.update(3.5, FAR, True, PathNews(1, False, 4), False)  # IV
    fsm.update(4.0, (0.5, 0.2, 0.0), True, PathNews(1, False, 4), False)  # VIII
    fsm.update(6.5, (0.5, 0.2, 0.0), True, PathNews(1, False, 4), False)  # skip, III
    fsm.update(7.0, FAR, True, PathNews(2, False, 5), False)  # IV
    fsm.update(8.0, OTHER.target, True, PathNews(2, False, 5), False)  # VIII
    fsm.update(8.5, OTHER.target, True, PathNews(2, False, 5), False)  # IX, X
    assert fsm.transitions == [
        (0.0, "IDLE", "INITIALIZING", "I"),
        (0.0, "INITIALIZING", "TASK_MANAGER", "II"),
        (0.0, "TASK_MANAGER", "PLANNING", "III"),
        (0.1, "PLANNING", "EXECUTING", "IV"),
        (1.0, "EXECUTING", "RECOVERING", "VI"),
        (2.0, "RECOVERING", "PLANNING", "VII"),
        (2.5, "PLANNING", "EXECUTING", "IV"),
        (3.0, "EXECUTING", "PLANNING", "V"),
        (3.5, "PLANNING", "EXECUTING", "IV"),
        (4.0, "EXECUTING", "POSITIONING", "VIII"),
        (6.5, "POSITIONING", "TASK_MANAGER", "skip"),
        (6.5, "TASK_MANAGER", "PLANNING", "III"),
        (7.0, "PLANNING", "EXECUTING", "IV"),
        (8.0, "EXECUTING", "POSITIONING", "VIII"),
        (8.5, "POSITIONING", "TASK_MANAGER", "IX"),
        (8.5, "TASK_MANAGER", "FINISHED", "X"),
    ]
    assert fsm.current is None and fsm.since == 8.5
    assert fsm.skipped == [(1, "could not position in time")] and fsm.visited == [(3, 8.5)]


def test_a_skip_for_no_path_is_logged_at_its_stamp():
    fsm = HospitalFSM(CABINETS, [1], HospitalParams(max_plan_attempts=1, plan_timeout_s=1.0))
    fsm.update(0.0, FAR, True, None, False)
    act = fsm.update(1.5, FAR, True, None, False)
    assert act.skipped == (1, "no path in time after 1 attempts")
    assert fsm.transitions[-2:] == [
        (1.5, "PLANNING", "TASK_MANAGER", "skip"),
        (1.5, "TASK_MANAGER", "FINISHED", "X"),
    ]
    fsm = HospitalFSM(CABINETS, [1], HospitalParams(max_plan_attempts=1, retry_s=1.0))
    fsm.update(0.0, FAR, True, None, False)
    act = fsm.update(1.0, FAR, True, PathNews(1, True, 1), False)  # empty, exactly retry_s on
    assert act.skipped == (1, "no path after 1 attempts")


def test_shift_moves_every_clock_of_the_state_on():
    fsm = executing([1])
    fsm.repel_until = 3.0
    fsm.anchor = (4.0, 3.0, 0.1)
    fsm.shift(2.5)
    assert fsm.since == 0.1 + 2.5 and fsm.repel_until == 5.5
    assert fsm.anchor == (4.0, 3.0, 0.1 + 2.5)
    fresh = HospitalFSM(CABINETS, [1])
    fresh.shift(1.0)
    assert fresh.anchor is None and fresh.since == 1.0 and fresh.repel_until == -math.inf


def test_the_progress_lists_the_current_cabinet_first_and_what_was_done():
    fsm = HospitalFSM(CABINETS, [3, 2], current=1, goal_id=7)
    fsm.visited = [(2, 4.5)]
    fsm.skipped = [(5, "no path in time after 4 attempts")]
    assert fsm.progress() == {
        "queue": [1, 3, 2],
        "visited": [[2, 4.5]],
        "skipped": [[5, "no path in time after 4 attempts"]],
        "goal_id": 7,
    }
    # being announced, but the last visit is another cabinet's: nothing is redone
    fsm.announcing = 9
    assert fsm.progress()["queue"] == [1, 3, 2] and fsm.progress()["visited"] == [[2, 4.5]]
    # being announced with nothing visited: nothing to redo either
    fsm.visited = []
    assert fsm.progress()["queue"] == [1, 3, 2]
    # no current cabinet
    idle = HospitalFSM(CABINETS, [3])
    assert idle.progress()["queue"] == [3]


def test_a_resumed_machine_reads_the_file_back_as_numbers_and_strings():
    progress = {
        "queue": ["3", 2.0],
        "visited": [["1", "4.5"]],
        "skipped": [["2", "no path after 4 attempts"]],
        "goal_id": "6",
    }
    params = HospitalParams(retry_s=1.0)
    fsm = HospitalFSM.resumed(CABINETS, progress, params)
    assert fsm.queue == [3, 2] and fsm.goal_id == 6 and fsm.params is params
    assert fsm.visited == [(1, 4.5)] and isinstance(fsm.visited[0][1], float)
    assert fsm.skipped == [(2, "no path after 4 attempts")]
    assert fsm.state == "IDLE" and fsm.current is None


def test_a_new_queue_is_a_copy_and_leaves_a_running_state_as_it_is():
    fsm = executing([1, 3])
    queue = [2, 3]
    fsm.replace_queue(queue)
    queue.append(1)
    assert fsm.queue == [2, 3] and fsm.state == "EXECUTING"


def at_target(cabinet: Cabinet, pose: tuple[float, float, float], **params: float) -> bool:
    fsm = HospitalFSM(CABINETS, [], HospitalParams(**params), current=cabinet.id)
    return fsm.at_target(pose)


def test_the_square_on_a_slanted_cabinet_is_along_its_normal_and_its_front():
    tx, ty, ta = SLANTED.target
    n, along = np.array([-0.8, 0.6]), np.array([-0.6, -0.8])
    wide = {"position_tolerance": 1.0, "square_margin": 0.05}  # the square alone: half 0.45
    for direction in (n, -n, along, -along):
        inside = (tx + 0.44 * direction[0], ty + 0.44 * direction[1], ta)
        outside = (tx + 0.46 * direction[0], ty + 0.46 * direction[1], ta)
        assert at_target(SLANTED, inside, **wide)
        assert not at_target(SLANTED, outside, **wide)
    # 0.44 along both at once is inside the square (0.62 from the centre)
    corner = 0.44 * (n + along)
    assert at_target(SLANTED, (tx + corner[0], ty + corner[1], ta), **wide)
    # without a margin the square's half is 0.5
    assert at_target(SLANTED, (tx + 0.49 * n[0], ty + 0.49 * n[1], ta), position_tolerance=1.0,
                     square_margin=0.0)  # fmt: skip


def test_the_squares_edges_the_centre_tolerance_and_the_yaw_tolerance_are_inclusive():
    # binary-exact numbers on the level cabinet: the square's half 0.5 - 0.125 = 0.375
    assert at_target(LEVEL, (0.5, 0.875, -math.pi / 2), position_tolerance=0.5, square_margin=0.125)
    assert at_target(LEVEL, (0.125, 0.5, -math.pi / 2), position_tolerance=0.5, square_margin=0.125)
    assert not at_target(
        LEVEL, (0.5, 0.9, -math.pi / 2), position_tolerance=0.5, square_margin=0.125
    )
    # the centre: 0.25 m off along y only, with a tolerance of 0.25 and of 0.2
    assert at_target(LEVEL, (0.5, 0.75, -math.pi / 2), position_tolerance=0.25)
    assert not at_target(LEVEL, (0.5, 0.75, -math.pi / 2), position_tolerance=0.2)
    assert not at_target(LEVEL, (0.75, 0.5, -math.pi / 2), position_tolerance=0.2)
    # the heading: exactly the tolerance off
    yaw = -math.pi / 2 + 0.0625
    tolerance = abs(math.remainder(yaw + math.pi / 2, 2 * math.pi))
    assert at_target(LEVEL, (0.5, 0.5, yaw), yaw_tolerance=tolerance)
    assert not at_target(LEVEL, (0.5, 0.5, yaw), yaw_tolerance=tolerance * 0.99)


def test_the_anchor_is_the_pose_and_stamp_of_the_last_progress():
    fsm = HospitalFSM(CABINETS, [1], HospitalParams(progress_m=0.125))
    fsm.update(0.0, (4.0, 3.0, 0.5), True, None, False)
    fsm.update(0.25, (4.0, 3.0, 0.5), True, PATH, False)  # IV: the anchor
    assert fsm.anchor == (4.0, 3.0, 0.25)
    fsm.update(1.0, (4.0, 3.0625, 0.5), True, PATH, False)  # not far enough: kept
    assert fsm.anchor == (4.0, 3.0, 0.25)
    fsm.update(1.5, (4.0, 3.125, 0.5), True, PATH, False)  # exactly progress_m: moved on
    assert fsm.anchor == (4.0, 3.125, 1.5)


@pytest.mark.parametrize("axis", [0, 1])
def test_driving_along_either_axis_is_progress(axis):
    params = HospitalParams(no_progress_s=1.0, progress_m=0.125)
    fsm = executing([1], params)
    for k in range(1, 40):  # 0.125 m every 0.5 s, exactly progress_m a step
        pose = list(FAR)
        pose[axis] -= 0.125 * k
        fsm.update(0.1 + 0.5 * k, (pose[0], pose[1], 0.0), True, PATH, False)
        assert fsm.state == "EXECUTING", k
    # standing still: no progress for more than 1 s
    fsm.update(0.1 + 0.5 * 39 + 1.0, (pose[0], pose[1], 0.0), True, PATH, False)
    assert fsm.state == "EXECUTING"  # exactly 1 s: not more
    fsm.update(0.1 + 0.5 * 39 + 1.25, (pose[0], pose[1], 0.0), True, PATH, False)
    assert fsm.state == "RECOVERING"


def test_positioning_starts_within_the_radius_measured_in_both_axes():
    params = HospitalParams(positioning_radius=0.5)
    for pose, state in [
        ((1.0, 0.5, 0.0), "POSITIONING"),  # 0.5 m along x: on the edge
        ((0.5, 1.0, 0.0), "POSITIONING"),  # along y
        ((1.01, 0.5, 0.0), "EXECUTING"),
        ((0.5, 1.01, 0.0), "EXECUTING"),
    ]:
        fsm = executing([1], params)
        fsm.update(1.0, pose, True, PATH, False)
        assert fsm.state == state, pose


def test_pushed_off_the_target_is_more_than_twice_the_radius():
    params = HospitalParams(positioning_radius=0.25)
    for pose, state in [((0.5, 1.0, 0.0), "POSITIONING"), ((0.5, 1.01, 0.0), "PLANNING")]:
        fsm = executing([1], params)
        fsm.update(1.0, (0.5, 0.625, 0.0), True, PATH, False)  # VIII
        fsm.update(2.0, pose, True, PATH, False)
        assert fsm.state == state, pose
    assert fsm.transitions[-1] == (2.0, "POSITIONING", "PLANNING", "V")


def test_positioning_and_planning_time_out_only_past_their_time():
    params = HospitalParams(positioning_timeout_s=2.0)
    fsm = executing([1], params)
    fsm.update(1.0, (0.5, 0.2, 0.0), True, PATH, False)  # VIII at 1.0, never at the target
    fsm.update(3.0, (0.5, 0.2, 0.0), True, PATH, False)  # exactly 2 s: still trying
    assert fsm.state == "POSITIONING" and fsm.skipped == []
    fsm = HospitalFSM(CABINETS, [1], HospitalParams(plan_timeout_s=1.0))
    fsm.update(0.0, FAR, True, None, False)
    act = fsm.update(1.0, FAR, True, None, False)  # exactly plan_timeout_s: not yet
    assert fsm.plan_attempts == 0 and not act.replan_fine


def test_a_new_usable_path_while_executing_keeps_executing_and_no_path_news_changes_nothing():
    fsm = executing([1])
    fsm.update(1.0, FAR, True, PathNews(1, False, 2), False)  # a replanned path for the goal
    assert fsm.state == "EXECUTING"
    fsm.update(1.5, FAR, True, None, False)  # no news
    assert fsm.state == "EXECUTING"
    fsm.update(2.0, FAR, True, PathNews(7, True, 3), False)  # another goal's empty path
    assert fsm.state == "EXECUTING"


def test_only_a_new_path_of_the_current_goal_counts_as_an_attempt():
    params = HospitalParams(retry_s=1.0, plan_timeout_s=100.0)
    fsm = HospitalFSM(CABINETS, [1], params)
    fsm.update(0.0, FAR, True, None, False)  # goal 1, PLANNING since 0.0
    fsm.update(0.5, FAR, True, PathNews(1, True, 1), False)  # empty, too soon to count
    act = fsm.update(2.0, FAR, True, PathNews(1, True, 1), False)  # the same path again
    assert not act.replan_fine and fsm.plan_attempts == 0
    act = fsm.update(2.5, FAR, True, PathNews(0, True, 2), False)  # an old goal's new path
    assert not act.replan_fine and fsm.plan_attempts == 0
    act = fsm.update(3.0, FAR, True, PathNews(1, True, 3), False)  # ours, new, empty
    assert act.replan_fine and fsm.plan_attempts == 1


def test_after_the_repulsive_field_the_recoveries_start_over():
    params = HospitalParams(recovery_attempts=1, repel_s=1.0)
    fsm = executing([1], params)
    first = fsm.update(1.0, FAR, True, PATH, True)  # VI: a fine replan
    assert first.replan_fine and fsm.recoveries == 1
    fsm.update(1.1, FAR, True, PATH, False)  # VII
    fsm.update(1.2, FAR, True, PathNews(1, False, 2), False)  # IV
    second = fsm.update(2.0, FAR, True, PathNews(1, False, 2), True)  # VI: the field
    assert second.repel_s == 1.0 and fsm.repel_until == 3.0 and fsm.recoveries == 2
    after = fsm.update(3.0, FAR, True, PathNews(1, False, 2), False)  # VII, then a replan
    assert fsm.state == "PLANNING" and after.replan_fine and fsm.recoveries == 0
    fsm.update(3.1, FAR, True, PathNews(1, False, 3), False)  # IV
    third = fsm.update(4.0, FAR, True, PathNews(1, False, 3), True)
    assert third.replan_fine and third.repel_s == 0.0  # a fine replan first again


def test_a_finished_mission_does_not_turn_while_the_localizer_is_lost():
    fsm = HospitalFSM(CABINETS, [], HospitalParams(turn_after_s=0.5))
    fsm.update(0.0, FAR, True, None, False)
    assert fsm.state == "FINISHED"
    acts = [fsm.update(t, FAR, False, None, False) for t in (1.0, 2.0, 3.0)]
    assert [a.turn_s for a in acts] == [0.0, 0.0, 0.0] and fsm.untracked_since is None


def test_lost_again_after_being_found_turns_again():
    params = HospitalParams(turn_after_s=1.0, turn_s=2.0)
    fsm = executing([1], params)
    assert fsm.update(1.0, FAR, False, PATH, False).turn_s == 0.0
    assert fsm.update(2.0, FAR, False, PATH, False).turn_s == 2.0  # turning until 4.0
    fsm.update(2.5, FAR, True, PATH, False)  # found (waited 1.5 s: the goal again, goal 2)
    assert fsm.goal_id == 2 and fsm.turn_until == -math.inf
    fsm.shift(0.5)  # a fault waited out right after: the clocks move, nothing breaks
    fsm.update(3.0, FAR, True, PathNews(2, False, 2), False)  # IV
    assert fsm.update(3.5, FAR, False, PathNews(2, False, 2), False).turn_s == 0.0
    assert fsm.update(4.5, FAR, False, PathNews(2, False, 2), False).turn_s == 2.0


def test_a_gap_of_exactly_turn_after_s_sends_the_goal_again():
    params = HospitalParams(turn_after_s=1.0)
    fsm = executing([1], params)
    fsm.update(1.0, FAR, False, PATH, False)
    act = fsm.update(2.0, FAR, True, PATH, False)
    assert act.goal == (2, LEVEL) and fsm.state == "PLANNING" and fsm.anchor is None
    assert fsm.transitions[-1] == (2.0, "EXECUTING", "PLANNING", "relocalized")


def test_the_actions_of_a_plain_step_are_all_off():
    fsm = executing([1])
    assert fsm.update(0.5, FAR, True, PATH, False) == Actions()
