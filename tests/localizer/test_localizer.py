"""The localizer with the simulator core in a loop (no middleware), against the sim's truth."""

import math

from common.geometry import compose, relative, wrap_angle
from common.world import World, world_from_dict
from pico.localizer_bench import drive, localize_tick
from pico.route import HOSPITAL_ROUTE, RouteFollower
from services.localizer.localizer import Localizer
from services.sim.core import SimCore
from worlds import load_world

HOSPITAL = load_world("hospital")


def error(estimate, truth):
    return math.hypot(estimate.mu[0] - truth[0], estimate.mu[1] - truth[1])


def test_a_drive_through_the_hallway_and_room_0_meets_the_accuracy_targets():
    result = drive(HOSPITAL, seed=5, route=HOSPITAL_ROUTE[:4])
    summary = result.summary()
    assert result.finished and result.collisions == 0
    assert result.tracking_from == 0.0
    # measured: rms 0.71 mm, max 2.3 mm, yaw rms 0.34 mrad; about 3x that is allowed
    assert summary["rms_xy_m"] <= 0.0025 and summary["max_xy_m"] <= 0.007
    assert summary["rms_yaw_rad"] <= 0.001
    assert summary["statuses"] == {"tracking": len(result.position_errors)}


def run_until(core, localizer, follower, done, limit_s):
    """Step sim and localizer, driving on truth, until ``done(estimate, tick)``."""
    tick = core.observe()
    stop = tick.stamp + limit_s
    while tick.stamp < stop:
        estimate, _ = localize_tick(localizer, tick)
        if done(estimate, tick):
            return estimate, tick
        core.set_command(*follower.command(tick.truth))
        tick = core.step()
    raise AssertionError(f"not done within {limit_s} s (status {localizer.status})")


def test_a_kidnapped_robot_is_reported_lost_and_found_again():
    core, localizer = SimCore(HOSPITAL, seed=2), Localizer(HOSPITAL)
    follower = RouteFollower(HOSPITAL_ROUTE[:2])  # into room 0
    run_until(core, localizer, follower, lambda e, t: follower.done, 30.0)
    # carry the robot 0.5 m away and turn it: odometry does not see this
    core.truth = compose(core.truth, (0.3, 0.4, 0.4))
    follower = RouteFollower([(1.9, 3.0)])
    seen = []

    def recovered(estimate, tick):
        seen.append((estimate.status, error(estimate, tick.truth)))
        return estimate.status == "tracking" and "lost" in [s for s, _ in seen]

    estimate, tick = run_until(core, localizer, follower, recovered, 6.0)
    assert error(estimate, tick.truth) < 0.002  # measured 0.6 mm
    assert abs(wrap_angle(estimate.mu[2] - tick.truth[2])) < math.radians(1.0)
    lost_at = [s for s, _ in seen].index("lost")
    assert lost_at <= 45  # within 1.5 s of simulated time
    assert localizer.times_lost == 1


def test_a_robot_carried_across_the_map_is_lost_within_2_s_and_found_again_while_turning():
    core, localizer = SimCore(HOSPITAL, seed=5), Localizer(HOSPITAL)
    tick = core.observe()
    assert localize_tick(localizer, tick)[0].status == "tracking"
    core.teleport((6.0, 4.5, 1.0))  # from the start area into the hallway's far end
    statuses, wrong_s = [], 0.0
    while tick.stamp < 12.0:
        tick = core.step()
        estimate, _ = localize_tick(localizer, tick)
        statuses.append(estimate.status)
        off = error(estimate, tick.truth) > 0.3
        if estimate.status == "tracking" and off:
            wrong_s += 1 / 30
        if estimate.status == "tracking" and not off and "lost" in statuses:
            break
        # what the supervisor asks for while the localizer searches: turn on the spot
        core.set_command(0.0, 0.0, 0.0 if estimate.status == "tracking" else 0.6)
    assert "lost" in statuses and wrong_s <= 2.0
    assert estimate.status == "tracking" and error(estimate, tick.truth) < 0.002  # measured 0.4 mm
    assert abs(wrap_angle(estimate.mu[2] - tick.truth[2])) < math.radians(1.0)
    assert tick.stamp <= 10.0


def test_a_localizer_started_in_the_middle_of_a_drive_finds_the_pose_without_the_start_area():
    core = SimCore(HOSPITAL, seed=3)
    follower = RouteFollower(HOSPITAL_ROUTE[:5])  # to room 1, far from the start area
    run_until(core, Localizer(HOSPITAL), follower, lambda e, t: follower.done, 60.0)
    fresh = Localizer(HOSPITAL)
    estimate, tick = run_until(
        core, fresh, RouteFollower([]), lambda e, t: e.status == "tracking", 3.0
    )
    assert error(estimate, tick.truth) < 0.002  # measured 0.2 mm
    assert fresh.start_area_failed  # it had to search the whole map


def test_scans_correct_only_after_enough_motion_or_time_and_predict_in_between():
    core, localizer = SimCore(HOSPITAL, seed=4), Localizer(HOSPITAL)
    p = localizer.params
    follower = RouteFollower(HOSPITAL_ROUTE[:2])
    tick = core.observe()
    last_fix, previous = None, None  # (stamp, odometry) of the last correction; last estimate
    gaps = []
    while not follower.done and tick.stamp < 30.0:
        estimate, _ = localize_tick(localizer, tick)
        assert estimate.status == "tracking"
        if last_fix is not None:
            stamp, odom = last_fix
            moved = math.hypot(tick.odom[0] - odom[0], tick.odom[1] - odom[1])
            turned = abs(wrap_angle(tick.odom[2] - odom[2]))
            due = (
                moved >= p.correct_distance
                or turned >= p.correct_angle
                or tick.stamp - stamp >= p.correct_interval - 1e-9
            )
            assert estimate.corrected == due
        if estimate.corrected:
            if last_fix is not None:
                gaps.append(tick.stamp - last_fix[0])
            last_fix = (tick.stamp, tick.odom)
        else:  # the prediction alone: the last estimate moved by the odometry step
            pose, odom_before = previous
            expected = compose(pose, relative(odom_before, tick.odom))
            assert math.hypot(expected[0] - estimate.mu[0], expected[1] - estimate.mu[1]) < 1e-9
            assert abs(wrap_angle(expected[2] - estimate.mu[2])) < 1e-9
        previous = (tuple(estimate.mu), tick.odom)
        core.set_command(*follower.command(tick.truth))
        tick = core.step()
    assert follower.done
    assert 0 < len(gaps) < 0.8 * tick.stamp * 30  # well under one correction per scan
    assert max(gaps) <= p.correct_interval + 1e-9


def hallway(box: bool) -> World:
    """A 10 x 2 m hallway along x with a room above its middle behind a closed door (|x| <=
    0.5 on y = 1), the start area in the middle, the robot facing the door. Without ``box`` the
    hallway with its door shut looks the same turned half round: facing the wall at y = -1.
    With it, a box in the bottom-right end tells the two apart."""
    xy = [(-5, -1), (5, -1), (5, 1), (-5, 1), (-0.5, 1), (0.5, 1), (-2, 1), (2, 1),
          (-2, 4), (2, 4), (-0.4, -0.4), (0.4, -0.4), (0.4, 0.4), (-0.4, 0.4),
          (4.0, -1.0), (4.6, -1.0), (4.6, -0.6), (4.0, -0.6)]  # fmt: skip
    walls = [[0, 1], [1, 2], [2, 5], [4, 3], [3, 0], [6, 8], [8, 9], [9, 7]]
    raw = {
        "points": [{"x": x, "y": y} for x, y in xy],
        "walls": walls + ([[14, 15], [15, 16], [16, 17], [17, 14]] if box else []),
        "doors": [[[4, 5]]],
        "start_area": [[[10, 11], [11, 12], [12, 13], [13, 10]]],
        "sim": {"start": {"x": 0.1, "y": 0.0, "a": math.pi / 2}, "doors_closed": [0]},
    }
    return world_from_dict(raw, "hallway")


def turn_until_sure(world: World, seconds: float) -> tuple[list[str], float, float]:
    """Turn on the spot while the localizer is not tracking: its statuses, the longest time
    tracking more than 0.3 m or 0.3 rad off (s), and the error when it first tracked."""
    core, localizer = SimCore(world, seed=6), Localizer(world)
    tick, statuses, wrong_s, first = core.observe(), [], 0.0, math.inf
    while tick.stamp < seconds:
        estimate, _ = localize_tick(localizer, tick)
        statuses.append(estimate.status)
        off = (
            error(estimate, tick.truth) > 0.3
            or abs(wrap_angle(estimate.mu[2] - tick.truth[2])) > 0.3
        )
        if estimate.status == "tracking":
            wrong_s += off / 30
            first = min(first, error(estimate, tick.truth)) if first == math.inf else first
        core.set_command(0.0, 0.0, 0.0 if estimate.status == "tracking" else 0.6)
        tick = core.step()
    return statuses, wrong_s, first


def test_a_hallway_that_looks_the_same_both_ways_with_its_door_shut_gives_no_confident_pose():
    statuses, wrong_s, _ = turn_until_sure(hallway(box=False), 10.0)
    assert wrong_s == 0.0
    assert statuses[-1] == "initializing"  # not sure, and says so, after 10 s of turning


def test_with_one_thing_to_tell_the_ends_apart_the_turn_finds_the_right_pose():
    statuses, wrong_s, first = turn_until_sure(hallway(box=True), 10.0)
    assert wrong_s == 0.0
    assert "tracking" in statuses and first < 0.05


def test_a_restarted_localizer_goes_on_from_its_last_pose_within_a_second():
    core = SimCore(HOSPITAL, seed=3)
    follower = RouteFollower(HOSPITAL_ROUTE[:5])  # to room 1, far from the start area
    first = Localizer(HOSPITAL)
    estimate, tick = run_until(core, first, follower, lambda e, t: follower.done, 60.0)
    saved = ((float(estimate.mu[0]), float(estimate.mu[1]), float(estimate.mu[2])), tick.odom)
    core.set_command(0.3, 0.0, 0.4)  # it drives on while the localizer restarts
    for _ in range(15):
        tick = core.step()
    fresh = Localizer(HOSPITAL)
    fresh.resume(*saved)
    estimate, found = run_until(
        core, fresh, RouteFollower([]), lambda e, t: e.status == "tracking", 1.0
    )
    assert error(estimate, found.truth) < 0.002  # measured 0.3 mm
    assert fresh.searches == 1 and not fresh.start_area_failed  # the box around the hint only


def test_a_hint_that_does_not_fit_the_scan_is_dropped_for_the_usual_search():
    core = SimCore(HOSPITAL, seed=3)
    localizer = Localizer(HOSPITAL)
    localizer.resume((6.0, 4.5, 1.0), (0.0, 0.0, 0.0))  # far from where it stands (the start)
    estimate, tick = run_until(
        core, localizer, RouteFollower([]), lambda e, t: e.status == "tracking", 3.0
    )
    assert error(estimate, tick.truth) < 0.002  # measured 0.5 mm
    assert localizer.searches >= 2
