"""Landmarks derived from the map (pure numpy): wall lines, and corners with the side they show.

The map's walls are zero-thickness segments, so one junction of walls looks different from each
side: a T-junction is two concave corners from the two rooms it separates and a straight wall
from the hallway; a free wall end (a door jamb) is seen as the end of a wall with space behind
it, which the laser cannot tell from a convex corner. So each junction is split into the
angular *sectors* between its walls, and each sector narrower than a straight angle is a
concave landmark, each wider one a convex landmark, visible only from inside its sector. This
replaces the seed's hand-made split of the hospital into rooms and hallway halves: a landmark
is tried when the predicted pose is in its sector, within range and field of view, and has a
clear line of sight to it.

Doors are left out: whether one is open or closed is not on the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from common.geometry import (
    FloatArray,
    point_in_polygon,
    polygon_segments,
    segments_touch,
    wrap_angles,
)
from common.world import World

Kind = Literal["convex", "concave"]

STRAIGHT_TOLERANCE = math.radians(5.0)  # sectors this close to pi are a straight wall
SAME_POINT_M = 1e-6


@dataclass(frozen=True)
class MapLandmarks:
    """Everything the localizer matches against, in the world frame (metres, radians)."""

    segments: FloatArray  # (S, 4) walls and cabinet outlines
    lines: FloatArray  # (S, 2) (phi, d) of each segment's line: (cos phi, sin phi) . p = d
    points: FloatArray  # (P, 2) corner landmarks
    kinds: NDArray[np.str_]  # (P,) "convex" | "concave"
    sectors: FloatArray  # (P, 2) start direction and width (rad) of the side a corner shows

    @property
    def count(self) -> int:
        return len(self.points)


def segment_lines(segments: FloatArray) -> FloatArray:
    """``(phi, d)`` of the line through each segment, with ``d >= 0``."""
    direction = segments[:, 2:4] - segments[:, 0:2]
    normal = np.column_stack([-direction[:, 1], direction[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    d = np.einsum("ij,ij->i", normal, segments[:, 0:2])
    normal = np.where((d < 0)[:, None], -normal, normal)
    return np.column_stack([np.arctan2(normal[:, 1], normal[:, 0]), np.abs(d)])


def _directions_at(point: FloatArray, segments: FloatArray) -> list[float]:
    """Directions (rad) of the walls that leave ``point``, sorted and without repeats."""
    a, b = segments[:, 0:2], segments[:, 2:4]
    angles: list[float] = []
    for start, end in zip(a, b, strict=True):
        if np.linalg.norm(start - point) < SAME_POINT_M:
            angles.append(math.atan2(*(end - start)[::-1]))
        elif np.linalg.norm(end - point) < SAME_POINT_M:
            angles.append(math.atan2(*(start - end)[::-1]))
        else:
            d = end - start
            t = float((point - start) @ d / (d @ d))
            if 0.0 < t < 1.0 and np.linalg.norm(start + t * d - point) < SAME_POINT_M:
                angles += [math.atan2(d[1], d[0]), math.atan2(-d[1], -d[0])]
    unique: list[float] = []
    for angle in sorted(np.mod(angles, 2 * math.pi).tolist()):
        if not unique or angle - unique[-1] > 1e-9:
            unique.append(angle)
    if len(unique) > 1 and unique[0] + 2 * math.pi - unique[-1] < 1e-9:
        unique.pop()
    return unique


def junction_sectors(point: FloatArray, segments: FloatArray) -> list[tuple[Kind, float, float]]:
    """``(kind, start, width)`` of every sector at ``point`` that shows as a corner."""
    angles = _directions_at(point, segments)
    if not angles:
        return []
    if len(angles) == 1:  # a free wall end: seen from every side but along the wall itself
        return [("convex", angles[0], 2 * math.pi)]
    out: list[tuple[Kind, float, float]] = []
    for i, start in enumerate(angles):
        end = angles[(i + 1) % len(angles)] + (2 * math.pi if i + 1 == len(angles) else 0.0)
        width = end - start
        if width < math.pi - STRAIGHT_TOLERANCE:
            out.append(("concave", start, width))
        elif width > math.pi + STRAIGHT_TOLERANCE:
            out.append(("convex", start, width))
    return out


def map_landmarks(world: World) -> MapLandmarks:
    """Lines and corners of the robot's map: walls and cabinets (not doors, not the sim block)."""
    cabinets = [c.polygon for c in world.cabinets]
    segments = np.vstack([world.walls, *(polygon_segments(p) for p in cabinets)])
    ends = np.unique(np.round(segments.reshape(-1, 2), 9), axis=0)
    points, kinds, sectors = [], [], []
    for point in ends:
        for kind, start, width in junction_sectors(point, segments):
            bisector = start + width / 2
            probe = point + 0.01 * np.array([math.cos(bisector), math.sin(bisector)])
            if any(point_in_polygon((probe[0], probe[1]), polygon) for polygon in cabinets):
                continue  # the inside of a cabinet
            points.append(point)
            kinds.append(kind)
            sectors.append((start, width))
    return MapLandmarks(
        segments=segments,
        lines=segment_lines(segments),
        points=np.array(points).reshape(-1, 2),
        kinds=np.array(kinds, dtype=np.str_),
        sectors=np.array(sectors).reshape(-1, 2),
    )


def visible_corners(
    landmarks: MapLandmarks,
    pose: FloatArray,
    range_max: float,
    fov_half: float,
    margin: float = 0.1,
) -> NDArray[np.bool_]:
    """Which corner landmarks the laser at ``pose`` can see: within range and field of view,
    the robot inside the corner's sector (``margin`` rad from its edges), nothing in between."""
    d = landmarks.points - pose[:2]
    r = np.hypot(d[:, 0], d[:, 1])
    bearing = wrap_angles(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
    back = np.mod(np.arctan2(-d[:, 1], -d[:, 0]) - landmarks.sectors[:, 0], 2 * math.pi)
    visible = (
        (r > 0.1)
        & (r < range_max)
        & (np.abs(bearing) < fov_half)
        & (back > margin)
        & (back < landmarks.sectors[:, 1] - margin)
    )
    candidates = np.flatnonzero(visible)
    if len(candidates):
        near = landmarks.points[candidates] - 0.03 * d[candidates] / r[candidates, None]
        sight = np.column_stack([np.repeat(pose[None, :2], len(candidates), axis=0), near])
        blocked = segments_touch(sight, landmarks.segments).any(axis=1)
        visible[candidates[blocked]] = False
    return visible


def line_overlaps(landmarks: MapLandmarks, seen: FloatArray) -> FloatArray:
    """How far (m) each segment seen in the world frame ``(L, 4)`` overlaps each map segment
    along the map segment: ``(L, S)``, negative where they are apart."""
    a = landmarks.segments[:, 0:2]
    d = landmarks.segments[:, 2:4] - a
    length = np.hypot(d[:, 0], d[:, 1])
    unit = d / length[:, None]
    t1 = np.einsum("lsk,sk->ls", seen[:, None, 0:2] - a[None], unit)
    t2 = np.einsum("lsk,sk->ls", seen[:, None, 2:4] - a[None], unit)
    low, high = np.minimum(t1, t2), np.maximum(t1, t2)
    return np.asarray(np.minimum(high, length[None]) - np.maximum(low, 0.0))
