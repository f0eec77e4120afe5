"""The hospital FSM, table-driven with made-up inputs (the FSM is pure), and the rope."""

import math

import numpy as np
import pytest

from services.controller.rope import blocked_ahead, footprint_distance, rope_target
from services.supervisor.hospital import HospitalFSM, HospitalParams, PathNews
from worlds import load_world

CABINETS = {c.id: c for c in load_world("hospital").cabinets}
FAR = (1.0, 4.45, 0.0)


def at(cabinet, dx=0.0, dy=0.0, da=0.0):
    x, y, a = CABINETS[cabinet].target
    return (x + dx, y + dy, a + da)


def run(fsm, steps):
    """Feed ``(stamp, pose, tracking, path, stop)`` rows; the labels of the transitions taken
    and the actions of every step."""
    actions = [fsm.update(*row) for row in steps]
    return [label for _, _, _, label in fsm.transitions], actions


def test_a_mission_of_two_cabinets_takes_transitions_i_to_x_in_order():
    fsm = HospitalFSM(CABINETS, [0, 3])
    labels, actions = run(
        fsm,
        [
            (0.0, None, False, None, False),  # I: starts, not yet localized
            (0.1, FAR, True, None, False),  # II, III: goal 1 for cabinet 0
            (0.2, FAR, True, PathNews(1, False, 1), False),  # IV: its path
            (5.0, at(0, dy=0.3), True, PathNews(1, False, 1), False),  # VIII: near the target
            (6.0, at(0, da=0.05), True, PathNews(1, False, 1), False),  # IX, III: cabinet 3 next
            (6.1, at(0), True, PathNews(2, False, 2), False),  # IV
            (9.0, at(3, dx=0.2, dy=-0.2), True, PathNews(2, False, 2), False),  # VIII
            (9.5, at(3), True, PathNews(2, False, 2), False),  # IX, X
        ],
    )
    assert labels == ["I", "II", "III", "IV", "VIII", "IX", "III", "IV", "VIII", "IX", "X"]
    assert fsm.state == "FINISHED" and fsm.visited == [(0, 6.0), (3, 9.5)]
    assert actions[1].goal is not None and actions[1].goal[0] == 1 and actions[1].goal[1].id == 0
    assert actions[4].reached == 0 and actions[4].speak == "I arrived at cabinet 0"
    assert actions[4].goal is not None and actions[4].goal[1].id == 3


@pytest.mark.parametrize(
    "pose, reached",
    [
        (at(1), True),
        (at(1, da=0.06), True),
        (at(1, da=0.08), False),  # facing it 0.08 rad off: tighter than the contract's 0.2
        (at(1, dx=0.04, dy=-0.04), True),  # 5.7 cm off centre
        (at(1, dx=0.07), False),  # inside the square, but 7 cm off its centre
        (at(1, dy=0.25), False),  # outside the square
    ],
)
def test_positioning_needs_the_square_and_the_heading(pose, reached):
    fsm = HospitalFSM(CABINETS, [1])
    run(fsm, [(0.0, FAR, True, None, False), (0.1, FAR, True, PathNews(1, False, 1), False)])
    fsm.update(1.0, at(1, dx=0.3), True, PathNews(1, False, 1), False)  # VIII
    assert fsm.state == "POSITIONING"
    act = fsm.update(2.0, pose, True, PathNews(1, False, 1), False)
    assert (act.reached == 1) is reached


def test_an_unreachable_cabinet_is_skipped_after_bounded_attempts_and_the_next_one_follows():
    params = HospitalParams(max_plan_attempts=3, retry_s=2.0)
    fsm = HospitalFSM(CABINETS, [5, 0], params)
    rows = [(0.0, FAR, True, None, False)]
    # empty paths 4 times a second: only one counts per 2 s
    rows += [(0.25 * k, FAR, True, PathNews(1, True, k), False) for k in range(1, 18)]
    _, actions = run(fsm, rows)
    counted = [k for k, a in enumerate(actions) if a.replan_fine]
    assert counted == [8, 16]  # at 2.0 s and 4.0 s
    assert [k for k, a in enumerate(actions) if a.reset_map] == [16]  # the second failure
    assert [k for k, a in enumerate(actions) if a.repel_s] == [16]  # and it steps back
    assert fsm.skipped == []
    act = fsm.update(6.0, FAR, True, PathNews(1, True, 30), False)
    assert fsm.skipped == [(5, "no path after 3 attempts")]
    assert act.skipped == (5, "no path after 3 attempts")
    assert fsm.current == 0 and fsm.state == "PLANNING" and fsm.goal_id == 2


def test_no_path_in_time_counts_as_an_attempt():
    fsm = HospitalFSM(CABINETS, [0], HospitalParams(plan_timeout_s=1.0, max_plan_attempts=2))
    _, actions = run(
        fsm,
        [
            (0.0, FAR, True, None, False),
            (1.5, FAR, True, None, False),
            (3.0, FAR, True, None, False),
        ],
    )
    assert actions[1].replan_fine and fsm.skipped == [(0, "no path in time after 2 attempts")]


def test_emergency_stops_replan_fine_first_then_follow_the_repulsive_field():
    params = HospitalParams(recovery_attempts=2, repel_s=1.5)
    fsm = HospitalFSM(CABINETS, [0], params)
    run(fsm, [(0.0, FAR, True, None, False), (0.1, FAR, True, PathNews(1, False, 1), False)])
    path = PathNews(1, False, 1)
    outcomes = []
    t = 1.0
    for _ in range(3):
        act = fsm.update(t, FAR, True, path, True)  # VI on the stop
        outcomes.append((fsm.state, act.replan_fine, act.repel_s))
        act = fsm.update(t + 0.1, FAR, True, path, False)  # VII unless repelling
        t += 2.0
        if fsm.state == "RECOVERING":
            outcomes.append(("still", act.replan_fine, act.repel_s))
            act = fsm.update(t - 0.3, FAR, True, path, False)
            outcomes.append((fsm.state, act.replan_fine, act.repel_s))
        act = fsm.update(t - 0.2, FAR, True, path, False)  # IV: the path is there
    assert outcomes == [
        ("RECOVERING", True, 0.0),
        ("RECOVERING", True, 0.0),
        ("RECOVERING", False, 1.5),
        ("still", False, 0.0),
        ("PLANNING", True, 0.0),
    ]


def test_no_progress_triggers_recovery():
    fsm = HospitalFSM(CABINETS, [0], HospitalParams(no_progress_s=2.0, progress_m=0.1))
    run(fsm, [(0.0, FAR, True, None, False), (0.1, FAR, True, PathNews(1, False, 1), False)])
    for k in range(1, 20):  # creeping 5 mm per 0.2 s: 0.025 m/s, too slow
        pose = (FAR[0] + 0.005 * k, FAR[1], 0.0)
        fsm.update(0.1 + 0.2 * k, pose, True, PathNews(1, False, 1), False)
        if fsm.state == "RECOVERING":
            break
    assert fsm.state == "RECOVERING" and 2.0 < 0.2 * k < 2.6


def test_a_new_task_list_replaces_the_queue_and_restarts_a_finished_mission():
    fsm = HospitalFSM(CABINETS, [])
    run(fsm, [(0.0, FAR, True, None, False)])
    assert fsm.state == "FINISHED"
    fsm.replace_queue([2])
    fsm.update(1.0, FAR, True, None, False)
    assert fsm.state == "PLANNING" and fsm.current == 2


def test_the_rope_target_lies_its_length_along_the_path_from_the_robots_projection():
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    # 0.5 m along the first leg from (0.3, 0.1): its projection is (0.3, 0)
    assert rope_target(path, np.array([0.3, 0.1]), 0.5) == pytest.approx((0.8, 0.0, 0.0))
    # around the corner: from (1.8, 0) 0.7 m is 0.2 m to the corner then 0.5 m up
    assert rope_target(path, np.array([1.8, -0.1]), 0.7) == pytest.approx((2.0, 0.5, math.pi / 2))
    # beyond the end: the end
    assert rope_target(path, np.array([2.0, 1.9]), 0.7) == pytest.approx((2.0, 2.0, math.pi / 2))


def test_emergency_stop_sees_only_what_is_close_on_the_side_of_motion():
    points = np.array([[0.13, 0.0], [-0.13, 0.0], [0.0, 0.5]])
    np.testing.assert_allclose(footprint_distance(points), [0.03, 0.03, 0.3])
    assert blocked_ahead(points, (0.3, 0.0), 0.04)  # 3 cm ahead
    assert blocked_ahead(points, (-0.3, 0.0), 0.04)  # 3 cm behind, backing up
    assert not blocked_ahead(points[2:], (0.0, 0.3), 0.04)  # 30 cm to the left
    assert not blocked_ahead(points, (0.0, 0.0), 0.04)  # standing still


def test_a_resumed_machine_goes_on_with_the_rest_of_the_queue_and_newer_goal_ids():
    fsm = HospitalFSM(CABINETS, [0, 3, 1])
    run(
        fsm,
        [
            (0.1, FAR, True, None, False),  # goal 1: cabinet 0
            (0.2, FAR, True, PathNews(1, False, 1), False),
            (5.0, at(0, dy=0.3), True, PathNews(1, False, 1), False),
            (6.0, at(0), True, PathNews(1, False, 1), False),  # reached; goal 2: cabinet 3
        ],
    )
    progress = fsm.progress()
    assert progress == {"queue": [3, 1], "visited": [[0, 6.0]], "skipped": [], "goal_id": 2}
    again = HospitalFSM.resumed(CABINETS, progress, HospitalParams())
    _, actions = run(again, [(7.0, at(0), True, None, False)])
    assert actions[0].goal is not None and actions[0].goal[0] == 3  # newer than goal 2
    assert actions[0].goal[1].id == 3 and again.queue == [1] and again.visited == [(0, 6.0)]


def test_a_fault_waited_out_counts_neither_as_planning_time_nor_as_no_progress():
    params = HospitalParams(plan_timeout_s=1.0)
    fsm = HospitalFSM(CABINETS, [0], params)
    run(fsm, [(0.0, FAR, True, None, False)])  # PLANNING since t = 0
    fsm.shift(5.0)  # the planner was gone from t = 0.5 to t = 5.5
    _, actions = run(fsm, [(5.6, FAR, True, None, False)])
    assert fsm.state == "PLANNING" and fsm.plan_attempts == 0 and not actions[0].replan_fine
    _, actions = run(fsm, [(6.1, FAR, True, None, False)])  # 1.1 s of planning time: too long
    assert fsm.plan_attempts == 1 and actions[0].replan_fine


def test_not_tracking_turns_the_robot_on_the_spot_and_tracking_again_sends_the_goal_anew():
    params = HospitalParams(turn_after_s=1.0, turn_s=2.0)
    fsm = HospitalFSM(CABINETS, [0, 3], params)
    path = PathNews(1, False, 1)
    run(fsm, [(0.0, FAR, True, None, False), (0.1, FAR, True, path, False)])
    assert fsm.state == "EXECUTING" and fsm.goal_id == 1
    lost = [(t, FAR, False, path, False) for t in (2.0, 2.5, 3.0, 4.9, 5.0, 7.0)]
    _, actions = run(fsm, lost)
    # turns start 1 s after tracking stopped, one request of 2 s at a time, nothing else
    assert [a.turn_s for a in actions] == [0.0, 0.0, 2.0, 0.0, 2.0, 2.0]
    assert all(a.goal is None and not a.replan_fine for a in actions)
    assert fsm.state == "EXECUTING"
    labels, actions = run(fsm, [(7.2, FAR, True, path, False)])
    assert labels[-1] == "relocalized" and fsm.state == "PLANNING"
    assert actions[0].goal is not None and actions[0].goal == (2, CABINETS[0])
    assert actions[0].turn_s == 0.0
    # the old path (goal 1) does not count for the new goal
    run(fsm, [(7.3, FAR, True, path, False)])
    assert fsm.state == "PLANNING"


def test_a_short_gap_in_tracking_neither_turns_nor_replans():
    fsm = HospitalFSM(CABINETS, [0], HospitalParams(turn_after_s=1.0))
    path = PathNews(1, False, 1)
    run(fsm, [(0.0, FAR, True, None, False), (0.1, FAR, True, path, False)])
    _, actions = run(fsm, [(0.5, FAR, False, path, False), (0.8, FAR, True, path, False)])
    assert not any(a.turn_s or a.goal for a in actions)
    assert fsm.state == "EXECUTING" and fsm.goal_id == 1


def test_initializing_without_a_pose_turns_until_the_localizer_is_sure():
    fsm = HospitalFSM(CABINETS, [0], HospitalParams(turn_after_s=1.0, turn_s=2.0))
    _, actions = run(fsm, [(t, None, False, None, False) for t in (0.0, 1.0, 2.0, 3.0)])
    assert [a.turn_s for a in actions] == [0.0, 2.0, 0.0, 2.0]
    labels, actions = run(fsm, [(3.5, FAR, True, None, False)])
    assert labels[-2:] == ["II", "III"] and actions[0].goal is not None


def test_a_cabinet_being_announced_is_visited_again_after_a_restart_as_the_same_visit():
    fsm = HospitalFSM(CABINETS, [0, 3, 1])
    _, actions = run(
        fsm,
        [
            (0.1, FAR, True, None, False),
            (0.2, FAR, True, PathNews(1, False, 1), False),
            (5.0, at(0, dy=0.3), True, PathNews(1, False, 1), False),
            (6.0, at(0), True, PathNews(1, False, 1), False),  # reached: visit 0
        ],
    )
    assert actions[-1].reached == 0 and actions[-1].visit == 0
    fsm.announcing = 0  # committed, and the process dies before it is known to be said
    progress = fsm.progress()
    assert progress["queue"] == [0, 3, 1] and progress["visited"] == []
    again = HospitalFSM.resumed(CABINETS, progress, HospitalParams())
    _, actions = run(
        again,
        [
            (7.0, at(0), True, None, False),  # goal 3 (newer): cabinet 0 again
            (7.1, at(0), True, PathNews(3, False, 1), False),
            (7.2, at(0), True, PathNews(3, False, 1), False),
            (7.3, at(0), True, PathNews(3, False, 1), False),
            (7.4, at(0), True, PathNews(3, False, 1), False),
        ],
    )
    said = [a for a in actions if a.reached is not None]
    assert [(a.reached, a.visit) for a in said] == [(0, 0)]  # the same announcement again
    fsm.announcing = None  # said: the cabinet stays visited
    assert fsm.progress()["queue"] == [3, 1] and fsm.progress()["visited"] == [[0, 6.0]]


def test_the_seeds_recovery_replans_coarse_first_and_planning_retries_stay_fine():
    params = HospitalParams(recovery_attempts=2, repel_s=1.5, recovery_plan="coarse_then_fine")
    fsm = HospitalFSM(CABINETS, [0], params)
    run(fsm, [(0.0, FAR, True, None, False), (0.1, FAR, True, PathNews(1, False, 1), False)])
    path = PathNews(1, False, 1)
    outcomes = []
    t = 1.0
    for _ in range(3):  # the same steps as the fine-first test above
        act = fsm.update(t, FAR, True, path, True)  # VI on the stop
        outcomes.append((fsm.state, act.replan_fine, act.replan_coarse, act.repel_s))
        act = fsm.update(t + 0.1, FAR, True, path, False)  # VII unless repelling
        t += 2.0
        if fsm.state == "RECOVERING":
            outcomes.append(("still", act.replan_fine, act.replan_coarse, act.repel_s))
            act = fsm.update(t - 0.3, FAR, True, path, False)
            outcomes.append((fsm.state, act.replan_fine, act.replan_coarse, act.repel_s))
        act = fsm.update(t - 0.2, FAR, True, path, False)  # IV: the path is there
    assert outcomes == [
        ("RECOVERING", False, True, 0.0),
        ("RECOVERING", False, True, 0.0),
        ("RECOVERING", False, False, 1.5),
        ("still", False, False, 0.0),
        ("PLANNING", False, True, 0.0),
    ]
    # PLANNING's retries (empty paths, one counted per 2 s) still ask for the fine grid
    params = HospitalParams(max_plan_attempts=3, retry_s=2.0, recovery_plan="coarse_then_fine")
    fsm = HospitalFSM(CABINETS, [5, 0], params)
    rows = [(0.0, FAR, True, None, False)]
    rows += [(0.25 * k, FAR, True, PathNews(1, True, k), False) for k in range(1, 18)]
    _, actions = run(fsm, rows)
    assert [k for k, a in enumerate(actions) if a.replan_fine] == [8, 16]
    assert not any(a.replan_coarse for a in actions)


def test_by_default_no_replan_asks_for_coarse_first():
    assert HospitalParams().recovery_plan == "fine"
    fsm = HospitalFSM(CABINETS, [0], HospitalParams(recovery_attempts=1))
    run(fsm, [(0.0, FAR, True, None, False), (0.1, FAR, True, PathNews(1, False, 1), False)])
    first = fsm.update(1.0, FAR, True, PathNews(1, False, 1), True)
    assert fsm.state == "RECOVERING" and first.replan_fine and not first.replan_coarse


def test_an_empty_path_while_executing_plans_again_and_a_push_off_the_target_too():
    fsm = HospitalFSM(CABINETS, [0])
    labels, _ = run(
        fsm,
        [
            (0.0, FAR, True, None, False),  # I, II, III
            (0.1, FAR, True, PathNews(1, False, 1), False),  # IV
            (0.2, FAR, True, PathNews(1, True, 2), False),  # V: the planner has no path now
            (0.3, FAR, True, PathNews(1, False, 3), False),  # IV: a path again
            (5.0, at(0, dy=0.3), True, PathNews(1, False, 3), False),  # VIII
            (5.5, at(0, dy=0.9), True, PathNews(1, False, 3), False),  # pushed 0.9 m off: V
        ],
    )
    assert labels == ["I", "II", "III", "IV", "V", "IV", "VIII", "V"]
    assert fsm.state == "PLANNING" and fsm.visited == []


def test_a_cabinet_not_positioned_in_time_is_skipped_with_its_reason():
    params = HospitalParams(positioning_timeout_s=5.0)
    fsm = HospitalFSM(CABINETS, [0, 3], params)
    near = at(0, dx=0.1)  # within the positioning radius, never inside the tolerance
    labels, actions = run(
        fsm,
        [
            (0.0, FAR, True, None, False),
            (0.1, FAR, True, PathNews(1, False, 1), False),
            (1.0, near, True, PathNews(1, False, 1), False),  # VIII at t = 1
            (5.9, near, True, PathNews(1, False, 1), False),  # 4.9 s: still trying
            (6.1, near, True, PathNews(1, False, 1), False),  # 5.1 s: skipped, cabinet 3 next
        ],
    )
    assert labels[-3:] == ["VIII", "skip", "III"]
    assert fsm.skipped == [(0, "could not position in time")]
    assert actions[-1].skipped == (0, "could not position in time")
    assert actions[-1].goal is not None and actions[-1].goal[1].id == 3
