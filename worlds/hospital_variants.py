"""Variants of the shipped hospital for the benchmark: random start, cabinet order, objects,
one closed door (seeded, so a variant can be run again by its number)."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from common.geometry import box_polygon, point_in_polygon, point_segment_distance, polygon_segments
from common.world import World
from worlds import load_world

OBJECT_CLEARANCE_M = 0.55  # from walls, doors, cabinets and other objects: room to pass
TARGET_CLEARANCE_M = 0.9  # from the start and every cabinet's target


def hospital_variant(seed: int, base: World | None = None) -> tuple[dict[str, Any], list[int]]:
    """A world dict and a cabinet order (3 to 5 cabinets) for variant ``seed``."""
    base = base or load_world("hospital")
    rng = np.random.default_rng(seed)
    raw = copy.deepcopy(base.raw)
    raw["name"] = f"hospital_variant_{seed}"
    area = base.start_area
    assert area is not None
    low, high = area.min(axis=0) + 0.15, area.max(axis=0) - 0.15
    while True:
        x, y = rng.uniform(low, high)
        if point_in_polygon((float(x), float(y)), area):
            break
    start = (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
    ids = [c.id for c in base.cabinets]
    cabinets = [int(c) for c in rng.permutation(ids)[: int(rng.integers(3, 6))]]
    solid = np.vstack(
        [base.walls, *base.doors, *(polygon_segments(c.polygon) for c in base.cabinets)]
    )
    keep_away = np.array([start[:2], *(c.target[:2] for c in base.cabinets)])
    shipped = [np.array(o.polygon, dtype=float) for o in base.sim.objects]
    added: list[np.ndarray] = []
    wanted = int(rng.integers(2, 4))
    low, high = (
        base.walls.reshape(-1, 2).min(axis=0) + 0.5,
        base.walls.reshape(-1, 2).max(axis=0) - 0.5,
    )
    for _ in range(2000):
        if len(added) == wanted:
            break
        cx, cy = rng.uniform(low, high)
        length, width = rng.uniform(0.25, 0.45, 2)
        box = box_polygon(float(cx), float(cy), float(rng.uniform(0, math.pi)), length, width)
        others = np.vstack([solid, *(polygon_segments(o) for o in shipped + added)])
        near_solid = point_segment_distance(box, others).min() < OBJECT_CLEARANCE_M
        near_goal = (
            point_segment_distance(keep_away, polygon_segments(box)).min() < TARGET_CLEARANCE_M
        )
        inside = any(point_in_polygon((float(cx), float(cy)), o) for o in shipped + added)
        if not (near_solid or near_goal or inside):
            added.append(box)
    raw["sim"]["start"] = {"x": start[0], "y": start[1], "a": start[2]}
    raw["sim"]["objects"] = [{"polygon": o.round(3).tolist()} for o in shipped + added]
    raw["sim"]["doors_closed"] = [int(rng.integers(0, len(base.doors)))]
    raw["sim"]["seed"] = seed
    return raw, cabinets
