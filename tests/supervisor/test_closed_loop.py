"""The escape algorithms in a closed loop with the simulator core, without middleware."""

import numpy as np
import pytest

from common.features import scan_points
from common.world import load_world
from pico.evaluation import escape_lower_bound, past_finish
from services.controller.potential_field import PotentialField
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, SimCore
from services.supervisor.escape import EscapeFSM, mouth_blocked, perceive


def escape(world, timeout=60.0):
    core, fsm, controller = SimCore(world), EscapeFSM(), PotentialField()
    tick = core.observe()
    while tick.stamp < timeout:
        points, beams = scan_points(tick.ranges, ANGLE_MIN, ANGLE_INCREMENT, 0.01, 10.0)
        mouths, centroid = perceive(points, beams, tick.odom)
        blocked = fsm.mouth is not None and mouth_blocked(points, fsm.mouth.into_frame(tick.odom))
        target = fsm.update(tick.stamp, tick.odom, mouths, centroid, blocked)
        command, _ = controller.step(tick.stamp, tick.odom, (target.x, target.y, target.a), points)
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
    assert finish_t <= 1.3 * escape_lower_bound(world)
