"""The fleet manager's bookkeeping on a line of cabinets, by hand: queues from routes and
visits, and a gone robot's cabinets inserted after the cabinet each other robot drives to."""

import numpy as np

from services.fleet.allocation import Timing
from services.fleet.manager import Fleet, from_points, reassign

UNIT = Timing(speed=1.0, visit_s=0.0)


def test_a_queue_is_the_route_less_what_was_visited():
    fleet = Fleet({"a": [0, 1, 2]})
    fleet.visited("a", 0)
    assert fleet.queue("a") == [1, 2]
    assert Fleet.resumed(fleet.progress()).queue("a") == [1, 2]
    assert fleet.progress()["pending"] == {"a": [1, 2]}


def test_a_gone_robots_cabinets_go_after_the_current_one_of_the_nearest_robot():
    # cabinets at x = 1, 2 (a's) and 8, 9 (b's); c at x = 5 has cabinet 5 ... on a line
    xs = {0: 1.0, 1: 2.0, 2: 8.0, 3: 9.0, 4: 5.0}
    cabinets = [0, 1, 2, 3, 4]
    fleet = Fleet({"a": [0, 1], "b": [2, 3], "c": [4]})
    fleet.visited("b", 2)  # b did cabinet 2, then died: 3 is left
    between = np.abs(np.subtract.outer([xs[c] for c in cabinets], [xs[c] for c in cabinets]))
    here = {"a": (0.0, 0.0), "c": (4.0, 0.0)}
    targets = {c: (x, 0.0) for c, x in xs.items()}
    points = from_points(["a", "c"], fleet, here, targets)
    assert points == [(1.0, 0.0), (5.0, 0.0)]  # a drives to cabinet 0, c to cabinet 4
    start = np.abs(np.subtract.outer([p[0] for p in points], [xs[c] for c in cabinets]))
    changed = reassign(fleet, "b", cabinets, start, between, UNIT)
    # a: 1 -> 2 -> 9 is 8 m; c: 5 -> 9 is 4 m: c takes it, after its current cabinet 4
    assert changed == {"c": [3]}
    assert fleet.routes["c"] == [4, 3] and fleet.retired == ["b"]
    assert fleet.routes["b"] == [2] and fleet.queue("b") == []
    assert reassign(fleet, "b", cabinets, start, between, UNIT) == {}  # retired once
    assert fleet.retired == ["b"]
