"""The occupancy grid: traversal, log-odds update and clamping, the prior, the contract's layout."""

import itertools
import math

import numpy as np
import pytest

from services.mapper.grid import (
    GridGeometry,
    GridParams,
    beam_cells,
    logit,
    occupancy_percent,
    prior,
    update,
)
from tests.conftest import square_room
from worlds import load_world

GEOMETRY = GridGeometry(origin_x=0.0, origin_y=0.0, resolution=0.1, width=40, height=30)


def cells_of(flat):
    return {(int(i) // GEOMETRY.width, int(i) % GEOMETRY.width) for i in flat}


def test_a_beam_along_a_row_frees_the_cells_before_its_return_and_marks_the_return():
    # from the centre of cell (5, 2) along +x, 1.0 m: cells (5, 2) .. (5, 11) free, (5, 12) hit
    pose = (0.25, 0.55, 0.0)
    free, hit = beam_cells(GEOMETRY, pose, np.array([1.0]), np.array([0.0]), 10.0, 3.0)
    assert cells_of(hit) == {(5, 12)}
    assert cells_of(free) == {(5, c) for c in range(2, 12)}


def test_a_diagonal_beam_visits_every_cell_it_crosses_4_connected():
    pose = (0.05, 0.05, 0.0)
    free, hit = beam_cells(
        GEOMETRY, pose, np.array([math.hypot(0.7, 0.7)]), np.array([math.pi / 4]), 10.0, 3.0
    )
    cells = sorted(cells_of(free) | cells_of(hit))
    # 4-connected: consecutive cells differ in one coordinate by one
    steps = {tuple(np.subtract(b, a)) for a, b in itertools.pairwise(cells)}
    assert steps <= {(0, 1), (1, 0)}
    assert cells[0] == (0, 0) and (7, 7) in cells_of(hit)


def test_no_return_clears_up_to_the_limit_and_marks_nothing():
    pose = (0.05, 1.55, 0.0)
    free, hit = beam_cells(GEOMETRY, pose, np.array([0.0]), np.array([0.0]), 10.0, 1.0)
    assert len(hit) == 0
    assert max(c for _, c in cells_of(free)) == 10  # 0.05 + 1.0 m lies in column 10


def test_log_odds_update_adds_and_clamps():
    params = GridParams()
    logodds = np.zeros((GEOMETRY.height, GEOMETRY.width))
    free, hit = np.array([0, 1]), np.array([2])
    for k in range(1, 30):
        update(logodds, free, hit, params)
        flat = logodds.reshape(-1)
        assert flat[0] == pytest.approx(max(k * params.free, params.clamp_min))
        assert flat[2] == pytest.approx(min(k * params.occupied, params.clamp_max))
    assert flat[3] == 0.0


def test_a_static_object_shows_within_a_second_and_a_trail_fades_within_a_few():
    # one cell seen free for long (at the lower clamp), then hit at every scan (30 a second):
    # occupied (p > 0.65) within a second; then seen free at every scan: under 0.65 within 3 s
    params = GridParams()
    logodds = np.full((GEOMETRY.height, GEOMETRY.width), params.clamp_min)
    cell, none = np.array([7]), np.array([], dtype=int)
    scans_to_show = 0
    while logodds.reshape(-1)[7] <= logit(0.65):
        update(logodds, none, cell, params)
        scans_to_show += 1
    for _ in range(100):  # a while longer: at the upper clamp
        update(logodds, none, cell, params)
    scans_to_fade = 0
    while logodds.reshape(-1)[7] >= logit(0.65):
        update(logodds, cell, none, params)
        scans_to_fade += 1
    assert scans_to_show <= 30 and scans_to_fade <= 90  # the targets; measured: 4 and 8 scans
    assert logodds.reshape(-1)[8] == params.clamp_min  # no other cell changed


def test_the_prior_marks_walls_likely_but_not_certainly_and_the_rest_unknown():
    world = square_room(4.0)
    params = GridParams()
    geometry = GridGeometry.around(world, params.resolution, params.margin)
    logodds = prior(world, geometry, params)
    rows, cols = geometry.cells(np.array([[2.0, 0.0], [0.0, 0.0]]))
    assert logodds[rows[0], cols[0]] == pytest.approx(logit(0.9))
    assert logodds[rows[1], cols[1]] == 0.0
    occupancy = occupancy_percent(logodds, logodds != 0)
    assert occupancy[rows[0], cols[0]] == 90 and occupancy[rows[1], cols[1]] == 255


def test_row_zero_is_at_origin_y():
    geometry = GridGeometry.around(load_world("hospital"), 0.05, 0.5)
    rows, cols = geometry.cells(np.array([[geometry.origin_x + 0.01, geometry.origin_y + 0.01]]))
    assert (rows[0], cols[0]) == (0, 0)
    np.testing.assert_allclose(
        geometry.centres(rows, cols)[0], [geometry.origin_x + 0.025, geometry.origin_y + 0.025]
    )
