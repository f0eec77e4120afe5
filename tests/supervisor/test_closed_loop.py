"""The escape algorithms in a closed loop with the simulator core, without middleware."""

import numpy as np
import pytest

from common.features import FeatureParams
from common.world import world_from_dict
from pico.evaluation import ONE_AXIS_SPEED, escape_lower_bound, past_finish
from pico.profiles import read_profile
from services.controller.potential_field import FieldParams, PotentialField, for_mission
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, RANGE_MAX, RANGE_MIN, SimCore
from services.supervisor.escape import Beams, EscapeFSM, EscapeParams, ExitParams, decide
from worlds import load_world
from worlds.escape import Pocket, escape_room


def escape(world, timeout=60.0, fsm=None, controller=None, features=None, exits=None):
    """The FSM and the controller on the simulator core: when the robot got out (inf: never)
    and the collisions; the look heading goes to the controller, as the services pass it."""
    core, controller = SimCore(world), controller or PotentialField()
    fsm = fsm or EscapeFSM()
    features, exits = features or FeatureParams(), exits or ExitParams()
    tick = core.observe()
    while tick.stamp < timeout:
        scan = Beams.of(tick.ranges, ANGLE_MIN, ANGLE_INCREMENT, RANGE_MIN, RANGE_MAX)
        target = decide(fsm, tick.stamp, tick.odom, scan, features, exits)
        goal = (target.x, target.y, target.a)
        command, _ = controller.step(tick.stamp, tick.odom, goal, scan.points, target.look)
        core.set_command(*command)
        tick = core.step()
        if past_finish(world, tick.truth):
            return tick.stamp, core.collisions
    return np.inf, core.collisions


@pytest.mark.parametrize(
    "name", ["escape_large_parallel_exit", "escape_small_exit", "escape_block_walls"]
)
def test_the_seed_rooms_are_escaped_without_contact_close_to_the_lower_bound(name):
    world = load_world(name)
    finish_t, collisions = escape(world)
    assert collisions == 0
    assert finish_t <= 1.3 * escape_lower_bound(world, ONE_AXIS_SPEED)


def test_a_pocket_facing_the_start_with_the_exit_behind_is_seen_through_and_escaped():
    corners = np.array([[0, 0], [5, 0], [5, 4], [0, 4]], dtype=float)
    pocket = Pocket(side=0, start=2.1, width=0.8, depth=0.7)  # x 2.1-2.9 at y = 0, facing PICO
    data = escape_room("t", corners, 2, 2.0, 0.9, 4.0, (2.5, 2.0, -np.pi / 2), pockets=[pocket])
    world = world_from_dict(data)
    fsm = EscapeFSM()
    finish_t, collisions = escape(world, fsm=fsm)
    assert collisions == 0
    # a robot that trusts the pocket stalls in it for seconds: 26 s here against a bound of 10 s
    assert finish_t <= 1.3 * escape_lower_bound(world, ONE_AXIS_SPEED), fsm.changes
    # the odometry frame starts at the start pose, facing the pocket 2 m ahead: remembered there
    assert any(np.linalg.norm(m.mid - np.array([2.0, 0.0])) < 0.15 for m in fsm.dead_ends)
    assert [b for _, _, b in fsm.transitions] == ["EXECUTING"]  # straight for the real exit


def seed_loop(world, repulsion, timeout):
    """The seed profile's escape (``deploy/profiles/seed.json``) in the closed loop, with the
    field's repulsion ``repulsion``."""
    seed = read_profile("seed")
    sup, field = seed["supervisor"], seed["controller"]["field"]
    params = for_mission(FieldParams(**{**field, "repulsion": repulsion}), "escape")
    return escape(
        world,
        timeout,
        EscapeFSM(params=EscapeParams(**sup["escape"])),
        PotentialField(params=params),
        FeatureParams(**sup["features"]),
        ExitParams(**sup["exits"]),
    )


@pytest.mark.parametrize(
    "name", ["escape_large_parallel_exit", "escape_small_exit", "escape_block_walls"]
)
def test_the_seeds_escape_leaves_its_rooms_once_its_field_is_a_weighted_mean(name):
    # with the seed's own field the robot stands metres before the exit (the push of the
    # exit's wall, scaled to length 1, cancels the attraction: tests/system/test_escape_run.py
    # and the ablation bench's "seed" row); the rest of the seed's algorithm gets out
    world = load_world(name)
    finish_t, collisions = seed_loop(world, "mean", timeout=60.0)
    assert collisions == 0
    assert finish_t <= 1.15 * escape_lower_bound(world, ONE_AXIS_SPEED)
