"""Several robots in one world (``sim.robots``, a fleet's simulator core), on hand-worked
cases: each robot's footprint is in the others' scans and stops them on contact, counted apart
from wall contacts; movers see the nearest robot; each robot has its own command, watchdog and
noise; the first robot's run is the one-robot world's when the others never meet it; and the
world file refuses what cannot be a fleet's start, naming the entry."""

import math

import numpy as np
import pytest

from common.world import Noise, world_from_dict
from services.sim.body import Body, move_until_contact
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, DT, SimCore
from services.sim.odometry import DriftingOdometry
from tests.conftest import QUIET, at, fleet_room, square_room


def beam(angle):
    return round((angle - ANGLE_MIN) / ANGLE_INCREMENT)


def test_each_robot_sees_the_others_footprint_in_its_scan():
    # a at the origin facing +x; b 2 m ahead facing +x: its back face is at x = 1.9
    core = SimCore(fleet_room([at("a", 0.0, 0.0), at("b", 2.0, 0.0)]))
    ticks = core.observe_all()
    assert ticks[0].ranges[beam(0.0)] == pytest.approx(1.9, abs=1e-5)
    assert ticks[1].ranges[beam(0.0)] == pytest.approx(2.0, abs=1e-5)  # the wall at x = 4
    # a's beam at 0.1 rad passes b's side (|y| <= 0.2) at x = 1.9: y = 1.9 tan 0.1 = 0.19
    angle = ANGLE_MIN + beam(0.1) * ANGLE_INCREMENT
    assert ticks[0].ranges[beam(0.1)] == pytest.approx(1.9 / math.cos(angle), abs=1e-5)
    alone = SimCore(fleet_room([at("a", 0.0, 0.0)])).observe()
    assert alone.ranges[beam(0.0)] == pytest.approx(4.0, abs=1e-5)


def test_a_robot_driving_into_another_stops_at_contact_and_counts_it_apart():
    core = SimCore(fleet_room([at("a", 0.0, 0.0), at("b", 1.0, 0.0)]))
    for _ in range(90):  # 0.5 m/s for 3 s: 1.5 m asked, 0.8 m free (fronts at 0.1 and 0.9)
        core.set_command(0.5, 0.0, 0.0, robot=0)
        ticks = core.step_all()
    a, b = core.bodies
    assert a.truth[0] == pytest.approx(0.8, abs=0.5 * DT / 1024 + 1e-9)
    assert a.truth[0] < 0.8
    assert (a.robot_contacts, a.collisions, b.robot_contacts, b.collisions) == (1, 0, 0, 0)
    assert b.truth == (1.0, 0.0, 0.0)  # a pushes nothing
    assert a.min_robot_clearance < 1e-3 and a.min_clearance == pytest.approx(3.1, abs=1e-3)
    assert ticks[0].events == []  # the contact was told once, when it began
    kinds = []
    core = SimCore(fleet_room([at("a", 0.0, 0.0), at("b", 1.0, 0.0)]))
    for _ in range(60):
        core.set_command(0.5, 0.0, 0.0, robot=0)
        kinds += [e.kind for e in core.step_all()[0].events]
    assert kinds == ["robot_contact"]


def test_a_wall_contact_next_to_a_robot_is_a_collision():
    # b stands 0.5 m beside a's way; a drives into the wall at x = 4 (front at x = 3.9)
    core = SimCore(fleet_room([at("a", 3.0, 0.0), at("b", 3.0, 0.5)]))
    for _ in range(90):
        core.set_command(0.5, 0.0, 0.0, robot=0)
        core.step_all()
    a = core.bodies[0]
    assert (a.collisions, a.robot_contacts) == (1, 0)
    assert a.truth[0] == pytest.approx(3.9, abs=0.5 * DT / 1024 + 1e-9)
    assert a.min_robot_clearance == pytest.approx(0.1, abs=1e-9)  # 0.5 m apart, 0.2 + 0.2


def test_each_robot_has_its_own_command_and_watchdog():
    core = SimCore(fleet_room([at("a", 0.0, 0.0), at("b", 0.0, 2.0)]))
    core.set_command(0.3, 0.0, 0.0, robot=1)
    ticks = core.step_all()
    assert core.bodies[0].truth == (0.0, 0.0, 0.0)
    assert core.bodies[1].truth == pytest.approx((0.3 * DT, 2.0, 0.0))
    told = [[e.kind for e in t.events] for t in ticks]
    for _ in range(3):  # no command since tick 0: the watchdog brakes b, and says so once
        ticks = core.step_all()
        told = [said + [e.kind for e in t.events] for said, t in zip(told, ticks, strict=True)]
    assert told == [[], ["watchdog"]]
    assert core.bodies[1].braking and not core.bodies[0].braking


def test_a_mover_is_triggered_by_the_nearest_robot():
    mover = {
        "length": 0.4, "width": 0.4, "velocity": 0.5, "trigger_radius": 1.0,
        "init_pose": [2.0, -3.0, 0.0], "final_pose": [2.0, 3.0, 0.0],
    }  # fmt: skip
    # b 0.7 m from the mover (its trigger radius 1 m), a 5.8 m: b sets it walking
    core = SimCore(fleet_room([at("a", -3.0, 0.0), at("b", 2.0, -2.3)], movers=[mover]))
    core.step_all()
    assert core.movers[0].triggered and core.movers[0].y == pytest.approx(-3.0 + 0.5 * DT)
    alone = SimCore(fleet_room([at("a", -3.0, 0.0)], movers=[mover]))
    alone.step_all()
    assert not alone.movers[0].triggered and alone.movers[0].y == -3.0


def test_the_first_robots_run_is_the_same_with_a_robot_it_never_meets():
    # a wall across x = 0 splits the room: a on the west, b on the east, never seen
    points = [
        {"x": -4, "y": -4}, {"x": 4, "y": -4}, {"x": 4, "y": 4}, {"x": -4, "y": 4},
        {"x": 0, "y": -4}, {"x": 0, "y": 4},
    ]  # fmt: skip
    walls = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5]]

    def world(robots):
        sim = {"robots": robots, "seed": 5}
        return world_from_dict({"points": points, "walls": walls, "sim": sim}, "split")

    two = SimCore(world([at("a", -2.0, 0.0), at("b", 2.0, 0.0, 3.0)]))
    one = SimCore(world([at("a", -2.0, 0.0)]))
    for k in range(120):
        command = (0.4, 0.2 * math.sin(k / 10), 0.5)
        for core in (one, two):
            core.set_command(*command)
        two.set_command(0.3, 0.0, -0.4, robot=1)
        got, want = two.step_all()[0], one.step()
        assert np.array_equal(got.ranges, want.ranges)
        assert (got.truth, got.odom) == (want.truth, want.odom)
    assert two.bodies[1].distance > 1.0  # b moved too, with noise of its own
    assert not np.array_equal(two.scan(1), two.scan(0))


def test_a_teleport_onto_another_robot_is_refused():
    core = SimCore(fleet_room([at("a", 0.0, 0.0), at("b", 2.0, 0.0)]))
    with pytest.raises(ValueError, match="would touch"):
        core.teleport((2.1, 0.0, 0.0), robot=0)
    core.teleport((-2.0, 1.0, 0.0), robot=1)
    assert core.bodies[1].truth == (-2.0, 1.0, 0.0) and core.bodies[1].teleports == 1


def test_state_lists_every_robot_of_a_fleet_and_keeps_a_single_robots_keys():
    state = SimCore(fleet_room([at("a", 0.0, 0.0), at("b", 2.0, 0.0)])).state()
    assert [r["name"] for r in state["robots"]] == ["a", "b"]
    assert state["robots"][0]["min_robot_clearance_m"] == pytest.approx(1.8)
    assert state["truth"] == [0.0, 0.0, 0.0]
    single = SimCore(square_room(noise=QUIET)).state()
    assert "robots" not in single and "robot_contacts" not in single


def test_move_until_contact_stops_at_the_first_touch_to_1_1024_of_the_motion():
    wall = np.array([[1.0, -1.0, 1.0, 1.0]])  # x = 1: the front (x + 0.1) touches at x = 0.9
    free = move_until_contact((0.0, 0.0, 0.0), (0.5, 0.0, 0.0), wall)
    assert (free.pose, free.contact, free.blocked) == ((0.5, 0.0, 0.0), False, None)
    assert free.clearance == pytest.approx(0.4)
    hit = move_until_contact((0.5, 0.0, 0.0), (0.45, 0.0, 0.0), wall)  # to 0.95: touching
    assert hit.contact and 0.9 - 0.45 / 1024 <= hit.pose[0] < 0.9 <= hit.blocked[0]
    assert hit.blocked[0] - hit.pose[0] == pytest.approx(0.45 / 1024)
    assert hit.clearance == pytest.approx(0.9 - hit.pose[0])


def test_a_bodys_outline_is_its_footprint():
    rng = np.random.default_rng(0)
    body = Body("a", (1.0, 2.0, math.pi / 2), rng, DriftingOdometry(Noise(**QUIET), rng))
    corners = body.outline()[:, :2]
    np.testing.assert_allclose(
        sorted(map(tuple, corners.round(12))), [(0.8, 1.9), (0.8, 2.1), (1.2, 1.9), (1.2, 2.1)]
    )


def test_a_fleet_world_of_one_robot_lists_it_with_its_contacts():
    (robot,) = SimCore(fleet_room([at("a", 0.0, 0.0)])).state()["robots"]
    assert (robot["name"], robot["robot_contacts"], robot["collisions"]) == ("a", 0, 0)
