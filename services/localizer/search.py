"""Finding the pose from one scan and the map (pure numpy/scipy): the seed left this empty.

1. **Score** every candidate pose of a grid (positions x headings) by how close the scan's
   points fall to the map: a likelihood field, i.e. the distance from each cell to the nearest
   wall, computed once with a Euclidean distance transform, looked up for all candidates at
   once. A soft kernel ``exp(-d^2 / 2 s^2)`` keeps a near miss of the coarse grid scoring.
2. **Refine** the best distinct candidates by Gauss-Newton on point-to-wall distances (an ICP
   against the map's segments), trimming points that belong to no wall (people, objects).
3. **Decide** on the beams, not only the points: the map is ray-cast from each refined pose and
   compared with the measured ranges, beam by beam. A beam that agrees counts for the pose, a
   beam that reaches farther than the map allows (through a wall) counts against it; a shorter
   one (an unmapped person or object in front) counts for neither. The points-near-walls score
   cannot see that negative evidence, and mistakes a room for its mirror image. The best pose
   must fit well and beat the best pose elsewhere by a margin; otherwise the search says it is
   not sure, and the localizer keeps looking rather than guess.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import Field
from scipy import ndimage

from common.config import StrictModel
from common.geometry import FloatArray, closest_on_segments, point_in_polygon, wrap_angle
from common.raycast import cast


class SearchParams(StrictModel):
    """Grid, kernel and decision thresholds of the pose search (metres, radians)."""

    resolution: float = Field(0.025, gt=0)  # likelihood field cell
    position_step: float = Field(0.1, gt=0)
    yaw_step: float = Field(math.radians(2.0), gt=0)
    kernel: float = Field(0.12, gt=0)  # the soft kernel's width for coarse scoring
    score_points: int = Field(120, ge=10)  # scan points used to score
    refine_candidates: int = Field(12, ge=1)
    refine_iterations: int = Field(12, ge=1)
    inlier_distance: float = Field(0.05, gt=0)  # a point this near a wall fits
    beam_tolerance: float = Field(0.05, gt=0)  # a beam agrees with the map within this
    min_fit: float = Field(0.7, gt=0, le=1)  # beam agreement the best pose must reach
    margin: float = Field(0.08, ge=0)  # the best must beat a distinct pose by this fraction
    distinct_position: float = Field(0.3, gt=0)
    distinct_yaw: float = Field(0.3, gt=0)
    clearance: float = Field(0.12, ge=0)  # candidate positions this far from walls at least


class LikelihoodField:
    """Distance (m) from each cell of a raster over the map to the nearest wall.

    The raster reaches ``margin`` beyond the map on every side, so that the points of a scan
    taken anywhere inside fall on it (``margin`` at least the laser's range).
    """

    def __init__(self, segments: FloatArray, resolution: float, margin: float = 11.0) -> None:
        low = segments.reshape(-1, 2).min(axis=0) - margin
        high = segments.reshape(-1, 2).max(axis=0) + margin
        shape = np.ceil((high - low) / resolution).astype(int) + 1
        occupied = np.zeros((shape[1], shape[0]), dtype=bool)
        for x1, y1, x2, y2 in segments:
            n = math.ceil(math.hypot(x2 - x1, y2 - y1) / (resolution / 4)) + 1
            xs = np.rint((np.linspace(x1, x2, n) - low[0]) / resolution).astype(int)
            ys = np.rint((np.linspace(y1, y2, n) - low[1]) / resolution).astype(int)
            occupied[ys, xs] = True
        self.origin: FloatArray = low
        self.resolution = resolution
        self.distance = (ndimage.distance_transform_edt(~occupied) * resolution).astype(np.float32)
        self._kernels: dict[float, NDArray[np.float32]] = {}

    def cells(self, xy: FloatArray) -> NDArray[np.int64]:
        """Flat raster index of world points ``(..., 2)``, clipped to the raster."""
        rows, cols = self.distance.shape
        ij = np.rint((xy - self.origin) / self.resolution).astype(np.int64)
        flat = np.clip(ij[..., 1], 0, rows - 1) * cols + np.clip(ij[..., 0], 0, cols - 1)
        return np.asarray(flat, dtype=np.int64)

    def lookup(self, xy: FloatArray) -> NDArray[np.float32]:
        """Distance to the nearest wall at world points ``(..., 2)``."""
        return np.asarray(self.distance.ravel()[self.cells(xy)], dtype=np.float32)

    def kernel(self, width: float) -> NDArray[np.float32]:
        """``exp(-d^2 / 2 width^2)`` of the distance, flat, computed once per width."""
        if width not in self._kernels:
            d = self.distance.ravel()
            self._kernels[width] = np.exp(-0.5 * (d / width) ** 2).astype(np.float32)
        return self._kernels[width]


@dataclass(frozen=True)
class LaserScan:
    """One scan: ranges (m, 0 for no return) of beams at ``angle_min + i * angle_increment``."""

    ranges: FloatArray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float


@dataclass(frozen=True)
class SearchResult:
    pose: tuple[float, float, float]
    fit: float  # beam agreement with the map at the pose (see beam_agreement)
    runner_up: float  # the same for the best distinct pose (0 if none)
    runner_up_pose: tuple[float, float, float] | None
    confident: bool
    candidates: int


def grid_positions(
    field: LikelihoodField, low: FloatArray, high: FloatArray, step: float, clearance: float
) -> FloatArray:
    """Positions ``(N, 2)`` on a grid over the box ``low..high``, ``clearance`` from walls."""
    xs = np.arange(low[0], high[0] + 1e-9, step)
    ys = np.arange(low[1], high[1] + 1e-9, step)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    return grid[field.lookup(grid) >= clearance]


def positions_in_polygon(
    field: LikelihoodField, polygon: FloatArray, step: float, clearance: float
) -> FloatArray:
    """Grid positions inside a polygon (the start area), ``clearance`` from walls."""
    grid = grid_positions(field, polygon.min(axis=0), polygon.max(axis=0), step, clearance)
    inside = [point_in_polygon((float(x), float(y)), polygon) for x, y in grid]
    return grid[np.array(inside, dtype=bool)] if len(grid) else grid


def score_poses(
    field: LikelihoodField,
    points: FloatArray,
    positions: FloatArray,
    yaws: FloatArray,
    kernel: float,
    chunk: int = 4_000_000,
) -> FloatArray:
    """Mean kernel score ``(N, K)`` of robot-frame points ``(M, 2)`` at every position and yaw.

    Positions and rotated points are rounded to cells separately and added as flat raster
    indices, so one candidate costs ``M`` integer additions and gathers.
    """
    c, s = np.cos(yaws), np.sin(yaws)
    rotated = np.stack(
        [c[:, None] * points[:, 0] - s[:, None] * points[:, 1],
         s[:, None] * points[:, 0] + c[:, None] * points[:, 1]],
        axis=-1,
    )  # (K, M, 2)  # fmt: skip
    cols = field.distance.shape[1]
    offsets = np.rint(rotated / field.resolution).astype(np.int64)
    flat_offsets = offsets[..., 1] * cols + offsets[..., 0]  # (K, M)
    bases = field.cells(positions)  # (N,)
    scores = field.kernel(kernel)
    out = np.empty((len(positions), len(yaws)))
    per_chunk = max(1, chunk // max(1, flat_offsets.size))
    for i in range(0, len(positions), per_chunk):
        index = bases[i : i + per_chunk, None, None] + flat_offsets[None]
        out[i : i + per_chunk] = scores[np.clip(index, 0, len(scores) - 1)].mean(axis=-1)
    return out


def to_world(points: FloatArray, pose: tuple[float, float, float]) -> FloatArray:
    """Robot-frame points ``(M, 2)`` in the world frame of ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack(
        [
            pose[0] + c * points[:, 0] - s * points[:, 1],
            pose[1] + s * points[:, 0] + c * points[:, 1],
        ]
    )


def refine(
    points: FloatArray,
    segments: FloatArray,
    pose: tuple[float, float, float],
    iterations: int,
    trim: tuple[float, float] = (0.3, 0.08),
) -> tuple[float, float, float]:
    """Gauss-Newton on the distances of robot-frame points to their nearest map segments,
    ignoring points farther than a trim distance that shrinks from ``trim[0]`` to ``trim[1]``."""
    x, y, a = pose
    for k in range(iterations):
        world = to_world(points, (x, y, a))
        closest = closest_on_segments(world, segments)
        offset = world[:, None, :] - closest
        dist = np.hypot(offset[..., 0], offset[..., 1])
        nearest = np.argmin(dist, axis=1)
        rows = np.arange(len(world))
        r = dist[rows, nearest]
        limit = trim[0] + (trim[1] - trim[0]) * k / max(1, iterations - 1)
        keep = (r < limit) & (r > 1e-9)
        if keep.sum() < 3:
            break
        n = offset[rows, nearest][keep] / r[keep, None]
        lever = world[keep] - (x, y)
        j = np.column_stack([n[:, 0], n[:, 1], n[:, 1] * lever[:, 0] - n[:, 0] * lever[:, 1]])
        step = np.linalg.lstsq(j, -r[keep], rcond=None)[0]
        x, y, a = x + float(step[0]), y + float(step[1]), wrap_angle(a + float(step[2]))
        if abs(step[0]) + abs(step[1]) < 1e-5 and abs(step[2]) < 1e-5:
            break
    return (x, y, a)


def inlier_fraction(
    field: LikelihoodField, points: FloatArray, pose: tuple[float, float, float], distance: float
) -> float:
    """Fraction of robot-frame points that land within ``distance`` of a wall at ``pose``."""
    if len(points) == 0:
        return 0.0
    return float((field.lookup(to_world(points, pose)) <= distance).mean())


def beam_agreement(
    scan: LaserScan,
    segments: FloatArray,
    pose: tuple[float, float, float],
    tolerance: float,
    doors: FloatArray | None = None,
) -> float:
    """Fraction of beams whose range agrees with the map cast from ``pose``, minus the fraction
    that reach farther than the map allows (see ``beam_evidence``)."""
    agree, beyond = beam_evidence(scan, segments, pose, tolerance, doors)
    return agree - beyond


def beam_evidence(
    scan: LaserScan,
    segments: FloatArray,
    pose: tuple[float, float, float],
    tolerance: float,
    doors: FloatArray | None = None,
    stride: int = 1,
) -> tuple[float, float]:
    """``(agree, beyond)``: the fractions of beams (every ``stride``-th) whose range agrees
    with the map cast from ``pose``, and that reach farther than the map allows. No return
    and nothing within range agree; a shorter beam (a person in front) counts for neither.

    A door may be open or closed (the map cannot know): a beam agrees with the map cast with
    the ``doors`` shut or with it cast through them, and only reaching past the walls behind
    an open door counts against the pose."""
    beams = LaserScan(
        scan.ranges[::stride],
        scan.angle_min,
        scan.angle_increment * stride,
        scan.range_min,
        scan.range_max,
    )
    through = _expected(beams, segments, pose)
    shut = (
        through
        if doors is None or len(doors) == 0
        else _expected(beams, np.vstack([segments, doors]), pose)
    )
    measured = np.where(
        (beams.ranges < beams.range_min) | (beams.ranges > beams.range_max), np.inf, beams.ranges
    )
    agree = _agrees(measured, through, tolerance) | _agrees(measured, shut, tolerance)
    with np.errstate(invalid="ignore"):
        beyond = ~(np.isinf(through) & np.isinf(measured)) & (measured > through + tolerance)
    return float(agree.mean()), float(beyond.mean())


def _expected(
    scan: LaserScan, segments: FloatArray, pose: tuple[float, float, float]
) -> FloatArray:
    """The ranges the map gives from ``pose`` (inf beyond the laser's range)."""
    expected = cast(pose, segments, scan.angle_min, scan.angle_increment, len(scan.ranges))
    return np.where(expected > scan.range_max, np.inf, expected)


def _agrees(measured: FloatArray, expected: FloatArray, tolerance: float) -> NDArray[np.bool_]:
    both_open = np.isinf(expected) & np.isinf(measured)
    with np.errstate(invalid="ignore"):
        return both_open | (np.abs(measured - expected) <= tolerance)


def subsample(points: FloatArray, count: int) -> FloatArray:
    """About ``count`` points spread evenly over the scan."""
    stride = max(1, len(points) // count)
    return points[::stride]


def distinct(
    pose: tuple[float, float, float], others: list[tuple[float, float, float]], params: SearchParams
) -> bool:
    """Whether ``pose`` is another hypothesis than each of ``others`` (apart by more than
    ``distinct_position`` or ``distinct_yaw``)."""
    return all(
        math.hypot(pose[0] - o[0], pose[1] - o[1]) > params.distinct_position
        or abs(wrap_angle(pose[2] - o[2])) > params.distinct_yaw
        for o in others
    )


def search(
    field: LikelihoodField,
    segments: FloatArray,
    scan: LaserScan,
    points: FloatArray,
    positions: FloatArray,
    yaws: FloatArray,
    params: SearchParams,
    doors: FloatArray | None = None,
) -> SearchResult | None:
    """The best pose among ``positions x yaws`` for a scan (and its valid points in the robot
    frame), refined; None when there is nothing to search (no positions or too few points).
    ``doors`` are segments that may be open or closed (see ``beam_agreement``)."""
    if len(positions) == 0 or len(points) < 10:
        return None
    sample = subsample(points, params.score_points)
    scores = score_poses(field, sample, positions, yaws, params.kernel)
    order = np.argsort(scores, axis=None)[::-1]
    seeds: list[tuple[float, float, float]] = []
    for flat in order:
        i, k = divmod(int(flat), len(yaws))
        pose = (float(positions[i, 0]), float(positions[i, 1]), float(yaws[k]))
        if distinct(pose, seeds, params):
            seeds.append(pose)
            if len(seeds) == params.refine_candidates:
                break
    solid = segments if doors is None or len(doors) == 0 else np.vstack([segments, doors])
    refined = [refine(sample, solid, seed, params.refine_iterations) for seed in seeds]
    fits = [beam_agreement(scan, segments, pose, params.beam_tolerance, doors) for pose in refined]
    best = int(np.argmax(fits))
    others = [
        (fit, pose)
        for pose, fit in zip(refined, fits, strict=True)
        if distinct(pose, [refined[best]], params)
    ]
    runner_up, runner_up_pose = max(others, default=(0.0, None))
    return SearchResult(
        pose=refined[best],
        fit=fits[best],
        runner_up=runner_up,
        runner_up_pose=runner_up_pose,
        confident=fits[best] >= params.min_fit and fits[best] - runner_up >= params.margin,
        candidates=len(positions) * len(yaws),
    )
