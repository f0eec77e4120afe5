"""Doors and movers (services.sim.actors) step by step on hand-worked numbers: a door's state,
reach, sliding and the part of it still in the opening; a mover's trigger, pause, walk, arrival
and return."""

import math

import numpy as np
import pytest

from common.world import Mover
from services.sim.actors import (
    DOOR_REACH,
    DOOR_SPEED,
    MOVER_PAUSE_MARGIN,
    Door,
    MoverState,
)

# two panels: 1 m along y from (2, 0), and 0.5 m along -x from (3, 1)
PANELS = np.array([[2.0, 0.0, 2.0, 1.0], [3.0, 1.0, 2.5, 1.0]])


def test_the_constants():
    assert (DOOR_SPEED, DOOR_REACH, MOVER_PAUSE_MARGIN) == (0.3, 1.0, 0.3)


def test_a_doors_state_names():
    assert Door(PANELS, closed=True).state == "closed"
    assert Door(PANELS, closed=True, opening=True).state == "opening"
    assert Door(PANELS, closed=False).state == "open"
    assert Door(PANELS, closed=False, opening=True).state == "open"


def test_a_closed_door_is_within_reach_up_to_one_metre_of_any_panel():
    door = Door(PANELS, closed=True)
    assert door.within_reach((1.0, 0.5))  # exactly 1 m from the first panel
    assert not door.within_reach((0.99, 0.5))
    assert door.within_reach((2.75, 2.0))  # 1 m above the second panel
    assert not door.within_reach((2.75, 2.01))
    assert not Door(PANELS, closed=False).within_reach((2.0, 0.5))  # open: nothing to open


def test_a_door_slides_at_its_speed_until_its_longest_panel_is_gone():
    door = Door(PANELS, closed=True)
    door.step(1.0)
    assert door.slid == 0.0  # not opening: nothing moves
    door.opening = True
    door.step(2.0)
    assert door.slid == pytest.approx(0.6) and door.closed and door.opening
    door.step(4.0 / 3.0)  # 1.0 m: exactly the longest panel
    assert door.slid == pytest.approx(1.0)
    assert not door.closed and not door.opening and door.state == "open"


def test_the_part_still_in_the_opening_slides_from_each_panels_first_end():
    door = Door(PANELS, closed=True)
    assert door.solid() is door.segments  # not slid at all: the panels as they are
    door.slid = 0.25
    np.testing.assert_allclose(door.solid(), [[2.0, 0.25, 2.0, 1.0], [2.75, 1.0, 2.5, 1.0]])
    door.slid = 0.5  # the short panel is gone exactly now
    np.testing.assert_allclose(door.solid(), [[2.0, 0.5, 2.0, 1.0]])
    door.slid = 0.75
    np.testing.assert_allclose(door.solid(), [[2.0, 0.75, 2.0, 1.0]])
    assert Door(PANELS, closed=False).solid().shape == (0, 4)


def walker(**spec: object) -> MoverState:
    values: dict[str, object] = {
        "length": 0.6,
        "width": 0.8,  # pause distance: 0.5 + 0.3 = 0.8 m
        "velocity": 0.5,
        "trigger_radius": 2.0,
        "init_pose": (0.0, 0.0, 0.0),
        "final_pose": (3.0, 4.0, 1.0),
    }
    values.update(spec)
    return MoverState.start(Mover.model_validate(values))


def test_a_mover_starts_at_its_initial_pose_and_pauses_beside_the_robot():
    mover = walker()
    assert (mover.x, mover.y, mover.a) == (0.0, 0.0, 0.0)
    assert mover.pause_distance == pytest.approx(0.8)
    assert not mover.triggered and not mover.done


def test_a_mover_waits_for_the_robot_within_its_trigger_radius():
    mover = walker()
    mover.step(1.0, (0.0, 2.01))
    assert not mover.triggered and (mover.x, mover.y) == (0.0, 0.0)
    mover.step(1.0, (-2.0, 0.0))  # exactly the trigger radius
    assert mover.triggered
    # 0.5 m along (3, 4) / 5 in 1 s
    assert (mover.x, mover.y) == pytest.approx((0.3, 0.4)) and mover.a == 0.0
    mover.step(1.0, (-5.0, -5.0))  # triggered for good, however far the robot goes
    assert (mover.x, mover.y) == pytest.approx((0.6, 0.8))


def test_a_mover_stands_while_the_robot_is_within_its_pause_distance():
    mover = walker()
    mover.step(0.1, (0.8, 0.0))  # triggered, but 0.8 m away: pauses
    assert mover.triggered and (mover.x, mover.y) == (0.0, 0.0)
    mover.step(0.1, (0.0, -0.81))
    assert (mover.x, mover.y) == pytest.approx((0.03, 0.04))


def test_a_mover_arrives_exactly_at_its_final_pose_and_stays():
    mover = walker(velocity=2.0)
    robot = (-1.0, 0.0)
    mover.step(2.0, robot)  # a stride of 4 m, 5 m to go
    assert (mover.x, mover.y) == pytest.approx((2.4, 3.2))
    mover.step(0.5, robot)  # a stride of 1 m, exactly what is left: arrives
    assert (mover.x, mover.y, mover.a) == (3.0, 4.0, 1.0) and mover.done
    mover.step(1.0, robot)
    assert (mover.x, mover.y, mover.a) == (3.0, 4.0, 1.0)


def test_a_repeating_mover_turns_back_at_each_end():
    mover = walker(velocity=5.0, repeat=True)
    robot = (-1.0, 0.0)
    mover.step(1.0, robot)
    assert (mover.x, mover.y, mover.a) == (3.0, 4.0, 1.0)
    assert not mover.done and not mover.heading_to_final
    mover.step(0.5, robot)  # 2.5 m back towards (0, 0)
    assert (mover.x, mover.y) == pytest.approx((1.5, 2.0))
    mover.step(1.0, robot)
    assert (mover.x, mover.y, mover.a) == (0.0, 0.0, 0.0) and mover.heading_to_final


def test_a_movers_segments_are_its_box_where_it_stands():
    mover = walker(init_pose=(1.0, 2.0, math.pi / 2))
    segments = mover.segments()
    assert segments.shape == (4, 4)
    corners = {(round(float(x), 9), round(float(y), 9)) for x, y in segments[:, :2]}
    # 0.6 along the heading (now y), 0.8 across it (x)
    assert corners == {(0.6, 1.7), (1.4, 1.7), (0.6, 2.3), (1.4, 2.3)}
    # each segment starts where the previous one ends
    np.testing.assert_allclose(segments[:, 2:], np.roll(segments[:, :2], -1, axis=0))


def test_the_robots_distance_is_measured_from_where_the_mover_stands():
    # the mover at (0, 1), the robot 1.5 m below it at (0, -0.5): triggered (2 m), not paused
    mover = walker(init_pose=(0.0, 1.0, 0.0), final_pose=(0.0, 3.0, 0.0))
    mover.step(1.0, (0.0, -0.5))
    assert mover.triggered and (mover.x, mover.y) == pytest.approx((0.0, 1.5))
    # the robot 0.75 m above it: paused
    mover.step(1.0, (0.0, 2.25))
    assert (mover.x, mover.y) == pytest.approx((0.0, 1.5))
