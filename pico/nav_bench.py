"""``pico bench planner`` and ``pico bench mapper``: the grid and the planner on the hospital, in
this process, next to baselines run in the same process."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from common.world import World
from pico.profiles import DEFAULT_PROFILE, profile_section
from pico.route import HOSPITAL_ROUTE, RouteFollower
from services.mapper.grid import (
    GridGeometry,
    GridParams,
    beam_cells,
    occupancy_percent,
    prior,
    update,
)
from services.planner.astar import astar_pyastar2d, astar_python
from services.planner.planner import CostGrid, PlannerParams, plan
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS, RANGE_MAX, SimCore
from worlds import load_world

# five start/goal pairs across rooms of the shipped hospital (cabinet targets among them)
PLANNER_PAIRS: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = (
    ((1.0, 4.45), (1.0, 0.6)),
    ((1.0, 4.45), (13.0, 0.6)),
    ((2.0, 2.0), (6.7, 8.9)),
    ((12.0, 2.0), (1.2, 8.9)),
    ((6.4, 2.2), (13.4, 7.5)),
)


def _median_ms(run: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append((time.perf_counter() - started) * 1000)
    return statistics.median(times)


def prior_cost_grid(world: World, params: PlannerParams) -> CostGrid:
    """The planner's maps on the mapper's prior (the map's walls and cabinets only)."""
    p = GridParams()
    geometry = GridGeometry.around(world, p.resolution, p.margin)
    logodds = prior(world, geometry, p)
    occupancy = occupancy_percent(logodds, logodds != 0)
    return CostGrid.from_occupancy(
        occupancy, (geometry.origin_x, geometry.origin_y), p.resolution, params.cost
    )


def _time_pair(
    grid: CostGrid,
    params: PlannerParams,
    start: tuple[float, float],
    goal: tuple[float, float],
    repeats: int,
) -> dict[str, Any]:
    """Coarse and fine plans, and both bare A* engines on the fine cost grid, for one pair.
    The coarse plan here ignores ``fine_near`` (every pair starts or ends near a wall)."""
    coarse_params = params.model_copy(update={"fine_near": 0.0})
    coarse = plan(grid, start, goal, coarse_params)
    fine = plan(grid, start, goal, params, fine_only=True)
    s, g = (
        (int(fine.cells[0][0]), int(fine.cells[0][1])),
        (int(fine.cells[-1][0]), int(fine.cells[-1][1])),
    )
    return {
        "start": start,
        "goal": goal,
        "coarse_ms": _median_ms(lambda: plan(grid, start, goal, coarse_params), repeats),
        "coarse_compression": coarse.compression,
        "fine_ms": _median_ms(lambda: plan(grid, start, goal, params, fine_only=True), repeats),
        "pyastar2d_ms": _median_ms(lambda: astar_pyastar2d(grid.cost, s, g), repeats),
        "python_ms": _median_ms(lambda: astar_python(grid.cost, s, g), 3),
        "length_m": float(np.hypot(*np.diff(fine.points, axis=0).T).sum()),
    }


def run_planner_bench(
    world_name: str, repeats: int, report: Path | None, profile: str | None = None
) -> int:
    """Plan times on the prior grid; the plans use ``profile``'s planner section (its
    ``engine``, say), the bare engines are the two fast ones whatever it says."""
    world = load_world(world_name)
    params = profile_section(profile, "planner", PlannerParams)
    grid = prior_cost_grid(world, params)
    rows, cols = grid.cost.shape
    build = _median_ms(lambda: prior_cost_grid(world, params), repeats)
    print(
        f"pico bench planner: {world.name}, {cols} x {rows} cells of {grid.resolution} m;"
        f" cost maps from a grid {build:.2f} ms; medians of {repeats};"
        f" profile {profile or DEFAULT_PROFILE} (engine {params.engine})"
    )
    print(
        "pair | coarse ms (x) | fine ms | pyastar2d ms | python A* ms | fine/pyastar2d | length m"
    )
    rows_out: list[dict[str, Any]] = []
    for k, (start, goal) in enumerate(PLANNER_PAIRS):
        row = _time_pair(grid, params, start, goal, repeats)
        rows_out.append(row)
        print(
            f"{k + 1:4d} | {row['coarse_ms']:8.2f} (x{row['coarse_compression']}) |"
            f" {row['fine_ms']:7.2f} |"
            f" {row['pyastar2d_ms']:12.2f} | {row['python_ms']:12.1f} |"
            f" {row['fine_ms'] / row['pyastar2d_ms']:14.2f} | {row['length_m']:8.2f}",
            flush=True,
        )
    fine_median = statistics.median(r["fine_ms"] for r in rows_out)
    ratio = statistics.median(r["fine_ms"] / r["pyastar2d_ms"] for r in rows_out)
    python_ratio = statistics.median(r["python_ms"] / r["fine_ms"] for r in rows_out)
    print(
        f"summary: fine plan median {fine_median:.2f} ms (target 5 ms), {ratio:.2f}x pyastar2d"
        f" alone (target 5x), plain-Python A* {python_ratio:.0f}x slower than the fine plan"
    )
    if report is not None:
        report.write_text(json.dumps({"world": world.name, "pairs": rows_out}, indent=1))
        print(f"report: {report}")
    return 0 if fine_median <= 5.0 and ratio <= 5.0 else 1


def _python_beam_loop(
    geometry: GridGeometry, pose: tuple[float, float, float], ranges: np.ndarray, angles: np.ndarray
) -> set[int]:
    """The baseline: the seed's Bresenham in a Python loop over beams and cells."""
    free: set[int] = set()
    r0, c0 = (int(v) for v in geometry.cells(np.array(pose[:2])))
    for r, angle in zip(ranges, angles, strict=True):
        reach = r if 0 < r <= RANGE_MAX else 3.0
        end = np.array(pose[:2]) + reach * np.array(
            [np.cos(angle + pose[2]), np.sin(angle + pose[2])]
        )
        r1, c1 = (int(v) for v in geometry.cells(end))
        dr, dc = abs(r1 - r0), abs(c1 - c0)
        sr, sc = (1 if r1 > r0 else -1), (1 if c1 > c0 else -1)
        err, r, c = dc - dr, r0, c0
        while (r, c) != (r1, c1):
            free.add(r * geometry.width + c)
            e2 = 2 * err
            if e2 > -dr:
                err, c = err - dr, c + sc
            if e2 < dc:
                err, r = err + dc, r + sr
    return free


def run_mapper_bench(world_name: str, report: Path | None) -> int:
    world = load_world(world_name)
    params = GridParams()
    geometry = GridGeometry.around(world, params.resolution, params.margin)
    logodds = prior(world, geometry, params)
    angles = (ANGLE_MIN + np.arange(BEAMS) * ANGLE_INCREMENT).astype(np.float64)
    core, follower = SimCore(world, seed=1), RouteFollower(HOSPITAL_ROUTE)
    tick = core.observe()
    times, baseline = [], []
    while not follower.done:
        ranges = tick.ranges.astype(float)
        started = time.perf_counter()
        free, hit = beam_cells(
            geometry, tick.truth, ranges, angles, RANGE_MAX, params.no_return_clear
        )
        update(logodds, free, hit, params)
        times.append((time.perf_counter() - started) * 1000)
        if tick.seq % 300 == 0:
            started = time.perf_counter()
            _python_beam_loop(geometry, tick.truth, ranges, angles)
            baseline.append((time.perf_counter() - started) * 1000)
        core.set_command(*follower.command(tick.truth))
        tick = core.step()
    p50, p99 = statistics.median(times), float(np.percentile(times, 99))
    base = statistics.median(baseline)
    print(
        f"pico bench mapper: {world.name}, {geometry.width} x {geometry.height} cells of"
        f" {geometry.resolution} m, {len(times)} scans of the scripted drive"
    )
    print(
        f"summary: scan update median {p50:.2f} ms, p99 {p99:.2f} ms (target 2 ms);"
        f" Python-loop Bresenham baseline {base:.1f} ms ({base / p50:.0f}x slower,"
        f" {len(baseline)} scans)"
    )
    if report is not None:
        report.write_text(
            json.dumps({"world": world.name, "p50_ms": p50, "p99_ms": p99, "baseline_ms": base})
        )
        print(f"report: {report}")
    return 0 if p50 <= 2.0 else 1
