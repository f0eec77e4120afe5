"""Greedy insertion on the makespan, on hand-worked cost matrices (robots and cabinets on a
line, where every route's time can be added up by hand), and its lower bound."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.fleet.allocation import (
    Timing,
    allocate,
    makespan_lower_bound,
    route_time,
)

UNIT = Timing(speed=1.0, visit_s=0.0)  # a route's time is its length in metres


def on_a_line(robots, cabinets):
    """Costs for robots and cabinets at positions on a line: |x - y| metres."""
    r, c = np.asarray(robots, float), np.asarray(cabinets, float)
    return np.abs(r[:, None] - c[None, :]), np.abs(c[:, None] - c[None, :])


def test_route_time_adds_the_legs_and_the_visits():
    start, between = on_a_line([0.0], [2.0, 5.0, 1.0])
    # 0 -> 2 -> 5 -> 1: 2 + 3 + 4 = 9 m at 0.5 m/s, and 3 visits of 1.5 s
    assert route_time(0, (0, 1, 2), start, between, Timing(0.5, 1.5)) == pytest.approx(22.5)
    assert route_time(0, (), start, between, UNIT) == 0.0


def test_two_robots_at_the_ends_of_a_line_split_it_in_the_middle():
    # robots at 0 and 10; cabinets at 1, 2, 3 (west) and 7, 8, 9 (east)
    start, between = on_a_line([0.0, 10.0], [1.0, 2.0, 3.0, 7.0, 8.0, 9.0])
    got = allocate(list(range(6)), start, between, UNIT)
    assert got.routes == ((0, 1, 2), (5, 4, 3)) and got.unassigned == ()
    times = [route_time(r, got.routes[r], start, between, UNIT) for r in range(2)]
    assert times == [3.0, 3.0]


def test_one_robot_gets_the_best_order_of_three_on_a_line():
    start, between = on_a_line([0.0], [4.0, 1.0, 2.0])
    (route,) = allocate([0, 1, 2], start, between, UNIT).routes
    assert route == (1, 2, 0)  # 1, 2, 4: 4 m, the shortest of the six orders
    best = min(route_time(0, p, start, between, UNIT) for p in itertools.permutations(range(3)))
    assert route_time(0, route, start, between, UNIT) == best


def test_a_cabinet_no_robot_reaches_is_left_out_and_one_robot_cannot_reach_goes_to_another():
    start, between = on_a_line([0.0, 10.0], [1.0, 9.0, 5.0])
    start[0, 1] = math.inf  # robot 0 cannot reach cabinet 1 (robot 1 can)
    start[:, 2] = math.inf  # nobody reaches cabinet 2 from a start ...
    between[:, 2] = math.inf  # ... nor from another cabinet
    got = allocate([0, 1, 2], start, between, UNIT)
    assert got.routes == ((0,), (1,)) and got.unassigned == (2,)


def test_committed_routes_are_kept_and_the_new_cabinet_is_inserted():
    # robot 1 died: its cabinet 1 goes to robot 0, whose committed (0, 2) keeps its order
    start, between = on_a_line([0.0], [1.0, 2.0, 3.0])
    got = allocate([1], start, between, UNIT, committed=((0, 2),))
    assert got.routes == ((0, 1, 2),)


def test_the_makespan_lower_bound_by_hand():
    # robots at 0 and 10, cabinets at 4 and 5: the single visit from the nearest start is 5 m
    # (cabinet 5 from robot 1); the sum of the nearest legs (4 from robot 0 to cabinet 4,
    # 1 from cabinet 4 to cabinet 5) shared by two is 2.5 m
    start, between = on_a_line([0.0, 10.0], [4.0, 5.0])
    assert makespan_lower_bound([0, 1], start, between, UNIT) == pytest.approx(5.0)
    start, between = on_a_line([0.0], [1.0, 2.0, 3.0])  # one robot: the sum, 1 + 1 + 1
    assert makespan_lower_bound([0, 1, 2], start, between, UNIT) == pytest.approx(3.0)


@given(
    robots=st.lists(st.floats(0, 20), min_size=1, max_size=3),
    cabinets=st.lists(st.floats(0, 20), min_size=1, max_size=5),
)
def test_every_cabinet_once_and_the_makespan_never_below_its_bound(robots, cabinets):
    start, between = on_a_line(robots, cabinets)
    timing = Timing(speed=0.7, visit_s=1.0)
    got = allocate(list(range(len(cabinets))), start, between, timing)
    visited = sorted(c for route in got.routes for c in route)
    assert visited == list(range(len(cabinets))) and got.unassigned == ()
    makespan = max(route_time(r, got.routes[r], start, between, timing) for r in range(len(robots)))
    bound = makespan_lower_bound(list(range(len(cabinets))), start, between, timing)
    assert makespan >= bound - 1e-9
