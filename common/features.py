"""Laser features: points, split-and-merge segments, orthogonal line fits, corners and edges.

Pure functions on numpy arrays in the robot frame (metres, radians), shared by the escape-room
exit detection and the localizer. The seed fitted ``y = a x + b``, which cannot represent walls
parallel to the robot's y axis; here every line is a total-least-squares fit (the principal axis
of the points), which handles every orientation. ``FeatureParams.fit = "y_ax_b"`` gives the
seed's ordinary least squares instead (the seed profile).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from common.config import StrictModel
from common.geometry import FloatArray, IntArray


class FeatureParams(StrictModel):
    """Thresholds of the feature extraction (metres unless said otherwise)."""

    split_threshold: float = 0.04  # farthest point off the chord before a range is split
    jump: float = 0.15  # a gap this wide between neighbouring points breaks a segment ...
    jump_per_metre: float = 0.05  # ... or this times the range, for walls seen at a grazing angle
    min_points: int = 6  # segments with fewer points are dropped
    corner_distance: float = 0.12  # neighbouring segment ends this close meet in a corner
    merge_angle: float = math.radians(4.0)  # neighbours this collinear are merged
    # "total_least_squares": the principal axis; "y_ax_b": the seed's y = a x + b
    fit: Literal["total_least_squares", "y_ax_b"] = "total_least_squares"


@dataclass(frozen=True)
class Line:
    """A fitted line: a point on it and a unit direction."""

    point: FloatArray
    direction: FloatArray

    @property
    def normal(self) -> FloatArray:
        return np.array([-self.direction[1], self.direction[0]])

    def distance(self, points: FloatArray) -> FloatArray:
        """Unsigned distance of ``(N, 2)`` points to the line."""
        return np.asarray(np.abs((points - self.point) @ self.normal))

    def project(self, points: FloatArray) -> FloatArray:
        """Orthogonal projection of ``(N, 2)`` points onto the line."""
        t = (points - self.point) @ self.direction
        return np.asarray(self.point + t[:, None] * self.direction)


@dataclass(frozen=True)
class Segment:
    """Consecutive laser points on one straight wall; ``start``/``end`` lie on the fitted line."""

    first: int  # index into the point array of the first point
    last: int  # index of the last point (inclusive)
    line: Line
    start: FloatArray
    end: FloatArray

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def count(self) -> int:
        return self.last - self.first + 1


@dataclass(frozen=True)
class Corner:
    point: FloatArray
    kind: Literal["convex", "concave"]
    segments: tuple[int, int]


@dataclass(frozen=True)
class Edge:
    """A segment end that meets no neighbour: a jump or a gap in the scan, or the scan's end."""

    point: FloatArray
    segment: int
    side: Literal["start", "end"]


def scan_points(
    ranges: NDArray[np.floating],
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
) -> tuple[FloatArray, IntArray]:
    """Valid beams as Cartesian points ``(N, 2)`` in the robot frame, and their beam indices."""
    r = np.asarray(ranges, dtype=float)
    beams = np.flatnonzero((r >= range_min) & (r <= range_max))
    angles = angle_min + beams * angle_increment
    points = np.column_stack([r[beams] * np.cos(angles), r[beams] * np.sin(angles)])
    return points, beams.astype(np.int64)


Fit = Literal["total_least_squares", "y_ax_b"]


def _line_of_moments(centre: FloatArray, cxx: float, cyy: float, cxy: float, fit: Fit) -> Line:
    """The line through ``centre`` fitted from the points' central second moments."""
    if fit == "y_ax_b":
        # ordinary least squares of y on x: slope a = cxy / cxx. Points on a line parallel to
        # the y axis have cxx near 0 and a slope made of noise: the seed's failure
        a = cxy / cxx if cxx > 1e-12 else math.copysign(1e12, cxy or 1.0)
        return Line(centre, np.array([1.0, a]) / math.hypot(1.0, a))
    angle = 0.5 * math.atan2(2.0 * cxy, cxx - cyy)  # the major axis of the scatter matrix
    return Line(centre, np.array([math.cos(angle), math.sin(angle)]))


def fit_line(points: FloatArray, fit: Fit = "total_least_squares") -> Line:
    """The line through ``(N >= 2, 2)`` points: total least squares (the principal axis), or
    with ``fit="y_ax_b"`` the seed's ``y = a x + b`` by ordinary least squares."""
    centre = points.mean(axis=0)
    d = points - centre
    sxx, syy, sxy = float(d[:, 0] @ d[:, 0]), float(d[:, 1] @ d[:, 1]), float(d[:, 0] @ d[:, 1])
    return _line_of_moments(centre, sxx, syy, sxy, fit)


class _PrefixSums:
    """Running sums of x, y, x^2, y^2 and xy over the points, so that the fitted line of any
    index range costs a handful of operations instead of a pass over its points."""

    def __init__(self, points: FloatArray, fit: Fit = "total_least_squares") -> None:
        x, y = points[:, 0], points[:, 1]
        columns = np.column_stack([x, y, x * x, y * y, x * y])
        self.sums = np.vstack([np.zeros(5), np.cumsum(columns, axis=0)])
        self.kind: Fit = fit

    def fit(self, first: int, last: int) -> Line:
        """The line ``fit_line(points[first : last + 1], fit)`` would give."""
        n = last - first + 1
        sx, sy, sxx, syy, sxy = (self.sums[last + 1] - self.sums[first]).tolist()
        mx, my = sx / n, sy / n
        cxx, cyy, cxy = sxx - n * mx * mx, syy - n * my * my, sxy - n * mx * my
        return _line_of_moments(np.array([mx, my]), cxx, cyy, cxy, self.kind)


def _make_segment(points: FloatArray, first: int, last: int, sums: _PrefixSums) -> Segment:
    line = sums.fit(first, last)
    ends = line.project(points[[first, last]])
    return Segment(first, last, line, ends[0], ends[1])


def _runs(points: FloatArray, beams: IntArray, params: FeatureParams) -> list[tuple[int, int]]:
    """Index ranges of points without a jump or a missing beam between neighbours."""
    if len(points) == 0:
        return []
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    reach = np.minimum(
        np.hypot(points[:-1, 0], points[:-1, 1]), np.hypot(points[1:, 0], points[1:, 1])
    )
    jump = np.maximum(params.jump, params.jump_per_metre * reach)
    breaks = np.flatnonzero((step > jump) | (np.diff(beams) > 1))
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [len(points) - 1]])
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _split(points: FloatArray, first: int, last: int, threshold: float) -> list[tuple[int, int]]:
    """The seed's iterative end-point fit: split at the farthest point off the chord."""
    out: list[tuple[int, int]] = []
    stack = [(first, last)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            out.append((i, j))
            continue
        a, b = points[i], points[j]
        chord = b - a
        length = float(np.hypot(*chord))
        inner = points[i + 1 : j] - a
        if length < 1e-9:
            distance = np.hypot(inner[:, 0], inner[:, 1])
        else:
            distance = np.abs(chord[0] * inner[:, 1] - chord[1] * inner[:, 0]) / length
        k = int(np.argmax(distance))
        if distance[k] <= threshold:
            out.append((i, j))
        else:
            split = i + 1 + k
            stack.append((split, j))
            stack.append((i, split))
    return sorted(out)


def split_and_merge(
    points: FloatArray, beams: IntArray, params: FeatureParams = FeatureParams()
) -> list[Segment]:
    """Segments of straight walls in beam order.

    Breaks at jumps and gaps between neighbouring beams, splits each run recursively at the point
    farthest from the chord while that is above ``split_threshold``, merges neighbours of one run
    whose fitted lines are collinear, and drops segments of fewer than ``min_points`` points.
    """
    segments: list[Segment] = []
    sums = _PrefixSums(points, params.fit) if len(points) else None
    for run_first, run_last in _runs(points, beams, params):
        assert sums is not None
        pieces = _split(points, run_first, run_last, params.split_threshold)
        merged: list[tuple[int, int]] = []
        for first, last in pieces:
            if merged and _collinear(points, merged[-1], (first, last), params, sums):
                merged[-1] = (merged[-1][0], last)
            else:
                merged.append((first, last))
        segments += [
            _make_segment(points, first, last, sums)
            for first, last in merged
            if last - first + 1 >= params.min_points
        ]
    return segments


def _collinear(
    points: FloatArray,
    a: tuple[int, int],
    b: tuple[int, int],
    params: FeatureParams,
    sums: _PrefixSums,
) -> bool:
    if a[1] - a[0] < 1 or b[1] - b[0] < 1:
        return False
    joined = sums.fit(a[0], b[1])
    la, lb = sums.fit(a[0], a[1]), sums.fit(b[0], b[1])
    angle = math.acos(min(1.0, abs(float(la.direction @ lb.direction))))
    return (
        angle <= params.merge_angle
        and float(joined.distance(points[a[0] : b[1] + 1]).max()) <= params.split_threshold
    )


def intersect(a: Line, b: Line) -> FloatArray | None:
    """Intersection of two lines, or None when they are (nearly) parallel."""
    cross = a.direction[0] * b.direction[1] - a.direction[1] * b.direction[0]
    if abs(cross) < 1e-6:
        return None
    d = b.point - a.point
    t = (d[0] * b.direction[1] - d[1] * b.direction[0]) / cross
    return np.asarray(a.point + t * a.direction)


def corner_kind(
    corner: FloatArray, before: FloatArray, after: FloatArray
) -> Literal["convex", "concave"]:
    """Concave: a room's corner seen from inside, where the robot (the origin) stands within
    the angle its two walls make, from the corner towards their far ends ``before`` and
    ``after``. Convex: outside it, the corner sticking out towards the robot (an entrance's
    jamb). Walls in line make no angle: concave, nothing sticks out. Which side of the chord
    between the two ends the robot is on does not tell: near a room's corner, with the ends far
    off at the edges of the laser's view, the chord passes behind the robot."""
    v, w, robot = before - corner, after - corner, -corner
    det = float(v[0] * w[1] - v[1] * w[0])
    if abs(det) < 1e-12:
        return "concave"
    # robot = alpha * v + beta * w: inside the angle when both are positive
    alpha = float(robot[0] * w[1] - robot[1] * w[0]) / det
    beta = float(v[0] * robot[1] - v[1] * robot[0]) / det
    return "concave" if alpha > 0 and beta > 0 else "convex"


def corners_and_edges(
    segments: list[Segment], params: FeatureParams = FeatureParams()
) -> tuple[list[Corner], list[Edge]]:
    """Corners where neighbouring segments meet, edges at every other segment end."""
    corners: list[Corner] = []
    edges: list[Edge] = []
    meets_next = [False] * len(segments)
    for j in range(len(segments) - 1):
        a, b = segments[j], segments[j + 1]
        if float(np.linalg.norm(b.start - a.end)) > params.corner_distance:
            continue
        point = intersect(a.line, b.line)
        if point is None or float(np.linalg.norm(point - a.end)) > 3 * params.corner_distance:
            continue
        meets_next[j] = True
        corners.append(Corner(point, corner_kind(point, a.start, b.end), (j, j + 1)))
    for j, segment in enumerate(segments):
        if j == 0 or not meets_next[j - 1]:
            edges.append(Edge(segment.start, j, "start"))
        if not meets_next[j]:
            edges.append(Edge(segment.end, j, "end"))
    return corners, edges
