"""The localizer's small decisions (services.localizer.localizer) on hand-made inputs: the
hand-over to tracking, when a view is new, the start area's slack, when a correction is due,
the recovery box, which search covers the whole map, how a weak lead is confirmed, and the
state it reports."""

import math

import numpy as np
import pytest

from common.world import world_from_dict
from services.localizer.localizer import Localizer, LocalizerParams
from services.localizer.search import SearchResult, grid_positions
from tests.conftest import square_room


def with_start_area():
    points = [
        {"x": -2, "y": -2}, {"x": 2, "y": -2}, {"x": 2, "y": 2}, {"x": -2, "y": 2},
        {"x": -1, "y": -1}, {"x": 0, "y": -1}, {"x": 0, "y": 0}, {"x": -1, "y": 0},
    ]  # fmt: skip
    return world_from_dict(
        {
            "points": points,
            "walls": [[0, 1], [1, 2], [2, 3], [3, 0]],
            "start_area": [[[4, 5], [5, 6], [6, 7], [7, 4]]],
        },
        "start_area_room",
    )


def result(pose, fit, runner_up, confident=False):
    return SearchResult(pose, fit, runner_up, None, confident, 10)


@pytest.fixture(scope="module")
def room_localizer():
    return Localizer(square_room(4.0))


def test_tracking_starts_from_the_pose_with_the_initial_spread(room_localizer):
    loc = Localizer(square_room(4.0), LocalizerParams(initial_std=(0.1, 0.2, 0.05)))
    loc.bad_since, loc.driven_since_good = 3.0, 2.5
    loc._start_tracking((1.0, -0.5, 0.3))
    assert loc.status == "tracking" and loc.mu.tolist() == [1.0, -0.5, 0.3]
    np.testing.assert_allclose(loc.sigma, np.diag([0.01, 0.04, 0.0025]))
    assert loc.bad_since is None and loc.last_good == (1.0, -0.5, 0.3)
    assert loc.driven_since_good == 0.0


def test_a_view_is_new_after_a_move_or_a_turn_inclusive(room_localizer):
    loc = room_localizer
    p = loc.params  # 0.2 m, 0.3 rad
    assert loc._new_view((0.0, 0.0, 0.0), (0.2, 0.0, 0.0))
    assert loc._new_view((0.0, 0.0, 0.0), (0.0, -0.2, 0.0))
    assert not loc._new_view((0.0, 0.0, 0.0), (0.12, 0.12, 0.29))
    assert loc._new_view((0.0, 0.0, 0.0), (0.0, 0.0, -p.confirm_turn))
    assert not loc._new_view((0.0, 0.0, 3.0), (0.0, 0.0, -3.0))  # 0.28 rad across pi
    assert loc._new_view((0.0, 0.0, 3.0), (0.0, 0.0, -2.95))  # 0.33 rad across pi


def test_near_the_start_area_is_inside_it_or_within_the_slack():
    loc = Localizer(with_start_area(), LocalizerParams(start_area_slack=0.25))
    assert loc._near_start_area((-0.5, -0.5, 0.0))
    assert loc._near_start_area((0.25, -0.5, 0.0))  # exactly the slack outside
    assert not loc._near_start_area((0.3, -0.5, 0.0))
    assert not loc._near_start_area((-0.5, 0.3, 0.0))
    assert not Localizer(square_room(4.0))._near_start_area((0.0, 0.0, 0.0))


def test_a_correction_is_due_after_a_move_a_turn_or_a_while():
    params = LocalizerParams(correct_distance=0.125, correct_angle=0.125, correct_interval=0.2)
    loc = Localizer(square_room(4.0), params)
    assert loc._correction_due(0.0, (0.0, 0.0, 0.0))  # never corrected
    loc.last_correction = (1.0, (1.0, 1.0, 0.5))
    assert not loc._correction_due(1.1, (1.0625, 1.0625, 0.5625))
    assert loc._correction_due(1.1, (1.125, 1.0, 0.5))  # exactly 0.125 m
    assert loc._correction_due(1.1, (1.0, 0.875, 0.5))
    assert loc._correction_due(1.1, (1.0, 1.0, 0.375))  # exactly 0.125 rad
    assert loc._correction_due(1.1, (1.0, 1.0, 0.625))
    assert loc._correction_due(1.2, (1.0, 1.0, 0.5))  # 0.2 s
    assert loc._correction_due(1.0 + 6 / 30, (1.0, 1.0, 0.5))  # six ticks, to rounding
    assert not loc._correction_due(1.0 + 5 / 30, (1.0, 1.0, 0.5))


def test_the_recovery_box_grows_with_the_distance_driven(room_localizer):
    loc = room_localizer
    p = loc.params
    centre = np.array([0.0, 0.0])
    box = loc._box(centre, 0.0)
    expected = grid_positions(
        loc.field, centre - 1.0, centre + 1.0, p.search.position_step, p.search.clearance
    )
    np.testing.assert_array_equal(box, expected)
    grown = loc._box(centre, 2.0)  # 1 + 0.3 * 2 = 1.6 m
    assert grown[:, 0].max() == pytest.approx(1.6) and grown[:, 0].min() == pytest.approx(-1.6)


def test_which_search_covers_the_whole_map():
    loc = Localizer(with_start_area(), LocalizerParams(local_recover_s=2.0))
    assert not loc._wide(0.0)  # initializing, a start area to search first
    loc.start_area_failed = True
    assert loc._wide(0.0)
    assert Localizer(square_room(4.0))._wide(0.0)  # no start area
    loc.status, loc.lost_since = "lost", 10.0
    assert not loc._wide(11.9) and loc._wide(12.0)


def test_a_weak_lead_must_hold_over_confirm_views():
    loc = Localizer(square_room(4.0), LocalizerParams(confirm=3, weak_margin=0.02))
    assert loc._accept(None, (0.0, 0.0, 0.0)) is None
    assert loc._accept(result((1.0, 1.0, 0.0), 0.9, 0.1, True), (0.0, 0.0, 0.0)) == (1.0, 1.0, 0.0)
    assert loc.pending is None
    # below min_fit (0.7) or a lead under weak_margin: nothing, nothing pending
    assert loc._accept(result((1.0, 1.0, 0.0), 0.69, 0.0), (0.0, 0.0, 0.0)) is None
    assert loc.pending is None
    assert loc._accept(result((1.0, 1.0, 0.0), 0.8, 0.79), (0.0, 0.0, 0.0)) is None
    assert loc.pending is None
    # a weak lead (0.8 against 0.75): counted once per new view, accepted at the third
    weak = result((1.0, 1.0, 0.0), 0.8, 0.75)
    assert loc._accept(weak, (0.0, 0.0, 0.0)) is None and loc.pending is not None
    assert loc.pending[2] == 1
    assert loc._accept(weak, (0.0, 0.0, 0.1)) is None  # the same view: not counted
    assert loc.pending[2] == 1
    # the robot turned 0.5 rad in its odometry: the pose expected moves with it
    turned = result((1.0, 1.0, 0.5), 0.8, 0.75)
    assert loc._accept(turned, (0.0, 0.0, 0.5)) is None and loc.pending[2] == 2
    again = result((1.0, 1.0, 1.0), 0.8, 0.75)
    assert loc._accept(again, (0.0, 0.0, 1.0)) == (1.0, 1.0, 1.0) and loc.pending is None
    # another pose starts the count afresh
    loc._accept(weak, (0.0, 0.0, 0.0))
    loc._accept(result((-1.0, 1.0, 0.3), 0.8, 0.75), (0.0, 0.0, 0.3))
    assert loc.pending is not None and loc.pending[2] == 1


def test_the_state_names_what_it_knows():
    loc = Localizer(square_room(4.0))
    state = loc.state()
    assert state == {
        "status": "initializing",
        "landmarks": {"lines": len(loc.landmarks.lines), "corners": loc.landmarks.count},
        "searches": 0,
        "last_search_ms": 0.0,
        "last_search": None,
        "times_lost": 0,
        "corrections": 0,
    }
    loc.last_search = SearchResult((1.0, 2.0, 0.5), 0.91234, 0.51234, None, True, 42)
    loc.search_ms = 12.345
    assert loc.state()["last_search"] == {
        "pose": [1.0, 2.0, 0.5], "fit": 0.912, "runner_up": 0.512, "confident": True,
        "candidates": 42,
    }  # fmt: skip
    assert loc.state()["last_search_ms"] == 12.3
    assert math.isfinite(loc.state()["last_search_ms"])
