"""Shortest paths among walls: one search to several targets gives, to the last bit, what a
search to each target gives."""

import numpy as np

from common.paths import path_costs, shortest_path, shortest_paths


def test_one_search_to_several_targets_is_a_search_to_each():
    # a 6 x 4 m room with a wall from (3, 0) up to (3, 3): round its end to the far side
    walls = np.array([
        [0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0], [3, 0, 3, 3],
    ], dtype=float)  # fmt: skip
    start = np.array([1.0, 1.0])
    targets = np.array([[5.0, 1.0], [2.0, 3.0], [5.0, 3.5]])
    got = shortest_paths(start, targets, walls, 0.1)
    want = [shortest_path(start, (t, t), walls, 0.1) for t in targets]
    assert got.tolist() == want
    assert want[1] == np.hypot(1.0, 2.0)  # in sight: a straight line
    # round the wall's end (3, 3) 0.1 m clear: two legs of hypot(2, 2.1), a little more for
    # the ring of points about the end (an octagon)
    assert 2 * np.hypot(2.0, 2.1) <= want[0] <= 2 * np.hypot(2.0, 2.1) + 0.03
    start_costs, between = path_costs([(1.0, 1.0)], [tuple(t) for t in targets], walls, 0.1)
    assert start_costs.tolist() == [want]
    assert np.allclose(between, between.T) and between[0, 1] == between[1, 0] > 0


def test_no_targets_give_no_lengths():
    walls = np.array([[0.0, 0.0, 1.0, 0.0]])
    assert shortest_paths(np.array([0.5, 0.5]), np.zeros((0, 2)), walls, 0.1).shape == (0,)
