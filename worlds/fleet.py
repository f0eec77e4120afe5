"""Generated hospitals for a fleet (seeded, so that a world can be made again by its number).

A hallway 1.5 m wide runs west to east between a row of rooms on each side, and on past them
into a bay at each end; each room has one door (0.8 to 1.0 m) onto the hallway and one cabinet
against its back wall. Each robot has a start area of its own, 1 m square, in the hallway and
clear of the doorways. Every cabinet is reachable (no door is closed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

HALL_WIDTH = 1.5  # m
ROOM_DEPTH = 4.0  # m, from the hallway's wall to the room's back wall
CABINET_SIZE = 0.4  # m, square
START_SIDE = 1.0  # m, each robot's start area
END_BAY = 1.5  # m: the hallway goes on this far past the rooms at each end
DOOR_CLEAR = 1.0  # m: a start's middle is this far (along the hallway) from any door's middle


@dataclass
class _Builder:
    """Points and the segments between them, as the course's map format lists them."""

    points: list[dict[str, float]] = field(default_factory=list)

    def point(self, x: float, y: float) -> int:
        self.points.append({"x": round(x, 4), "y": round(y, 4)})
        return len(self.points) - 1

    def segment(self, a: tuple[float, float], b: tuple[float, float]) -> list[int]:
        return [self.point(*a), self.point(*b)]

    def polygon(self, corners: list[tuple[float, float]]) -> list[list[int]]:
        ids = [self.point(x, y) for x, y in corners]
        return [[ids[i], ids[(i + 1) % len(ids)]] for i in range(len(ids))]


def _widths(rng: np.random.Generator, rooms: int, length: float) -> list[float]:
    """``rooms`` room widths (m) that add up to ``length``, none under 2.6 m."""
    raw = rng.uniform(1.0, 1.4, rooms)
    return [float(w) for w in raw / raw.sum() * length]


def _row(
    rng: np.random.Generator,
    build: _Builder,
    widths: list[float],
    wall_y: float,
    back_y: float,
) -> tuple[list[list[int]], list[list[list[int]]], list[list[list[int]]], list[float]]:
    """One row of rooms between the hallway's wall at ``wall_y`` and the back wall at
    ``back_y``: the walls, each room's door (a segment in the hallway wall's gap) and cabinet
    (against the back wall, its front towards the hallway), and the doors' middles (x, m)."""
    walls, doors, cabinets, middles = [], [], [], []
    inward = 1.0 if back_y > wall_y else -1.0  # from the hallway's wall towards the back wall
    x0 = 0.0
    for width in widths:
        x1 = x0 + width
        door = float(rng.uniform(0.8, 1.0))
        middle = float(rng.uniform(x0 + 0.4 + door / 2, x1 - 0.4 - door / 2))
        a, b = middle - door / 2, middle + door / 2
        walls += [
            build.segment((x0, wall_y), (a, wall_y)),
            build.segment((b, wall_y), (x1, wall_y)),
        ]
        doors.append([build.segment((a, wall_y), (b, wall_y))])
        middles.append(middle)
        if x1 < sum(widths) - 1e-9:
            walls.append(build.segment((x1, wall_y), (x1, back_y)))
        cx = float(rng.uniform(x0 + 0.5, x1 - 0.5))
        h = CABINET_SIZE / 2
        front_y = back_y - inward * CABINET_SIZE
        # the first side is the front: the one that faces the hallway
        corners = [(cx - h, front_y), (cx + h, front_y), (cx + h, back_y), (cx - h, back_y)]
        cabinets.append(build.polygon(corners))
        x0 = x1
    return walls, doors, cabinets, middles


def _start_areas(
    rng: np.random.Generator, robots: int, length: float, hall_y: float, doors: list[float]
) -> list[tuple[float, float]]:
    """Each robot's start area's middle: spread along the hallway, clear of the doors."""
    clear = [
        x
        for x in np.arange(0.8 - END_BAY, length + END_BAY - 0.8, 0.1)
        if all(abs(x - d) >= DOOR_CLEAR for d in doors)
    ]
    if len(clear) < robots:
        raise ValueError(f"no room for {robots} start areas in a hallway of {length:.1f} m")
    chosen: list[float] = []
    for i in range(robots):  # the i-th of ``robots`` equal parts, the clear place nearest
        want = (i + 0.5) * length / robots + float(rng.uniform(-0.5, 0.5))
        free = [x for x in clear if all(abs(x - c) >= START_SIDE + 0.2 for c in chosen)]
        if not free:
            raise ValueError(f"no room for {robots} start areas in a hallway of {length:.1f} m")
        chosen.append(float(min(free, key=lambda x: abs(x - want))))
    return [(x, hall_y + HALL_WIDTH / 2) for x in chosen]


def fleet_hospital(seed: int, robots: int = 3, cabinets: int = 9) -> dict[str, Any]:
    """The world dict of generated fleet hospital ``seed``: ``cabinets`` rooms (one cabinet
    each, the north row one more than the south when odd) and ``robots`` robots named
    ``r1``, ``r2``, ... in start areas of their own, facing along the hallway."""
    rng = np.random.default_rng(seed)
    north, south = math.ceil(cabinets / 2), cabinets // 2
    length = max(north, max(south, 1)) * float(rng.uniform(3.0, 3.6))
    build = _Builder()
    hall_low, hall_high = ROOM_DEPTH, ROOM_DEPTH + HALL_WIDTH
    top = hall_high + ROOM_DEPTH
    walls_s, doors_s, cabs_s, mid_s = _row(rng, build, _widths(rng, south, length), hall_low, 0.0)
    walls_n, doors_n, cabs_n, mid_n = _row(rng, build, _widths(rng, north, length), hall_high, top)
    west, east = -END_BAY, length + END_BAY
    outline = build.polygon(
        [
            (0.0, 0.0), (length, 0.0), (length, hall_low), (east, hall_low), (east, hall_high),
            (length, hall_high), (length, top), (0.0, top), (0.0, hall_high), (west, hall_high),
            (west, hall_low), (0.0, hall_low),
        ]
    )  # fmt: skip
    middles = _start_areas(rng, robots, length, hall_low, mid_s + mid_n)
    fleet = []
    for i, (x, y) in enumerate(middles):
        h = START_SIDE / 2
        area = [[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]]
        heading = float(rng.choice([0.0, math.pi]) + rng.uniform(-0.3, 0.3))
        start = {"x": x + float(rng.uniform(-0.2, 0.2)), "y": y, "a": heading}
        fleet.append({"name": f"r{i + 1}", "start": start, "start_area": area})
    return {
        "name": f"fleet_hospital_{seed}",
        "points": build.points,
        "walls": walls_s + walls_n + outline,
        "cabinets": cabs_n + cabs_s,
        "doors": doors_n + doors_s,
        "sim": {"robots": fleet, "seed": seed},
    }
