"""The escape mission's look around where it stands: all that is unseen, by the least turn."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.supervisor.escape import (
    EscapeFSM,
    Mouth,
    bin_bearings,
    look_heading,
    looked_along,
)

FOV = 1.7  # rad each side, as the FSM counts it (field of view less the look margin)


def unseen_gap(seen: np.ndarray, heading: float) -> float:
    """The largest angle (rad) between ``heading`` and a bearing not looked along yet."""
    bearings = bin_bearings(len(seen))[~seen]
    return float(np.abs(np.angle(np.exp(1j * (bearings - heading)))).max())


def turn(a: float, b: float) -> float:
    return abs(math.remainder(b - a, 2 * math.pi))


@pytest.mark.parametrize("prefer", [2.5, -2.5, 1.2, -1.2])
def test_standing_the_look_goes_the_shorter_way_to_all_that_is_unseen(prefer: float) -> None:
    seen = np.zeros(72, dtype=bool)
    looked_along(seen, 0.0, FOV)  # the unseen sector is the back, 2.88 rad wide around pi
    heading = look_heading(0.0, seen, math.pi, FOV, prefer=prefer)
    assert heading is not None
    assert unseen_gap(seen, heading) <= FOV  # one heading shows all of it
    # by brute force: of the headings that show all of it, none is a shorter turn away
    grid = np.linspace(-math.pi, math.pi, 3601)
    shows_all = [h for h in grid if unseen_gap(seen, float(h)) <= FOV]
    best = min(turn(prefer, float(h)) for h in shows_all)
    assert turn(prefer, heading) <= best + 2 * math.pi / 64  # the function tries 65 headings
    assert math.copysign(1.0, heading) == math.copysign(1.0, prefer)  # the side it prefers


def test_without_a_preference_ties_go_to_the_travel() -> None:
    seen = np.zeros(72, dtype=bool)
    looked_along(seen, 0.0, FOV)
    near_travel = look_heading(2.0, seen, math.pi, FOV)
    assert near_travel is not None and unseen_gap(seen, near_travel) <= FOV
    assert near_travel > 0  # the side of the travel (+2 rad), not -2.9 or so


def test_a_mouth_given_up_starts_a_sweep_of_its_own_not_the_end_of_the_last() -> None:
    fsm = EscapeFSM()
    mouth = Mouth(np.array([3.0, -0.5]), np.array([3.0, 0.5]), np.array([1.0, 0.0]))
    fsm.update(0.0, (0.0, 0.0, 0.0), [mouth], None)
    fsm.look = -1.0  # the way there looked to the right
    centroid = np.array([1.5, 0.2])
    for k in range(fsm.params.blocked_scans):
        fsm.update(0.1 * (k + 1), (0.0, 0.0, 0.0), [mouth], centroid, blocked=True)
    assert fsm.state == "EXPLORING"
    target = fsm.update(1.0, (0.0, 0.0, 0.0), [], centroid)
    # standing, it turns to where all that is unseen since the mouth was given up shows at
    # once (the back, around pi), not to the old sweep's -1 rad
    assert (target.x, target.y) == (0.0, 0.0)
    assert unseen_gap(fsm.seen, target.a) <= FOV
