"""The occupancy grid (pure numpy): a prior from the map, log-odds updates from each scan.

Cells hold log-odds ``l = log(p / (1 - p))``. The map's walls and cabinets start at a high but not
certain occupancy (``prior_occupied``), so that beams can still clear a wall cell that a
localization error put in the wrong place; every other cell starts unknown (``p = 0.5``).

Each scan, from the estimated pose:

- every cell a beam passes through on its way to the return gets ``free`` once (the seed's
  inverse measurement model), the cell of the return ``occupied`` once, and a cell that is both
  in one scan counts as occupied;
- a beam with no return clears up to ``no_return_clear`` metres and marks nothing;
- the result is clamped to ``[clamp_min, clamp_max]``, so that an object that leaves is
  forgotten within a bounded number of scans (the seed's "shadow" of a walking person).

The traversal is the seed's Bresenham line per beam, from the robot's cell to the end cell,
4-connected (every cell the line crosses, not only one per column): OpenCV draws all 1000 beams
in one call, so there is no Python loop over beams and a scan costs about a millisecond.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from common.config import StrictModel
from common.geometry import FloatArray, polygon_segments
from common.world import World


class GridParams(StrictModel):
    """Grid size and the log-odds model (metres; log-odds are dimensionless)."""

    resolution: float = Field(0.05, gt=0)
    margin: float = Field(0.5, ge=0)  # beyond the map's extent on every side
    prior_occupied: float = Field(0.9, gt=0.5, lt=1)  # the map's walls and cabinets
    free: float = Field(-0.4, lt=0)
    occupied: float = Field(0.85, gt=0)
    clamp_min: float = -2.0
    clamp_max: float = 3.5
    no_return_clear: float = Field(3.0, ge=0)


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class GridGeometry:
    """Where the grid lies: cell ``(row, col)`` covers ``origin + (col, row) * resolution``
    to one cell further; row 0 is at ``origin_y`` (the contract's ``Grid`` layout)."""

    origin_x: float
    origin_y: float
    resolution: float
    width: int
    height: int

    @classmethod
    def around(cls, world: World, resolution: float, margin: float) -> GridGeometry:
        points = np.vstack([world.walls.reshape(-1, 2), *[c.polygon for c in world.cabinets]])
        low = points.min(axis=0) - margin
        high = points.max(axis=0) + margin
        size = np.ceil((high - low) / resolution).astype(int)
        return cls(float(low[0]), float(low[1]), resolution, int(size[0]), int(size[1]))

    def cells(self, xy: FloatArray) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """``(rows, cols)`` of world points ``(..., 2)`` (may lie outside the grid)."""
        cols = np.floor((xy[..., 0] - self.origin_x) / self.resolution).astype(np.int64)
        rows = np.floor((xy[..., 1] - self.origin_y) / self.resolution).astype(np.int64)
        return rows, cols

    def centres(self, rows: NDArray[np.int64], cols: NDArray[np.int64]) -> FloatArray:
        """World centres ``(..., 2)`` of cells."""
        return np.stack(
            [
                self.origin_x + (cols + 0.5) * self.resolution,
                self.origin_y + (rows + 0.5) * self.resolution,
            ],
            axis=-1,
        )

    def inside(self, rows: NDArray[np.int64], cols: NDArray[np.int64]) -> NDArray[np.bool_]:
        return np.asarray((rows >= 0) & (rows < self.height) & (cols >= 0) & (cols < self.width))


def rasterize(geometry: GridGeometry, segments: FloatArray) -> NDArray[np.bool_]:
    """The cells that segments ``(N, 4)`` pass through (sampled at a quarter cell)."""
    mask = np.zeros((geometry.height, geometry.width), dtype=bool)
    for x1, y1, x2, y2 in segments:
        n = math.ceil(math.hypot(x2 - x1, y2 - y1) / (geometry.resolution / 4)) + 1
        xy = np.column_stack([np.linspace(x1, x2, n), np.linspace(y1, y2, n)])
        rows, cols = geometry.cells(xy)
        keep = geometry.inside(rows, cols)
        mask[rows[keep], cols[keep]] = True
    return mask


def prior(world: World, geometry: GridGeometry, params: GridParams) -> FloatArray:
    """Log-odds before any scan: the map's walls and cabinets likely occupied, the rest 0."""
    known = np.vstack([world.walls, *(polygon_segments(c.polygon) for c in world.cabinets)])
    logodds = np.zeros((geometry.height, geometry.width))
    logodds[rasterize(geometry, known)] = logit(params.prior_occupied)
    return logodds


def beam_cells(
    geometry: GridGeometry,
    pose: tuple[float, float, float],
    ranges: FloatArray,
    angles: FloatArray,
    range_max: float,
    no_return_clear: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Flat indices of the cells the beams pass through (free) and of their returns
    (occupied), each cell once. ``ranges`` of 0 or beyond ``range_max`` are no return."""
    returned = (ranges > 0) & (ranges <= range_max)
    reach = np.where(returned, ranges, no_return_clear)
    heading = angles + pose[2]
    ends = np.column_stack([pose[0] + reach * np.cos(heading), pose[1] + reach * np.sin(heading)])
    occupied = _mark(geometry, ends[returned])
    # every beam as a 4-connected Bresenham line from the robot's cell to its end cell, drawn
    # by OpenCV in one call (OpenCV draws 4-connected lines only between whole cells)
    rows, cols = geometry.cells(np.vstack([np.array(pose[:2])[None], ends]))
    lines = np.empty((len(ranges), 2, 2), dtype=np.int32)
    lines[:, 0] = (cols[0], rows[0])
    lines[:, 1, 0], lines[:, 1, 1] = cols[1:], rows[1:]
    canvas = np.zeros((geometry.height, geometry.width), dtype=np.uint8)
    cv2.polylines(canvas, list(lines), False, 1, lineType=cv2.LINE_4)
    free = canvas.reshape(-1).astype(bool) & ~occupied
    return np.flatnonzero(free), np.flatnonzero(occupied)


def _mark(geometry: GridGeometry, xy: FloatArray) -> NDArray[np.bool_]:
    """A flat mask of the cells that hold any of the points ``(N, 2)``."""
    rows, cols = geometry.cells(xy)
    keep = geometry.inside(rows, cols)
    mask = np.zeros(geometry.height * geometry.width, dtype=bool)
    mask[rows[keep] * geometry.width + cols[keep]] = True
    return mask


def update(
    logodds: FloatArray,
    free: NDArray[np.int64],
    occupied: NDArray[np.int64],
    params: GridParams,
) -> None:
    """Apply one scan's free and occupied cells (disjoint flat indices) to ``logodds`` in place,
    clamped."""
    flat = logodds.reshape(-1)
    flat[free] = np.maximum(flat[free] + params.free, params.clamp_min)
    flat[occupied] = np.minimum(flat[occupied] + params.occupied, params.clamp_max)


def occupancy_percent(logodds: FloatArray, seen: NDArray[np.bool_]) -> NDArray[np.uint8]:
    """The contract's occupancy: probability percent 0..100, 255 where nothing is known."""
    percent = np.rint(100.0 / (1.0 + np.exp(-logodds))).astype(np.uint8)
    percent[~seen] = 255
    return percent
