import math
from dataclasses import replace

import numpy as np
import pytest

from common.features import scan_points, split_and_merge
from common.geometry import FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH, relative
from common.raycast import cast
from common.world import world_from_dict
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS, SimCore
from services.supervisor.escape import (
    EscapeFSM,
    EscapeParams,
    Mouth,
    bin_bearings,
    corridor_middle,
    escape_target,
    find_exits,
    look_heading,
    look_through,
    looked_along,
    mouth_blocked,
    pass_heading,
    perceive,
    seen_depth,
    sees_through,
    sideways,
)
from worlds import load_world
from worlds.escape import Pocket, escape_room


def segments_seen(world, pose):
    ranges = cast(pose, world.walls, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    ranges = np.where(ranges <= 10.0, ranges, 0.0)
    points, beams = scan_points(ranges, ANGLE_MIN, ANGLE_INCREMENT, 0.01, 10.0)
    return split_and_merge(points, beams)


def room(exit_side=2, exit_start=1.5, width=1.0, blocks=False, rotation=0.0, side=4.0):
    c, s = math.cos(rotation), math.sin(rotation)
    corners = np.array([[0, 0], [side, 0], [side, side], [0, side]]) @ np.array([[c, s], [-s, c]])
    start = (corners.mean(axis=0) @ np.eye(2)).tolist()
    data = escape_room(
        "t", corners, exit_side, exit_start, width, 4.0, (start[0], start[1], 0.0), blocks, seed=1
    )
    return world_from_dict(data)


def true_mouth(world, pose):
    """The mouth in the robot frame, from the finish line (3 m into the corridor) and the start."""
    a, b = np.array(world.sim.finish[0]), np.array(world.sim.finish[1])
    d = (b - a) / np.linalg.norm(b - a)
    n = np.array([d[1], -d[0]])
    if float((np.array(pose[:2]) - a) @ n) > 0:
        n = -n
    mid = (a + b) / 2 - 3.0 * n
    return np.array(relative(pose, (mid[0], mid[1], 0.0))[:2]), float(np.linalg.norm(b - a))


@pytest.mark.parametrize(
    ("pose", "what"),
    [
        ((2.0, 1.5, math.pi / 2), "in front: both walls beside the corridor seen"),
        ((0.6, 2.0, 0.6), "at an angle: one corridor wall and the entrance seen"),
        ((3.5, 3.2, 2.8), "close beside the entrance"),
    ],
)
def test_exit_found_where_the_world_has_it(pose, what):
    world = room()
    mouths = find_exits(segments_seen(world, pose))
    mid, width = true_mouth(world, pose)
    assert mouths, what
    assert np.linalg.norm(mouths[0].mid - mid) < 0.1, what
    assert mouths[0].width == pytest.approx(width, abs=0.06)
    # the normal points out of the room, away from the robot
    assert float(mouths[0].normal @ mouths[0].mid) > 0


@pytest.mark.parametrize("rotation", [0.0, math.pi / 2, 1.1, -2.5])
def test_rotated_rooms_with_walls_parallel_to_the_laser_y_axis(rotation):
    world = room(rotation=rotation)
    pose = (world.sim.start.x, world.sim.start.y, rotation + math.pi / 2)
    mouths = find_exits(segments_seen(world, pose))
    mid, _ = true_mouth(world, pose)
    assert mouths and np.linalg.norm(mouths[0].mid - mid) < 0.1


def test_exit_flush_with_a_side_wall_is_found():
    world = room(exit_side=2, exit_start=0.0, width=0.8)  # the corridor continues the wall x = 4
    pose = (2.0, 1.0, 0.9)
    mouths = find_exits(segments_seen(world, pose))
    mid, width = true_mouth(world, pose)
    assert mouths and np.linalg.norm(mouths[0].mid - mid) < 0.15
    assert mouths[0].width == pytest.approx(width, abs=0.08)


def test_gaps_between_blocks_and_a_corridor_narrower_than_the_robot_are_not_exits():
    blocks = room(exit_start=1.5, width=1.0, blocks=True)
    pose = (2.0, 1.5, math.pi / 2)
    mouths = find_exits(segments_seen(blocks, pose))
    mid, _ = true_mouth(blocks, pose)
    assert len(mouths) == 1 and np.linalg.norm(mouths[0].mid - mid) < 0.1
    narrow = room(width=0.35)
    assert find_exits(segments_seen(narrow, (2.0, 2.0, math.pi / 2))) == []


def test_a_closed_room_has_no_exit():
    walls = np.array([[0, 0, 4, 0], [4, 0, 4, 4], [4, 4, 0, 4], [0, 4, 0, 0]], dtype=float)
    ranges = cast((2.0, 2.0, 0.3), walls, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    points, beams = scan_points(ranges, ANGLE_MIN, ANGLE_INCREMENT, 0.01, 10.0)
    assert find_exits(split_and_merge(points, beams)) == []


def straight_mouth(width=1.0):
    return Mouth(np.array([-width / 2, 0.0]), np.array([width / 2, 0.0]), np.array([0.0, 1.0]))


def test_escape_target_lines_up_in_front_then_follows_the_centre_line():
    mouth = straight_mouth(1.0)  # allows 0.2 m off the centre line (0.5 - 0.3)
    params = EscapeParams()
    facing = math.pi / 2  # the corridor runs along +y
    goal, heading, entering = escape_target((1.5, -2.0, 0.0), mouth, False, params)
    assert not entering and heading == pytest.approx(facing)
    np.testing.assert_allclose(goal, [0.2, -params.approach])  # entry point, clamped to 0.2
    goal, _, entering = escape_target((0.2, -1.0, 0.0), mouth, False, params)
    assert entering  # a 1 m mouth is wide enough to enter at any heading
    np.testing.assert_allclose(goal, [0.0, -params.approach + params.lookahead])
    goal, _, _ = escape_target((0.0, 3.5, facing), mouth, True, params)
    np.testing.assert_allclose(goal, [0.0, params.deep])


def test_a_narrow_mouth_is_entered_only_facing_it_when_so_configured():
    mouth = straight_mouth(0.5)
    params = EscapeParams(sideways_below=0.0)
    _, _, entering = escape_target((0.0, -0.5, 0.0), mouth, False, params)  # sideways: wait
    assert not entering
    _, _, entering = escape_target((0.0, -0.5, math.pi / 2 - 0.1), mouth, False, params)
    assert entering
    _, _, entering = escape_target((0.04, -0.5, math.pi / 2), mouth, False, params)
    assert not entering  # 4 cm off the centre line leaves less than 2 cm beside a jamb


def test_a_narrow_mouth_is_passed_sideways_on_the_side_nearer_the_heading():
    mouth = straight_mouth(0.5)  # the corridor along +y: sideways is 0 or pi
    params = EscapeParams(line_up=0.05, min_gap=0.02, narrow_tilt=0.3, sideways_below=0.55)
    assert pass_heading(0.4, mouth, params) == (0.0, FOOTPRINT_HALF_LENGTH)
    heading, across = pass_heading(2.0, mouth, params)
    assert heading == pytest.approx(math.pi) and across == FOOTPRINT_HALF_LENGTH
    # a corridor along +x: sideways is +-pi / 2; from 0.4 rad, pi / 2 is 1.17 rad away and
    # -pi / 2 1.97 rad
    along_x = Mouth(np.array([0.0, 0.25]), np.array([0.0, -0.25]), np.array([1.0, 0.0]))
    assert pass_heading(0.4, along_x, params) == (pytest.approx(math.pi / 2), 0.1)
    assert pass_heading(-0.4, along_x, params) == (pytest.approx(-math.pi / 2), 0.1)
    # a mouth 0.55 m wide or more is passed facing it, the footprint's width across
    assert pass_heading(0.4, straight_mouth(0.55), params) == (math.pi / 2, FOOTPRINT_HALF_WIDTH)
    assert sideways(straight_mouth(0.549), params) and not sideways(straight_mouth(0.55), params)
    # sideways: 0.25 - 0.1 - 0.02 = 0.13 m to spare across, more than line_up (0.05): 4 cm
    # off the centre line is lined up, 6 cm is not; a tilt of 0.29 rad is
    _, heading, entering = escape_target((0.04, -0.5, 0.29), mouth, False, params)
    assert entering and heading == 0.0
    _, _, entering = escape_target((0.06, -0.5, 0.0), mouth, False, params)
    assert not entering
    # 0.31 rad off, the footprint clears the jambs by 0.25 - (0.1 cos 0.31 + 0.2 sin 0.31) =
    # 0.094 m anyway (tilt_clear 0.06); 0.7 rad off by 0.045 m only: the entry point first
    _, _, entering = escape_target((0.0, -0.5, -0.31), mouth, False, params)
    assert entering
    goal, heading, entering = escape_target((0.0, -0.5, -0.7), mouth, False, params)
    assert not entering and heading == 0.0
    np.testing.assert_allclose(goal, [0.0, -params.approach])  # the entry point first


def sideways_fsm(width: float) -> EscapeFSM:
    """Executing towards a settled ``straight_mouth(width)``, everything around seen."""
    fsm = EscapeFSM(EscapeParams(sideways_below=0.55, look_until=1.0, approach=0.35))
    fsm.seen = np.ones(fsm.params.look_bins, dtype=bool)
    fsm._choose(0.0, replace(straight_mouth(width), verdict="exit"))
    return fsm


def test_a_mouth_passed_sideways_is_turned_to_near_its_entry_and_held_through_it():
    fsm = sideways_fsm(0.5)
    # 2.65 m from the entry point (0, -0.35) and turned 1 rad off: neither lined up nor near,
    # the controller picks the heading on the way
    target = fsm._through_mouth((0.0, -3.0, 1.0), np.array([0.0, -3.0]))
    assert not fsm.entering and target.look is None and (target.x, target.y) == (0.0, -0.35)
    # 0.25 m from it, 0.8 rad off: not lined up yet (0.25 - (0.1 cos 0.8 + 0.2 sin 0.8) =
    # 0.037 m beside the jambs): turned to the pass heading (0, the nearer of 0, pi)
    target = fsm._through_mouth((0.0, -0.6, 0.8), np.array([0.0, -0.6]))
    assert not fsm.entering and target.look == 0.0 and target.a == 0.0
    # lined up (0.2 rad off): entering, the carrot ahead, the heading held
    target = fsm._through_mouth((0.0, -0.6, 0.2), np.array([0.0, -0.6]))
    assert fsm.entering and target.look == 0.0 and target.y == pytest.approx(-0.35 + 1.0)
    # a mouth 0.6 m wide is passed facing it, the heading on the way left to the controller
    wide = sideways_fsm(0.6)
    target = wide._through_mouth((0.0, -0.6, 0.5), np.array([0.0, -0.6]))
    assert target.look is None and target.a == pytest.approx(math.pi / 2)


def test_a_mouth_entered_sideways_is_no_longer_refined():
    fsm = sideways_fsm(0.5)
    moved = replace(straight_mouth(0.5), near=np.array([-0.25, 0.3]), far=np.array([0.25, 0.3]))
    fsm.entering = True  # 1 m before the mouth, before update_until (-0.6 m)
    fsm._refine_mouth(np.array([0.0, -1.0]), [moved], None)
    assert fsm.mouth is not None and fsm.mouth.mid[1] == 0.0
    # not entering yet: a refined estimate is taken
    fsm.entering = False
    fsm._refine_mouth(np.array([0.0, -1.0]), [moved], None)
    assert fsm.mouth is not None and fsm.mouth.mid[1] == pytest.approx(0.3)


def test_fsm_turns_to_look_then_explores_then_executes_then_reaches():
    fsm = EscapeFSM()
    target = fsm.update(0.0, (0.0, 0.0, 0.0), [], None)
    assert fsm.state == "INITIALIZING" and target.a == pytest.approx(fsm.params.scan_turn)
    fsm.update(1.0, (0.0, 0.0, fsm.params.scan_turn), [], np.array([2.0, 0.0]))
    assert fsm.state == "EXPLORING"
    # the turn left a sliver unlooked at (the margin inside the field of view): look there first
    target = fsm.update(1.1, (0.0, 0.0, fsm.params.scan_turn), [], np.array([2.0, 0.0]))
    assert (target.x, target.y) == (0.0, 0.0) and not fsm.seen.all()
    target = fsm.update(1.5, (0.0, 0.0, target.a), [], np.array([2.0, 0.0]))
    assert fsm.seen.all() and (target.x, target.y) == (2.0, 0.0)
    mouth = Mouth(np.array([3.0, -0.5]), np.array([3.0, 0.5]), np.array([1.0, 0.0]))
    target = fsm.update(1.2, (0.0, 0.0, 0.0), [mouth], None)
    assert fsm.state == "EXECUTING"
    # lined up with a mouth not seen to run on yet: the carrot, from view_from in front of it
    p = fsm.params
    assert target.x == pytest.approx(3.0 - p.view_from + p.lookahead) and target.look is None
    fsm.update(9.0, (3.0 + fsm.params.deep, 0.0, 0.0), [], None)
    assert fsm.state == "REACHED"
    assert [s for _, _, s in fsm.transitions] == ["EXPLORING", "EXECUTING", "REACHED"]


def test_fsm_drops_a_mouth_that_turns_out_closed():
    fsm = EscapeFSM()
    mouth = Mouth(np.array([3.0, -0.5]), np.array([3.0, 0.5]), np.array([1.0, 0.0]))
    fsm.update(0.0, (0.0, 0.0, 0.0), [mouth], None)
    for k in range(fsm.params.blocked_scans):
        fsm.update(0.1 * (k + 1), (0.0, 0.0, 0.0), [mouth], np.array([1.0, 0.0]), blocked=True)
    assert fsm.state == "EXPLORING" and fsm.mouth is None
    fsm.update(1.0, (0.0, 0.0, 0.0), [mouth], np.array([1.0, 0.0]))
    assert fsm.state == "EXPLORING"  # the same mouth is not taken again


def test_mouth_blocked_when_a_wall_stands_in_it():
    mouth = Mouth(np.array([2.0, -0.5]), np.array([2.0, 0.5]), np.array([1.0, 0.0]))
    wall = np.column_stack([np.full(50, 1.5), np.linspace(-1, 1, 50)])
    assert mouth_blocked(wall, mouth)
    assert not mouth_blocked(wall + np.array([3.0, 0.0]), mouth)
    assert not mouth_blocked(wall, Mouth(-mouth.near, -mouth.far, -mouth.normal))  # behind: unseen


def test_perceive_gives_the_mouth_in_the_odometry_frame():
    world = load_world("escape_small_exit")
    core = SimCore(world)
    tick = core.observe()
    points, beams = scan_points(tick.ranges, ANGLE_MIN, ANGLE_INCREMENT, 0.01, 10.0)
    odom_pose = (5.0, -1.0, 1.0)  # any odometry frame: the mouth must come out in it
    mouths, centroid = perceive(points, beams, odom_pose)
    mid_robot, _ = true_mouth(world, core.truth)
    c, s = math.cos(1.0), math.sin(1.0)
    expected = np.array([[c, -s], [s, c]]) @ mid_robot + np.array([5.0, -1.0])
    assert mouths and np.linalg.norm(mouths[0].mid - expected) < 0.1
    assert centroid is not None


def test_a_mouth_found_closed_may_be_tried_again_later():
    fsm = EscapeFSM()
    mouth = Mouth(np.array([3.0, -0.5]), np.array([3.0, 0.5]), np.array([1.0, 0.0]))
    fsm.update(0.0, (0.0, 0.0, 0.0), [mouth], None)
    for k in range(fsm.params.blocked_scans):
        fsm.update(0.1 * (k + 1), (0.0, 0.0, 0.0), [mouth], np.array([1.0, 0.0]), blocked=True)
    later = 0.5 + fsm.params.forget_after + 0.1
    fsm.update(later, (0.0, 0.0, 0.0), [mouth], np.array([1.0, 0.0]))
    assert fsm.state == "EXECUTING"


def test_sees_through_a_real_opening_but_not_a_wall_seen_edge_on():
    mouth = Mouth(np.array([2.0, -0.5]), np.array([2.0, 0.5]), np.array([1.0, 0.0]))
    behind = np.column_stack([np.full(50, 5.0), np.linspace(-2, 2, 50)])
    assert sees_through(behind, mouth)  # the corridor's far end, 3 m behind the mouth
    assert sees_through(np.array([[0.0, 3.0]]), mouth)  # nothing returned that way
    wall = np.column_stack([np.full(50, 2.05), np.linspace(-1, 1, 50)])
    assert not sees_through(wall, mouth)


SQUARE = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)


def view(pockets, pose, gap_world, normal_world, exit_start=1.5):
    """The scan from ``pose`` (ranges, angles, which returned) and the gap from
    ``gap_world[0]`` to ``[1]`` (world frame) as a mouth in the robot frame, in a 4 m square
    room whose exit is the top side's gap 1.5-2.5 m from (4, 4)."""
    world = world_from_dict(
        escape_room("t", SQUARE, 2, exit_start, 1.0, 4.0, (2.0, 2.0, 0.0), pockets=pockets)
    )
    ranges = cast(pose, world.walls, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    valid = ranges <= 10.0
    angles = ANGLE_MIN + np.arange(BEAMS) * ANGLE_INCREMENT
    near, far = (np.array(relative(pose, (x, y, 0.0))[:2]) for x, y in gap_world)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    normal = np.array([[c, s], [-s, c]]) @ np.array(normal_world, dtype=float)
    return np.where(valid, ranges, 10.0), angles, valid, Mouth(near, far, normal)


def look(pockets, pose, gap_world, normal_world, exit_start=1.5):
    """``look_through`` the gap (see ``view``)."""
    return look_through(*view(pockets, pose, gap_world, normal_world, exit_start))


EXIT = ([(2.5, 4.0), (1.5, 4.0)], (0.0, 1.0))  # the top side's gap, out of the room is +y
POCKET_BELOW = Pocket(side=0, start=1.5, width=0.8, depth=0.7)  # x 1.5-2.3 at y = 0, 0.7 m deep
POCKET_BELOW_GAP = ([(1.5, 0.0), (2.3, 0.0)], (0.0, -1.0))


def test_a_corridor_that_runs_on_is_an_exit():
    assert look([], (2.0, 2.0, math.pi / 2), *EXIT) == "exit"


def test_a_pocket_as_wide_as_a_corridor_is_a_dead_end():
    assert look([POCKET_BELOW], (2.0, 2.0, -math.pi / 2), *POCKET_BELOW_GAP) == "dead_end"


def test_a_corridor_seen_at_10_degrees_is_not_settled_yet():
    pose = (3.6, 3.72, math.pi)  # the mouth's middle 10 degrees off the line of its wall
    assert math.degrees(math.atan2(4.0 - 3.72, 3.6 - 2.0)) == pytest.approx(10, abs=0.5)
    assert look([], pose, *EXIT) == "unknown"


def test_a_pocket_beside_the_real_exit_is_told_apart_from_it():
    beside = Pocket(side=2, start=0.5, width=0.7, depth=0.6)  # x 3.5-2.8 at y = 4, next to the exit
    pose = (2.6, 1.5, math.pi / 2)
    assert look([beside], pose, *EXIT) == "exit"
    assert look([beside], pose, [(3.5, 4.0), (2.8, 4.0)], (0.0, 1.0)) == "dead_end"


def test_find_exits_takes_a_pocket_for_a_mouth_that_look_through_then_rejects():
    world = world_from_dict(
        escape_room("t", SQUARE, 2, 1.5, 1.0, 4.0, (2.0, 2.0, 0.0), pockets=[POCKET_BELOW])
    )
    mouths = find_exits(segments_seen(world, (2.0, 2.0, -math.pi / 2)))
    assert any(abs(m.width - 0.8) < 0.1 and m.mid[0] > 1.5 for m in mouths)  # it looks like one


def test_a_dead_end_rules_out_only_mouths_as_wide_as_it():
    fsm = EscapeFSM()
    wide = Mouth(np.array([3.0, -0.9]), np.array([3.0, 0.8]), np.array([1.0, 0.0]), "dead_end")
    real = Mouth(np.array([3.0, -0.5]), np.array([3.0, 0.4]), np.array([1.0, 0.0]))
    fsm.update(0.0, (0.0, 0.0, 0.0), [wide], None)
    assert fsm.state == "INITIALIZING" and len(fsm.dead_ends) == 1  # never taken
    fsm.update(0.1, (0.0, 0.0, 0.0), [wide, real], None)
    assert fsm.state == "EXECUTING" and fsm.mouth is real  # 0.1 m off, but 0.8 m narrower
    again = Mouth(wide.near + 0.05, wide.far + 0.05, wide.normal)
    assert fsm._dead(again)


def test_a_corridor_at_41_degrees_is_settled_by_its_side_wall_running_on():
    # from (0.6, 2.4) the mouth's middle (2, 4) is 41 degrees off its normal: a ray through the
    # near jamb (1.5, 4) meets the far corridor wall (x = 2.5) at y = 2.4 + 1.6 * 1.9 / 0.9
    pose = (0.6, 2.4, 0.9)
    assert math.degrees(math.atan2(2.0 - 0.6, 4.0 - 2.4)) == pytest.approx(41, abs=0.5)
    ranges, angles, valid, mouth = view([], pose, *EXIT)
    reach = 2.4 + 1.6 * 1.9 / 0.9 - 4.0
    assert seen_depth(ranges, angles, valid, mouth) == pytest.approx(reach, abs=0.05)
    assert reach > EscapeParams().pocket_depth and look([], pose, *EXIT) == "exit"


def test_a_pocket_at_the_same_angle_shows_no_more_than_its_depth():
    pose = (0.6, 1.6, -0.9)  # the pocket below seen as the corridor above was, mirrored
    ranges, angles, valid, mouth = view([POCKET_BELOW], pose, *POCKET_BELOW_GAP)
    assert 0.3 < seen_depth(ranges, angles, valid, mouth) <= POCKET_BELOW.depth + 1e-6
    assert look([POCKET_BELOW], pose, *POCKET_BELOW_GAP) != "exit"


def test_a_jambs_own_wall_seen_edge_on_does_not_block_its_mouth():
    mouth = Mouth(np.array([2.0, 3.5]), np.array([2.0, 4.5]), np.array([1.0, 0.0]))
    wall = np.column_stack([np.full(200, 2.0), np.linspace(0.0, 3.5, 200)])  # up to the jamb
    robot = np.array([1.7, 0.0])  # the mouth's middle 4.0 m away, 4 degrees off the wall
    points = wall - robot
    seen = Mouth(mouth.near - robot, mouth.far - robot, mouth.normal)
    bearing = math.atan2(seen.mid[1], seen.mid[0])
    near_sight = np.abs(np.arctan2(points[:, 1], points[:, 0]) - bearing) < 0.03
    nearer = np.hypot(points[:, 0], points[:, 1]) < np.linalg.norm(seen.mid) - 0.15
    assert np.any(near_sight & nearer)  # the wall runs along the line of sight, in front
    assert not mouth_blocked(points, seen)
    ahead = np.array([0.0, 4.0])  # seen from in front, a wall standing in it does block it
    across = np.column_stack([np.full(20, 1.5), np.linspace(3.6, 4.4, 20)]) - ahead
    assert mouth_blocked(across, Mouth(mouth.near - ahead, mouth.far - ahead, mouth.normal))


def test_looked_along_marks_the_field_of_view():
    seen = np.zeros(72, dtype=bool)
    looked_along(seen, 1.0, 2.0)
    assert np.array_equal(seen, np.abs(bin_bearings(72) - 1.0) <= 2.0)


def test_the_look_heading_reaches_as_far_behind_as_it_may_and_keeps_a_sweep_going():
    seen = np.zeros(72, dtype=bool)
    looked_along(seen, 0.0, 2.0)  # behind, 2.28 rad, is unseen
    heading = look_heading(0.0, seen, 1.8, 2.0)
    assert heading is not None and abs(heading) == pytest.approx(1.8, abs=0.06)
    looked_along(seen, -1.0, 2.0)  # half-way through a sweep to the right
    left = np.sum(np.abs(bin_bearings(72)[~seen] - 1.8) <= 2.0)
    right = np.sum(np.abs(np.angle(np.exp(1j * (bin_bearings(72)[~seen] + 1.8)))) <= 2.0)
    assert right < left  # the other side has more to show now ...
    assert look_heading(0.0, seen, 1.8, 2.0, current=-1.8) == -1.8  # ... but the sweep goes on


def test_the_look_heading_standing_sees_all_that_is_unseen_or_nothing_when_all_is_seen():
    seen = np.zeros(72, dtype=bool)
    looked_along(seen, 0.0, 2.0)
    heading = look_heading(0.0, seen, math.pi, 2.0)
    assert heading is not None
    gap = np.abs(np.angle(np.exp(1j * (bin_bearings(72)[~seen] - heading))))
    assert gap.max() <= 2.0  # one heading shows the whole unseen sector
    assert look_heading(0.0, seen, 0.0, 2.0) is None  # out of reach: face the travel
    assert look_heading(0.0, np.ones(72, dtype=bool), math.pi, 2.0) is None


def test_on_the_way_to_an_unsettled_mouth_the_robot_looks_around_not_to_an_exit():
    fsm = EscapeFSM()
    far = Mouth(np.array([5.0, 2.0]), np.array([5.0, 3.0]), np.array([1.0, 0.0]))  # not lined up
    target = fsm.update(0.0, (0.0, 0.0, 0.0), [far], None)
    assert fsm.state == "EXECUTING" and target.look is not None
    off = abs(target.look - math.atan2(target.y, target.x))  # from the travel to the entry point
    assert off == pytest.approx(fsm.params.look_reach, abs=0.1)
    fsm = EscapeFSM()
    target = fsm.update(0.0, (0.0, 0.0, 0.0), [replace(far, verdict="exit")], None)
    assert target.look is None  # a corridor seen to run on: straight there


def test_a_turned_estimate_of_the_chosen_mouth_does_not_replace_it():
    fsm = EscapeFSM()
    chosen = Mouth(np.array([3.0, -0.5]), np.array([3.0, 0.5]), np.array([1.0, 0.0]))
    fsm.update(0.0, (0.0, 0.0, 0.0), [chosen], None)
    c, s = math.cos(0.6), math.sin(0.6)
    turn = np.array([[c, -s], [s, c]])
    mid = chosen.mid
    turned = Mouth(
        mid + turn @ (chosen.near - mid), mid + turn @ (chosen.far - mid), turn @ chosen.normal
    )
    fsm.update(0.1, (0.0, 0.0, 0.0), [turned], None)
    assert fsm.mouth is not None and np.allclose(fsm.mouth.normal, chosen.normal)
    step = np.array([0.0, 0.05])
    shifted = Mouth(chosen.near + step, chosen.far + step, chosen.normal)
    fsm.update(0.2, (0.0, 0.0, 0.0), [shifted], None)
    assert np.allclose(fsm.mouth.near, shifted.near)  # a refinement facing the same way


def test_an_unsettled_mouth_gives_way_to_one_seen_deeper_than_a_pocket():
    fsm = EscapeFSM()
    shallow = Mouth(np.array([3.0, -0.5]), np.array([3.0, 0.5]), np.array([1.0, 0.0]), depth=0.4)
    fsm.update(0.0, (0.0, 0.0, 0.0), [shallow], None)
    deep = Mouth(np.array([-0.5, 3.0]), np.array([0.5, 3.0]), np.array([0.0, 1.0]), depth=1.3)
    fsm.update(0.1, (0.0, 0.0, 0.0), [shallow, deep], None)
    assert fsm.mouth is deep and "deeper than a pocket" in fsm.changes[-1][1]


def test_exploring_keeps_to_where_it_set_off_for():
    fsm = EscapeFSM(state="EXPLORING")
    fsm.seen = np.ones(fsm.params.look_bins, dtype=bool)
    target = fsm.update(0.0, (0.0, 0.0, 0.0), [], np.array([3.0, 0.0]))
    assert (target.x, target.y) == (3.0, 0.0)
    target = fsm.update(1.0, (0.5, 0.0, 0.0), [], np.array([0.5, 3.0]))  # a new view ...
    assert (target.x, target.y) == (3.0, 0.0)  # ... does not turn it round
    later = fsm.params.explore_s + 0.1
    target = fsm.update(later, (1.0, 0.0, 0.0), [], np.array([1.0, 3.0]))
    assert (target.x, target.y) == (1.0, 3.0)  # too long on the way: the newest view


def test_inside_a_corridor_its_middle_is_where_the_laser_sees_it():
    # a corridor along +x between walls at y = -0.3 and y = 0.5, the robot 0.6 m in at y = 0;
    # the mouth was taken 0.1 m off: its middle at (0, 0) instead of (0, 0.1)
    xs = np.linspace(0.0, 3.0, 100)
    walls = np.vstack(
        [np.column_stack([xs, np.full(100, -0.3)]), np.column_stack([xs, np.full(100, 0.5)])]
    )
    robot = np.array([0.6, 0.0])
    mouth = Mouth(np.array([0.0, -0.4]) - robot, np.array([0.0, 0.4]) - robot, np.array([1.0, 0.0]))
    assert mouth.tangent @ np.array([0.0, 1.0]) == pytest.approx(1.0)
    assert corridor_middle(walls - robot, mouth) == pytest.approx(0.1, abs=0.01)
    one_side = walls[walls[:, 1] > 0] - robot
    assert corridor_middle(one_side, mouth) is None  # one wall seen: no middle
