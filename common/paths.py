"""Shortest paths among walls (pure geometry): the judge's lower bounds and a fleet's costs.

A disc of a given radius goes from a point to a goal segment on a visibility graph through
points set around every wall end; the length is exact for the disc up to the ring's polygon.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Iterator

import numpy as np

from common.geometry import FloatArray, point_segment_distance, segment_distances

CORNER_POINTS = 8


def _clear(p: FloatArray, targets: FloatArray, walls: FloatArray, radius: float) -> np.ndarray:
    """Which of the straight moves from p to each target keep a disc of ``radius`` off all walls."""
    moves = np.hstack([np.broadcast_to(p, targets.shape), targets])
    return np.asarray(segment_distances(moves, walls).min(axis=1) >= radius - 1e-9)


def _nodes(start: FloatArray, walls: FloatArray, radius: float) -> FloatArray:
    """The visibility graph's nodes: ``start``, then the points of a ring about every wall
    end that are ``radius`` clear of every wall."""
    ends = np.unique(walls.reshape(-1, 2).round(6), axis=0)
    ring = radius / math.cos(math.pi / CORNER_POINTS) * 1.01
    angles = np.arange(CORNER_POINTS) * 2 * math.pi / CORNER_POINTS
    around = (ends[:, None, :] + ring * np.stack([np.cos(angles), np.sin(angles)], axis=1)).reshape(
        -1, 2
    )
    nodes: FloatArray = np.vstack(
        [start, around[point_segment_distance(around, walls).min(axis=1) >= radius]]
    )
    return nodes


def _settle(
    start: FloatArray, walls: FloatArray, radius: float, bound: Callable[[], float]
) -> Iterator[tuple[float, FloatArray]]:
    """Dijkstra on the visibility graph from ``start``: each node as it is settled, with its
    distance (m), in increasing order, until the next would be ``bound()`` or further (the
    caller lowers the bound between two nodes, as it finds its goals)."""
    nodes = _nodes(start, walls, radius)
    dist = np.full(len(nodes), math.inf)
    dist[0] = 0.0
    queue: list[tuple[float, int]] = [(0.0, 0)]
    done = np.zeros(len(nodes), dtype=bool)
    while queue:
        d, i = heapq.heappop(queue)
        if done[i] or d >= bound():
            continue
        done[i] = True
        p = nodes[i]
        yield d, p
        todo = np.flatnonzero(~done)
        steps = np.linalg.norm(nodes[todo] - p, axis=1)
        better = d + steps < dist[todo]
        todo, steps = todo[better], steps[better]
        reachable = _clear(p, nodes[todo], walls, radius)
        for j, step in zip(todo[reachable], steps[reachable], strict=True):
            dist[j] = d + step
            heapq.heappush(queue, (d + step, int(j)))


def shortest_path(
    start: FloatArray, goal: tuple[FloatArray, FloatArray], walls: FloatArray, radius: float
) -> float:
    """Length (m) of the shortest path for a disc of ``radius`` from ``start`` to the segment
    ``goal``, on a visibility graph through points around every wall end; inf if none."""
    a, b = goal
    best = [math.inf]
    for d, p in _settle(start, walls, radius, lambda: best[0]):
        t = float(np.clip((p - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-12), 0.0, 1.0))
        foot = a + t * (b - a)
        if _clear(p, foot[None, :], walls, radius)[0]:
            best[0] = min(best[0], d + float(np.linalg.norm(foot - p)))
    return best[0]


def shortest_paths(
    start: FloatArray, targets: FloatArray, walls: FloatArray, radius: float
) -> FloatArray:
    """``shortest_path`` from ``start`` to each point of ``targets`` ``(K, 2)`` at once: one
    search, which goes on until no target can get nearer (the lengths are those of K
    searches, to the last bit)."""
    best = [np.full(len(targets), math.inf)]
    for d, p in _settle(start, walls, radius, lambda: float(best[0].max(initial=-math.inf))):
        seen = _clear(p, targets, walls, radius)
        reach = d + np.linalg.norm(targets - p, axis=1)
        best[0] = np.where(seen, np.minimum(best[0], reach), best[0])
    return best[0]


def path_costs(
    starts: list[tuple[float, float]],
    targets: list[tuple[float, float]],
    solid: FloatArray,
    radius: float,
) -> tuple[FloatArray, FloatArray]:
    """Shortest path lengths (m) for a disc of ``radius`` around ``solid``: from each start to
    each target ``[start, target]``, and between the targets ``[target, target]`` (inf where
    there is none)."""
    points = np.asarray(targets, dtype=float).reshape(-1, 2)
    start = np.array([shortest_paths(np.asarray(p, float), points, solid, radius) for p in starts])
    start = start.reshape(len(starts), len(points))
    between = np.zeros((len(points), len(points)))
    for i in range(len(points) - 1):
        between[i, i + 1 :] = shortest_paths(points[i], points[i + 1 :], solid, radius)
    between = np.triu(between) + np.triu(between, 1).T
    return start, between
