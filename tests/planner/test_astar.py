"""The A* engines (services.planner.astar) on hand-worked grids: the octile heuristic, the
python engine's costs, edges and counts, the blocked ends of every engine, and the seed
engine's edges; their optimality on random grids (against scipy) is in test_planner.py."""

import math
from itertools import pairwise, product

import numpy as np
import pytest
from numpy.typing import NDArray

from services.planner.astar import (
    ENGINES,
    MOVES,
    _octile,
    _walk_back,
    astar_pyastar2d,
    astar_python,
    astar_seed,
)

SQRT2 = math.sqrt(2.0)
INF = np.inf


def ones(rows: int, cols: int) -> NDArray[np.float32]:
    return np.ones((rows, cols), dtype=np.float32)


def cells_of(path: NDArray[np.int64] | None) -> list[list[int]]:
    assert path is not None
    assert path.dtype == np.int64
    return [[int(r), int(c)] for r, c in path]


def test_octile_distance_by_hand():
    # 3 rows and 5 columns apart: 3 diagonals and 2 straight steps
    assert _octile(0, 0, (3, 5)) == pytest.approx(3 * SQRT2 + 2)
    assert _octile(3, 5, (0, 0)) == pytest.approx(3 * SQRT2 + 2)
    assert _octile(7, 2, (1, 2)) == 6.0  # straight
    assert _octile(4, 4, (0, 8)) == pytest.approx(4 * SQRT2)  # diagonal
    assert _octile(2, 9, (2, 9)) == 0.0
    # every pair of a 4 x 4 block: the octile shortest path, by brute force over step counts
    for r, c, gr, gc in product(range(4), repeat=4):
        dr, dc = abs(r - gr), abs(c - gc)
        best = min(d * SQRT2 + (dr - d) + (dc - d) for d in range(min(dr, dc) + 1))
        assert _octile(r, c, (gr, gc)) == pytest.approx(best)


def test_the_moves_are_the_eight_neighbours_with_their_lengths():
    assert sorted(MOVES) == sorted(
        (dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)
    )


def test_walk_back_follows_the_parents_from_the_goal():
    parent = {(0, 1): (0, 0), (1, 2): (0, 1), (2, 2): (1, 2), (5, 5): (4, 4)}
    assert cells_of(_walk_back(parent, (0, 0), (2, 2))) == [[0, 0], [0, 1], [1, 2], [2, 2]]
    assert cells_of(_walk_back(parent, (0, 0), (0, 0))) == [[0, 0]]


def test_python_engine_along_a_corridor_expands_each_cell_once():
    # a 1 x 9 corridor: the only path is every cell, each expanded once, the goal included
    for start, goal in [((0, 0), (0, 8)), ((0, 8), (0, 0))]:
        counter: list[int | None] = [None]
        path = astar_python(ones(1, 9), start, goal, counter)
        expected = [[0, c] for c in range(9)]
        assert cells_of(path) == (expected if start == (0, 0) else expected[::-1])
        assert counter[0] == 9
    # the same down a column (no step leaves the grid, none wraps round to the far end)
    counter = [None]
    assert cells_of(astar_python(ones(7, 1), (6, 0), (0, 0), counter)) == [
        [r, 0] for r in range(6, -1, -1)
    ]
    assert counter[0] == 7


def path_cost(cost: NDArray[np.float32], path: list[list[int]]) -> float:
    """Each step's entered cell's cost times the step's length, summed."""
    return sum(
        float(cost[r1, c1]) * math.hypot(r1 - r0, c1 - c0) for (r0, c0), (r1, c1) in pairwise(path)
    )


def test_python_engine_pays_the_entered_cells_cost_times_the_step_length():
    # 3 x 3, the centre costing c: from a corner to the opposite one through it is (c + 1)
    # sqrt 2; round it a straight step, a diagonal and a straight step, 2 + sqrt 2, cheaper
    # for c above sqrt 2
    cost = ones(3, 3)
    for c in (10.0, 1.5):
        cost[1, 1] = c
        path = cells_of(astar_python(cost, (0, 0), (2, 2)))
        assert path[0] == [0, 0] and path[-1] == [2, 2] and [1, 1] not in path
        assert len(path) == 4 and path_cost(cost, path) == pytest.approx(2 + SQRT2)
    cost[1, 1] = 1.3
    assert cells_of(astar_python(cost, (0, 0), (2, 2))) == [[0, 0], [1, 1], [2, 2]]
    # a diagonal (sqrt 2) beats two straight steps (2) on a uniform grid
    assert cells_of(astar_python(ones(2, 2), (0, 0), (1, 1))) == [[0, 0], [1, 1]]


def test_python_engine_takes_the_cheaper_of_two_ways_found_in_turn():
    # 3 x 5 with a dear middle row: a way along row 0 is found first, the cheaper one round
    # row 2 later; A* must keep the cheaper (a better g replaces a worse one)
    cost = np.array([[1, 1, 1, 1, 1], [1, 50, 50, 50, 1], [1, 1, 1, 1, 1]], dtype=np.float32)
    cost[0, 1:4] = 3.0  # row 0 costs 3 a cell, row 2 costs 1
    path = cells_of(astar_python(cost, (1, 0), (1, 4)))
    assert path == [[1, 0], [2, 1], [2, 2], [2, 3], [1, 4]]


def test_python_engine_reports_an_unreachable_goal_and_counts_what_it_expanded():
    cost = ones(4, 4)
    cost[:, 2] = INF  # a wall down column 2: 8 cells on the start's side
    counter: list[int | None] = [None]
    assert astar_python(cost, (0, 0), (3, 3), counter) is None
    assert counter[0] == 8
    assert astar_python(cost, (0, 0), (3, 3)) is None  # without a counter too


@pytest.mark.parametrize("name", ["python", "pyastar2d", "seed"])
def test_every_engine_refuses_a_blocked_start_or_goal(name):
    engine = ENGINES[name]
    cost = ones(3, 3)
    cost[2, 2] = INF
    assert engine(cost, (0, 0), (2, 2), [None]) is None
    assert engine(cost, (2, 2), (0, 0), [None]) is None
    cost[2, 2] = 1.0
    path = engine(cost, (0, 0), (2, 2), [None])
    assert cells_of(path) == [[0, 0], [1, 1], [2, 2]]


def test_pyastar2d_engine_returns_int64_cells_and_a_blocked_start_with_a_free_goal_is_none():
    cost = ones(3, 3)
    cost[0, 0] = INF  # pyastar2d itself would plan from here
    assert astar_pyastar2d(cost, (0, 0), (2, 2)) is None
    cost[0, 0] = 1.0
    cost[1, :2] = INF
    path = astar_pyastar2d(cost, (0, 0), (2, 0))
    cells = cells_of(path)
    assert cells[0] == [0, 0] and cells[-1] == [2, 0]
    assert all(cost[r, c] == 1.0 for r, c in cells)


def test_seed_engine_along_a_corridor_both_ways_and_down_a_column():
    for start, goal in [((0, 0), (0, 6)), ((0, 6), (0, 0))]:
        counter: list[int | None] = [None]
        path = cells_of(astar_seed(ones(1, 7), start, goal, counter))
        expected = [[0, c] for c in range(7)]
        assert path == (expected if start == (0, 0) else expected[::-1])
        assert counter[0] == 7
    assert cells_of(astar_seed(ones(5, 1), (4, 0), (0, 0))) == [[r, 0] for r in range(4, -1, -1)]
    assert astar_seed(ones(1, 1), (0, 0), (0, 0)) is not None


def test_seed_engine_heuristic_is_the_euclidean_distance_to_the_goal():
    # 2 x 7, row 1's cells 1 to 5 weighted w = 0.5; from (1, 0) to (1, 6). f = g + h + w:
    # (1, 0)'s neighbours (1, 1): 1 + 5 + 0.5 = 6.5, (0, 1): sqrt 2 + sqrt 26 = 6.51,
    # (0, 0): 1 + sqrt 37 = 7.08. (1, 1) is expanded and evaluates (1, 2): 2 + 4 + 0.5 = 6.5
    # and (0, 2): 1 + sqrt 2 + sqrt 17 = 6.54; and so along row 1, each node at 6.5 below every
    # row-0 node, until (1, 5) evaluates the goal at 6 + 0 + 0 = 6: 7 nodes expanded
    cost = ones(2, 7)
    cost[1, 1:6] = 1.5
    counter: list[int | None] = [None]
    path = cells_of(astar_seed(cost, (1, 0), (1, 6), counter))
    assert path == [[1, c] for c in range(7)]
    assert counter[0] == 7
    # with w = 0.52 row 1's nodes (6.52) come after (0, 1) (6.51), whose neighbour (0, 2)
    # has f = 1 + sqrt 2 + ... : the path leaves row 1 at the first step
    cost[1, 1:6] = 1.52
    path = cells_of(astar_seed(cost, (1, 0), (1, 6)))
    assert path[1] == [0, 1]


def test_python_engine_expands_only_the_straight_line_on_an_open_grid():
    # 3 x 9, from (0, 0) to (0, 8): each cell of row 0 has f = g + h = 8; a row-1 neighbour
    # (1, c + 1) has g = c + sqrt 2 and h = 6 - c + sqrt 2 (octile), f = 6 + 2 sqrt 2 > 8: with
    # its heuristic A* expands the 9 cells of row 0 and nothing else
    counter: list[int | None] = [None]
    path = astar_python(ones(3, 9), (0, 0), (0, 8), counter)
    assert cells_of(path) == [[0, c] for c in range(9)]
    assert counter[0] == 9


def test_seed_engine_breaks_a_tie_by_the_order_of_evaluation_up_before_down():
    # 3 x 3, the centre blocked, from (1, 0) to (1, 2). The start evaluates, in the order of
    # its moves (up, down, left, right, then the diagonals up-left, up-right, down-left,
    # down-right): (0, 0), (2, 0) (f = 1 + sqrt 5), (0, 1), (2, 1) (f = 2 sqrt 2 each). The tie
    # goes to (0, 1), evaluated first; it evaluates the goal at f = 2 sqrt 2, which comes after
    # (2, 1) (evaluated before it) but before anything else. The goal's parent is (0, 1)
    cost = ones(3, 3)
    cost[1, 1] = INF
    counter: list[int | None] = [None]
    path = cells_of(astar_seed(cost, (1, 0), (1, 2), counter))
    assert path == [[1, 0], [0, 1], [1, 2]]
    assert counter[0] == 4  # (1, 0), (0, 1), (2, 1), the goal


def test_seed_engine_breaks_a_tie_by_the_order_of_evaluation_left_before_right():
    # the same turned a quarter: from (0, 1) to (2, 1); (1, 0) (down-left) is evaluated
    # before (1, 2) (down-right), both at f = 2 sqrt 2
    cost = ones(3, 3)
    cost[1, 1] = INF
    path = cells_of(astar_seed(cost, (0, 1), (2, 1)))
    assert path == [[0, 1], [1, 0], [2, 1]]


def test_seed_engine_breaks_a_tie_by_evaluation_not_by_cell():
    # 3 x 3, the centre blocked, from (0, 2) to (2, 0). The start evaluates (1, 2) (down) and
    # then (0, 1) (left), both f = 1 + sqrt 5: (1, 2) is expanded first although (0, 1) is the
    # smaller cell, and evaluates (2, 1) (f = 1 + sqrt 2 + 1); (0, 1) then evaluates (1, 0), at
    # the same f: (2, 1), evaluated first, is expanded first and evaluates the goal
    cost = ones(3, 3)
    cost[1, 1] = INF
    path = cells_of(astar_seed(cost, (0, 2), (2, 0)))
    assert path == [[0, 2], [1, 2], [2, 1], [2, 0]]
