"""Which robot visits which cabinets, in which order (pure: no Zenoh).

The rule is **greedy insertion on the makespan**: starting from the routes already committed
(each robot's cabinets still to visit, in order), take the cabinet, the robot and the place in
that robot's route whose insertion gives the smallest makespan (the longest route's time),
ties broken by the smallest sum of route times, then the lowest robot index, then the lowest
cabinet index; repeat until every cabinet has a robot. A route's time is its path lengths
divided by a speed plus a fixed time per visit (positioning, the announcement). It is the
cheapest-insertion heuristic of the min-max vehicle routing problem, the rule Open-RMF's task
dispatcher approximates with its bids (each robot bids the cost of fitting the task into its
queue, and the lowest bid wins).

Costs are given as matrices of path lengths (m): ``start[r, c]`` from robot r's position to
cabinet c's target, ``between[c, d]`` from cabinet c's target to d's. ``math.inf`` marks a
cabinet a robot cannot reach; a cabinet no robot reaches is left out (``unassigned``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Route = tuple[int, ...]  # cabinet indices, in the order of the visits
Costs = NDArray[np.float64]


@dataclass(frozen=True)
class Timing:
    """How long a route takes: metres at ``speed`` (m/s), plus ``visit_s`` (s) a cabinet."""

    speed: float = math.hypot(0.5, 0.5)
    visit_s: float = 1.0


DEFAULT_TIMING = Timing()


@dataclass(frozen=True)
class Allocation:
    """Each robot's route, and the cabinets no robot can reach."""

    routes: tuple[Route, ...]
    unassigned: tuple[int, ...]


def route_time(robot: int, route: Route, start: Costs, between: Costs, timing: Timing) -> float:
    """Seconds for ``robot`` to visit ``route`` from where it is (inf if a leg is)."""
    if not route:
        return 0.0
    metres = start[robot, route[0]] + sum(between[a, b] for a, b in itertools.pairwise(route))
    return float(metres / timing.speed + timing.visit_s * len(route))


def allocate(
    cabinets: list[int],
    start: Costs,
    between: Costs,
    timing: Timing = DEFAULT_TIMING,
    committed: tuple[Route, ...] | None = None,
) -> Allocation:
    """Greedy insertion of ``cabinets`` (indices into the matrices) into the routes
    ``committed`` (default: every robot's route empty), minimising the makespan."""
    robots = start.shape[0]
    routes: list[Route] = [tuple(r) for r in committed or ((),) * robots]
    todo = sorted(set(cabinets) - {c for route in routes for c in route})
    while todo:
        best = _best_insertion(todo, routes, start, between, timing)
        if best is None:  # what is left, no robot reaches
            break
        robot, cabinet, route = best
        routes[robot] = route
        todo.remove(cabinet)
    return Allocation(tuple(routes), tuple(todo))


def _best_insertion(
    todo: list[int], routes: list[Route], start: Costs, between: Costs, timing: Timing
) -> tuple[int, int, Route] | None:
    """The ``(robot, cabinet, new route)`` of the insertion with the smallest makespan, then
    sum of route times, robot, cabinet and place; None if no robot reaches any of ``todo``."""
    times = [route_time(r, route, start, between, timing) for r, route in enumerate(routes)]
    best: tuple[tuple[float, float, int, int, int], Route] | None = None
    for cabinet in todo:
        for robot, old in enumerate(routes):
            others = [t for r, t in enumerate(times) if r != robot]
            for place in range(len(old) + 1):
                route = (*old[:place], cabinet, *old[place:])
                time = route_time(robot, route, start, between, timing)
                key = (max([time, *others]), sum(others) + time, robot, cabinet, place)
                if math.isfinite(time) and (best is None or key < best[0]):
                    best = (key, route)
    if best is None:
        return None
    (_, _, robot, cabinet, _), route = best
    return robot, cabinet, route


def makespan_lower_bound(
    cabinets: list[int], start: Costs, between: Costs, timing: Timing = DEFAULT_TIMING
) -> float:
    """Seconds no fleet can beat: the longest single visit from the nearest robot, or the
    visits' sum shared by all robots (each visit from the nearest robot or cabinet), whichever
    is larger; the reachable cabinets only."""
    reach = [c for c in cabinets if np.isfinite(start[:, c]).any()]
    if not reach:
        return 0.0
    single = max(float(start[:, c].min()) for c in reach) / timing.speed + timing.visit_s
    legs = []
    for c in reach:
        nearest = min([float(start[:, c].min()), *(float(between[d, c]) for d in reach if d != c)])
        legs.append(nearest / timing.speed + timing.visit_s)
    return float(max(single, sum(legs) / start.shape[0]))
