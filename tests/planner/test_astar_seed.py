"""The seed's A* (``engine: seed``) against hand-worked cases: f = g + h + w with each node's cost
functions computed once, when it is first evaluated."""

import math

import numpy as np
import pytest

from services.planner.astar import ENGINES, astar_python, astar_seed
from services.planner.planner import PlannerParams, path_valid, plan
from tests.planner.test_planner import PAIRS, hospital_grid

SQRT2 = math.sqrt(2.0)
INF = np.inf


def length(cells: np.ndarray) -> float:
    return float(np.hypot(*np.diff(cells, axis=0).T).sum())


def test_the_seed_engine_is_a_planner_engine():
    assert ENGINES["seed"] is astar_seed
    assert PlannerParams(engine="seed").engine == "seed"
    assert PlannerParams().engine == "pyastar2d"


@pytest.mark.parametrize(
    "goal, expected",
    [
        ((2, 3), 1 + 2 * SQRT2),  # 3 right, 2 down: 2 diagonals and 1 straight step
        ((0, 5), 5.0),  # straight along a row
        ((4, 4), 4 * SQRT2),  # the diagonal
        ((4, 6), 2 + 4 * SQRT2),  # 6 right, 4 down
    ],
)
def test_on_a_uniform_grid_the_path_is_the_octile_shortest(goal, expected):
    cost = np.ones((5, 7), dtype=np.float32)
    cells = astar_seed(cost, (0, 0), goal)
    assert cells is not None
    assert tuple(cells[0]) == (0, 0) and tuple(cells[-1]) == goal
    assert (np.abs(np.diff(cells, axis=0)) <= 1).all()  # 8-connected steps
    assert length(cells) == pytest.approx(expected)


def strip(cols: tuple[int, ...], w: float) -> np.ndarray:
    """7 x 9 cells of cost 1, with columns ``cols`` costing 1 + w in rows 1 to 5 (rows 0 and 6
    stay free: the detour)."""
    cost = np.ones((7, 9), dtype=np.float32)
    for c in cols:
        cost[1:6, c] = 1 + w
    return cost


def test_a_weighted_strip_is_avoided_when_the_detour_is_short():
    # from (3, 0) to (3, 8): straight across is 8 steps, round the strip through row 0 or 6 is
    # 3 diagonals, 2 straight steps and 3 diagonals: 2 + 6 sqrt 2 = 10.49. The strip's cheapest
    # node (3, 4) has f = g + h + w = 4 + 4 + w: with w = 5 it is 13, above every node of the
    # detour (f <= 10.49), so the goal is reached round it ...
    cells = astar_seed(strip((4,), 5.0), (3, 0), (3, 8))
    assert cells is not None
    assert not any(c == 4 and 1 <= r <= 5 for r, c in cells.tolist())
    assert length(cells) == pytest.approx(2 + 6 * SQRT2)
    # ... with w = 1 it is 9, cheaper than the detour: straight across
    cells = astar_seed(strip((4,), 1.0), (3, 0), (3, 8))
    assert cells is not None and cells.tolist() == [[3, c] for c in range(9)]


def test_the_weight_is_not_summed_along_the_path():
    # a strip 3 columns wide with w = 2: each of its nodes has f = g + h + 2 = 10 on row 3, less
    # than the detour's 10.49, so the seed goes straight across; the python engine sums the
    # entry costs, 5 + 3 * 3 = 14 > 10.49, and goes round
    cost = strip((3, 4, 5), 2.0)
    seed = astar_seed(cost, (3, 0), (3, 8))
    assert seed is not None and seed.tolist() == [[3, c] for c in range(9)]
    python = astar_python(cost, (3, 0), (3, 8))
    assert python is not None and length(python) == pytest.approx(2 + 6 * SQRT2)


def test_a_blocked_goal_or_start_or_an_enclosed_goal_is_no_path():
    cost = np.ones((5, 5), dtype=np.float32)
    cost[4, 4] = INF
    assert astar_seed(cost, (0, 0), (4, 4)) is None
    assert astar_seed(cost, (4, 4), (0, 0)) is None
    cost = np.ones((5, 5), dtype=np.float32)
    cost[2:5, 2] = cost[2, 2:5] = INF  # the corner (3..4, 3..4) walled in, diagonals too
    counter: list[int | None] = [None]
    assert astar_seed(cost, (0, 0), (4, 4), counter) is None
    assert counter[0] == 25 - 5 - 4  # every reachable node expanded once


def test_a_node_keeps_the_parent_it_was_first_evaluated_from():
    # start S (2, 0), goal G (0, 3); '#' blocked:
    #   # . # G
    #   # . # .
    #   S . . .
    # S evaluates (1, 1): g = sqrt 2, h = sqrt 5, f = 3.65, and (2, 1): g = 1, h = sqrt 8,
    # f = 3.83. (1, 1) is expanded first and evaluates (0, 1) (f = 2.41 + 2) and (2, 2) with
    # g = 2 sqrt 2 = 2.83. Expanding (2, 1) next would reach (2, 2) with g = 2, but (2, 2) was
    # evaluated already: it keeps g = 2.83 and its parent (1, 1). (0, 1) is a dead end;
    # (2, 2) evaluates (1, 3) (g = 4.24, f = 5.24) and (2, 3) (f = 5.83); (1, 3) evaluates G
    # (f = 5.24), which is expanded next. 7 nodes expanded.
    cost = np.array([[INF, 1, INF, 1], [INF, 1, INF, 1], [1, 1, 1, 1]], dtype=np.float32)
    counter: list[int | None] = [None]
    seed = astar_seed(cost, (2, 0), (0, 3), counter)
    assert seed is not None
    assert seed.tolist() == [[2, 0], [1, 1], [2, 2], [1, 3], [0, 3]]
    assert length(seed) == pytest.approx(1 + 3 * SQRT2)
    assert counter[0] == 7
    # the optimal engine re-parents (2, 2) to (2, 1): 2 + sqrt 2 + 1
    python = astar_python(cost, (2, 0), (0, 3))
    assert python is not None
    assert python.tolist() == [[2, 0], [2, 1], [2, 2], [1, 3], [0, 3]]
    assert length(python) == pytest.approx(3 + SQRT2)


@pytest.mark.parametrize("start, goal", PAIRS[:3])
def test_the_planner_plans_valid_hospital_paths_with_the_seed_engine(start, goal):
    grid = hospital_grid()
    result = plan(grid, start, goal, PlannerParams(engine="seed"), fine_only=True)
    assert len(result.points) >= 2 and result.fine
    assert path_valid(grid.blocked, result.cells)
    assert result.expanded is not None and result.expanded > 0
