"""From occupancy to the planner's cost grid (pure numpy/scipy): the seed's blocking and weighted
maps, and its compression.

- *Clearance*: the distance (m) from every cell centre to the nearest occupied cell, one
  Euclidean distance transform (instead of the seed's search in growing circles per cell).
- *Blocking map*: cells with less clearance than half the robot's width plus half a cell are
  closed, so that a straight line between free cell centres keeps the footprint off obstacles.
- *Weighted map*: entering a cell costs ``1 + gain * (1 - clearance / reach)^2`` within ``reach``
  of an obstacle and 1 beyond, so paths keep off walls when a detour is cheap.
- *Compression by N*: a block of N x N cells is blocked if any of its cells is and costs its
  dearest cell; a compressed cell's centre is the centre cell of its block. That closes narrow
  doors on coarse grids; the optimistic compression (a block is free if any cell is) gives the
  planner a bound to notice the detour this forces.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from common.config import StrictModel
from common.geometry import FOOTPRINT_HALF_WIDTH, FloatArray

BoolArray = NDArray[np.bool_]


class CostParams(StrictModel):
    """Thresholds and weights of the cost grid (metres, occupancy percent)."""

    occupied_percent: int = Field(65, ge=1, le=100)  # this probability or more is an obstacle
    unknown_is_free: bool = True  # 255 in the grid: what has never been seen
    robot_radius: float = Field(FOOTPRINT_HALF_WIDTH, gt=0)
    reach: float = Field(0.6, gt=0)  # the weighted map's maximum distance
    gain: float = Field(6.0, ge=0)


def obstacles(occupancy: NDArray[np.uint8], params: CostParams) -> BoolArray:
    """Occupied cells of a contract ``Grid`` occupancy array."""
    unknown = occupancy == 255
    occupied = (occupancy >= params.occupied_percent) & ~unknown
    return np.asarray(occupied | (unknown & (not params.unknown_is_free)))


def clearance(occupied: BoolArray, resolution: float) -> FloatArray:
    """Distance (m) from each cell centre to the centre of the nearest occupied cell."""
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    # OpenCV's exact Euclidean transform (Felzenszwalb's): 3.6x faster than scipy's here
    free = (~occupied).astype(np.uint8)
    cells = np.asarray(cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE), np.float32)
    return exact_roots(cells).astype(np.float64) * resolution


def exact_roots(cells: NDArray[np.float32]) -> NDArray[np.float32]:
    """An exact Euclidean transform's distances (cells) as the correctly rounded float32 roots
    of their whole squares. OpenCV 5.1 now and then returns some cells one unit in the last
    place off from what the same call on the same grid gives otherwise (seen on a busy
    machine, a few calls in a hundred), which would make a lockstep run depend on chance. The
    squares are whole numbers to well within 0.5 (1e-5 near a wall, 1.5e-3 at 100 cells off),
    so rounding them takes that noise out and leaves the usual answer as it is."""
    squares = np.rint(cells.astype(np.float64) ** 2)
    return np.sqrt(squares).astype(np.float32)


def blocking(distance: FloatArray, resolution: float, params: CostParams) -> BoolArray:
    """Cells where the robot's centre may not be."""
    return np.asarray(distance < params.robot_radius + resolution / 2)


def weights(distance: FloatArray, blocked: BoolArray, params: CostParams) -> NDArray[np.float32]:
    """Cost of entering each cell: at least 1, infinite where blocked."""
    near = np.clip(1.0 - distance / params.reach, 0.0, 1.0)
    cost = (1.0 + params.gain * near**2).astype(np.float32)
    cost[blocked] = np.inf
    return cost


def compress(cost: NDArray[np.float32], n: int, *, optimistic: bool = False) -> NDArray[np.float32]:
    """Cost grid compressed by ``n``: each block costs its dearest cell, so it is blocked if any
    cell is (the seed's rule). ``optimistic``: its cheapest cell instead, blocked only if all
    are; a path there is a lower bound that tells a detour forced by compression. Cells beyond
    a whole number of blocks count as blocked."""
    if n == 1:
        return cost
    rows, cols = -(-cost.shape[0] // n) * n, -(-cost.shape[1] // n) * n
    padded = np.full((rows, cols), np.inf, dtype=np.float32)
    padded[: cost.shape[0], : cost.shape[1]] = cost
    blocks = padded.reshape(rows // n, n, cols // n, n)
    return np.asarray(blocks.min(axis=(1, 3)) if optimistic else blocks.max(axis=(1, 3)))


def decompress(cells: NDArray[np.int64], n: int, shape: tuple[int, int]) -> NDArray[np.int64]:
    """Fine ``(row, col)`` of compressed cells ``(K, 2)``: the centre cell of each block."""
    fine = cells * n + n // 2
    return np.asarray(np.minimum(fine, np.array(shape) - 1), dtype=np.int64)
