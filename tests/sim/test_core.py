import copy
import math

import numpy as np
import pytest

from common.geometry import footprint_clearance
from common.world import WorldError, world_from_dict
from services.sim.core import (
    ANGLE_INCREMENT,
    ANGLE_MIN,
    BEAMS,
    DT,
    MAX_VA,
    MAX_VX,
    MAX_VY,
    BaseParams,
    SimCore,
    body_motion,
    brake,
    clip_command,
)
from tests.conftest import door_room, square_room

QUIET = {"laser": 0.0, "odom_trans": 0.0, "odom_rot": 0.0, "odom_bias": 0.0}


def run(core: SimCore, ticks: int, command=None):
    last = None
    for _ in range(ticks):
        if command is not None:
            core.set_command(*command)
        last = core.step()
    return last


def test_each_speed_component_is_clipped_on_its_own():
    assert clip_command(2.0, -3.0, 5.0) == (MAX_VX, -MAX_VY, MAX_VA)
    assert clip_command(0.1, -0.2, -0.3) == (0.1, -0.2, -0.3)
    core = SimCore(square_room(8.0, noise=QUIET))
    run(core, 30, (2.0, 0.0, 0.0))
    assert core.truth[0] == pytest.approx(30 * DT * MAX_VX, rel=1e-9)


def test_body_motion_integrates_a_constant_twist_exactly():
    # a quarter circle of radius 1 m: vx = 1 m/s, va = pi/2 rad/s for 1 s
    dx, dy, da = body_motion(1.0, 0.0, math.pi / 2, 1.0)
    r = 1.0 / (math.pi / 2)
    assert (dx, dy, da) == pytest.approx((r, r, math.pi / 2))


def test_a_command_holds_until_the_watchdog_brakes_the_base_to_a_stop():
    core = SimCore(square_room(8.0, noise=QUIET))  # watchdog 0.067 s, braking 10 m/s^2
    core.set_command(0.5, 0.0, 1.0)
    # full speed for every tick that starts within 0.067 s of the command: 0, 1/30, 2/30
    tick = run(core, 3)
    assert core.truth[0] == pytest.approx(0.5 * 3 * DT, abs=2e-3)  # (an arc: turning too)
    assert tick.events == []
    full = core.distance
    # then 10 m/s^2 takes 1/3 m/s off per tick, 10 rad/s^2 takes 1/3 rad/s: 1/6, 0 m/s
    tick = run(core, 1)
    assert [e.kind for e in tick.events] == ["watchdog"]
    run(core, 10)
    assert core.command == (0.0, 0.0, 0.0)
    assert core.distance - full == pytest.approx((1 / 6) * DT, rel=1e-4)  # (chords)
    # killed right after its last command: the base stood within 0.14 s, 0.039 m on
    assert core.distance - 0.5 * DT == pytest.approx(0.5 * 2 * DT + (1 / 6) * DT, rel=1e-4)
    stood = core.distance
    run(core, 30)
    assert core.distance == stood  # and stays
    core.set_command(0.3, 0.0, 0.0)  # a command again: it drives at once
    run(core, 1)
    assert core.distance == pytest.approx(stood + 0.3 * DT)


def test_braking_slows_the_linear_velocity_along_its_direction_and_never_past_zero():
    base = BaseParams(brake_linear=3.0, brake_angular=6.0)
    vx, vy, va = brake((0.3, 0.4, -0.5), base, 0.1)  # 0.5 m/s less 0.3: 0.2 m/s, same way
    assert (vx, vy) == pytest.approx((0.12, 0.16)) and va == pytest.approx(0.0)
    assert brake((0.01, 0.0, 0.2), base, 0.1) == (0.0, 0.0, 0.0)
    assert brake((0.0, 0.0, 1.0), base, 0.1)[2] == pytest.approx(0.4)


def test_driving_into_a_wall_stops_at_contact_and_counts_one_collision():
    core = SimCore(square_room(2.0, noise=QUIET))  # wall at x = 1, footprint front at x + 0.1
    events = []
    for _ in range(90):
        core.set_command(0.5, 0.0, 0.0)
        events += core.step().events
    assert core.truth[0] == pytest.approx(0.9, abs=0.5 * DT / 2**8)
    assert core.truth[0] < 0.9
    assert core.collisions == 1
    assert [e.kind for e in events] == ["collision"]
    assert footprint_clearance(core.truth, core.obstacles) > 0.0
    run(core, 30, (-0.5, 0.0, 0.0))  # backing off is free and starts no new contact
    run(core, 60, (0.5, 0.0, 0.0))  # a second approach is a second contact
    assert core.collisions == 2
    assert core.min_clearance < 1e-3


def test_laser_sees_the_room_with_bounded_uniform_noise_and_zero_for_no_return():
    core = SimCore(square_room(4.0))
    angles = ANGLE_MIN + np.arange(BEAMS) * ANGLE_INCREMENT
    exact = np.minimum(
        2.0 / np.maximum(np.abs(np.cos(angles)), 1e-12),
        2.0 / np.maximum(np.abs(np.sin(angles)), 1e-12),
    )
    ranges = core.observe().ranges
    assert ranges.dtype == np.float32 and ranges.shape == (1000,)
    error = ranges - exact
    assert np.abs(error).max() <= 0.01 + 1e-6
    assert error.std() > 0.003  # uniform on +-1 cm has std 5.8 mm
    big = square_room(30.0)  # every wall beyond range_max: no returns at all
    assert np.all(SimCore(big).observe().ranges == 0.0)


def _world_with(**extra):
    h = 3.0
    points = [{"x": -h, "y": -h}, {"x": h, "y": -h}, {"x": h, "y": h}, {"x": -h, "y": h}]
    data = {"points": points, "walls": [[0, 1], [1, 2], [2, 3], [3, 0]]}
    sim = extra.pop("sim")
    data.update(extra)
    data["sim"] = {"noise": QUIET, **sim}
    return world_from_dict(data)


def test_mover_waits_for_the_robot_then_walks_and_pauses_beside_it():
    mover = {
        "length": 0.4,
        "width": 0.4,
        "velocity": 0.5,
        "trigger_radius": 2.0,
        "repeat": False,
        "init_pose": [2.5, 0.0, math.pi],
        "final_pose": [-2.5, 0.0, math.pi],
    }
    core = SimCore(_world_with(sim={"start": {"x": -1.0, "y": 0.5, "a": 0.0}, "movers": [mover]}))
    run(core, 30)
    assert (core.movers[0].x, core.movers[0].y) == (2.5, 0.0)  # robot 3.5 m away: not triggered
    run(core, 120, (0.5, 0.0, 0.0))  # robot drives to (1, 0.5), 1.6 m from the mover
    assert core.movers[0].triggered and core.movers[0].x < 2.5
    pause = math.hypot(0.4, 0.4) / 2 + 0.3
    run(core, 300)
    m = core.movers[0]
    gap = math.hypot(m.x - core.truth[0], m.y - core.truth[1])
    # it stopped at the step that took it within the pause distance (a step: 0.5 m/s * DT) and
    # waits there beside the robot, which stands half a metre from its path
    assert not m.done and pause - 0.5 * DT < gap <= pause
    held = (m.x, m.y)
    run(core, 60)
    assert (core.movers[0].x, core.movers[0].y) == held
    # park the robot on the mover's path: it must stop short of it
    near = {**mover, "trigger_radius": 3.0}
    core2 = SimCore(_world_with(sim={"start": {"x": 0.0, "y": 0.0, "a": 0.0}, "movers": [near]}))
    run(core2, 400)
    m2 = core2.movers[0]
    assert m2.x > 0.0 and math.hypot(m2.x, m2.y) == pytest.approx(pause, abs=0.5 * DT + 1e-9)
    assert core2.collisions == 0


def test_mover_with_repeat_goes_back_and_forth():
    mover = {
        "length": 0.2,
        "width": 0.2,
        "velocity": 1.0,
        "trigger_radius": 10.0,
        "repeat": True,
        "init_pose": [1.0, 2.0, 0.0],
        "final_pose": [2.0, 2.0, 0.0],
    }
    core = SimCore(_world_with(sim={"start": {"x": -2.0, "y": -2.0, "a": 0.0}, "movers": [mover]}))
    xs = []
    for _ in range(150):
        core.step()
        xs.append(core.movers[0].x)
    assert max(xs) == pytest.approx(2.0) and min(xs[40:]) < 1.1  # reached final, came back


def test_closed_door_blocks_until_opened_nearby_and_slides_at_0_3_m_s():
    def world(start_x):
        return door_room(1.0, 0.6, start_x, noise=QUIET)

    far = SimCore(world(-1.0))  # 2 m from the door: a request does nothing
    assert far.open_doors_near_robot() == []
    core = SimCore(world(0.2))  # 0.8 m from the door line
    ahead = BEAMS // 2
    assert core.observe().ranges[ahead] == pytest.approx(0.8, abs=1e-3)
    assert core.open_doors_near_robot() == [0]
    run(core, 60)  # 2 s: 0.6 m of the 1.2 m panel has slid away, from its first end (y = -0.6)
    solid = core.doors[0].solid()
    assert solid[0, 1] == pytest.approx(-0.6 + 0.3 * 60 * DT, abs=1e-9)
    assert core.observe().ranges[ahead] == pytest.approx(0.8, abs=1e-3)  # y = 0 still covered
    run(core, 61)
    assert core.doors[0].state == "open"
    assert core.observe().ranges[ahead] == pytest.approx(2.8, abs=1e-3)  # through to the far wall


def _odometry_error(distance_m: float, seed: int) -> float:
    core = SimCore(square_room(40.0), seed=seed)
    ticks = int(distance_m / (0.5 * DT))
    for k in range(ticks):
        core.set_command(0.5, 0.0, 0.4 * math.sin(k / 40))
        core.step()
    ox, oy, _ = core.odometry.pose  # odometry starts at (0, 0, 0) at the start pose (0, 0, 0)
    return math.hypot(ox - core.truth[0], oy - core.truth[1])


def test_odometry_drift_grows_with_distance():
    short = [_odometry_error(1.0, seed) for seed in range(8)]
    long = [_odometry_error(10.0, seed) for seed in range(8)]
    assert np.median(long) > 3 * np.median(short)
    assert 0.0 < np.median(short) < 0.05


def test_standing_still_adds_no_drift_and_runs_are_reproducible():
    core = SimCore(square_room(4.0), seed=3)
    run(core, 100)
    assert core.odometry.pose == (0.0, 0.0, 0.0)
    a, b = SimCore(square_room(4.0), seed=5), SimCore(square_room(4.0), seed=5)
    ta, tb = run(a, 50, (0.2, 0.1, 0.3)), run(b, 50, (0.2, 0.1, 0.3))
    np.testing.assert_array_equal(ta.ranges, tb.ranges)
    assert ta.odom == tb.odom


def test_a_teleport_moves_the_robot_and_not_its_odometry():
    core = SimCore(square_room(6.0, noise=QUIET))
    run(core, 15, (0.3, 0.0, 0.0))
    core.set_command(0.0, 0.0, 0.0)
    odom_before = core.odometry.pose
    core.teleport((-1.5, 1.0, 2.0))
    assert core.truth == (-1.5, 1.0, 2.0)
    assert core.teleports == 1
    tick = core.step()  # standing still: odometry goes on from where it was
    assert tick.odom == pytest.approx(odom_before)
    assert tick.truth[:2] == pytest.approx((-1.5, 1.0))
    with pytest.raises(ValueError, match="touch"):
        core.teleport((2.95, 0.0, 0.0))  # the footprint would cross the wall at x = 3
    with pytest.raises(ValueError, match="finite"):
        core.teleport((math.nan, 0.0, 0.0))
    assert core.truth == (-1.5, 1.0, 2.0)


def test_the_worlds_teleports_happen_at_their_tick_and_a_blocked_one_is_reported():
    world = square_room(6.0, noise=QUIET, teleports=[{"at_s": 0.5, "x": 1.0, "y": 1.0, "a": 0.5}])
    core = SimCore(world)
    run(core, 14)  # 14 ticks: 0.467 s
    assert core.truth[:2] == pytest.approx((0.0, 0.0))
    run(core, 2)  # the step that starts at 0.5 s carries it
    assert core.truth == pytest.approx((1.0, 1.0, 0.5))
    # a teleport onto an object in the world file is refused when the file is read
    raw = copy.deepcopy(world.raw)
    raw["sim"]["objects"] = [{"polygon": [[1.8, 1.8], [2.2, 1.8], [2.2, 2.2], [1.8, 2.2]]}]
    raw["sim"]["teleports"] = [{"at_s": 1.0, "x": 2.0, "y": 2.0}]
    with pytest.raises(WorldError, match=r"sim\.teleports\[0\].*sim\.objects\[0\]"):
        world_from_dict(raw, "room")
