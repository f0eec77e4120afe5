"""What the localizer measures in one scan (pure numpy), in the robot frame, with covariances.

- **Corners** where two fitted walls meet, as range and bearing, signature convex or concave.
- **Wall ends**: a wall that stops with open space behind it (the next beam goes much farther
  or returns nothing). The laser cannot tell these from convex corners, so they carry that
  signature. The true end lies between the last hit and the next beam's ray; the estimate is
  the middle, uncertain along the wall by that gap.
- **Lines**: every long segment as ``(rho, alpha)``, the distance and the normal's direction,
  with the covariance of its total-least-squares fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from common.config import StrictModel
from common.features import (
    FeatureParams,
    Segment,
    corners_and_edges,
    split_and_merge,
)
from common.geometry import FloatArray, IntArray


class ObservationParams(StrictModel):
    """Noise and thresholds of the measurements (metres, radians)."""

    corner_sigma: float = Field(0.015, gt=0)  # position of a corner, each axis
    end_sigma: float = Field(0.01, gt=0)  # position of a wall end, across the wall and floor
    point_sigma: float = Field(0.01, gt=0)  # one laser point off its line
    line_min_length: float = Field(0.4, gt=0)
    line_alpha_floor: float = Field(0.003, ge=0)  # scans are not independent: a floor
    line_offset_floor: float = Field(0.005, ge=0)
    end_jump: float = Field(0.3, gt=0)  # the next beam this much farther: open space behind


@dataclass(frozen=True)
class Observations:
    """One scan's measurements in the robot frame."""

    points: FloatArray  # (P, 2) corners and wall ends, Cartesian
    kinds: NDArray[np.str_]  # (P,)
    point_z: FloatArray  # (P, 2) range, bearing
    point_q: FloatArray  # (P, 2, 2) covariance of (range, bearing)
    line_z: FloatArray  # (L, 2) rho, alpha
    line_q: FloatArray  # (L, 2, 2)
    line_segments: FloatArray  # (L, 4) the measured extent of each line
    segments: list[Segment]


def polar_covariance(point: FloatArray, cartesian: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Range and bearing of a point and their covariance, from its Cartesian covariance."""
    r = float(np.hypot(point[0], point[1]))
    j = np.array([[point[0] / r, point[1] / r], [-point[1] / r**2, point[0] / r**2]])
    return np.array([r, math.atan2(point[1], point[0])]), j @ cartesian @ j.T


def line_measurement(
    segment: Segment, points: FloatArray, params: ObservationParams
) -> tuple[FloatArray, FloatArray]:
    """``(rho, alpha)`` of a segment's fitted line and its covariance.

    The fit's errors are an offset ``e`` along the normal at the centroid ``c`` and a turn
    ``da``; ``rho = n . c`` then moves by ``e + da (t . c)`` with ``t`` the normal turned by
    90 degrees, which couples rho to alpha for lines whose centroid is off to the side.
    """
    line = segment.line
    normal = line.normal
    rho = float(normal @ line.point)
    if rho < 0:
        normal, rho = -normal, -rho
    tangent = np.array([-normal[1], normal[0]])
    along = (points[segment.first : segment.last + 1] - line.point) @ line.direction
    var_alpha = params.point_sigma**2 / float(along @ along) + params.line_alpha_floor**2
    var_offset = params.point_sigma**2 / segment.count + params.line_offset_floor**2
    lever = float(tangent @ line.point)
    q = np.array(
        [
            [var_offset + lever**2 * var_alpha, lever * var_alpha],
            [lever * var_alpha, var_alpha],
        ]
    )
    return np.array([rho, math.atan2(normal[1], normal[0])]), q


def _beam_direction(beam: int, angle_min: float, angle_increment: float) -> FloatArray:
    angle = angle_min + beam * angle_increment
    return np.array([math.cos(angle), math.sin(angle)])


def wall_end(
    segment: Segment,
    side: str,
    points: FloatArray,
    beams: IntArray,
    beam_count: int,
    angle_min: float,
    angle_increment: float,
    params: ObservationParams,
) -> tuple[FloatArray, FloatArray] | None:
    """Where a segment's wall really ends and the Cartesian covariance of that, or None when
    the segment only stops because the scan ends, something nearer hides it, or it goes on."""
    index, step = (segment.last, 1) if side == "end" else (segment.first, -1)
    end = segment.end if side == "end" else segment.start
    next_beam = int(beams[index]) + step
    if not 0 <= next_beam < beam_count:
        return None
    neighbour = index + step
    if 0 <= neighbour < len(points) and beams[neighbour] == next_beam:
        farther = np.hypot(*points[neighbour]) > np.hypot(*end) + params.end_jump
        if not farther or segment.line.distance(points[neighbour : neighbour + 1])[0] < 0.1:
            return None
    ray = _beam_direction(next_beam, angle_min, angle_increment)
    cross = ray[0] * segment.line.direction[1] - ray[1] * segment.line.direction[0]
    if abs(cross) < 1e-6:
        return None
    # where the next beam would have hit the wall had it gone on
    t = (
        segment.line.point[0] * segment.line.direction[1]
        - segment.line.point[1] * segment.line.direction[0]
    ) / cross
    if t <= 0:
        return None
    beyond = ray * t
    gap = float(np.linalg.norm(beyond - end))
    if gap > 0.5:
        return None
    middle = (end + beyond) / 2
    u = segment.line.direction
    n = segment.line.normal
    along = gap**2 / 12 + params.end_sigma**2
    cov = along * np.outer(u, u) + params.end_sigma**2 * np.outer(n, n)
    return middle, cov


def observe(
    points: FloatArray,
    beams: IntArray,
    beam_count: int,
    angle_min: float,
    angle_increment: float,
    features: FeatureParams,
    params: ObservationParams,
) -> Observations:
    """The corners, wall ends and lines of one scan's valid points ``(N, 2)``."""
    segments = split_and_merge(points, beams, features)
    corners, edges = corners_and_edges(segments, features)
    found: list[tuple[FloatArray, str, FloatArray]] = [
        (c.point, c.kind, params.corner_sigma**2 * np.eye(2)) for c in corners
    ]
    for edge in edges:
        end = wall_end(
            segments[edge.segment],
            edge.side,
            points,
            beams,
            beam_count,
            angle_min,
            angle_increment,
            params,
        )
        if end is not None:
            found.append((end[0], "convex", end[1]))
    polar = [polar_covariance(point, cov) for point, _, cov in found]
    long = [s for s in segments if s.length >= params.line_min_length]
    lines = [line_measurement(s, points, params) for s in long]
    return Observations(
        points=np.array([p for p, _, _ in found]).reshape(-1, 2),
        kinds=np.array([k for _, k, _ in found], dtype=np.str_),
        point_z=np.array([z for z, _ in polar]).reshape(-1, 2),
        point_q=np.array([q for _, q in polar]).reshape(-1, 2, 2),
        line_z=np.array([z for z, _ in lines]).reshape(-1, 2),
        line_q=np.array([q for _, q in lines]).reshape(-1, 2, 2),
        line_segments=np.array([np.concatenate([s.start, s.end]) for s in long]).reshape(-1, 4),
        segments=segments,
    )
