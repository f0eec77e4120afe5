"""The planner's parts (services.planner.planner) on small hand-worked grids: the cost grid's
cells and centres, the compressed grids it keeps, the cells a polyline passes, the snapping of
a blocked start, the search on a compressed grid, the rejections, plan's attempts and reasons,
and the shortcut's clearance rule."""

import math
import time
from itertools import pairwise

import numpy as np
import pytest
from numpy.typing import NDArray

from services.planner.astar import ENGINES
from services.planner.costmap import CostParams, compress
from services.planner.planner import (
    CostGrid,
    PlannerParams,
    _block,
    _length,
    _rejection,
    _search,
    _snap,
    path_ahead,
    path_valid,
    plan,
    polyline_cells,
    shortcut,
)


def room(rows: int, cols: int, resolution: float = 0.05, **cost: float) -> CostGrid:
    """A room of ``rows`` x ``cols`` cells walled round its border."""
    occupancy = np.zeros((rows, cols), dtype=np.uint8)
    occupancy[[0, -1], :] = occupancy[:, [0, -1]] = 100
    return CostGrid.from_occupancy(occupancy, (0.0, 0.0), resolution, CostParams(**cost))


def cells(*rc: tuple[int, int]) -> NDArray[np.int64]:
    return np.array(rc, dtype=np.int64)


def test_the_cost_grid_keeps_its_origin_resolution_and_blocking_distance() -> None:
    occupancy = np.zeros((6, 8), dtype=np.uint8)
    occupancy[2, 3] = 100
    params = CostParams(robot_radius=0.25)
    grid = CostGrid.from_occupancy(occupancy, (1.0, -2.0), 0.125, params)
    assert grid.origin.dtype == np.float64 and grid.origin.tolist() == [1.0, -2.0]
    assert grid.resolution == 0.125
    assert grid.block_below == 0.25 + 0.0625
    assert grid.distance[2, 5] == 0.25 and grid.distance[0, 3] == 0.25
    # blocked within 0.3125 m: 2 cells straight, (1, 1) diagonal (0.177 m), not (2, 1) (0.28)
    assert grid.blocked[2, 5] and not grid.blocked[2, 6]
    assert grid.blocked[4, 4] and not grid.blocked[5, 3]
    assert math.isinf(grid.cost[2, 5]) and grid.cost[2, 6] > 1.0


def test_cell_and_centre_convert_world_metres_and_cells() -> None:
    grid = room(4, 6, 0.5)
    grid.origin = np.array([1.0, 2.0])
    # x picks the column, y the row, by floor; outside the grid: its nearest cell
    assert grid.cell((1.74, 2.26)) == (0, 1)
    assert grid.cell((1.0, 2.0)) == (0, 0)
    assert grid.cell((3.99, 3.51)) == (3, 5)
    assert grid.cell((0.9, 1.9)) == (0, 0)  # floor, not rounding towards zero
    assert grid.cell((-5.0, 99.0)) == (3, 0)
    assert grid.cell((99.0, -5.0)) == (0, 5)
    assert grid.cell((4.0, 4.0)) == (3, 5)  # just past the last cell's edge
    np.testing.assert_array_equal(grid.centres(cells((0, 0), (3, 5))), [[1.25, 2.25], [3.75, 3.75]])


def test_the_compressed_grids_are_made_once_each() -> None:
    grid = room(20, 22)
    hard, soft = grid.compressed(2), grid.compressed(2, optimistic=True)
    assert hard is grid.compressed(2) and soft is grid.compressed(2, True)
    np.testing.assert_array_equal(hard, compress(grid.cost, 2))
    np.testing.assert_array_equal(soft, compress(grid.cost, 2, optimistic=True))
    assert not np.array_equal(hard, soft)
    assert grid.compressed(3).shape == (7, 8)


def test_polyline_cells_by_hand() -> None:
    # (0, 0) to (1, 2): 7 samples at t = (k + 0.5) / 7, rounded: (0, 0) (0, 0) (0, 1) (1, 1)
    # (1, 1) (1, 2) (1, 2), then the last cell
    assert polyline_cells(cells((0, 0), (1, 2))).tolist() == [
        [0, 0], [0, 0], [0, 1], [1, 1], [1, 1], [1, 2], [1, 2], [1, 2]
    ]  # fmt: skip
    # two segments: 4 samples of a one-cell step (t = 1/8, 3/8, ...), 7 of a two-cell one
    # (rows 3 + 2 (k + 0.5) / 7, rounded), then the last cell
    got = polyline_cells(cells((3, 3), (3, 4), (5, 4)))
    assert got.dtype == np.int64
    assert got.tolist() == [
        [3, 3], [3, 3], [3, 4], [3, 4],
        [3, 4], [3, 4], [4, 4], [4, 4], [4, 4], [5, 4], [5, 4],
        [5, 4],
    ]  # fmt: skip


def test_a_path_is_valid_only_with_cells_and_off_the_blocked_ones() -> None:
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[2, 2] = True
    assert not path_valid(blocked, np.zeros((0, 2), dtype=np.int64))
    assert path_valid(blocked, cells((1, 1)))
    assert not path_valid(blocked, cells((2, 2)))
    assert not path_valid(blocked, cells((2, 0), (2, 4)))
    assert not path_valid(blocked, cells((0, 0), (2, 2)))  # ending on it
    assert path_valid(blocked, cells((1, 0), (1, 4), (4, 4)))


def test_the_length_of_a_polyline_of_cells() -> None:
    assert _length(cells((0, 0), (3, 4), (3, 10))) == 11.0
    assert _length(cells((2, 2))) == 0.0
    assert _length(cells((0, 0), (1, 1))) == pytest.approx(math.sqrt(2))


def test_the_block_of_a_cell() -> None:
    assert _block((7, 12), 4) == (1, 3)
    assert _block((8, 3), 4) == (2, 0)
    assert _block((5, 6), 1) == (5, 6)


def test_a_blocked_cell_snaps_to_the_nearest_free_one_within_the_radius() -> None:
    grid = room(12, 12, 0.1)  # blocked within 0.2 + 0.05 m of the walls: rows/cols 0 to 2
    assert _snap(grid, (5, 5), 0.0) == (5, 5)  # free: itself
    assert _snap(grid, (1, 6), 0.2) == (3, 6)  # 0.2 m straight in
    assert _snap(grid, (1, 6), 0.19) is None  # the window holds it, the radius does not
    assert _snap(grid, (0, 6), 0.31) == (3, 6)
    assert _snap(grid, (0, 0), 0.5) == (3, 3)  # the corner: diagonal, 0.42 m
    assert _snap(grid, (0, 0), 0.4) is None
    assert _snap(grid, (11, 11), 0.5) == (8, 8)
    assert _snap(grid, (1, 6), 0.1) is None  # no free cell in the window at all
    assert isinstance(_snap(grid, (1, 6), 0.2)[0], int)  # type: ignore[index]


def test_the_search_on_a_compressed_grid_runs_between_the_fine_start_and_goal() -> None:
    # 32 x 32 cells of 0.05 m: blocked within 0.225 m of the border walls, cells 0 to 4 and 27
    # to 31; by 4, blocks 2 to 5 are free, blocks 1 and 6 hold blocked cells; no weights
    grid = room(32, 32, gain=0.0)
    counter: list[int | None] = [None]
    found = _search(grid, ENGINES["python"], (6, 10), (25, 10), 4, counter)
    assert found is not None and found.dtype == np.int64
    # the start and goal blocks (1, 2) and (6, 2) are entered although blocked as a whole;
    # between them the centres of blocks (2, 2) to (5, 2), the ends the fine cells
    assert found.tolist() == [[6, 10], [10, 10], [14, 10], [18, 10], [22, 10], [25, 10]]
    assert counter[0] == 6  # straight down a column: each block expanded once
    # one block: start and goal
    same = _search(grid, ENGINES["python"], (9, 9), (10, 10), 4, [None])
    assert same is not None and same.tolist() == [[9, 9], [10, 10]]
    # fine: the cells themselves
    fine = _search(grid, ENGINES["python"], (10, 10), (10, 12), 1, [None])
    assert fine is not None and fine.tolist() == [[10, 10], [10, 11], [10, 12]]
    # nothing open between them: None
    grid.cost[:, 16] = np.inf
    grid._compressed.clear()
    assert _search(grid, ENGINES["python"], (10, 10), (10, 20), 4, [None]) is None


def test_a_rejection_names_the_first_blocked_cell_or_the_detour() -> None:
    grid = room(24, 24)
    grid.blocked[10, 8:12] = True
    path = cells((5, 10), (15, 10))
    why = _rejection(grid, ENGINES["python"], (5, 10), (15, 10), 1, path, 0.1)
    assert why == "blocked between nodes at cell (10, 10)"
    ok = cells((5, 5), (5, 15))
    assert _rejection(grid, ENGINES["python"], (5, 5), (5, 15), 1, ok, 0.1) is None
    # compressed by 4: a path 40 % longer than the optimistic bound is a detour, 5 % is not
    grid = room(24, 24)
    long = cells((6, 6), (6, 18), (18, 18))  # 24 cells against the bound's 18 diagonal ...
    assert _rejection(grid, ENGINES["python"], (6, 6), (18, 18), 4, long, 0.1) == (
        "a detour (a passage closed by compression)"
    )
    assert _rejection(grid, ENGINES["python"], (6, 6), (18, 18), 4, long, 0.5) is None
    straight = cells((6, 6), (18, 18))
    assert _rejection(grid, ENGINES["python"], (6, 6), (18, 18), 4, straight, 0.0) is None


def test_plan_says_which_end_is_inside_an_obstacles_margin() -> None:
    grid = room(40, 40)
    params = PlannerParams(snap_radius=0.05)
    inside, free = (0.06, 1.0), (1.0, 1.0)
    start = plan(grid, inside, free, params)
    assert start.reason == "the start is inside an obstacle's margin" and len(start.points) == 0
    goal = plan(grid, free, inside, params)
    assert goal.reason == "the goal is inside an obstacle's margin"
    assert goal.points.shape == (0, 2) and goal.cells.shape == (0, 2)


def test_plan_tries_each_compression_and_says_why_each_failed() -> None:
    grid = room(48, 48)
    grid.blocked[:, 24] = True
    grid.cost[:, 24] = np.inf
    params = PlannerParams(engine="python", fine_near=0.0)
    result = plan(grid, (0.6, 1.2), (1.8, 1.2), params)
    assert result.attempts == ["x4: no path", "x2: no path", "x1: no path"]
    assert result.reason == "no path: x4: no path; x2: no path; x1: no path"
    assert result.points.shape == (0, 2) and result.expanded is not None
    assert result.compression == 0 and not result.fine
    # the expanded nodes of every attempt, summed: each engine run alone
    total = 0
    for n in (4, 2, 1):
        counter: list[int | None] = [None]
        _search(grid, ENGINES["python"], grid.cell((0.6, 1.2)), grid.cell((1.8, 1.2)), n, counter)
        assert counter[0] is not None
        total += counter[0]
    assert result.expanded == total
    # pyastar2d does not count
    assert plan(grid, (0.6, 1.2), (1.8, 1.2), PlannerParams(fine_near=0.0)).expanded is None


def test_plan_returns_the_first_valid_path_with_the_exact_start_and_goal() -> None:
    grid = room(48, 48)
    params = PlannerParams(engine="python")
    start, goal = (0.61, 0.62), (1.83, 1.79)
    result = plan(grid, start, goal, params)
    assert result.compression == 4 and not result.fine and result.attempts == []
    assert result.points[0].tolist() == [0.61, 0.62] and result.points[-1].tolist() == [1.83, 1.79]
    assert len(result.points) == 2  # open room: shortcut to a straight line
    assert result.cells.tolist() == [list(grid.cell(start)), list(grid.cell(goal))]
    assert result.reason == "" and result.ms >= 0.0 and result.expanded is not None
    fine = plan(grid, start, goal, params, fine_only=True)
    assert fine.compression == 1 and fine.fine
    # a start within fine_near of a wall: fine at once
    near = plan(grid, (0.3, 1.2), goal, params)
    assert near.fine and near.compression == 1
    coarse = plan(grid, (0.3, 1.2), goal, PlannerParams(engine="python", fine_near=0.1))
    assert coarse.compression == 4
    # a custom compression list is followed
    two = plan(grid, start, goal, PlannerParams(engine="python", compressions=(2, 1)))
    assert two.compression == 2


def test_shortcut_keeps_two_or_fewer_cells_and_cuts_an_open_corner() -> None:
    grid = room(30, 30)
    assert shortcut(grid, cells((5, 5), (20, 20)), 0.4).tolist() == [[5, 5], [20, 20]]
    assert shortcut(grid, cells((5, 5)), 0.4).tolist() == [[5, 5]]
    corner = cells(*[(5, c) for c in range(5, 21)], *[(r, 20) for r in range(6, 21)])
    assert shortcut(grid, corner, 0.2).tolist() == [[5, 5], [20, 20]]


def test_shortcut_goes_round_an_obstacle_it_would_come_closer_to() -> None:
    # a post at (15, 15); the path goes round it via (5, 25): a straight line from (5, 5) to
    # (25, 25) would pass over the post
    occupancy = np.zeros((31, 31), dtype=np.uint8)
    occupancy[[0, -1], :] = occupancy[:, [0, -1]] = 100
    occupancy[15, 15] = 100
    grid = CostGrid.from_occupancy(occupancy, (0.0, 0.0), 0.05, CostParams())
    path = cells(*[(5, c) for c in range(5, 26)], *[(r, 25) for r in range(6, 26)])
    short = shortcut(grid, path, 0.4)
    assert short[0].tolist() == [5, 5] and short[-1].tolist() == [25, 25]
    assert 3 <= len(short) <= 4
    assert path_valid(grid.blocked, short)
    # every kept line keeps min(comfort, the skipped stretch's clearance): here 0.2 m of the post
    for a, b in pairwise(short):
        t = np.linspace(0, 1, 200)[:, None]
        p = a + t * (b - a)
        assert np.hypot(p[:, 0] - 15, p[:, 1] - 15).min() * 0.05 >= 0.2 - 0.05


def test_the_path_ahead_from_a_cell_on_it() -> None:
    path = cells((0, 0), (0, 3), (3, 3))
    got = path_ahead(path, (0, 3))
    assert got.dtype == np.int64 and got.tolist() == [[0, 3], [0, 3], [3, 3]]
    # (2, 1) is 3 blocks from (0, 0), 4 from (0, 3) and 4 from (3, 3)
    assert path_ahead(path, (2, 1)).tolist() == [[2, 1], [0, 0], [0, 3], [3, 3]]


def test_an_origin_given_in_whole_metres_is_kept_as_floats() -> None:
    grid = CostGrid.from_occupancy(np.zeros((4, 4), dtype=np.uint8), (1, -2), 0.5, CostParams())
    assert grid.origin.dtype == np.float64
    assert grid.centres(cells((0, 0))).tolist() == [[1.25, -1.75]]


def test_shortcut_straightens_three_and_four_cells_in_a_row() -> None:
    grid = room(30, 30)
    assert shortcut(grid, cells((10, 10), (10, 11), (10, 12)), 0.4).tolist() == [
        [10, 10],
        [10, 12],
    ]
    assert shortcut(grid, cells((10, 10), (10, 11), (10, 12), (10, 13)), 0.4).tolist() == [
        [10, 10],
        [10, 13],
    ]
    # 6 and 9 cells: galloping 1, 2, 4 and then halving the step lands on the last cell
    for n in (6, 9, 17):
        line = cells(*[(10, 5 + k) for k in range(n)])
        assert shortcut(grid, line, 0.4).tolist() == [[10, 5], [10, 4 + n]]


def test_shortcut_samples_the_line_itself_not_a_cell_beside_it() -> None:
    # along row 26 of a 32-cell room: 0.25 m from the wall, the path's own clearance, above
    # the 0.225 m of blocking; the row below (27) is blocked. The straight line keeps 0.25 m
    grid = room(32, 32)
    along = cells(*[(26, c) for c in range(6, 26)])
    assert grid.distance[26, 6] == pytest.approx(0.25) and grid.blocked[27, 10]
    assert shortcut(grid, along, 0.4).tolist() == [[26, 6], [26, 25]]


def test_shortcut_does_not_cut_closer_to_a_post_than_the_path_went() -> None:
    # a post at (15, 15) of a 31-cell room; the path runs along row 9 (0.3 m from the post's
    # centre at its nearest) and up column 21 (0.3 m too). The straight line from (9, 9) to
    # (21, 21) passes over the post; a line from (9, 9) to (21, 21) via (9, 21) keeps 0.3 m.
    occupancy = np.zeros((31, 31), dtype=np.uint8)
    occupancy[[0, -1], :] = occupancy[:, [0, -1]] = 100
    occupancy[15, 15] = 100
    grid = CostGrid.from_occupancy(occupancy, (0.0, 0.0), 0.05, CostParams())
    path = cells(*[(9, c) for c in range(9, 22)], *[(r, 21) for r in range(10, 22)])
    short = shortcut(grid, path, 0.3)
    assert short.tolist()[0] == [9, 9] and short.tolist()[-1] == [21, 21]
    # the post's clearance along each kept line, on a fine sampling: at least the path's 0.3 m
    # less half a cell (a cell's centre stands for the cell)
    for a, b in pairwise(short.astype(float)):
        t = np.linspace(0, 1, 400)[:, None]
        p = a + t * (b - a)
        assert np.hypot(p[:, 0] - 15, p[:, 1] - 15).min() * 0.05 >= 0.3 - 0.025


def test_snapping_near_the_grids_first_row_and_column() -> None:
    # no walls: a post at (3, 5) of a 10 x 10 grid of 0.1 m, blocked within 0.17 + 0.05 m:
    # (1, 5) at 0.2 m is, (1, 4) at sqrt 5 / 10 = 0.224 m and (0, 5) at 0.3 m are not
    occupancy = np.zeros((10, 10), dtype=np.uint8)
    occupancy[3, 5] = 100
    params = CostParams(robot_radius=0.17)
    grid = CostGrid.from_occupancy(occupancy, (0.0, 0.0), 0.1, params)
    assert grid.blocked[1, 5] and not grid.blocked[0, 5] and not grid.blocked[1, 4]
    # (0, 5) and (1, 4) are both 0.1 m away: the first in row order, in row 0
    assert _snap(grid, (1, 5), 0.1) == (0, 5)
    transposed = CostGrid.from_occupancy(occupancy.T.copy(), (0.0, 0.0), 0.1, params)
    assert _snap(transposed, (5, 1), 0.1) == (4, 1)  # (4, 1) before (5, 0), both 0.1 m
    # a wall down column 3: columns 1, 2, 4 and 5 blocked; from (5, 1) only (5, 0) is 0.1 m off
    wall = np.zeros((10, 10), dtype=np.uint8)
    wall[:, 3] = 100
    walled = CostGrid.from_occupancy(wall, (0.0, 0.0), 0.1, params)
    assert walled.blocked[5, 1] and not walled.blocked[5, 0]
    assert _snap(walled, (5, 1), 0.1) == (5, 0)
    row_wall = CostGrid.from_occupancy(wall.T.copy(), (0.0, 0.0), 0.1, params)
    assert _snap(row_wall, (1, 5), 0.1) == (0, 5)
    # a free cell exactly the radius away along a row (the walls' 3 blocked columns)
    grid2 = room(12, 12, 0.1)
    assert _snap(grid2, (6, 1), 0.2) == (6, 3)
    assert _snap(grid2, (6, 1), 0.19) is None


def test_a_rejection_names_a_blocked_cell_one_sample_touched() -> None:
    # the step (5, 5) -> (6, 7) passes (5, 6) with a single sample of its 7
    grid = room(24, 24)
    grid.blocked[:] = False
    grid.blocked[5, 6] = True
    path = cells((5, 5), (6, 7))
    assert polyline_cells(path).tolist().count([5, 6]) == 1
    why = _rejection(grid, ENGINES["python"], (5, 5), (6, 7), 1, path, 0.1)
    assert why == "blocked between nodes at cell (5, 6)"


def test_a_fine_path_is_never_a_detour() -> None:
    grid = room(24, 24)
    long = cells((6, 6), (6, 17), (17, 17))  # twice as long as the diagonal, on the fine grid
    assert _rejection(grid, ENGINES["python"], (6, 6), (17, 17), 1, long, 0.1) is None


def test_plan_times_itself_on_the_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    ticks = iter([100.0, 100.25])
    monkeypatch.setattr(time, "perf_counter", lambda: next(ticks))
    grid = room(48, 48)
    found = plan(grid, (0.61, 0.62), (1.83, 1.79), PlannerParams(engine="python"))
    assert found.ms == 250.0 and len(found.points) == 2
    ticks = iter([7.0, 7.5])
    grid.blocked[:, 24] = True
    grid.cost[:, 24] = np.inf
    none = plan(grid, (0.6, 1.2), (1.8, 1.2), PlannerParams(engine="python", fine_near=0.0))
    assert none.ms == 500.0 and len(none.points) == 0


def clearances(low: dict[tuple[int, int], float], size: int = 24) -> CostGrid:
    """A grid of ``size`` x ``size`` free cells 1 m from anything but the ``low`` ones (their
    clearance given), nothing blocked (blocking below 0.05 m)."""
    distance = np.ones((size, size))
    for cell, d in low.items():
        distance[cell] = d
    return CostGrid(
        np.zeros(2),
        0.05,
        distance,
        np.zeros((size, size), dtype=bool),
        np.ones((size, size), dtype=np.float32),
        0.05,
    )


def test_shortcut_reads_a_cell_the_line_enters_across_a_row_edge() -> None:
    # the line from the centre of (10, 10) to that of (13, 14), (10.5, 10.5) + s (3, 4), is in
    # cell (10, 11) for s in (1/8, 1/6) (col 11 at s = 1/8, row 11 at s = 1/6), and in (13, 13)
    # for s in (5/6, 7/8) (row 13 at s = 5/6, col 14 at s = 7/8); the samples of thirds of a
    # cell meet each only on its edge (s = 1/6, 5/6). A cell with 0.1 m of clearance there,
    # under the path's 1 m and the comfort's 0.4, keeps the bend, both ways
    path = cells((10, 10), (13, 10), (13, 14))
    assert shortcut(clearances({(10, 11): 0.1}), path, 0.4).tolist() == path.tolist()
    back = path[::-1]
    assert shortcut(clearances({(13, 13): 0.1}), back, 0.4).tolist() == back.tolist()
    # with the cell as clear as the rest the line is taken
    assert shortcut(clearances({}), path, 0.4).tolist() == [[10, 10], [13, 14]]


def test_shortcut_needs_the_clearance_of_the_skipped_stretch_not_of_the_cell_after_it() -> None:
    # the line (10, 10) -> (12, 11) passes through (11, 11) (col 11 at s = 1/2, row 12 at s = 1)
    # with 0.2 m of clearance, under the stretch's 1 m: refused, (11, 10) kept. From (11, 10)
    # the line to (12, 12) passes (11, 11) too, but the stretch to it includes (12, 12) with
    # its 0.15 m, so 0.2 m is enough
    path = cells((10, 10), (11, 10), (12, 11), (12, 12))
    grid = clearances({(11, 11): 0.2, (12, 12): 0.15})
    assert shortcut(grid, path, 0.4).tolist() == [[10, 10], [11, 10], [12, 12]]


def test_shortcut_tries_the_next_but_one_cell_first() -> None:
    # the line (10, 10) -> (12, 11) enters (11, 11) (0.2 m) and is refused; the line to (13, 11)
    # crosses column 11 at row 12, (11, 11)'s corner, and never enters it: (11, 10) is kept
    # (the gallop stops at the first refusal), and from it the line to (13, 11) is taken
    path = cells((10, 10), (11, 10), (12, 11), (13, 11))
    grid = clearances({(11, 11): 0.2})
    assert shortcut(grid, path, 0.4).tolist() == [[10, 10], [11, 10], [13, 11]]


def test_shortcut_gallops_by_doubling_steps() -> None:
    # along row 10 to (10, 14), a step down to row 11 for (11, 15) and (11, 16), and back to
    # row 10 for (10, 17) and (10, 18). The gallop from (10, 10) tries cells 2, 4 and 8 (the
    # line along row 10, all clear) and ends on the last; the line to cell 6, (11, 16), enters
    # (11, 13) (0.2 m), which a gallop by 2 would try and stop at
    path = cells(*[(10, c) for c in range(10, 15)], (11, 15), (11, 16), (10, 17), (10, 18))
    grid = clearances({(11, 13): 0.2})
    assert shortcut(grid, path, 0.4).tolist() == [[10, 10], [10, 18]]
