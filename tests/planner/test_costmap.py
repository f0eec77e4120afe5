"""The planner's clearance takes out OpenCV's last-place noise (services.planner.costmap);
that it is the exact distance: tests/planner/test_planner.py."""

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from services.planner.costmap import (
    CostParams,
    blocking,
    clearance,
    compress,
    decompress,
    exact_roots,
    obstacles,
    weights,
)


def test_a_root_one_unit_in_the_last_place_off_is_put_right():
    exact = np.sqrt(np.array([[0.0, 1.0, 2.0, 5.0, 1000.0]])).astype(np.float32)
    off = np.nextafter(exact, np.float32(np.inf))  # what OpenCV's vector code gives now and then
    assert not np.array_equal(off[0, 2:], exact[0, 2:])
    assert np.array_equal(exact_roots(off), exact)
    down = np.nextafter(exact, np.float32(0.0))
    assert np.array_equal(exact_roots(down)[0, 1:], exact[0, 1:])


def test_opencvs_usual_answer_is_left_as_it_is():
    # so that the snapping changes no run where OpenCV gave its usual answer
    rng = np.random.default_rng(1)
    for shape in [(97, 131), (200, 300)]:
        free = (rng.random(shape) > 0.1).astype(np.uint8)
        cells = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        snapped = exact_roots(cells)
        assert (snapped != cells).sum() <= cells.size // 100  # a stray last-place cell at most
        assert np.abs(snapped - cells).max() <= 2e-6 * max(1.0, float(cells.max()))


# --- each step of the cost grid against a hand-worked or brute-force answer ------------------

RES = 0.05


def brute_clearance(occupied: NDArray[np.bool_], resolution: float) -> NDArray[np.float64]:
    """The distance from every cell centre to the nearest occupied centre, by trying them all."""
    rows, cols = np.nonzero(occupied)
    r, c = np.indices(occupied.shape)
    d2 = (r[..., None] - rows) ** 2 + (c[..., None] - cols) ** 2
    return np.sqrt(d2.min(axis=-1)) * resolution


def test_obstacles_reads_the_threshold_and_the_unknown_value():
    occupancy = np.array([[0, 64, 65, 66, 100, 254, 255]], dtype=np.uint8)
    assert obstacles(occupancy, CostParams()).tolist() == [
        [False, False, True, True, True, True, False]
    ]
    strict = CostParams(occupied_percent=100, unknown_is_free=False)
    assert obstacles(occupancy, strict).tolist() == [[False, False, False, False, True, True, True]]
    # 255 is unknown, never "at least the threshold", even with a threshold of 1
    low = CostParams(occupied_percent=1)
    assert obstacles(occupancy, low).tolist() == [[False, True, True, True, True, True, False]]
    assert obstacles(occupancy, low).dtype == np.bool_


def test_clearance_is_the_distance_to_the_nearest_occupied_centre():
    rng = np.random.default_rng(3)
    for shape, resolution in [((13, 17), RES), ((30, 21), 0.1)]:
        occupied = rng.random(shape) < 0.05
        occupied[0, 0] = True
        expected = brute_clearance(occupied, resolution)
        got = clearance(occupied, resolution)
        assert got.dtype == np.float64
        np.testing.assert_allclose(got, expected, rtol=1e-6, atol=0.0)
        assert (got[occupied] == 0.0).all()


def test_clearance_without_any_obstacle_is_infinite_everywhere():
    d = clearance(np.zeros((4, 6), dtype=bool), RES)
    assert d.shape == (4, 6) and np.isinf(d).all() and (d > 0).all()


def test_exact_roots_squares_whole_numbers_exactly():
    squares = np.arange(0, 20001, dtype=np.float64)
    cells = np.sqrt(squares).astype(np.float32)
    got = exact_roots(cells)
    assert got.dtype == np.float32
    assert np.array_equal(got, np.sqrt(squares).astype(np.float32))
    # a root 0.004 off its whole square (well within 0.5 of it) snaps back
    noisy = (np.sqrt(squares[1:]) + 0.004 / (2 * np.sqrt(squares[1:]))).astype(np.float32)
    assert np.array_equal(exact_roots(noisy), np.sqrt(squares[1:]).astype(np.float32))


def test_blocking_is_strictly_under_radius_plus_half_a_cell():
    params = CostParams(robot_radius=0.25)
    # 0.25 + 0.125 / 2 = 0.3125, exact in binary
    distance = np.array([0.0, 0.3, 0.3125 - 2**-20, 0.3125, 0.4, np.inf])
    assert blocking(distance, 0.125, params).tolist() == [True, True, True, False, False, False]


def test_weights_rise_with_the_square_of_the_nearness():
    params = CostParams(reach=0.5, gain=4.0)
    distance = np.array([0.0, 0.125, 0.25, 0.375, 0.5, 0.75, np.inf])
    blocked = np.array([True, False, False, False, False, False, False])
    cost = weights(distance, blocked, params)
    assert cost.dtype == np.float32
    # 1 + 4 (1 - d / 0.5)^2: d = 0.125 -> 1 + 4 * 0.5625, 0.25 -> 2, 0.375 -> 1.25
    assert cost.tolist() == [math.inf, 3.25, 2.0, 1.25, 1.0, 1.0, 1.0]
    # unblocked at distance 0 the cost is 1 + gain; no gain, every free cell costs 1
    assert weights(np.array([0.0]), np.array([False]), params).tolist() == [5.0]
    flat = weights(distance, blocked, CostParams(reach=0.5, gain=0.0))
    assert flat.tolist() == [math.inf, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]


def test_compress_takes_each_blocks_dearest_or_cheapest_cell():
    cost = np.arange(1, 31, dtype=np.float32).reshape(5, 6)  # 5 x 6 by 2: a ragged last row
    cost[0, 1] = np.inf
    hard = compress(cost, 2)
    soft = compress(cost, 2, optimistic=True)
    assert hard.dtype == np.float32 and hard.shape == (3, 3) and soft.shape == (3, 3)
    for i in range(3):
        for j in range(3):
            block = cost[2 * i : 2 * i + 2, 2 * j : 2 * j + 2]
            outside = block.shape != (2, 2)
            assert hard[i, j] == (math.inf if outside else block.max())
            assert soft[i, j] == block.min()
    assert hard[0, 0] == math.inf and soft[0, 0] == 1.0
    assert compress(cost, 1) is cost
    three = compress(cost, 3)
    assert three.shape == (2, 2)
    assert three[0, 0] == math.inf and three[0, 1] == 18.0 and np.isinf(three[1]).all()


def test_decompress_gives_each_blocks_centre_cell_inside_the_grid():
    cells = np.array([[0, 0], [1, 2], [3, 3]], dtype=np.int64)
    # by 3 on a 10 x 11 grid: centres 3 k + 1, the last row's 10 clipped to 9
    got = decompress(cells, 3, (10, 11))
    assert got.dtype == np.int64
    assert got.tolist() == [[1, 1], [4, 7], [9, 10]]
    assert decompress(cells, 4, (16, 20)).tolist() == [[2, 2], [6, 10], [14, 14]]
    assert decompress(cells, 1, (4, 4)).tolist() == [[0, 0], [1, 2], [3, 3]]
