"""Planning a path on the occupancy grid (pure): coarse first, finer when that fails.

``CostGrid`` turns one occupancy grid into clearance, blocking and weighted maps (once per grid).
``plan`` then tries each compression factor in turn (by default 4, 2, 1; only the fine grid when
the start or the goal is near an obstacle, or when asked): A* on the compressed
cost grid, the path decompressed to block centres, and *validated on the fine grid along the
whole path, between the nodes too* (the seed's "potential improvement": a coarse path can pass
an obstacle that lies between its nodes). The first valid path is shortcut where a straight line
keeps at least the clearance the A* path had (or ``comfort``), and returned in world metres.
No path is a ``Plan`` with no points and a reason, never an exception.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from common.config import StrictModel
from common.geometry import FloatArray
from services.planner.astar import ENGINES, Engine
from services.planner.costmap import (
    CostParams,
    blocking,
    clearance,
    compress,
    decompress,
    obstacles,
    weights,
)

Cells = NDArray[np.int64]


class PlannerParams(StrictModel):
    """Which engine, which compressions, and how paths are finished (metres)."""

    # "seed": the seed's A* literally (not optimal; see services/planner/astar.py)
    engine: Literal["pyastar2d", "python", "seed"] = "pyastar2d"
    cost: CostParams = CostParams()
    compressions: tuple[int, ...] = (4, 2, 1)  # tried in this order; 1 is the fine grid
    snap_radius: float = Field(0.35, ge=0)  # a blocked start or goal moves to free space this near
    comfort: float = Field(0.4, ge=0)  # shortcuts keep this clearance, or what the path had
    max_detour: float = Field(0.10, ge=0)  # a coarse path this much longer than its bound: finer
    fine_near: float = Field(0.3, ge=0)  # start or goal this close to an obstacle: plan fine


@dataclass
class CostGrid:
    """The maps the planner needs from one occupancy grid."""

    origin: FloatArray  # world position of cell (0, 0)'s corner
    resolution: float
    distance: FloatArray  # clearance (m) of each cell centre
    blocked: NDArray[np.bool_]
    cost: NDArray[np.float32]
    block_below: float  # clearance under which a cell is blocked
    _compressed: dict[tuple[int, bool], NDArray[np.float32]] = field(default_factory=dict)

    @classmethod
    def from_occupancy(
        cls,
        occupancy: NDArray[np.uint8],
        origin: tuple[float, float],
        resolution: float,
        params: CostParams,
    ) -> CostGrid:
        distance = clearance(obstacles(occupancy, params), resolution)
        blocked = blocking(distance, resolution, params)
        return cls(
            np.array(origin, dtype=float),
            resolution,
            distance,
            blocked,
            weights(distance, blocked, params),
            params.robot_radius + resolution / 2,
        )

    def compressed(self, n: int, optimistic: bool = False) -> NDArray[np.float32]:
        if (n, optimistic) not in self._compressed:
            self._compressed[n, optimistic] = compress(self.cost, n, optimistic=optimistic)
        return self._compressed[n, optimistic]

    def cell(self, xy: tuple[float, float]) -> tuple[int, int]:
        col, row = np.floor((np.array(xy) - self.origin) / self.resolution).astype(int)
        rows, cols = self.blocked.shape
        return (int(np.clip(row, 0, rows - 1)), int(np.clip(col, 0, cols - 1)))

    def centres(self, cells: Cells) -> FloatArray:
        return self.origin + (cells[:, ::-1] + 0.5) * self.resolution


@dataclass
class Plan:
    points: FloatArray  # (K, 2) world metres, start first; empty when there is no path
    compression: int = 0
    fine: bool = False
    reason: str = ""
    cells: Cells = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    ms: float = 0.0
    attempts: list[str] = field(default_factory=list)
    expanded: int | None = None  # nodes expanded by A*, summed over attempts (if it tells)


def polyline_cells(cells: Cells) -> Cells:
    """The cells the straight segments between consecutive cell centres ``(K, 2)`` pass through,
    each segment sampled at the middles of thirds of a cell, all segments at once. Middles never
    fall on a cell corner, so a diagonal step between two free cells passes whichever way it
    points (sampling at the corner would test the two corner cells for one diagonal and not for
    the other)."""
    a, b = cells[:-1], cells[1:]
    counts = 3 * np.max(np.abs(b - a), axis=1) + 1
    segment = np.repeat(np.arange(len(a)), counts)
    first = np.cumsum(counts) - counts
    t = (np.arange(int(counts.sum())) - first[segment] + 0.5) / counts[segment]
    points = a[segment] + t[:, None] * (b - a)[segment]
    return np.vstack([np.floor(points + 0.5).astype(np.int64), cells[-1:]])


def path_valid(blocked: NDArray[np.bool_], cells: Cells) -> bool:
    """Whether the whole path, between its cells too, avoids the blocked cells."""
    if len(cells) == 0:
        return False
    touched = polyline_cells(cells) if len(cells) > 1 else cells
    return not bool(blocked[touched[:, 0], touched[:, 1]].any())


def shortcut(grid: CostGrid, cells: Cells, comfort: float) -> Cells:
    """Drop the cells a straight line can skip without coming closer to obstacles than the
    skipped stretch did (or than ``comfort``). Greedy, galloping forward from each kept cell."""
    if len(cells) <= 2:
        return cells
    clear = grid.distance[cells[:, 0], cells[:, 1]]

    def fine(i: int, j: int) -> bool:
        d = cells[j] - cells[i]
        n = 3 * int(np.abs(d).max())
        points = cells[i] + (np.arange(n + 1) / n)[:, None] * d + 0.5
        low, high = (
            np.floor(points - 1e-9).astype(np.int64),
            np.floor(points + 1e-9).astype(np.int64),
        )
        nearest = min(
            grid.distance[low[:, 0], low[:, 1]].min(), grid.distance[high[:, 0], high[:, 1]].min()
        )
        need = min(comfort, float(clear[i : j + 1].min()))
        # blocked cells have less clearance than any free one; the samples can still pass
        # either side of a blocked cell's corner, which the path's validation would catch
        enough = nearest >= max(need, grid.block_below) - 1e-9
        return bool(enough) and path_valid(grid.blocked, cells[[i, j]])

    kept = [0]
    i, last = 0, len(cells) - 1
    while i < last:
        good, step = i + 1, 1
        while good + step <= last and fine(i, good + step):
            good += step
            step *= 2
        while step > 1:
            step //= 2
            if good + step <= last and fine(i, good + step):
                good += step
        kept.append(good)
        i = good
    return cells[kept]


def _length(cells: Cells) -> float:
    """Length of a polyline of cells, in cells."""
    return float(np.hypot(*np.diff(cells, axis=0).T).sum()) if len(cells) > 1 else 0.0


def _snap(grid: CostGrid, cell: tuple[int, int], radius: float) -> tuple[int, int] | None:
    """The cell itself if it is free, else the nearest free cell within ``radius``."""
    if not grid.blocked[cell]:
        return cell
    k = math.ceil(radius / grid.resolution)
    r0, c0 = max(0, cell[0] - k), max(0, cell[1] - k)
    window = grid.blocked[r0 : cell[0] + k + 1, c0 : cell[1] + k + 1]
    free = np.argwhere(~window)
    if len(free) == 0:
        return None
    d = np.hypot(free[:, 0] + r0 - cell[0], free[:, 1] + c0 - cell[1])
    best = int(np.argmin(d))
    if d[best] * grid.resolution > radius:
        return None
    return (int(free[best, 0] + r0), int(free[best, 1] + c0))


def _block(cell: tuple[int, int], n: int) -> tuple[int, int]:
    """The block of the grid compressed ``n`` times that holds the fine ``cell``."""
    return (cell[0] // n, cell[1] // n)


def _search(
    grid: CostGrid,
    engine: Engine,
    s: tuple[int, int],
    g: tuple[int, int],
    n: int,
    counter: list[int | None],
) -> Cells | None:
    """A* from the fine cell ``s`` to ``g`` on the grid compressed ``n`` times, the path back on
    the fine grid (block centres, between ``s`` and ``g`` themselves); None if there is none.
    The engine puts the nodes it expanded in ``counter[0]`` (when it can tell)."""
    coarse = grid.compressed(n)
    cs, cg = _block(s, n), _block(g, n)
    if n > 1:
        # a block near an obstacle is blocked as a whole; the start and goal blocks may be
        # entered all the same, the fine validation (``_rejection``) has the last word
        coarse = coarse.copy()
        coarse[cs], coarse[cg] = grid.cost[s], grid.cost[g]
    found = engine(coarse, cs, cg, counter)
    if found is None:
        return None
    cells = decompress(found, n, grid.blocked.shape)
    return np.vstack([[s], cells[1:-1], [g]]) if len(cells) > 1 else np.array([s, g])


def _rejection(
    grid: CostGrid,
    engine: Engine,
    s: tuple[int, int],
    g: tuple[int, int],
    n: int,
    cells: Cells,
    max_detour: float,
) -> str | None:
    """Why the path ``cells`` from ``s`` to ``g``, found on the grid compressed ``n`` times, will
    not do, or None: it passes a blocked fine cell, between its nodes too; or (compressed) it is
    more than ``max_detour`` (a fraction) longer than its bound, the path on the optimistic
    compression (a passage closed by compression)."""
    if not path_valid(grid.blocked, cells):
        touched = polyline_cells(cells)
        hit = touched[grid.blocked[touched[:, 0], touched[:, 1]]][0]
        return f"blocked between nodes at cell {tuple(int(v) for v in hit)}"
    if n > 1:
        bound = engine(grid.compressed(n, optimistic=True), _block(s, n), _block(g, n), [None])
        if bound is not None and _length(cells) > (1 + max_detour) * _length(
            decompress(bound, n, grid.blocked.shape)
        ):
            return "a detour (a passage closed by compression)"
    return None


def plan(
    grid: CostGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    params: PlannerParams,
    *,
    fine_only: bool = False,
) -> Plan:
    """A path from ``start`` to ``goal`` (world metres), coarse first unless ``fine_only``."""
    began = time.perf_counter()
    engine = ENGINES[params.engine]
    s = _snap(grid, grid.cell(start), params.snap_radius)
    g = _snap(grid, grid.cell(goal), params.snap_radius)
    if s is None or g is None:
        where = "start" if s is None else "goal"
        return Plan(np.zeros((0, 2)), reason=f"the {where} is inside an obstacle's margin")
    attempts: list[str] = []
    expanded: int | None = None
    near = min(grid.distance[s], grid.distance[g]) < params.fine_near
    for n in (1,) if fine_only or near else params.compressions:
        counter: list[int | None] = [None]
        cells = _search(grid, engine, s, g, n, counter)
        if counter[0] is not None:
            expanded = (expanded or 0) + counter[0]
        if cells is None:
            attempts.append(f"x{n}: no path")
            continue
        problem = _rejection(grid, engine, s, g, n, cells, params.max_detour)
        if problem is not None:
            attempts.append(f"x{n}: {problem}")
            continue
        cells = shortcut(grid, cells, params.comfort)
        points = grid.centres(cells)
        points[0], points[-1] = start, goal
        return Plan(
            points,
            compression=n,
            fine=n == 1,
            cells=cells,
            ms=(time.perf_counter() - began) * 1000,
            attempts=attempts,
            expanded=expanded,
        )
    return Plan(
        np.zeros((0, 2)),
        reason="no path: " + "; ".join(attempts),
        ms=(time.perf_counter() - began) * 1000,
        attempts=attempts,
        expanded=expanded,
    )


PlanWhy = Literal["new goal", "asked", "no path yet", "blocked"]


def plan_now(
    new_goal: bool,
    asked: bool | None,
    new_grid: bool,
    has_goal: bool,
    had_path: bool,
    path_clear: Callable[[], bool],
) -> tuple[PlanWhy, bool] | None:
    """Whether the planner plans on this scan, why, and whether on the fine grid only: for a
    new goal (coarse first); when asked (``asked``: fine or not); on a new grid, when the goal
    has no path yet or its path is blocked now (``path_clear`` is asked only then); else None."""
    if new_goal:
        return "new goal", False
    if asked is not None:
        return "asked", asked
    if new_grid and has_goal:
        if not had_path:
            return "no path yet", False
        if not path_clear():
            return "blocked", False
    return None


def path_ahead(cells: Cells, here: tuple[int, int]) -> Cells:
    """The path's cells from the robot's cell ``here`` on: ``here``, then the path from its cell
    nearest to it (in steps, the city-block distance) to the end."""
    nearest = int(np.argmin(np.abs(cells - np.array(here)).sum(axis=1)))
    return np.asarray(np.vstack([[here], cells[nearest:]]), dtype=np.int64)
