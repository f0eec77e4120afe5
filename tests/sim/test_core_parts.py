"""The simulator core's parts (services.sim.core) on hand-worked cases: the exact arc of a
twist against small steps, the seed and base it keeps, where a world without a start puts the
robot, the watchdog's one event, the contact found by bisection to 1/1024 of a tick's motion,
the events of a collision and of a refused teleport, the order of the world's teleports, and
the state it reports."""

import numpy as np
import pytest

from common.geometry import compose
from common.tick import DT
from common.world import world_from_dict
from services.sim.core import BaseParams, SimCore, body_motion
from tests.conftest import square_room

QUIET = {"laser": 0.0, "odom_trans": 0.0, "odom_rot": 0.0, "odom_bias": 0.0}


def integrated(vx: float, vy: float, va: float, dt: float, n: int = 2000):
    """The twist held for ``dt``, applied in ``n`` small steps in the moving frame (each a
    half turn, the step's translation and a half turn: second-order accurate)."""
    pose = (0.0, 0.0, 0.0)
    h = dt / n
    for _ in range(n):
        pose = compose(pose, (0.0, 0.0, va * h / 2))
        pose = compose(pose, (vx * h, vy * h, va * h / 2))
    return pose


@pytest.mark.parametrize(
    "twist",
    [(0.5, 0.0, 0.0), (0.3, -0.4, 0.0), (0.5, 0.2, 1.2), (-0.2, 0.5, -0.9), (0.0, 0.3, 0.6)],
)
def test_body_motion_is_the_twists_exact_arc(twist):
    got = body_motion(*twist, 0.5)
    np.testing.assert_allclose(got, integrated(*twist, 0.5), atol=1e-6)


def test_a_turn_below_1e_9_rad_a_tick_is_straight():
    assert body_motion(0.3, 0.2, 1e-8, 0.05) == pytest.approx((0.015, 0.01, 5e-10), abs=1e-15)


def test_the_base_and_the_seed_given_are_kept_and_the_worlds_seed_is_the_default():
    base = BaseParams(cmd_timeout_s=1.0)
    assert SimCore(square_room(4.0), base=base).base is base
    assert SimCore(square_room(4.0)).base == BaseParams()
    assert SimCore(square_room(4.0), seed=7).seed == 7
    assert SimCore(square_room(4.0, seed=5)).seed == 5
    assert SimCore(square_room(4.0, seed=5), seed=0).seed == 0
    assert SimCore(square_room(4.0)).seed == 0


def room(**extra):
    points = [{"x": -2, "y": -1}, {"x": 4, "y": -1}, {"x": 4, "y": 3}, {"x": -2, "y": 3}]
    data = {"points": points, "walls": [[0, 1], [1, 2], [2, 3], [3, 0]], **extra}
    return world_from_dict(data, "room")


def test_without_a_start_the_robot_starts_in_the_start_areas_centre_or_at_the_origin():
    points = [
        {"x": -2, "y": -1}, {"x": 4, "y": -1}, {"x": 4, "y": 3}, {"x": -2, "y": 3},
        {"x": 1.0, "y": 0.0}, {"x": 3.0, "y": 0.0}, {"x": 3.0, "y": 1.0}, {"x": 1.0, "y": 1.0},
    ]  # fmt: skip
    world = world_from_dict(
        {
            "points": points,
            "walls": [[0, 1], [1, 2], [2, 3], [3, 0]],
            "start_area": [[[4, 5], [5, 6], [6, 7], [7, 4]]],
        },
        "start_area",
    )
    core = SimCore(world)
    assert core.truth == (2.0, 0.5, 0.0) and core.seq == 0 and core.stamp == 0.0
    assert SimCore(room()).truth == (0.0, 0.0, 0.0)
    assert core.state()["in_start_area"] is True
    assert SimCore(room()).state()["in_start_area"] is False


def test_the_first_tick_observed_is_tick_0_as_it_stands():
    core = SimCore(square_room(4.0, noise=QUIET, start={"x": 0.5, "y": -0.25, "a": 0.1}))
    tick = core.observe()
    assert (tick.seq, tick.stamp, tick.odom, tick.truth, tick.events) == (
        0, 0.0, (0.0, 0.0, 0.0), (0.5, -0.25, 0.1), []
    )  # fmt: skip
    assert tick.ranges.shape == (1000,)
    step = core.step()
    assert (step.seq, step.stamp) == (1, DT) and step.truth == (0.5, -0.25, 0.1)
    assert step.ranges.dtype == np.float32 and step.events == []


def test_the_watchdog_says_once_that_it_brakes():
    core = SimCore(square_room(8.0, noise=QUIET))
    core.set_command(0.4, 0.3, 0.0)
    events = [e for _ in range(8) for e in core.step().events]
    assert len(events) == 1
    (event,) = events
    assert event.kind == "watchdog"
    assert event.text == "no command for 0.067 s: braking"
    assert event.data == {"command": [0.4, 0.3, 0.0]}
    assert core.command == (0.0, 0.0, 0.0)


def test_a_contact_is_found_to_1_1024_of_the_ticks_motion():
    # the front 0.1 m ahead of the centre; the wall at x = 2; a tick's motion m = 0.5 / 30.
    # From 513.5 / 1024 of m before contact, ten halvings of [0, 1] stop at 513 / 1024 of m
    m = 0.5 * DT
    start = 2.0 - 0.1 - m * 513.5 / 1024
    core = SimCore(square_room(4.0, noise=QUIET, start={"x": start, "y": 0.0, "a": 0.0}))
    core.set_command(0.5, 0.0, 0.0)
    tick = core.step()
    assert tick.truth[0] == pytest.approx(start + m * 513 / 1024, abs=1e-12)
    assert core.collisions == 1  # the very first step's contact counts
    (event,) = tick.events
    assert event.kind == "collision"


def test_a_collisions_event_names_where_and_how_many():
    core = SimCore(square_room(4.0, noise=QUIET, start={"x": 1.5, "y": 0.75, "a": 0.0}))
    for _ in range(40):
        core.set_command(0.5, 0.0, 0.0)
        tick = core.step()
        if tick.events:
            break
    (event,) = tick.events
    x = core.truth[0]
    assert event.text == f"contact at ({x:.2f}, 0.75)" and x == pytest.approx(1.9, abs=1e-3)
    assert event.data == {"x": x, "y": 0.75, "a": 0.0, "count": 1}
    # after a teleport away from the wall and back next to it, a new contact counts again
    core.teleport((1.5, -0.75, 0.0))
    core.teleport((1.89, -0.75, 0.0))
    assert core.teleports == 2 and not core.in_contact
    core.set_command(0.5, 0.0, 0.0)
    assert core.step().events[0].data["count"] == 2


def test_a_teleport_that_would_touch_says_where():
    core = SimCore(square_room(4.0, noise=QUIET))
    with pytest.raises(ValueError, match=r"^teleport to \(1\.95, 0\.50\) would touch an obstacle$"):
        core.teleport((1.95, 0.5, 0.3))
    core.teleport((1.5, 1.25, 0.0))  # 0.25 m from two walls: fine
    assert core.truth == (1.5, 1.25, 0.0)


def test_the_worlds_teleports_go_in_time_order_and_a_refused_one_is_an_event():
    # a mover that walks at 10 m/s from (1, 2) to (1, 1), there after 3 ticks (0.1 s)
    mover = {
        "length": 0.4, "width": 0.4, "velocity": 10.0, "trigger_radius": 3.0,
        "init_pose": [1.0, 2.0, 0.0], "final_pose": [1.0, 1.0, 0.0],
    }  # fmt: skip
    world = square_room(
        6.0,
        noise=QUIET,
        movers=[mover],
        teleports=[
            {"at_s": 0.2, "x": -1.0, "y": -1.0, "a": 0.0},
            {"at_s": 0.1, "x": 1.0, "y": 1.0, "a": 0.0},  # onto the mover: refused
        ],
    )
    core = SimCore(world)
    events = [e for _ in range(3) for e in core.step().events]  # up to 0.067 s
    assert events == [] and core.teleports == 0
    events = [e for _ in range(4) for e in core.step().events]  # 0.1 s
    (refused,) = events
    assert refused.kind == "teleport" and refused.data == {"at_s": 0.1}
    assert refused.text == "teleport refused: teleport to (1.00, 1.00) would touch an obstacle"
    for _ in range(4):
        core.step()
    assert core.truth[:2] == (-1.0, -1.0) and core.teleports == 1


def test_the_state_reports_everything_it_keeps():
    world = square_room(4.0, noise=QUIET, start={"x": 0.25, "y": 0.5, "a": 0.0})
    core = SimCore(world)
    core.set_command(0.3, 0.0, 0.0)
    for _ in range(3):
        core.step()
    state = core.state()
    assert set(state) == {
        "world", "seq", "stamp", "truth", "odom", "command", "collisions", "min_clearance_m",
        "distance_m", "teleports", "doors", "movers", "in_start_area",
    }  # fmt: skip
    assert state["world"] == "square_room" and state["seq"] == 3 and state["stamp"] == 3 * DT
    assert state["truth"] == pytest.approx([0.25 + 0.3 * 3 * DT, 0.5, 0.0])
    assert state["odom"] == pytest.approx([0.3 * 3 * DT, 0.0, 0.0])
    assert state["command"] == [0.3, 0.0, 0.0]
    assert state["collisions"] == 0 and state["teleports"] == 0
    assert state["distance_m"] == pytest.approx(0.3 * 3 * DT)
    # the nearest wall is y = 2, 1.5 m from the centre, 1.3 m from the footprint's side
    assert state["min_clearance_m"] == pytest.approx(1.3)
    assert state["doors"] == [] and state["movers"] == [] and state["in_start_area"] is False
