"""The planner's maps, compression, validation and paths, against hand-worked cases and an
independent shortest-path computation (scipy's Dijkstra)."""

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from common.geometry import polygon_segments, segment_distances
from services.mapper.grid import GridGeometry, GridParams, occupancy_percent, prior
from services.planner.astar import ENGINES, astar_python
from services.planner.costmap import CostParams, blocking, clearance, compress, decompress, weights
from services.planner.planner import (
    CostGrid,
    PlannerParams,
    path_ahead,
    path_valid,
    plan,
    plan_now,
    shortcut,
)
from worlds import load_world

HOSPITAL = load_world("hospital")
PAIRS = [
    ((1.0, 4.45), (1.0, 0.6)),
    ((1.0, 4.45), (13.0, 0.6)),
    ((2.0, 2.0), (6.7, 8.9)),
    ((12.0, 2.0), (1.2, 8.9)),
    ((6.4, 2.2), (13.4, 7.5)),
]


def hospital_grid():
    p = GridParams()
    geometry = GridGeometry.around(HOSPITAL, p.resolution, p.margin)
    logodds = prior(HOSPITAL, geometry, p)
    occupancy = occupancy_percent(logodds, logodds != 0)
    return CostGrid.from_occupancy(
        occupancy, (geometry.origin_x, geometry.origin_y), p.resolution, CostParams()
    )


def test_clearance_blocking_and_weights_around_one_obstacle_cell():
    occupied = np.zeros((21, 21), dtype=bool)
    occupied[10, 10] = True
    d = clearance(occupied, 0.05)
    assert d[10, 13] == pytest.approx(0.15) and d[13, 14] == pytest.approx(0.25)
    params = CostParams(robot_radius=0.2, reach=0.6, gain=6.0)
    blocked = blocking(d, 0.05, params)
    # blocked within 0.2 + half a cell = 0.225 m of the obstacle's centre
    assert blocked[10, 14] and not blocked[10, 15]
    cost = weights(d, blocked, params)
    assert math.isinf(cost[10, 14])
    assert cost[10, 15] == pytest.approx(1 + 6 * (1 - 0.25 / 0.6) ** 2)
    assert cost[0, 0] == 1.0  # more than 0.6 m away


def test_clearance_is_the_distance_to_the_nearest_occupied_cell_centre():
    occupied = np.random.default_rng(4).random((30, 40)) < 0.03
    rows, cols = np.nonzero(occupied)
    grid_rows, grid_cols = np.indices(occupied.shape)
    brute = np.min(
        np.hypot(grid_rows[..., None] - rows, grid_cols[..., None] - cols), axis=-1
    )  # every cell against every occupied cell
    assert np.allclose(clearance(occupied, 0.05), brute * 0.05, atol=1e-6)


def test_compression_is_pessimistic_or_optimistic_and_decompression_centres_blocks():
    cost = np.ones((4, 6), dtype=np.float32)
    cost[0, 1] = np.inf
    cost[1, 4] = 3.0
    np.testing.assert_array_equal(compress(cost, 2), [[np.inf, 1, 3], [1, 1, 1]])
    cost[0:2, 0:2] = np.inf
    np.testing.assert_array_equal(compress(cost, 2, optimistic=True), [[np.inf, 1, 1], [1, 1, 1]])
    # a 5 x 5 grid compressed by 2: the padding counts as blocked
    assert compress(np.ones((5, 5), dtype=np.float32), 2)[2, 2] == np.inf
    np.testing.assert_array_equal(decompress(np.array([[1, 2]]), 4, (100, 100)), [[6, 10]])
    np.testing.assert_array_equal(decompress(np.array([[1, 2]]), 4, (7, 100)), [[6, 10]])


def test_path_validation_checks_between_nodes():
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[5, 5] = True
    assert not path_valid(blocked, np.array([[5, 0], [5, 9]]))  # through it, no node on it
    assert path_valid(blocked, np.array([[5, 0], [2, 5], [5, 9]]))
    assert not path_valid(blocked, np.array([[0, 0], [9, 9]]))  # diagonally across it


def dijkstra_cost(cost, start, goal):
    """Independent optimum: scipy's Dijkstra on the 8-connected grid graph, a move costing the
    entered cell's cost times the move's length."""
    rows, cols = cost.shape
    index = np.arange(rows * cols).reshape(rows, cols)
    src, dst, w = [], [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == dc == 0:
                continue
            r0, r1 = max(0, -dr), rows - max(0, dr)
            c0, c1 = max(0, -dc), cols - max(0, dc)
            a = index[r0:r1, c0:c1].ravel()
            b = index[r0 + dr : r1 + dr, c0 + dc : c1 + dc].ravel()
            step = cost.ravel()[b] * math.hypot(dr, dc)
            keep = np.isfinite(step)
            src += [a[keep]]
            dst += [b[keep]]
            w += [step[keep]]
    graph = coo_matrix(
        (np.concatenate(w), (np.concatenate(src), np.concatenate(dst))), shape=(rows * cols,) * 2
    )
    return dijkstra(graph.tocsr(), indices=index[tuple(start)])[index[tuple(goal)]]


def path_cost(cost, cells):
    steps = np.hypot(*np.diff(cells, axis=0).T)
    return float((cost[cells[1:, 0], cells[1:, 1]] * steps).sum())


@pytest.mark.parametrize("seed", range(5))
def test_python_astar_is_optimal_and_pyastar2d_finds_a_path_on_the_same_grid(seed):
    rng = np.random.default_rng(seed)
    cost = rng.uniform(1.0, 3.0, size=(30, 40)).astype(np.float32)
    cost[rng.uniform(size=cost.shape) < 0.25] = np.inf
    cost[0, 0] = cost[29, 39] = 1.0
    expected = dijkstra_cost(cost, (0, 0), (29, 39))
    path = astar_python(cost, (0, 0), (29, 39))
    fast = ENGINES["pyastar2d"](cost, (0, 0), (29, 39), [None])
    if math.isinf(expected):
        assert path is None and fast is None
        return
    assert path_cost(cost, path) == pytest.approx(expected, rel=1e-5)
    assert np.isfinite(cost[fast[:, 0], fast[:, 1]]).all()
    assert np.abs(np.diff(fast, axis=0)).max() == 1  # neighbours only


@pytest.mark.parametrize("start, goal", PAIRS)
@pytest.mark.parametrize("fine_only", [False, True])
def test_hospital_paths_keep_clear_and_are_near_the_shortest(start, goal, fine_only):
    grid = hospital_grid()
    result = plan(grid, start, goal, PlannerParams(), fine_only=fine_only)
    assert len(result.points) >= 2 and result.reason == ""
    # clearance from the map's walls and cabinets, exact geometry, except the final approach
    # to a cabinet (its target lies 0.2 m from the front by the contract)
    solids = np.vstack([HOSPITAL.walls, *(polygon_segments(c.polygon) for c in HOSPITAL.cabinets)])
    segments = np.hstack([result.points[:-1], result.points[1:]])[:-1]
    assert segment_distances(segments, solids).min() >= 0.20 - 1e-9
    # shortest path on the same grid, with the same blocking map and no weights
    unweighted = np.where(grid.blocked, np.inf, 1.0).astype(np.float32)
    shortest = dijkstra_cost(unweighted, result.cells[0], result.cells[-1]) * grid.resolution
    length = float(np.hypot(*np.diff(result.points, axis=0).T).sum())
    assert length <= 1.15 * shortest + 0.1  # 0.1 m: the snapped start and goal


def test_no_path_is_an_empty_plan_with_a_reason():
    grid = hospital_grid()
    grid.blocked[:, 150] = True  # a wall across the whole map
    grid.cost[:, 150] = np.inf
    grid._compressed.clear()
    result = plan(grid, (1.0, 4.45), (13.0, 0.6), PlannerParams())
    assert len(result.points) == 0 and result.reason.startswith("no path")


def test_shortcut_never_cuts_closer_to_walls_than_the_path_was():
    grid = hospital_grid()
    result = plan(grid, (1.0, 4.45), (6.7, 8.9), PlannerParams(), fine_only=True)
    raw = ENGINES["pyastar2d"](grid.cost, tuple(result.cells[0]), tuple(result.cells[-1]), [None])
    short = shortcut(grid, raw, comfort=0.4)
    assert len(short) < len(raw) / 5
    assert path_valid(grid.blocked, short)


@pytest.mark.parametrize("step", [(1, 1), (1, -1), (-1, 1), (-1, -1)])
def test_a_diagonal_step_between_free_cells_is_valid_whichever_way_it_points(step):
    # the two corner cells of the step are blocked; the step itself touches them at a point
    blocked = np.zeros((5, 5), dtype=bool)
    a = np.array([2, 2])
    b = a + step
    blocked[a[0], b[1]] = blocked[b[0], a[1]] = True
    assert path_valid(blocked, np.array([a, b]))
    # a step onto a blocked cell is not
    blocked[b[0], b[1]] = True
    assert not path_valid(blocked, np.array([a, b]))


def _cluttered_grid(seed: int) -> CostGrid:
    """A 12 x 12 m room (0.05 m cells) with thin wall pieces at random."""
    rng = np.random.default_rng(seed)
    occupancy = np.zeros((240, 240), dtype=np.uint8)
    occupancy[[0, -1], :] = occupancy[:, [0, -1]] = 100
    for _ in range(14):
        r, c = rng.integers(20, 220, size=2)
        length = int(rng.integers(20, 80))
        if rng.random() < 0.5:
            occupancy[r, c : c + length] = 100
        else:
            occupancy[r : r + length, c] = 100
    return CostGrid.from_occupancy(occupancy, (0.0, 0.0), 0.05, CostParams())


@pytest.mark.parametrize("seed", range(12))
def test_every_path_plan_returns_is_valid_on_the_fine_grid(seed):
    # a path plan() returns never crosses a blocked fine cell, between its cells either: not
    # after a coarse search (it validates and falls back to a finer grid), nor after its
    # shortcuts. Starts and goals at the edge of the free space, where a compressed grid's
    # start and goal blocks are opened although they hold blocked cells. With shortcuts
    # judged by sampling the clearance alone, 3 of these 360 paths clipped a blocked cell
    grid, rng = _cluttered_grid(seed), np.random.default_rng(100 + seed)
    free = np.argwhere(~grid.blocked)
    depth = grid.distance[free[:, 0], free[:, 1]]
    edge = free[depth < np.percentile(depth, 15)]
    returned = 0
    for _ in range(30):
        (r0, c0), (r1, c1) = edge[rng.integers(len(edge), size=2)]
        start, goal = ((c0 + 0.5) * 0.05, (r0 + 0.5) * 0.05), ((c1 + 0.5) * 0.05, (r1 + 0.5) * 0.05)
        result = plan(grid, start, goal, PlannerParams())
        if len(result.points):
            returned += 1
            assert path_valid(grid.blocked, result.cells), result.attempts
    assert returned > 0


def test_the_planner_plans_for_a_new_goal_when_asked_and_when_a_new_grid_blocks_its_path():
    asked_clear = []

    def clear(answer):
        def ask():
            asked_clear.append(answer)
            return answer

        return ask

    # a new goal: coarse first, whatever else came (a request waits for the next scan)
    assert plan_now(True, True, True, True, True, clear(True)) == ("new goal", False)
    assert plan_now(False, True, False, True, True, clear(True)) == ("asked", True)
    assert plan_now(False, False, True, True, True, clear(False)) == ("asked", False)
    # a new grid: at once if the path is blocked now or there is none yet
    assert plan_now(False, None, True, True, True, clear(False)) == ("blocked", False)
    assert plan_now(False, None, True, True, False, clear(True)) == ("no path yet", False)
    assert plan_now(False, None, True, True, True, clear(True)) is None
    assert plan_now(False, None, False, True, True, clear(False)) is None  # no new grid
    assert plan_now(False, None, True, False, False, clear(False)) is None  # no goal
    assert asked_clear == [False, True]  # the path is checked only when a new grid may block it


def test_the_path_ahead_starts_at_the_robot_and_runs_on_from_its_nearest_cell():
    cells = np.array([[0, 0], [0, 5], [5, 5], [5, 10]])
    np.testing.assert_array_equal(path_ahead(cells, (1, 4)), [[1, 4], [0, 5], [5, 5], [5, 10]])
    np.testing.assert_array_equal(path_ahead(cells, (6, 9)), [[6, 9], [5, 10]])


def test_plan_refuses_a_coarse_path_that_cuts_an_obstacle_between_its_nodes():
    # a 2 m square with a 10 cm post at (1.3, 0.85) m: the start's 4 x 4 block may be entered
    # although the post's blocked ring reaches into it, and the coarse path's first segment,
    # from the start to the next block's centre, cuts that ring
    occupancy = np.zeros((40, 40), dtype=np.uint8)
    occupancy[16:18, 25:27] = 100
    params = PlannerParams(fine_near=0.0)  # coarse first, near the post too
    grid = CostGrid.from_occupancy(occupancy, (0.0, 0.0), 0.05, params.cost)
    start, goal = (grid.centres(np.array([cell]))[0] for cell in ([15, 31], [5, 23]))
    result = plan(grid, tuple(start), tuple(goal), params)
    assert result.attempts[0].startswith("x4: blocked between nodes")
    assert result.compression == 2  # the next grid's path is valid
    assert path_valid(grid.blocked, result.cells)
