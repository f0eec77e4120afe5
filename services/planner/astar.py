"""A* on a cost grid, by name: ``ENGINES[name](cost, start, goal)``.

The engines plan on the same grid of entry costs (``>= 1``, ``inf`` blocked), 8-connected, and
return the ``(row, col)`` cells from start to goal, or None when the goal cannot be reached.

- ``"python"``: the plain heapq A*, readable in one screen: a move costs the entered cell's
  cost times the step's length (1 or sqrt 2), with the octile-distance heuristic.
- ``"pyastar2d"`` (the default): the C++ A* of the pyastar2d package. Its moves cost the
  entered cell's cost whatever their direction (a Chebyshev metric), with the matching
  heuristic, so its raw paths can zig-zag where the Python one goes diagonally; the planner's
  line-of-sight shortcut straightens both. It is some 100x faster, which is what the fine plan's
  5 ms budget on the hospital (53 000 cells) needs.
- ``"seed"``: the seed's A* as its wiki describes it, literally: ``f(n) = g(n) + h(n) + w(n)``
  with ``g`` the Euclidean length of the path from the start (steps of 1 or sqrt 2), ``h`` the
  Euclidean distance to the goal and ``w(n) = cost[n] - 1`` the weighted map's value of the node
  alone. Each node's ``g`` and ``f`` are computed once, when it is first evaluated as a neighbour
  of an expanded node (the OPEN list, "such that cost functions of adjacent nodes only have to be
  computed once"), and expanded nodes go to the CLOSED list, visited once. It differs from the
  others in two ways, and is not optimal, which is the point of having it: ``w`` is a penalty on
  the order in which nodes are expanded, not a cost summed along the path (a wide weighted band
  costs what one of its cells does), and a node keeps the parent it was first reached from even
  when a shorter way to it turns up later (no re-parenting), so even on a uniform grid a path can
  be longer than the octile shortest. Ties in ``f`` go to the node evaluated first.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import numpy as np
import pyastar2d
from numpy.typing import NDArray

Cell = tuple[int, int]
# (cost, start, goal, counter) -> cells; the engine puts the nodes it expanded in counter[0]
# when it can tell (pyastar2d cannot: it leaves None)
Engine = Callable[[NDArray[np.float32], Cell, Cell, list[int | None]], "NDArray[np.int64] | None"]
SQRT2 = math.sqrt(2.0)
MOVES = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0)] + [
    (dr, dc, SQRT2) for dr in (-1, 1) for dc in (-1, 1)
]


def _octile(r: int, c: int, goal: Cell) -> float:
    """The octile distance (cells) from ``(r, c)`` to ``goal``: ``astar_python``'s heuristic,
    admissible and consistent for its moves (an entry cost is at least 1)."""
    dr, dc = abs(r - goal[0]), abs(c - goal[1])
    return (dr + dc) + (SQRT2 - 2.0) * min(dr, dc)


def _walk_back(parent: dict[Cell, Cell], start: Cell, goal: Cell) -> NDArray[np.int64]:
    """The path from ``start`` to ``goal`` by the ``parent`` links, as ``(row, col)`` cells."""
    path = [goal]
    while path[-1] != start:
        path.append(parent[path[-1]])
    return np.array(path[::-1], dtype=np.int64)


def astar_python(
    cost: NDArray[np.float32], start: Cell, goal: Cell, counter: list[int | None] | None = None
) -> NDArray[np.int64] | None:
    """The reference A*; ``counter`` (a one-element list), if given, receives the number of
    nodes expanded."""
    rows, cols = cost.shape
    if not (np.isfinite(cost[start]) and np.isfinite(cost[goal])):
        return None
    best = {start: 0.0}
    parent: dict[Cell, Cell] = {}
    frontier = [(_octile(*start, goal), 0.0, start)]
    expanded = 0
    while frontier:
        _, g, node = heapq.heappop(frontier)
        if g > best[node]:
            continue
        expanded += 1
        if node == goal:
            break
        r, c = node
        for dr, dc, length in MOVES:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols):
                continue
            step = float(cost[nr, nc])
            if step == math.inf:
                continue
            ng = g + step * length
            if ng < best.get((nr, nc), math.inf):
                best[(nr, nc)] = ng
                parent[(nr, nc)] = node
                heapq.heappush(frontier, (ng + _octile(nr, nc, goal), ng, (nr, nc)))
    if counter is not None:
        counter[0] = expanded
    if goal not in best:
        return None
    return _walk_back(parent, start, goal)


def astar_pyastar2d(
    cost: NDArray[np.float32], start: Cell, goal: Cell, counter: list[int | None] | None = None
) -> NDArray[np.int64] | None:
    """The C++ engine (pyastar2d)."""
    if not (np.isfinite(cost[start]) and np.isfinite(cost[goal])):
        return None
    path = pyastar2d.astar_path(cost, start, goal, allow_diagonal=True)
    return None if path is None else np.asarray(path, dtype=np.int64)


def astar_seed(
    cost: NDArray[np.float32], start: Cell, goal: Cell, counter: list[int | None] | None = None
) -> NDArray[np.int64] | None:
    """The seed's A* (see the module's docstring); ``counter`` (a one-element list), if given,
    receives the number of nodes expanded (moved to the CLOSED list)."""
    rows, cols = cost.shape
    if not (np.isfinite(cost[start]) and np.isfinite(cost[goal])):
        return None

    def h(r: int, c: int) -> float:
        return math.hypot(r - goal[0], c - goal[1])

    g = {start: 0.0}  # every node evaluated so far (OPEN or CLOSED), with its g
    parent: dict[Cell, Cell] = {}
    closed: set[Cell] = set()
    evaluated = 0  # insertion order: the tie-break
    open_list = [(h(*start) + float(cost[start]) - 1.0, evaluated, start)]
    while open_list:
        _, _, node = heapq.heappop(open_list)
        closed.add(node)
        if node == goal:
            break
        r, c = node
        for dr, dc, length in MOVES:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or (nr, nc) in g:
                continue  # outside, or evaluated before: its cost functions stand
            w = float(cost[nr, nc]) - 1.0
            if w == math.inf:
                continue  # an obstacle: on the CLOSED list from the start
            g[(nr, nc)] = g[node] + length
            parent[(nr, nc)] = node
            evaluated += 1
            heapq.heappush(open_list, (g[(nr, nc)] + h(nr, nc) + w, evaluated, (nr, nc)))
    if counter is not None:
        counter[0] = len(closed)
    if goal not in closed:
        return None
    path = [goal]
    while path[-1] != start:
        path.append(parent[path[-1]])
    return np.array(path[::-1], dtype=np.int64)


ENGINES: dict[str, Engine] = {
    "pyastar2d": astar_pyastar2d,
    "python": astar_python,
    "seed": astar_seed,
}
