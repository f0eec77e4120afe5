"""The occupancy grid's parts (services.mapper.grid) on hand-worked cases: the geometry around a
world, cells, centres and the grid's edges, the rasterized segments, the prior with a cabinet,
which beams return, the flat marks of a grid wider than it is high, the update's clamps and
the contract's percentages."""

import math

import numpy as np
import pytest

from common.world import world_from_dict
from services.mapper.grid import (
    GridGeometry,
    GridParams,
    _mark,
    beam_cells,
    logit,
    occupancy_percent,
    prior,
    rasterize,
    update,
)

# 0.25 m cells, 8 wide and 4 high, the origin at (1, 2): binary-exact numbers throughout
WIDE = GridGeometry(origin_x=1.0, origin_y=2.0, resolution=0.25, width=8, height=4)


def cells(geometry: GridGeometry, flat: np.ndarray) -> set[tuple[int, int]]:
    return {(int(i) // geometry.width, int(i) % geometry.width) for i in flat}


def room_with_a_cabinet():
    points = [
        {"x": 0.0, "y": 1.5}, {"x": 3.0, "y": 1.5}, {"x": 3.0, "y": 3.5}, {"x": 0.0, "y": 3.5},
        {"x": 2.0, "y": 3.0}, {"x": 2.5, "y": 3.0}, {"x": 2.5, "y": 3.5}, {"x": 2.0, "y": 3.5},
    ]  # fmt: skip
    return world_from_dict(
        {
            "points": points,
            "walls": [[0, 1], [1, 2], [2, 3], [3, 0]],
            "cabinets": [[[4, 5], [5, 6], [6, 7], [7, 4]]],
            "sim": {"start": {"x": 1.0, "y": 2.5, "a": 0.0}},
        },
        "room",
    )


def test_logit_by_hand():
    assert logit(0.5) == 0.0
    assert logit(0.9) == pytest.approx(math.log(9.0))
    assert logit(0.2) == pytest.approx(-math.log(4.0))


def test_the_geometry_spans_the_walls_and_cabinets_plus_the_margin():
    world = room_with_a_cabinet()
    geometry = GridGeometry.around(world, 0.25, 0.5)
    assert (geometry.origin_x, geometry.origin_y) == (-0.5, 1.0)
    assert (geometry.width, geometry.height) == (16, 12)  # 4 m by 3 m
    assert isinstance(geometry.width, int) and isinstance(geometry.origin_x, float)
    # a size that is not a whole number of cells is rounded up
    odd = GridGeometry.around(world, 0.3, 0.0)
    assert (odd.width, odd.height) == (10, 7)  # 3 / 0.3 = 10, 2 / 0.3 = 6.7


def test_cells_centres_and_the_grids_edges():
    xy = np.array([[1.0, 2.0], [1.24, 2.26], [0.99, 1.99], [3.0, 3.0], [2.99, 2.99]])
    rows, cols = WIDE.cells(xy)
    assert rows.dtype == np.int64 and cols.dtype == np.int64
    assert rows.tolist() == [0, 1, -1, 4, 3] and cols.tolist() == [0, 0, -1, 8, 7]
    assert WIDE.inside(rows, cols).tolist() == [True, True, False, False, True]
    np.testing.assert_array_equal(
        WIDE.centres(np.array([0, 3]), np.array([0, 7])), [[1.125, 2.125], [2.875, 2.875]]
    )
    # a grid of cells in, a grid of centres out: (2, 3) cells, (2, 3, 2) centres
    rows2, cols2 = np.array([[0, 0, 0], [1, 1, 1]]), np.array([[0, 1, 2], [0, 1, 2]])
    grid = WIDE.centres(rows2, cols2)
    assert grid.shape == (2, 3, 2)
    assert grid[1, 2].tolist() == [1.625, 2.375] and grid[0, 1].tolist() == [1.375, 2.125]
    # each edge alone: row -1 and 4, column -1 and 8 are outside, 0, 3, 0 and 7 inside
    r = np.array([-1, 0, 3, 4, 0, 0, 0, 0])
    c = np.array([0, 0, 0, 0, -1, 0, 7, 8])
    assert WIDE.inside(r, c).tolist() == [False, True, True, False, False, True, True, False]


def test_a_segment_is_rasterized_into_every_cell_it_passes_and_none_outside():
    # along row 1 (y = 2.375) from x = 1.125 to 2.625: columns 0 to 6
    mask = rasterize(WIDE, np.array([[1.125, 2.375, 2.625, 2.375]]))
    assert mask.dtype == np.bool_ and mask.shape == (4, 8)
    assert {tuple(map(int, rc)) for rc in np.argwhere(mask)} == {(1, c) for c in range(7)}
    # a diagonal from (1.1, 2.1) to (1.9, 2.9): the cells of the diagonal and the ones it
    # clips between them, sampled at a quarter cell
    diagonal = rasterize(WIDE, np.array([[1.1, 2.1, 1.9, 2.9]]))
    assert {(0, 0), (1, 1), (2, 2), (3, 3)} <= {tuple(map(int, rc)) for rc in np.argwhere(diagonal)}
    # a short segment inside one cell, and one partly outside the grid
    assert np.argwhere(rasterize(WIDE, np.array([[1.3, 2.3, 1.4, 2.4]]))).tolist() == [[1, 1]]
    part = rasterize(WIDE, np.array([[0.0, 2.125, 1.6, 2.125]]))
    assert np.argwhere(part).tolist() == [[0, 0], [0, 1], [0, 2]]
    # two segments
    both = rasterize(WIDE, np.array([[1.125, 2.125, 1.125, 2.125], [2.875, 2.875, 2.875, 2.875]]))
    assert np.argwhere(both).tolist() == [[0, 0], [3, 7]]


def test_a_segment_across_x_0_is_sampled_along_its_length():
    grid = GridGeometry(origin_x=-1.0, origin_y=0.0, resolution=0.25, width=8, height=2)
    mask = rasterize(grid, np.array([[-0.5, 0.125, 0.5, 0.125]]))
    assert np.argwhere(mask).tolist() == [[0, c] for c in range(2, 7)]


def test_a_segment_of_a_cell_and_a_bit_reaches_the_next_cell():
    # from the middle of column 0 to just past column 1's start: quarter-cell samples
    mask = rasterize(WIDE, np.array([[1.125, 2.125, 1.26, 2.125]]))
    assert np.argwhere(mask).tolist() == [[0, 0], [0, 1]]


def test_the_prior_marks_the_cabinets_outline_as_well_as_the_walls():
    world = room_with_a_cabinet()
    params = GridParams(resolution=0.25, margin=0.5, prior_occupied=0.8)
    geometry = GridGeometry.around(world, params.resolution, params.margin)
    logodds = prior(world, geometry, params)
    assert logodds.shape == (12, 16)
    rows, cols = geometry.cells(np.array([[2.25, 3.0], [1.0, 2.5], [1.5, 1.5], [2.25, 3.25]]))
    assert logodds[rows, cols].tolist() == pytest.approx([math.log(4.0), 0.0, math.log(4.0), 0.0])


def test_which_beams_return_and_where_they_end():
    grid = GridGeometry(origin_x=0.0, origin_y=0.0, resolution=0.25, width=16, height=8)
    pose = (0.125, 1.125, 0.0)  # the centre of cell (4, 0)
    # 0 and beyond range_max are no return (cleared to 1 m); exactly range_max returns
    ranges = np.array([0.0, 2.5, 3.0, 3.5])
    angles = np.zeros(4)
    free, hit = beam_cells(grid, pose, ranges, angles, 3.0, 1.0)
    # returns at x = 2.625 (column 10) and 3.125 (column 12)
    assert cells(grid, hit) == {(4, 10), (4, 12)}
    assert cells(grid, free) == {(4, c) for c in range(12) if c != 10}


def test_beams_turn_with_the_pose_and_end_at_the_range():
    grid = GridGeometry(origin_x=0.0, origin_y=0.0, resolution=0.25, width=16, height=16)
    # facing +y, a beam at -pi/2 relative points along +x; one at 0 along +y
    pose = (1.125, 1.125, math.pi / 2)
    free, hit = beam_cells(grid, pose, np.array([1.0, 0.5]), np.array([-math.pi / 2, 0.0]), 5, 3)
    assert cells(grid, hit) == {(4, 8), (6, 4)}
    assert cells(grid, free) == {(4, 4), (4, 5), (4, 6), (4, 7), (5, 4)}
    assert free.dtype == np.int64 and hit.dtype == np.int64
    # a return off the grid is marked nowhere, its way is still cleared to the edge
    free, hit = beam_cells(grid, pose, np.array([10.0]), np.array([-math.pi / 2]), 20, 3)
    assert len(hit) == 0 and cells(grid, free) == {(4, c) for c in range(4, 16)}


def test_a_cell_hit_by_one_beam_and_passed_by_another_is_occupied():
    grid = GridGeometry(origin_x=0.0, origin_y=0.0, resolution=0.25, width=16, height=8)
    pose = (0.125, 1.125, 0.0)
    free, hit = beam_cells(grid, pose, np.array([1.0, 2.0]), np.zeros(2), 5.0, 1.0)
    assert cells(grid, hit) == {(4, 4), (4, 8)}
    assert (4, 4) not in cells(grid, free)


def test_marks_are_flat_indices_row_by_width():
    mask = _mark(WIDE, np.array([[1.125, 2.875], [2.875, 2.125], [0.5, 2.1], [9.0, 9.0]]))
    assert mask.shape == (32,) and mask.dtype == np.bool_
    assert np.flatnonzero(mask).tolist() == [7, 24]  # (0, 7) and (3, 0)


def test_the_update_adds_and_clamps_at_both_ends():
    params = GridParams(free=-0.5, occupied=1.0, clamp_min=-1.25, clamp_max=2.5)
    logodds = np.array([[0.0, -1.0, 0.0, 2.0], [0.5, 0.5, 0.5, 0.5]])
    update(logodds, np.array([0, 1, 4]), np.array([2, 3]), params)
    assert logodds.tolist() == [[-0.5, -1.25, 1.0, 2.5], [0.0, 0.5, 0.5, 0.5]]


def test_occupancy_percent_rounds_the_probability_and_marks_the_unseen():
    logodds = np.array([[0.0, math.log(9.0), -math.log(9.0)], [50.0, -50.0, math.log(3.0)]])
    seen = np.array([[True, True, True], [True, True, False]])
    got = occupancy_percent(logodds, seen)
    assert got.dtype == np.uint8
    assert got.tolist() == [[50, 90, 10], [100, 0, 255]]
    # 1 / (1 + e^-l) = 0.625 exactly at l = log(5 / 3): rounds to 62 (half to even)
    assert occupancy_percent(np.array([math.log(5 / 3)]), np.array([True])).tolist() == [62]
