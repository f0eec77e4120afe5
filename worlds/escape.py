"""Escape rooms: one builder for the shipped rooms and a seeded random generator.

A room is a quadrilateral (corners counter-clockwise) with an exit gap in one side and a corridor
leaving perpendicular to that side. The finish line lies 3 m into the corridor.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from common.geometry import point_in_polygon, point_segment_distance, polygon_segments

FINISH_DEPTH = 3.0
MIN_EXIT_MARGIN = 0.3
START_MARGIN = 0.45


def _side_pieces(
    a: np.ndarray, b: np.ndarray, blocks: bool, rng: np.random.Generator
) -> list[np.ndarray]:
    """A wall from a to b, solid or cut into blocks with gaps narrower than the robot (< 0.2 m)."""
    length = float(np.linalg.norm(b - a))
    if length < 1e-9:
        return []
    if not blocks:
        return [np.concatenate([a, b])]
    d = (b - a) / length
    pieces, s = [], 0.0
    while s < length - 1e-9:
        end = min(s + rng.uniform(0.6, 1.4), length)
        pieces.append(np.concatenate([a + d * s, a + d * end]))
        s = end + rng.uniform(0.03, 0.12)
    return pieces


def escape_room(
    name: str,
    corners: ArrayLike,
    exit_side: int,
    exit_start: float,
    exit_width: float,
    corridor_length: float,
    start: tuple[float, float, float],
    blocks: bool = False,
    seed: int = 0,
) -> dict[str, Any]:
    """A world dict. ``exit_start`` is the gap's distance (m) from ``corners[exit_side]``."""
    c = np.asarray(corners, dtype=float)
    rng = np.random.default_rng(seed)
    a, b = c[exit_side], c[(exit_side + 1) % 4]
    d = (b - a) / np.linalg.norm(b - a)
    outward = np.array([d[1], -d[0]])
    g0, g1 = a + d * exit_start, a + d * (exit_start + exit_width)
    segments: list[np.ndarray] = []
    for i in range(4):
        p, q = c[i], c[(i + 1) % 4]
        if i == exit_side:
            segments += _side_pieces(p, g0, blocks, rng) + _side_pieces(g1, q, blocks, rng)
        else:
            segments += _side_pieces(p, q, blocks, rng)
    segments += [np.concatenate([g0, g0 + outward * corridor_length])]
    segments += [np.concatenate([g1, g1 + outward * corridor_length])]
    points = [
        {"x": round(float(v[0]), 4), "y": round(float(v[1]), 4)}
        for s in segments
        for v in (s[:2], s[2:])
    ]
    finish = [g0 + outward * FINISH_DEPTH, g1 + outward * FINISH_DEPTH]
    return {
        "name": name,
        "_room": {
            "corners": np.round(c, 4).tolist(),
            "exit_side": exit_side,
            "exit_width": exit_width,
            "corridor_length": corridor_length,
        },
        "points": points,
        "walls": [[2 * i, 2 * i + 1] for i in range(len(segments))],
        "sim": {
            "start": {"x": start[0], "y": start[1], "a": start[2]},
            "finish": [[round(float(p[0]), 4), round(float(p[1]), 4)] for p in finish],
        },
    }


def _interior_angles(c: np.ndarray) -> np.ndarray:
    prev = np.roll(c, 1, axis=0) - c
    nxt = np.roll(c, -1, axis=0) - c
    cos = np.einsum("ij,ij->i", prev, nxt) / (
        np.linalg.norm(prev, axis=1) * np.linalg.norm(nxt, axis=1)
    )
    angles: np.ndarray = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return angles


def random_escape_room(seed: int) -> dict[str, Any]:
    """A random room: sides 3-10 m, corners 88-92 deg, any rotation, corridor 0.5-1.5 m wide and
    3.5-5 m long (sometimes flush with a wall), sometimes block walls, random start pose and yaw."""
    rng = np.random.default_rng(seed)
    width, height = rng.uniform(3.0, 10.0, size=2)
    rect = np.array([[0, 0], [width, 0], [width, height], [0, height]])
    while True:
        corners = rect + rng.uniform(-1, 1, size=(4, 2)) * 0.015 * min(width, height)
        sides = np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)
        if np.all(np.abs(_interior_angles(corners) - 90.0) <= 2.0) and np.all(
            (sides >= 3.0) & (sides <= 10.0)
        ):
            break
    rotation = rng.uniform(-math.pi, math.pi)
    rot = np.array(
        [[math.cos(rotation), math.sin(rotation)], [-math.sin(rotation), math.cos(rotation)]]
    )
    corners = corners @ rot + rng.uniform(-5, 5, size=2)
    side = int(rng.integers(4))
    side_length = float(np.linalg.norm(corners[(side + 1) % 4] - corners[side]))
    exit_width = float(rng.uniform(0.5, 1.5))
    roll = rng.random()
    if roll < 0.15:
        exit_start = 0.0
    elif roll < 0.3:
        exit_start = side_length - exit_width
    else:
        exit_start = float(rng.uniform(MIN_EXIT_MARGIN, side_length - exit_width - MIN_EXIT_MARGIN))
    # start anywhere inside the room with its centre at least START_MARGIN off every wall
    outline = polygon_segments(corners)
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    while True:
        start_xy = rng.uniform(lo, hi)
        inside = point_in_polygon((float(start_xy[0]), float(start_xy[1])), corners)
        if inside and point_segment_distance(start_xy, outline).min() >= START_MARGIN:
            break
    start = (
        round(float(start_xy[0]), 4),
        round(float(start_xy[1]), 4),
        round(float(rng.uniform(-math.pi, math.pi)), 4),
    )
    return escape_room(
        f"escape_random_{seed}",
        corners,
        exit_side=side,
        exit_start=exit_start,
        exit_width=exit_width,
        corridor_length=float(rng.uniform(3.5, 5.0)),
        start=start,
        blocks=bool(rng.random() < 0.3),
        seed=seed,
    )
