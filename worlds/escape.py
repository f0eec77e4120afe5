"""Escape rooms: one builder for the shipped rooms and a seeded random generator.

A room is a quadrilateral (corners counter-clockwise) with an exit gap in one side and a corridor
leaving perpendicular to that side. The finish line lies 3 m into the corridor. A room may also
have pockets: gaps as wide as a corridor that lead into a recess closed at its end (a closet, an
alcove), which are no exit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from common.geometry import point_in_polygon, point_segment_distance, polygon_segments

FINISH_DEPTH = 3.0
MIN_EXIT_MARGIN = 0.3
START_MARGIN = 0.45
POCKET_WIDTH = (0.6, 1.0)  # m: as wide as a corridor
POCKET_DEPTH = (0.5, 0.9)  # m: closed well before a finish line 3 m in
POCKET_GAP = 0.3  # m of wall kept between a pocket and the exit, another pocket or a corner


class Pocket(NamedTuple):
    """A dead-end recess in side ``side``: a gap ``start`` m from ``corners[side]``, ``width``
    m wide, walled ``depth`` m out of the room and closed there."""

    side: int
    start: float
    width: float
    depth: float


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
    pockets: Sequence[Pocket] = (),
) -> dict[str, Any]:
    """A world dict. ``exit_start`` is the gap's distance (m) from ``corners[exit_side]``."""
    c = np.asarray(corners, dtype=float)
    rng = np.random.default_rng(seed)
    gaps: dict[int, list[tuple[float, float]]] = {i: [] for i in range(4)}
    gaps[exit_side].append((exit_start, exit_width))
    for pocket in pockets:
        gaps[pocket.side].append((pocket.start, pocket.width))
    segments: list[np.ndarray] = []
    for i in range(4):
        p, q = c[i], c[(i + 1) % 4]
        d = (q - p) / np.linalg.norm(q - p)
        at = 0.0
        for gap_start, gap_width in sorted(gaps[i]):
            segments += _side_pieces(p + d * at, p + d * gap_start, blocks, rng)
            at = gap_start + gap_width
        segments += _side_pieces(p + d * at, q, blocks, rng)
    g0, g1, outward = _gap(c, exit_side, exit_start, exit_width)
    segments += [np.concatenate([g0, g0 + outward * corridor_length])]
    segments += [np.concatenate([g1, g1 + outward * corridor_length])]
    for pocket in pockets:
        p0, p1, out = _gap(c, pocket.side, pocket.start, pocket.width)
        back0, back1 = p0 + out * pocket.depth, p1 + out * pocket.depth
        segments += [np.concatenate([p0, back0]), np.concatenate([p1, back1])]
        segments += [np.concatenate([back0, back1])]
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
            "pockets": [
                [p.side, round(p.start, 4), round(p.width, 4), round(p.depth, 4)] for p in pockets
            ],
        },
        "points": points,
        "walls": [[2 * i, 2 * i + 1] for i in range(len(segments))],
        "sim": {
            "start": {"x": start[0], "y": start[1], "a": start[2]},
            "finish": [[round(float(p[0]), 4), round(float(p[1]), 4)] for p in finish],
        },
    }


def _gap(
    c: np.ndarray, side: int, start: float, width: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The two ends of a gap in side ``side`` and the unit normal out of the room."""
    a, b = c[side], c[(side + 1) % 4]
    d = (b - a) / np.linalg.norm(b - a)
    return a + d * start, a + d * (start + width), np.array([d[1], -d[0]])


def pocket_openings(room: dict[str, Any]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """The pockets of a generated room, from its ``_room`` record: for each, the two ends of its
    mouth, the unit normal out of the room and its depth (m)."""
    corners = np.asarray(room["corners"], dtype=float)
    out = []
    for side, start, width, depth in room.get("pockets", []):
        p0, p1, normal = _gap(corners, int(side), float(start), float(width))
        out.append((p0, p1, normal, float(depth)))
    return out


def random_pockets(
    corners: np.ndarray, exit_side: int, exit_start: float, exit_width: float, seed: int
) -> list[Pocket]:
    """0, 1 or 2 pockets (a third of the rooms each), in any side, beside the exit or not, each
    at least ``POCKET_GAP`` from the exit, the other pocket and the corners; a pocket that finds
    no room on its side is left out. Seeded apart from the room, so that the room stays the same."""
    rng = np.random.default_rng([seed, 1])
    taken: dict[int, list[tuple[float, float]]] = {i: [] for i in range(4)}
    taken[exit_side].append((exit_start, exit_start + exit_width))
    pockets = []
    for _ in range(int(rng.integers(3))):
        side = int(rng.integers(4))
        width = float(rng.uniform(*POCKET_WIDTH))
        depth = float(rng.uniform(*POCKET_DEPTH))
        length = float(np.linalg.norm(corners[(side + 1) % 4] - corners[side]))
        lo, hi = POCKET_GAP, length - width - POCKET_GAP
        if hi <= lo:
            continue
        start = float(rng.uniform(lo, hi))
        if any(start < b + POCKET_GAP and start + width > a - POCKET_GAP for a, b in taken[side]):
            continue
        taken[side].append((start, start + width))
        pockets.append(Pocket(side, start, width, depth))
    return pockets


def _interior_angles(c: np.ndarray) -> np.ndarray:
    prev = np.roll(c, 1, axis=0) - c
    nxt = np.roll(c, -1, axis=0) - c
    cos = np.einsum("ij,ij->i", prev, nxt) / (
        np.linalg.norm(prev, axis=1) * np.linalg.norm(nxt, axis=1)
    )
    angles: np.ndarray = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return angles


def random_escape_room(seed: int, pockets: bool = True) -> dict[str, Any]:
    """A random room: sides 3-10 m, corners 88-92 deg, any rotation, corridor 0.5-1.5 m wide and
    3.5-5 m long (sometimes flush with a wall), sometimes block walls, random start pose and yaw,
    and 0, 1 or 2 dead-end pockets (``random_pockets``; none with ``pockets=False``: the same
    room without its traps)."""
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
    corridor_length = float(rng.uniform(3.5, 5.0))
    blocks = bool(rng.random() < 0.3)
    return escape_room(
        f"escape_random_{seed}",
        corners,
        exit_side=side,
        exit_start=exit_start,
        exit_width=exit_width,
        corridor_length=corridor_length,
        start=start,
        blocks=blocks,
        seed=seed,
        pockets=random_pockets(corners, side, exit_start, exit_width, seed) if pockets else (),
    )
