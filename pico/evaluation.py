"""Judging a run from the simulator's truth: the finish line and the lower bound of the report.

Nothing here is seen by the robot stack.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.geometry import (
    FOOTPRINT_HALF_LENGTH,
    FOOTPRINT_HALF_WIDTH,
    MAX_VX,
    MAX_VY,
    FloatArray,
    box_polygon,
    wrap_angle,
)
from common.paths import shortest_path
from common.world import World

# m/s: the best speed the caps allow, on the robot's diagonal with vx and vy each at its cap;
# the contract's lower_bound_s divides the shortest path's length by it
BEST_SPEED = math.hypot(MAX_VX, MAX_VY)
ONE_AXIS_SPEED = MAX_VX  # m/s: lower_bound_05_s, the older figure, divides by this


def finish_line(world: World) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The finish line's two ends, its unit normal pointing away from the start, and the start."""
    if world.sim.finish is None or world.sim.start is None:
        raise ValueError(f"{world.source}: an escape world needs sim.finish and sim.start")
    a, b = np.array(world.sim.finish[0]), np.array(world.sim.finish[1])
    start = np.array([world.sim.start.x, world.sim.start.y])
    d = (b - a) / np.linalg.norm(b - a)
    n = np.array([d[1], -d[0]])
    if float((start - a) @ n) > 0:
        n = -n
    return a, b, n, start


def past_finish(world: World, pose: tuple[float, float, float]) -> bool:
    """True when the whole footprint is beyond the finish line."""
    a, _, n, _ = finish_line(world)
    corners = box_polygon(*pose, 2 * FOOTPRINT_HALF_LENGTH, 2 * FOOTPRINT_HALF_WIDTH)
    return bool(np.all((corners - a) @ n > 0))


def escape_path_length(world: World) -> float:
    """Length (m) of the shortest path that takes the footprint past the finish line.

    The footprint is relaxed to a disc of its smallest half-extent (0.1 m), which fits wherever
    the footprint does, and the goal is the finish line moved 0.1 m on: a path for the real
    footprint can only be longer.
    """
    a, b, n, start = finish_line(world)
    radius = min(FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH)
    return shortest_path(start, (a + n * radius, b + n * radius), world.walls, radius)


def escape_lower_bound(world: World, speed: float = BEST_SPEED) -> float:
    """Seconds along ``escape_path_length`` at ``speed`` (m/s): at ``BEST_SPEED``, no faster
    than the caps allow, a true lower bound (the report's ``lower_bound_s``)."""
    return escape_path_length(world) / speed


def cabinet_legs(world: World, cabinets: list[int]) -> list[float]:
    """Shortest path lengths (m) from the start through the targets of ``cabinets`` in order,
    for a disc of the footprint's smallest half-extent around the walls, cabinets, static
    objects and closed doors (movers ignored). An unreachable cabinet's leg is inf and the next
    leg starts where the robot was."""
    assert world.sim.start is not None
    solid = np.vstack([world.static_segments(), *(world.doors[i] for i in world.sim.doors_closed)])
    radius = min(FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH)
    by_id = {c.id: c for c in world.cabinets}
    here = np.array([world.sim.start.x, world.sim.start.y])
    legs = []
    for cabinet in cabinets:
        target = np.array(by_id[cabinet].target[:2])
        legs.append(shortest_path(here, (target, target), solid, radius))
        if math.isfinite(legs[-1]):
            here = target
    return legs


def hospital_path_length(world: World, cabinets: list[int]) -> float:
    """Length (m) of ``cabinet_legs`` to the reachable cabinets."""
    return sum(leg for leg in cabinet_legs(world, cabinets) if math.isfinite(leg))


def hospital_lower_bound(world: World, cabinets: list[int], speed: float = BEST_SPEED) -> float:
    """Seconds along ``hospital_path_length`` at ``speed`` (m/s): at ``BEST_SPEED``, a true
    lower bound (the report's ``lower_bound_s``)."""
    return hospital_path_length(world, cabinets) / speed


def pocket_depth_reached(
    openings: list[tuple[FloatArray, FloatArray, FloatArray, float]], positions: FloatArray
) -> float:
    """How far (m) past its mouth line the robot's centre got into any pocket, 0.0 if it never
    crossed one: ``openings`` as ``worlds.escape.pocket_openings`` gives them, ``positions`` the
    true positions (N, 2) of a run. A robot that checks a mouth before it commits sees a
    pocket's back wall from the room and never needs to go in."""
    deepest = 0.0
    for p0, p1, normal, _ in openings:
        width = float(np.linalg.norm(p1 - p0))
        along = (positions - p0) @ ((p1 - p0) / width)
        depth = (positions - p0) @ normal
        inside = (along >= 0) & (along <= width) & (depth > 0)
        if inside.any():
            deepest = max(deepest, float(depth[inside].max()))
    return deepest


UNDER_WAY = ("EXECUTING", "POSITIONING")  # the supervisor drives the robot
MOVED_M, TURNED_RAD = 0.02, 0.05  # how far the robot must have gone or turned (truth)


def recovery_s(
    fault_tick: int,
    states: dict[int, str],
    poses: dict[int, tuple[float, float, float]],
    rate_hz: float,
) -> float | None:
    """Simulated seconds from a fault at ``fault_tick`` to the first tick after it at which
    the supervisor drives (``UNDER_WAY``) and the robot has moved ``MOVED_M`` or turned
    ``TURNED_RAD`` from where the fault found it (or the mission has finished); None if that
    never happens. In lockstep the simulator waits while a service is gone, so this is the
    time the stack takes to find its feet again, not the time a process takes to start."""
    start = poses.get(fault_tick)
    for tick in sorted(t for t in states if t > fault_tick):
        state, here = states[tick], poses.get(tick)
        moved = start is None or (
            here is not None
            and (
                math.hypot(here[0] - start[0], here[1] - start[1]) >= MOVED_M
                or abs(wrap_angle(here[2] - start[2])) >= TURNED_RAD
            )
        )
        if state == "FINISHED" or (state in UNDER_WAY and moved):
            return round((tick - fault_tick) / rate_hz, 3)
    return None


@dataclass
class StandStill:
    """Whether the robot has stood still (moved less than ``move_m``, turned less than
    ``turn_rad``) for ``seconds`` of simulated time: a robot held by an equilibrium of its field
    never gets out, and a bench need not wait for its timeout."""

    seconds: float
    move_m: float = 0.1
    turn_rad: float = 0.2
    anchor: tuple[float, float, float, float] | None = None  # (t, x, y, a) where it last moved

    def update(self, t: float, pose: tuple[float, float, float]) -> bool:
        if self.anchor is None:
            self.anchor = (t, *pose)
        _, x, y, a = self.anchor
        moved = math.hypot(pose[0] - x, pose[1] - y) >= self.move_m
        if moved or abs(wrap_angle(pose[2] - a)) >= self.turn_rad:
            self.anchor = (t, *pose)
        return t - self.anchor[0] >= self.seconds
