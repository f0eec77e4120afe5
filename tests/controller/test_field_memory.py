"""The field's memory of the blind sector (services.controller.potential_field.recall) on
hand-worked poses: what a moved or turned robot can no longer see comes back in its new frame,
and nothing the laser still sees, nothing too old and nothing out of reach does."""

import math

import numpy as np
import pytest

from common.geometry import FloatArray, from_frame, to_frame
from services.controller.potential_field import (
    FieldParams,
    Memory,
    PotentialField,
    for_mission,
    recall,
)

PARAMS = FieldParams(memory_s=0.6, memory_reach=1.0, blind_angle=2.0)
NOTHING = np.zeros((0, 2))
ORIGIN = (0.0, 0.0, 0.0)


def seen(
    points: list[list[float]],
    pose: tuple[float, float, float] = ORIGIN,
    stamp: float = 0.0,
    params: FieldParams = PARAMS,
) -> Memory:
    """The memory after one scan of robot-frame ``points`` at ``pose``."""
    return recall(Memory.empty(), stamp, pose, np.array(points, dtype=float), params)[1]


def test_the_frames_are_each_others_inverse_and_a_quarter_turn_is_hand_worked() -> None:
    pose = (1.0, 2.0, math.pi / 2)
    # facing +y from (1, 2): a point 1 m ahead is (1, 3), one 1 m to the left is (0, 2)
    world = from_frame(np.array([[1.0, 0.0], [0.0, 1.0]]), pose)
    assert world == pytest.approx(np.array([[1.0, 3.0], [0.0, 2.0]]))
    assert to_frame(world, pose) == pytest.approx(np.array([[1.0, 0.0], [0.0, 1.0]]))
    # a segment (x0, y0, x1, y1) goes the same way
    segment = from_frame(np.array([[1.0, 0.0, 0.0, 1.0]]), pose)
    assert segment == pytest.approx(np.array([[1.0, 3.0, 0.0, 2.0]]))


def test_a_point_beside_the_robot_comes_back_behind_it_after_it_drove_on() -> None:
    memory = seen([[0.0, 0.5]])  # beside, 90 degrees left: in the laser's +-2 rad
    # 0.5 m on along +x the point is at (-0.5, 0.5): 135 degrees, behind the laser's edge
    behind, kept = recall(memory, 0.3, (0.5, 0.0, 0.0), NOTHING, PARAMS)
    assert behind == pytest.approx(np.array([[-0.5, 0.5]]))
    assert kept.points == pytest.approx(np.array([[0.0, 0.5]]))
    assert kept.stamps == pytest.approx([0.0])  # the stamp of the scan that saw it


def test_a_turn_on_the_spot_puts_a_point_ahead_behind() -> None:
    memory = seen([[0.4, 0.0]])
    behind, _ = recall(memory, 0.1, (0.0, 0.0, math.pi), NOTHING, PARAMS)
    assert behind == pytest.approx(np.array([[-0.4, 0.0]]))


def test_what_the_laser_still_sees_is_not_recalled_but_kept_from_the_new_scan() -> None:
    memory = seen([[0.0, 0.5]])
    # 0.2 m on the point is at (-0.2, 0.5): 112 degrees, 1.95 rad, still in view
    behind, kept = recall(memory, 0.1, (0.2, 0.0, 0.0), np.array([[-0.2, 0.5]]), PARAMS)
    assert len(behind) == 0
    assert kept.points == pytest.approx(np.array([[0.0, 0.5]]))  # the new scan's copy
    assert kept.stamps == pytest.approx([0.1])


def test_older_than_memory_s_or_further_than_its_reach_is_forgotten() -> None:
    memory = seen([[0.0, 0.5], [0.0, 0.9]])
    # at 0.6 s exactly the points are still recalled
    behind, _ = recall(memory, 0.6, (0.5, 0.0, 0.0), NOTHING, PARAMS)
    assert len(behind) == 1  # (-0.5, 0.9) is 1.03 m away: out of reach
    assert behind == pytest.approx(np.array([[-0.5, 0.5]]))
    behind, kept = recall(memory, 0.61, (0.5, 0.0, 0.0), NOTHING, PARAMS)
    assert len(behind) == 0 and len(kept.points) == 0
    # a scan's points beyond the reach are not kept at all
    assert len(seen([[0.0, 1.01], [2.0, 0.0]]).points) == 0


def test_no_memory_recalls_nothing_and_keeps_nothing() -> None:
    off = PARAMS.model_copy(update={"memory_s": 0.0})
    memory = seen([[0.0, 0.5]], params=off)
    assert len(memory.points) == 0
    behind, _ = recall(seen([[0.0, 0.5]]), 0.1, (0.5, 0.0, 0.0), NOTHING, off)
    assert len(behind) == 0


def test_a_remembered_point_by_the_rear_corner_pushes_where_the_scan_alone_does_not() -> None:
    # seen ahead-left at (0.2, 0.23); 0.35 m on along +x it lies at (-0.15, 0.23): 2.15 rad,
    # behind the laser's edge, and 0.058 m from the footprint's rear-left corner (-0.1, 0.2),
    # within side_influence (0.07 m) beside the swept strip: it pushes to the right
    point = np.array([[0.2, 0.23]])
    pushes: dict[float, FloatArray] = {}
    for memory_s in (0.0, 0.6):
        pf = PotentialField(PARAMS.model_copy(update={"memory_s": memory_s, "heading": "travel"}))
        pf.step(0.0, ORIGIN, (5.0, 0.0, 0.0), point)
        pushes[memory_s] = pf.step(0.1, (0.35, 0.0, 0.0), (5.0, 0.0, 0.0), NOTHING)[1].repulsive
    assert pushes[0.0] == pytest.approx([0.0, 0.0])
    assert pushes[0.6][0] == pytest.approx(0.0, abs=1e-12)  # beside the strip: sideways only
    assert pushes[0.6][1] < 0


def test_the_escape_room_has_its_own_influence_and_memory_where_set():
    params = FieldParams(memory_s=0.6, escape_memory_s=0.0, influence=0.5, escape_influence=2.0)
    escape = for_mission(params, "escape")
    assert (escape.memory_s, escape.influence) == (0.0, 2.0)
    assert for_mission(params, "hospital") == params
    unset = FieldParams(memory_s=0.6, escape_memory_s=None)  # None: the hospital's values
    assert for_mission(unset, "escape") == unset
    # by default the escape room remembers nothing
    assert for_mission(FieldParams(), "escape").memory_s == 0.0
    assert FieldParams().memory_s > 0
