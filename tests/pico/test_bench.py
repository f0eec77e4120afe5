"""The mission benches' figures from run reports (pure: no run)."""

import math

import numpy as np
import pytest

from common.raycast import cast
from pico.bench import (
    add_ratios,
    peer_raycast,
    peer_rows,
    ratio_figures,
    ratio_text,
    split_segments,
)
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS


def report(world, success, sim_time_s, length_m):
    """A run report's fields the ratios read: a shortest path of ``length_m`` over the caps'
    best speed, 0.5 * sqrt(2) m/s, and over 0.5 m/s."""
    return {
        "world": world,
        "success": success,
        "sim_time_s": sim_time_s,
        "lower_bound_s": length_m / (0.5 * math.sqrt(2)),
        "lower_bound_05_s": length_m / 0.5,
    }


def test_a_runs_ratios_are_its_time_over_each_bound_and_a_failure_is_infinite():
    run = report("a", True, 10.0, 4.0)  # 4 m: 5.657 s at 0.7071 m/s, 8 s at 0.5 m/s
    add_ratios(run)
    assert run["ratio"] == pytest.approx(10.0 / 5.656854, rel=1e-6)
    assert run["ratio_05"] == pytest.approx(10.0 / 8.0)
    failed = report("b", False, 10.0, 4.0)
    add_ratios(failed)
    assert failed["ratio"] == math.inf and failed["ratio_05"] == math.inf


def test_a_suites_median_and_max_against_both_bounds():
    runs = [report("a", True, 10.0, 4.0), report("b", True, 12.0, 4.0), report("c", True, 9, 4)]
    for run in runs:
        add_ratios(run)
    figures = ratio_figures(runs)
    # times 9, 10, 12 s over 8 s (0.5 m/s): median 1.25, max 1.5
    assert figures["median_ratio_05"] == pytest.approx(1.25)
    assert figures["max_ratio_05"] == pytest.approx(1.5)
    # the true bound is shorter by sqrt(2): the same runs score sqrt(2) times as much
    assert figures["median_ratio"] == pytest.approx(1.25 * math.sqrt(2))
    assert figures["max_ratio"] == pytest.approx(1.5 * math.sqrt(2))
    text = ratio_text({**figures, "worst": [{"world": "b"}]})
    assert text == "median 1.77, max 2.12 (b; against 0.5 m/s: median 1.25, max 1.50)"


def test_split_segments_cuts_each_segment_into_equal_collinear_pieces_in_order() -> None:
    segments = np.array([[0.0, 0.0, 4.0, 0.0], [1.0, 1.0, 1.0, -2.0]])
    pieces = split_segments(segments, 4)
    assert pieces.shape == (8, 4)
    np.testing.assert_allclose(pieces[:4], [[0, 0, 1, 0], [1, 0, 2, 0], [2, 0, 3, 0], [3, 0, 4, 0]])
    np.testing.assert_allclose(pieces[4:, 1], [1.0, 0.25, -0.5, -1.25])  # each 0.75 m down
    np.testing.assert_allclose(pieces[4:, 3], [0.25, -0.5, -1.25, -2.0])
    np.testing.assert_allclose(pieces[4:, [0, 2]], 1.0)


# a square room 4 m wide around the laser: every beam hits a wall, split or not
ROOM = np.array(
    [[-2.0, -2.0, 2.0, -2.0], [2.0, -2.0, 2.0, 2.0], [2.0, 2.0, -2.0, 2.0], [-2.0, 2.0, -2.0, -2.0]]
)
POSE = (0.3, -0.4, 0.7)


def test_a_scan_of_split_walls_is_the_scan_of_the_walls() -> None:
    whole = cast(POSE, ROOM, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    split = cast(POSE, split_segments(ROOM, 7), ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    assert np.isfinite(whole).all()
    np.testing.assert_allclose(split, whole, rtol=1e-12)


def test_the_c_plus_plus_peer_casts_the_same_walls_or_its_row_says_it_is_missing() -> None:
    peer = peer_raycast()
    if peer is None:  # irsim-x is an optional peer of pico bench sim (not in the dev extras)
        (row,) = peer_rows({"cast_ms": 0.1})
        assert row[1:] == ("skipped", "not installed (pip install irsim-x)")
        return
    ours = cast(POSE, ROOM, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    np.testing.assert_allclose(peer(ROOM)(POSE), ours, atol=1e-4)  # its floats are 32-bit
    rows = peer_rows({"cast_ms": 0.1, "cast_ms_again": 0.3, "peer_ms": 0.1, "peer_split_ms": 2.0,
                       "split_cast_ms": 0.5})  # fmt: skip
    assert rows[0][2] == "this cast takes x2.00 its time (<= x1.0)"  # (0.1 + 0.3) / 2 / 0.1
    assert rows[1][2] == "this cast takes x0.25 its time"
