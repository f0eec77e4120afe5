"""The localizer (services.localizer.localizer) a step at a time, on scans ray-cast in small
rooms at known poses: what a new localizer holds, which search each status runs and what it
takes from it, a hint checked against the scan and the whole map, the fusion of lines and
corners, the fit check that marks it lost, and the estimate each step returns. No middleware,
no clock: the time a search took is read from a clock the test steps by hand."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from common.features import scan_points
from common.geometry import XYA, FloatArray, compose, point_segment_distance, relative
from common.raycast import cast
from common.world import World, world_from_dict
from services.localizer import ekf
from services.localizer import localizer as localizer_module
from services.localizer.localizer import Localizer, LocalizerParams
from services.localizer.observations import Observations, observe
from services.localizer.search import (
    LaserScan,
    SearchParams,
    SearchResult,
    grid_positions,
    positions_in_polygon,
)
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS, RANGE_MAX, RANGE_MIN
from tests.conftest import door_room, square_room

ODOM: XYA = (0.0, 0.0, 0.0)


def room() -> World:
    """A 4 x 4 m room centred on the origin with an inner wall from (0, -2) up to (0, 0), so
    that no turn of it looks the same; its start area the square -1.5 .. -0.5 on both axes."""
    xy = [(-2, -2), (2, -2), (2, 2), (-2, 2), (0, -2), (0, 0),
          (-1.5, -1.5), (-0.5, -1.5), (-0.5, -0.5), (-1.5, -0.5)]  # fmt: skip
    raw = {
        "points": [{"x": x, "y": y} for x, y in xy],
        "walls": [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5]],
        "start_area": [[[6, 7], [7, 8], [8, 9], [9, 6]]],
    }
    return world_from_dict(raw, "inner_wall_start_room")


ROOM = room()
IN_START = (-1.0, -1.0, 0.5)  # inside the start area
OUTSIDE = (1.0, 1.0, -2.0)  # in the other half of the room, far from the start area


def scan_at(pose: XYA, walls: FloatArray = ROOM.walls) -> LaserScan:
    """The sim's laser at ``pose`` among ``walls``, exact (no noise), 0 where nothing is hit."""
    ranges = cast(pose, walls, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
    return LaserScan(
        np.where(ranges <= RANGE_MAX, ranges, 0.0), ANGLE_MIN, ANGLE_INCREMENT, RANGE_MIN, RANGE_MAX
    )


def points_of(scan: LaserScan) -> FloatArray:
    return scan_points(
        scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
    )[0]


def observations_of(scan: LaserScan, params: LocalizerParams) -> Observations:
    points, beams = scan_points(
        scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
    )
    return observe(
        points,
        beams,
        len(scan.ranges),
        scan.angle_min,
        scan.angle_increment,
        params.features,
        params.observations,
    )


def near(pose: Any, truth: XYA, position: float = 0.002, yaw: float = 0.002) -> bool:
    dx, dy = float(pose[0]) - truth[0], float(pose[1]) - truth[1]
    turn = abs(math.remainder(float(pose[2]) - truth[2], 2 * math.pi))
    return math.hypot(dx, dy) < position and turn < yaw


Searches = list[tuple[FloatArray, SearchParams]]


def spy_searches(loc: Localizer, monkeypatch: pytest.MonkeyPatch) -> Searches:
    """Every grid the localizer searches (its positions and parameters), the search still run."""
    calls: Searches = []
    run = loc._run_search

    def spy(
        scan: LaserScan, points: FloatArray, positions: FloatArray, params: SearchParams
    ) -> SearchResult | None:
        calls.append((positions, params))
        return run(scan, points, positions, params)

    monkeypatch.setattr(loc, "_run_search", spy)
    return calls


class SteppedClock:
    """A stand-in for the ``time`` module: each reading 0.25 s after the one before."""

    def __init__(self) -> None:
        self.now = 100.0

    def perf_counter(self) -> float:
        self.now += 0.25
        return self.now


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> SteppedClock:
    stepped = SteppedClock()
    monkeypatch.setattr(localizer_module, "time", stepped)
    return stepped


def whole_map_grid(loc: Localizer, low: tuple[float, float], high: tuple[float, float]) -> Any:
    g = loc.params.global_search
    return grid_positions(loc.field, np.array(low), np.array(high), g.position_step, g.clearance)


def box_grid(loc: Localizer, centre: tuple[float, float], half: float) -> Any:
    p = loc.params.search
    c = np.array(centre)
    return grid_positions(loc.field, c - half, c + half, p.position_step, p.clearance)


# --- a new localizer --------------------------------------------------------------------------


def test_a_new_localizer_holds_no_pose_and_has_counted_nothing() -> None:
    loc = Localizer(ROOM)
    assert loc.status == "initializing"
    assert loc.mu.tolist() == [0.0, 0.0, 0.0]
    # a spread of about 32 m on x and y, and the heading anywhere on the circle
    np.testing.assert_array_equal(loc.sigma, np.diag([1e3, 1e3, math.pi**2]))
    assert loc.odom is None and loc.last_good is None and loc.bad_since is None
    assert loc.pending is None and loc.last_search is None and loc.last_correction is None
    assert loc.hint is None and loc.start_area_failed is False
    assert loc.driven_since_good == 0.0 and loc.beyond == 0.0
    assert loc.lost_since == -math.inf and loc.last_search_stamp == -math.inf
    assert (loc.searches, loc.times_lost, loc.corrections, loc.search_ms) == (0, 0, 0, 0.0)
    assert loc.doors.shape == (0, 4)


def test_the_doors_are_kept_apart_and_in_the_field_a_scan_is_fitted_to() -> None:
    loc = Localizer(door_room(1.0, 0.5, -1.0))
    np.testing.assert_array_equal(loc.doors, [[1.0, -0.5, 1.0, 0.5]])
    # a point on the door fits (closed or open); 0.5 m before it, 0.5 m from the nearest
    assert loc.field.lookup(np.array([[1.0, 0.0], [0.5, 0.0]])).tolist() == [0.0, 0.5]
    # without doors nothing more: the middle of a 4 x 4 room is 2 m from every wall
    assert Localizer(square_room(4.0)).field.lookup(np.array([[0.0, 0.0]])).tolist() == [2.0]


# --- which search, and what is taken from it ---------------------------------------------------


def test_a_first_scan_in_the_start_area_is_searched_for_there_and_tracked_at_once(
    monkeypatch: pytest.MonkeyPatch, clock: SteppedClock
) -> None:
    loc = Localizer(ROOM)
    searched = spy_searches(loc, monkeypatch)
    estimate = loc.step(0.0, scan_at(IN_START), ODOM)
    assert estimate.status == "tracking" and estimate.corrected and near(estimate.mu, IN_START)
    ((positions, params),) = searched
    p = loc.params.search
    assert ROOM.start_area is not None
    area = positions_in_polygon(loc.field, ROOM.start_area, p.position_step, p.clearance)
    np.testing.assert_array_equal(positions, area)
    assert params == p
    assert loc.searches == 1 and not loc.start_area_failed and loc.last_search_stamp == 0.0
    assert loc.last_search is not None and near(loc.last_search.pose, IN_START)
    assert loc.search_ms == 250.0  # two readings of the clock, 0.25 s apart


def test_a_scan_that_fits_outside_the_start_area_is_searched_for_over_the_whole_map_next(
    monkeypatch: pytest.MonkeyPatch, clock: SteppedClock
) -> None:
    loc = Localizer(ROOM)
    searched = spy_searches(loc, monkeypatch)
    scan = scan_at(OUTSIDE)
    first = loc.step(0.0, scan, ODOM)
    # nothing in the start area fits: the best guess is reported, not trusted
    assert first.status == "initializing" and not first.corrected and first.stamp == 0.0
    assert loc.last_search is not None and not loc.last_search.confident
    np.testing.assert_array_equal(first.mu, loc.last_search.pose)
    np.testing.assert_array_equal(first.sigma, np.diag([1e3, 1e3, math.pi**2]))
    assert loc.start_area_failed and loc.last_search_stamp == -math.inf and loc.searches == 1
    # the very next scan (not a second later): the whole map, on its own coarser grid
    second = loc.step(1 / 30, scan, ODOM)
    assert second.status == "tracking" and near(second.mu, OUTSIDE)
    assert len(searched) == 2 and searched[1][1] == loc.params.global_search
    np.testing.assert_array_equal(searched[1][0], whole_map_grid(loc, (-2.0, -2.0), (2.0, 2.0)))
    assert loc.searches == 2 and loc.last_search_stamp == 1 / 30 and loc.search_ms == 250.0
    assert loc.last_search is not None and near(loc.last_search.pose, OUTSIDE)


def test_a_whole_map_search_that_is_not_sure_is_retried_after_global_retry_s() -> None:
    # a square room looks the same turned by a quarter: the whole map is never sure
    params = LocalizerParams(retry_s=0.5, global_retry_s=1.0)
    loc = Localizer(square_room(4.0), params)
    scan = scan_at((0.8, 0.5, 0.3), square_room(4.0).walls)
    counts = []
    for stamp in (0.0, 0.5, 0.9, 1.0, 1.5):
        estimate = loc.step(stamp, scan, (0.1 * stamp, 0.0, 0.0))  # odometry drifts on
        assert estimate.status == "initializing" and not estimate.corrected
        assert estimate.stamp == stamp
        np.testing.assert_array_equal(estimate.sigma, np.diag([1e3, 1e3, math.pi**2]))
        assert loc.last_search is not None and not loc.last_search.confident
        np.testing.assert_array_equal(estimate.mu, loc.last_search.pose)
        counts.append(loc.searches)
    assert counts == [1, 1, 1, 2, 2]
    assert loc.last_search_stamp == 1.0 and loc.driven_since_good == 0.0
    assert loc.start_area_failed is False  # there is none to fail


def lost_at(loc: Localizer, pose: XYA, since: float, driven: float) -> None:
    """The localizer tracked ``pose`` and has been lost since ``since``, ``driven`` m ago."""
    loc._start_tracking(pose)
    loc.status, loc.lost_since, loc.driven_since_good = "lost", since, driven


def test_lost_the_box_around_the_estimate_is_searched_then_after_a_while_the_whole_map(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the robot was carried from the start area to the other half: the box misses it
    params = LocalizerParams(recover_radius=0.3, recover_growth=0.2, local_recover_s=2.0)
    loc = Localizer(ROOM, params)
    lost_at(loc, IN_START, since=10.0, driven=1.0)
    searched = spy_searches(loc, monkeypatch)
    scan = scan_at(OUTSIDE)
    statuses, counts = [], []
    for stamp in (10.0, 10.25, 10.5, 11.0, 11.25, 11.5, 12.0, 12.25, 12.5):
        estimate = loc.step(stamp, scan, ODOM)
        statuses.append(estimate.status)
        counts.append(loc.searches)
        if estimate.status == "lost":  # the estimate stays where it was, not the best guess
            assert estimate.mu.tolist() == list(IN_START) and not estimate.corrected
            assert estimate.stamp == stamp
            assert estimate.sigma.shape == (3, 3)
    assert statuses == ["lost"] * 8 + ["tracking"]
    # the box every retry_s (0.5 s); from lost_since + 2 s the whole map, global_retry_s (1 s)
    # after the last search
    assert counts == [1, 1, 2, 3, 3, 4, 4, 4, 5]
    box = box_grid(loc, IN_START[:2], 0.3 + 0.2 * 1.0)  # grown by the distance driven
    for positions, used in searched[:4]:
        np.testing.assert_array_equal(positions, box)
        assert used == loc.params.search
    assert len(searched) == 5 and searched[4][1] == loc.params.global_search
    np.testing.assert_array_equal(searched[4][0], whole_map_grid(loc, (-2.0, -2.0), (2.0, 2.0)))
    assert near(loc.mu, OUTSIDE)


def test_lost_a_pose_found_in_the_box_is_taken_once_the_whole_map_agrees(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    loc = Localizer(ROOM, LocalizerParams(recover_radius=0.3, recover_growth=0.0))
    truth = (-0.8, -1.1, 0.6)
    lost_at(loc, (-1.0, -1.0, 0.5), since=5.0, driven=0.0)  # 0.22 m and 0.1 rad off
    searched = spy_searches(loc, monkeypatch)
    estimate = loc.step(5.0, scan_at(truth), ODOM)
    assert estimate.status == "tracking" and estimate.corrected and near(estimate.mu, truth)
    assert [used for _, used in searched] == [loc.params.search, loc.params.global_search]
    np.testing.assert_array_equal(searched[0][0], box_grid(loc, (-1.0, -1.0), 0.3))
    assert loc.last_search is not None and near(loc.last_search.pose, truth)


# --- a hint from before a restart, and a pose checked against the whole map ---------------------


def spy_boxes(loc: Localizer, monkeypatch: pytest.MonkeyPatch) -> list[tuple[FloatArray, float]]:
    """The centre and distance driven of every box the localizer searches."""
    calls: list[tuple[FloatArray, float]] = []
    box = loc._box

    def spy(centre: FloatArray, driven: float) -> FloatArray:
        calls.append((centre, driven))
        return box(centre, driven)

    monkeypatch.setattr(loc, "_box", spy)
    return calls


def test_a_hint_that_fits_is_taken_moved_on_by_the_odometry_since(
    monkeypatch: pytest.MonkeyPatch, clock: SteppedClock
) -> None:
    loc = Localizer(ROOM, LocalizerParams(recover_radius=0.3))
    then = (5.0, -3.0, 1.0)  # odometry when the pose was saved: its own frame
    now = compose(then, (0.3, 0.4, 0.2))  # 0.5 m driven and 0.2 rad turned since
    loc.resume((-1.0, -1.0, 0.0), then)
    boxes = spy_boxes(loc, monkeypatch)
    truth = (-0.7, -0.6, 0.2)  # (-1, -1, 0) moved on by (0.3, 0.4, 0.2)
    estimate = loc.step(0.0, scan_at(truth), now)
    assert estimate.status == "tracking" and near(estimate.mu, truth)
    ((centre, driven),) = boxes
    np.testing.assert_allclose(centre, [-0.7, -0.6], atol=1e-12)
    assert driven == pytest.approx(0.5, abs=1e-12)
    assert loc.hint is None and loc.searches == 1 and not loc.start_area_failed
    assert loc.last_search is not None and near(loc.last_search.pose, truth)
    assert loc.search_ms == 250.0


def test_a_hint_that_does_not_fit_is_dropped_and_the_next_scan_searched_for_as_without() -> None:
    loc = Localizer(ROOM, LocalizerParams(recover_radius=0.3))
    loc.resume(OUTSIDE, ODOM)  # the robot stands in the start area
    scan = scan_at(IN_START)
    first = loc.step(0.0, scan, ODOM)
    assert first.status == "initializing" and loc.hint is None and loc.searches == 1
    assert loc.last_search_stamp == -math.inf and not loc.start_area_failed
    second = loc.step(1 / 30, scan, ODOM)
    assert second.status == "tracking" and near(second.mu, IN_START) and loc.searches == 2
    # handed a hint again, as by a second restart: each search counts once
    loc.resume(IN_START, ODOM)
    loc.status = "initializing"
    assert loc.step(1.0, scan, ODOM).status == "tracking" and loc.searches == 3


def test_a_hint_that_fits_nowhere_with_confidence_is_dropped_even_if_the_map_is_not_sure() -> None:
    # in a square room the whole map is never sure; around the hint the scan fits badly
    world = square_room(4.0)
    loc = Localizer(world, LocalizerParams(recover_radius=0.2))
    loc.resume((0.0, 0.0, 0.0), ODOM)
    loc.step(0.0, scan_at((0.8, 0.5, 0.3), world.walls), ODOM)
    assert loc.status == "initializing" and loc.searches == 1
    assert loc.last_search is not None and not loc.last_search.confident


def scripted_whole_map(
    loc: Localizer, monkeypatch: pytest.MonkeyPatch, result: SearchResult | None
) -> None:
    monkeypatch.setattr(loc, "_whole_map", lambda scan, points: result)


@pytest.mark.parametrize(
    ("whole", "taken"),
    [
        (None, True),
        (SearchResult(OUTSIDE, 0.95, 0.5, None, True, 10), False),  # sure of another pose
        (SearchResult(OUTSIDE, 0.75, 0.7, None, False, 10), True),  # another, not sure
        (SearchResult((-1.05, -1.0, 0.5), 0.95, 0.5, None, True, 10), True),  # the same pose
    ],
)
def test_a_hint_that_fits_is_dropped_only_when_the_whole_map_is_sure_of_another_pose(
    monkeypatch: pytest.MonkeyPatch, whole: SearchResult | None, taken: bool
) -> None:
    loc = Localizer(ROOM, LocalizerParams(recover_radius=0.3))
    scripted_whole_map(loc, monkeypatch, whole)
    loc.resume(IN_START, ODOM)
    loc.step(0.0, scan_at(IN_START), ODOM)
    assert (loc.status == "tracking") == taken
    assert (loc.last_search_stamp == -math.inf) == (not taken)  # dropped: search at once


def test_a_pose_found_around_a_lost_estimate_is_checked_against_the_whole_map() -> None:
    loc = Localizer(ROOM)  # recover_fit 0.9
    scan = scan_at(OUTSIDE)
    points = points_of(scan)
    fits = SearchResult(OUTSIDE, 0.95, 0.2, None, True, 10)
    assert loc._verified(scan, points, fits) is fits  # the whole map agrees
    wrong = SearchResult(IN_START, 0.95, 0.2, None, True, 10)  # a box that missed the robot
    found = loc._verified(scan, points, wrong)
    assert found is not None and found.confident and near(found.pose, OUTSIDE)
    assert loc._verified(scan, points, None) is None
    at_bound = SearchResult(OUTSIDE, 0.9, 0.2, None, True, 10)
    assert loc._verified(scan, points, at_bound) is at_bound  # recover_fit itself is enough
    below = SearchResult(OUTSIDE, 0.89, 0.2, None, True, 10)
    assert loc._verified(scan, points, below) is None


def test_a_pose_found_around_a_lost_estimate_is_refused_when_the_map_is_not_sure() -> None:
    world = square_room(4.0)
    loc = Localizer(world)
    scan = scan_at((0.8, 0.5, 0.3), world.walls)
    fits = SearchResult((0.8, 0.5, 0.3), 1.0, 0.2, None, True, 10)
    assert loc._verified(scan, points_of(scan), fits) is None


def test_the_whole_map_is_the_box_of_its_walls_on_the_coarse_grid() -> None:
    # a 4 x 2 m room from (1, 3): x and y spans differ, and neither starts at 0
    # (its first wall from its south-east corner, so that no wall end alone gives the box)
    walls = {"points": [{"x": 5, "y": 3}, {"x": 5, "y": 5}, {"x": 1, "y": 5}, {"x": 1, "y": 3}],
             "walls": [[0, 1], [1, 2], [2, 3], [3, 0]]}  # fmt: skip
    loc = Localizer(world_from_dict(walls, "wide_room"))
    positions = loc._global_positions()
    # 0.2 m apart, at least 0.12 m from the walls: all but the border rows and columns
    xs = {round(x, 6) for x in positions[:, 0]}
    ys = {round(y, 6) for y in positions[:, 1]}
    assert xs == {round(1.0 + 0.2 * k, 6) for k in range(1, 20)}
    assert ys == {round(3.0 + 0.2 * k, 6) for k in range(1, 10)}
    assert len(positions) == 19 * 9


# --- fusing lines and corners ------------------------------------------------------------------


def in_world(xy: FloatArray, pose: XYA) -> FloatArray:
    """Robot-frame points ``(N, 2)`` at ``pose``, in the world."""
    return np.array([compose(pose, (float(x), float(y), 0.0))[:2] for x, y in xy]).reshape(-1, 2)


def hand_made(
    lines: list[tuple[float, float, float, float]] | None = None,
    points: list[tuple[float, float, str]] | None = None,
    line_z: tuple[float, float] = (2.0, 0.0),
) -> Observations:
    """Observations seen from the origin facing +x: measured lines ``(x1, y1, x2, y2)`` of the
    room's east wall x = 2 (so rho 2, alpha 0, unless ``line_z`` says otherwise), and corners
    ``(x, y, kind)``; 1 cm spreads."""
    lines, points = lines or [], points or []
    xy = np.array([(x, y) for x, y, _ in points]).reshape(-1, 2)
    return Observations(
        points=xy,
        kinds=np.array([k for _, _, k in points], dtype=np.str_),
        point_z=np.column_stack([np.hypot(*xy.T), np.arctan2(xy[:, 1], xy[:, 0])]),
        point_q=np.tile(np.diag([1e-4, 1e-4]), (len(points), 1, 1)),
        line_z=np.tile(line_z, (len(lines), 1)),
        line_q=np.tile(np.diag([1e-4, 1e-4]), (len(lines), 1, 1)),
        line_segments=np.array(lines).reshape(-1, 4),
        segments=[],
    )


@pytest.fixture(scope="module")
def square() -> Localizer:
    return Localizer(square_room(4.0))


def at_origin(loc: Localizer, mu: XYA = ODOM) -> Localizer:
    loc._start_tracking(mu)
    return loc


EAST = 1  # the wall from (2, -2) to (2, 2) of the square room


def test_each_line_is_matched_to_the_wall_it_overlaps_by_enough(square: Localizer) -> None:
    loc = at_origin(square)
    assert loc.landmarks.segments[EAST].tolist() == [2.0, -2.0, 2.0, 2.0]
    empty = loc._fuse_lines(hand_made())
    assert empty.dtype == np.int64 and empty.tolist() == []
    assert loc._fuse_lines(hand_made([(2.0, -1.0, 2.0, 1.0)])).tolist() == [EAST]
    # a wall seen in two pieces (something in front of its middle): both pieces are its
    two = [(2.0, -1.5, 2.0, -0.5), (2.0, 0.5, 2.0, 1.5)]
    assert loc._fuse_lines(hand_made(two)).tolist() == [EAST, EAST]
    # a line that runs on past the wall's end must overlap it by 0.2 m, or by half its
    # length when shorter than 0.4 m (exactly that is enough)
    assert loc._fuse_lines(hand_made([(2.0, 1.7, 2.0, 2.7)])).tolist() == [EAST]  # 0.3 of 1
    assert loc._fuse_lines(hand_made([(2.0, 1.85, 2.0, 2.85)])).tolist() == [-1]  # 0.15 of 1
    assert loc._fuse_lines(hand_made([(2.0, 1.875, 2.0, 2.125)])).tolist() == [EAST]  # half
    assert loc._fuse_lines(hand_made([(2.0, 1.9, 2.0, 2.15)])).tolist() == [-1]  # 0.1 of 0.25
    # seen from where the estimate is: 1 m further along the wall, the line is off its end
    shifted = at_origin(Localizer(square_room(4.0)), (0.0, 1.0, 0.0))
    assert shifted._fuse_lines(hand_made([(2.0, 1.0, 2.0, 1.5)])).tolist() == [-1]
    # the same along the north wall y = 2 (index 2), from 1 m east of the origin
    east = at_origin(Localizer(square_room(4.0)), (1.0, 0.0, 0.0))
    north = (2.0, math.pi / 2)
    assert east._fuse_lines(hand_made([(0.2, 2.0, 1.0, 2.0)], line_z=north)).tolist() == [2]
    assert east._fuse_lines(hand_made([(1.2, 2.0, 2.2, 2.0)], line_z=north)).tolist() == [-1]


def test_a_matched_line_pulls_the_estimate_across_it_as_the_kalman_gain_says() -> None:
    loc = at_origin(Localizer(square_room(4.0)), (0.03, 0.0, 0.0))  # 3 cm off along x
    loc._fuse_lines(hand_made([(2.0, -1.0, 2.0, 1.0)]))
    # x variance 0.03^2 against 0.01^2 for rho: the gain is 0.9, 3 cm off becomes 3 mm
    np.testing.assert_allclose(loc.mu, [0.003, 0.0, 0.0], atol=1e-12)
    assert loc.sigma[0, 0] == pytest.approx(1 / (1 / 0.03**2 + 1 / 0.01**2))


def test_the_maps_first_wall_pulls_the_estimate_like_any_other() -> None:
    loc = at_origin(Localizer(square_room(4.0)), (0.0, 0.03, 0.0))  # 3 cm off along y
    assert loc.landmarks.segments[0].tolist() == [-2.0, -2.0, 2.0, -2.0]  # y = -2
    south = hand_made([(-1.0, -2.0, 1.0, -2.0)], line_z=(2.0, -math.pi / 2))
    assert loc._fuse_lines(south).tolist() == [0]
    np.testing.assert_allclose(loc.mu, [0.0, 0.003, 0.0], atol=1e-12)  # the gain of 0.9


def corner_index(loc: Localizer, xy: tuple[float, float], kind: str = "concave") -> int:
    """The map's corner of ``kind`` at ``xy`` (a room's corner is concave inside, convex out)."""
    at = np.hypot(*(loc.landmarks.points - np.array(xy)).T) < 1e-9
    (index,) = np.flatnonzero(at & (loc.landmarks.kinds == kind))
    return int(index)


def test_each_corner_is_matched_to_a_visible_map_corner_of_its_kind(square: Localizer) -> None:
    loc = at_origin(square)
    ne, se = corner_index(loc, (2.0, 2.0)), corner_index(loc, (2.0, -2.0))
    empty = loc._fuse_points(hand_made())
    assert empty.dtype == np.int64 and empty.tolist() == []
    assert loc._fuse_points(hand_made(points=[(2.0, 2.0, "concave")])).tolist() == [ne]
    both = [(2.0, 2.0, "concave"), (2.0, -2.0, "concave")]
    assert loc._fuse_points(hand_made(points=both)).tolist() == [ne, se]
    # the kinds must agree
    assert loc._fuse_points(hand_made(points=[(2.0, 2.0, "convex")])).tolist() == [-1]
    # a corner behind the laser (135 degrees off, the field of view is 112): not seen
    behind = [(-2.0, 2.0, "concave"), (2.0, 2.0, "concave")]
    assert loc._fuse_points(hand_made(points=behind)).tolist() == [-1, ne]


def test_no_corner_is_matched_when_the_map_shows_none_in_view() -> None:
    loc = at_origin(Localizer(square_room(4.0), LocalizerParams(fov_half=0.5)))
    both = [(2.0, 2.0, "concave"), (2.0, -2.0, "concave")]
    unmatched = loc._fuse_points(hand_made(points=both))  # the corners 45 degrees off
    assert unmatched.dtype == np.int64 and unmatched.tolist() == [-1, -1]
    assert loc.mu.tolist() == [0.0, 0.0, 0.0]


def test_a_matched_corner_pulls_the_estimate_towards_where_it_was_seen_from() -> None:
    loc = at_origin(Localizer(square_room(4.0)), (0.02, -0.01, 0.0))
    loc._fuse_points(hand_made(points=[(2.0, 2.0, "concave"), (2.0, -2.0, "concave")]))
    assert math.hypot(loc.mu[0], loc.mu[1]) < 0.005  # was 2.2 cm off the origin


def test_the_maps_first_corner_pulls_the_estimate_like_any_other() -> None:
    # facing -x from near the origin: the corner (-2, -2) is 2 m ahead and 2 m to the left
    loc = at_origin(Localizer(square_room(4.0)), (0.02, -0.01, math.pi))
    assert corner_index(loc, (-2.0, -2.0)) == 0
    seen = hand_made(points=[(2.0, 2.0, "concave")])  # as from the origin, facing -x

    def off() -> float:  # how far the corner is from where the estimate expects it
        expected, _ = ekf.expected_points(loc.mu, loc.landmarks.points[:1])
        return float(np.linalg.norm(ekf.innovations(seen.point_z, expected)))

    before = off()
    assert loc._fuse_points(seen).tolist() == [0]
    assert off() < 0.5 * before


def test_lines_and_corners_of_a_scan_are_matched_to_the_walls_and_corners_they_lie_on() -> None:
    loc = Localizer(ROOM)
    truth = (-1.5, -0.2, -1.8)  # facing the south-west corner (-2, -2) and the south wall
    loc._start_tracking((-1.48, -0.21, -1.79))
    obs = observations_of(scan_at(truth), loc.params)
    lines = loc._fuse_lines(obs)
    ends = np.vstack(
        [in_world(obs.line_segments[:, :2], truth), in_world(obs.line_segments[:, 2:], truth)]
    )
    on = point_segment_distance(ends, ROOM.walls) < 0.01  # (2 L, walls)
    walls = [int(np.flatnonzero(on[k] & on[k + len(lines)])[0]) for k in range(len(lines))]
    assert lines.tolist() == walls and 0 in walls and len(set(walls)) == 3
    corners = loc._fuse_points(obs)
    seen = in_world(obs.points, truth)
    for k, j in enumerate(corners.tolist()):
        assert j >= 0 and obs.kinds[k] == loc.landmarks.kinds[j]
        assert math.hypot(*(seen[k] - loc.landmarks.points[j])) < 0.02
    assert 0 in corners.tolist()  # (-2, -2), the first corner of the map
    assert near(loc.mu, truth, 0.003, 0.003)  # was 2.2 cm and 0.01 rad off


def test_a_rooms_corner_seen_from_inside_is_concave_wherever_the_robot_stands() -> None:
    truth = (-1.0, -1.0, -2.0)  # the south-west corner (-2, -2) 0.36 rad right of ahead
    loc = Localizer(ROOM)
    obs = observations_of(scan_at(truth), loc.params)
    seen = in_world(obs.points, truth)
    (k,) = np.flatnonzero(np.hypot(*(seen - np.array([-2.0, -2.0])).T) < 0.02)
    assert obs.kinds[k] == "concave"
    loc._start_tracking(truth)
    assert loc._fuse_points(obs)[k] == corner_index(loc, (-2.0, -2.0))


# --- the fit check -----------------------------------------------------------------------------


def checked_at(pose: XYA, params: LocalizerParams | None = None) -> Localizer:
    loc = Localizer(ROOM, params)
    loc._start_tracking(pose)
    return loc


def check(loc: Localizer, scan: LaserScan, stamp: float) -> float:
    return loc._check(scan, points_of(scan), stamp)


def test_a_scan_that_fits_keeps_tracking_and_marks_the_pose_good() -> None:
    pose = (-1.2, -0.7, 0.4)
    loc = checked_at(pose)
    loc.bad_since, loc.driven_since_good, loc.last_good = 0.5, 2.0, None
    assert check(loc, scan_at(pose), 1.0) == 1.0  # every point on a wall
    assert loc.status == "tracking" and loc.beyond == 0.0 and loc.bad_since is None
    assert loc.last_good == pose and all(type(v) is float for v in loc.last_good)
    assert loc.driven_since_good == 0.0 and loc.times_lost == 0


def test_a_scan_that_stops_fitting_marks_the_localizer_lost_after_lost_after_s() -> None:
    loc = checked_at(IN_START)
    check(loc, scan_at(IN_START), 1.0)
    wrong = scan_at(OUTSIDE)  # carried off: the scan is of another place
    loc.mu = np.array([-0.9, -1.0, 0.5])  # odometry moved the estimate on meanwhile
    loc.driven_since_good = 0.1
    assert check(loc, wrong, 2.0) < 0.3
    assert loc.status == "tracking" and loc.bad_since == 2.0
    assert check(loc, wrong, 2.5) < 0.3
    assert loc.status == "tracking" and loc.bad_since == 2.0  # since the first bad scan
    assert loc.last_good == IN_START and loc.driven_since_good == 0.1
    loc.last_search_stamp = 1.5
    check(loc, wrong, 3.0)  # lost_after_s (1 s) exactly
    assert loc.state()["status"] == "lost" and loc.lost_since == 3.0 and loc.times_lost == 1
    assert loc.last_search_stamp == -math.inf and loc.bad_since is None  # search at once
    assert loc.last_good == IN_START
    # found again and lost again: counted twice
    loc._start_tracking(IN_START)
    check(loc, wrong, 4.0)
    check(loc, wrong, 5.0)
    assert loc.status == "lost" and loc.times_lost == 2 and loc.lost_since == 5.0


def beyond_share(scan: LaserScan, pose: XYA, walls: FloatArray, stride: int) -> float:
    """The share of every ``stride``-th beam that reaches 5 cm or more past the map's walls."""
    expected = cast(pose, walls, scan.angle_min, scan.angle_increment * stride, BEAMS // stride)
    measured = scan.ranges[::stride]
    return float(np.mean(measured > expected + 0.05))


def test_beams_through_walls_make_a_scan_fit_badly_past_lost_beyond() -> None:
    # the inner wall is gone (the map is out of date, or the pose wrong): beams pass it
    pose = (-1.2, -0.9, 0.2)
    scan = scan_at(pose, ROOM.walls[:4])
    share = beyond_share(scan, pose, ROOM.walls, 4)
    assert 0.05 < share < 0.5 and share != beyond_share(scan, pose, ROOM.walls, 1)
    at_limit = checked_at(pose, LocalizerParams(lost_beyond=share))
    assert check(at_limit, scan, 1.0) == 1.0  # the points still lie on walls (outer ones)
    assert at_limit.beyond == share and at_limit.bad_since is None
    past = checked_at(pose, LocalizerParams(lost_beyond=share - 0.01))
    check(past, scan, 1.0)
    assert past.bad_since == 1.0 and past.beyond == share
    # every beam is looked at with a stride of 1
    one = checked_at(pose, LocalizerParams(check_stride=1, lost_beyond=0.9))
    check(one, scan, 1.0)
    assert one.beyond == beyond_share(scan, pose, ROOM.walls, 1)


def test_points_off_the_walls_make_a_scan_fit_badly_under_lost_inliers() -> None:
    # a box no map knows of, 0.3 m from the nearest wall, in front of the robot
    pose = (-1.0, -1.0, 0.0)
    box = np.array([[-0.3, -1.2], [-0.3, -0.8], [-0.5, -0.8], [-0.5, -1.2]])
    outline = np.hstack([box, np.roll(box, -1, axis=0)])
    scan = scan_at(pose, np.vstack([ROOM.walls, outline]))
    hit = scan.ranges < scan_at(pose).ranges - 0.05  # the beams that end on the box
    share = 1.0 - hit.sum() / len(scan.ranges)  # every beam returns in a closed room
    assert 0.5 < share < 1.0
    params = LocalizerParams(check_points=BEAMS, lost_inliers=share, lost_beyond=0.9)
    at_limit = checked_at(pose, params)
    assert check(at_limit, scan, 1.0) == share and at_limit.bad_since is None
    under = checked_at(pose, params.model_copy(update={"lost_inliers": share + 0.01}))
    check(under, scan, 1.0)
    assert under.bad_since == 1.0 and under.status == "tracking"


@pytest.mark.parametrize(
    ("variances", "lost"),
    [
        ((0.25**2, 0.25**2, 0.15**2), False),  # at the bounds
        ((0.26**2, 0.0, 0.0), True),
        ((0.0, 0.26**2, 0.0), True),
        ((0.0, 0.0, 0.16**2), True),
    ],
)
def test_an_estimate_spread_past_its_bounds_is_lost_at_once(
    variances: tuple[float, float, float], lost: bool
) -> None:
    loc = checked_at(IN_START)
    loc.sigma = np.diag(variances)
    check(loc, scan_at(IN_START), 1.0)
    assert (loc.status == "lost") == lost
    assert loc.times_lost == int(lost)
    assert loc.lost_since == (1.0 if lost else -math.inf)


# --- a step ------------------------------------------------------------------------------------

MOTION = ekf.MotionNoise(rot_rot=0.1, rot_trans=0.02, trans_trans=0.08, trans_rot=0.03)


def test_between_corrections_a_step_is_the_odometry_prediction_alone() -> None:
    loc = Localizer(ROOM, LocalizerParams(motion=MOTION))
    odom0 = (1.0, 2.0, 0.3)  # odometry's own frame
    first = loc.step(0.0, scan_at(IN_START), odom0)
    assert first.status == "tracking" and first.corrected
    odom1, odom2 = (1.03, 2.04, 0.3), (1.03, 2.08, 0.32)  # 5 cm, then 4 cm and 0.02 rad
    mu, sigma = first.mu, first.sigma
    for stamp, before, after in ((1 / 30, odom0, odom1), (2 / 30, odom1, odom2)):
        estimate = loc.step(stamp, scan_at(IN_START), after)
        mu, sigma = ekf.predict(mu, sigma, before, after, MOTION)
        assert estimate.stamp == stamp and estimate.status == "tracking"
        assert not estimate.corrected and estimate.matched_lines == 0
        np.testing.assert_allclose(estimate.mu, mu, atol=1e-12)
        np.testing.assert_allclose(estimate.sigma, sigma, atol=1e-15)
    start = (float(first.mu[0]), float(first.mu[1]), float(first.mu[2]))
    moved = compose(start, relative(odom0, odom2))
    np.testing.assert_allclose(mu, moved, atol=1e-12)
    assert loc.driven_since_good == pytest.approx(0.09, abs=1e-12)
    assert loc.corrections == 1 and loc.last_correction == (0.0, odom0)


def test_while_initializing_odometry_moves_nothing() -> None:
    world = square_room(4.0)  # the whole map is never sure: it stays initializing
    loc = Localizer(world)
    scan = scan_at((0.8, 0.5, 0.3), world.walls)
    loc.step(0.0, scan, (0.0, 0.0, 0.0))
    estimate = loc.step(1 / 30, scan, (0.2, 0.1, 0.3))  # no search (retry), no prediction
    assert estimate.status == "initializing" and not estimate.corrected
    np.testing.assert_array_equal(estimate.sigma, np.diag([1e3, 1e3, math.pi**2]))
    assert loc.last_search is not None
    np.testing.assert_array_equal(estimate.mu, loc.last_search.pose)
    assert loc.driven_since_good == 0.0 and loc.odom == (0.2, 0.1, 0.3)


def test_a_correction_reports_what_it_matched_how_well_the_scan_fits_and_counts() -> None:
    loc = Localizer(ROOM)
    truth = (-1.5, -0.2, -1.8)
    loc._start_tracking((-1.48, -0.21, -1.79))
    scan = scan_at(truth)
    estimate = loc.step(3.0, scan, (0.5, 0.5, 0.0))
    obs = observations_of(scan, loc.params)
    assert estimate.stamp == 3.0 and estimate.status == "tracking" and estimate.corrected
    assert near(estimate.mu, truth, 0.003, 0.003)
    np.testing.assert_array_equal(estimate.sigma, loc.sigma)
    # the walls x = -2, y = -2 and x = 0 (the inner one), and the corners (-2, -2), (0, -2)
    # and the inner wall's end (0, 0): all of them matched, the first wall and the first
    # corner of the map among them
    assert estimate.matched_lines == 3 and estimate.matched_points == 3
    assert estimate.inliers == 1.0
    assert estimate.debug["lines"] == obs.line_segments.tolist()
    corners = estimate.debug["corners"]
    assert [c[:3] for c in corners] == [
        [float(p[0]), float(p[1]), str(k)] for p, k in zip(obs.points, obs.kinds, strict=True)
    ]
    seen = in_world(obs.points, truth)
    for (_, _, kind, j), xy in zip(corners, seen, strict=True):
        assert loc.landmarks.kinds[j] == kind and math.hypot(*(loc.landmarks.points[j] - xy)) < 0.02
    assert sorted(c[3] for c in corners)[0] == 0
    assert loc.corrections == 1 and loc.last_correction == (3.0, (0.5, 0.5, 0.0))
    loc.step(3.2, scan, (0.5, 0.5, 0.0))  # correct_interval (0.2 s) later
    assert loc.corrections == 2


def test_a_correction_on_a_scan_that_does_not_fit_starts_the_count_to_lost() -> None:
    loc = Localizer(ROOM)
    loc._start_tracking(IN_START)
    estimate = loc.step(4.0, scan_at(OUTSIDE), ODOM)
    assert estimate.corrected and estimate.status == "tracking" and estimate.inliers < 0.3
    assert loc.bad_since == 4.0
    loc.step(5.0, scan_at(OUTSIDE), ODOM)
    assert loc.status == "lost" and loc.lost_since == 5.0


# --- confirming a weak lead, a new view ---------------------------------------------------------


def weak(pose: XYA) -> SearchResult:
    return SearchResult(pose, 0.8, 0.75, None, False, 10)  # over min_fit, lead over weak_margin


@pytest.mark.parametrize(
    ("found", "same"),
    [
        ((1.3, 1.19, 0.0), True),  # 0.19 m from where the lead is expected
        ((1.45, 1.15, 0.0), False),  # 0.21 m: 0.15 along x and 0.15 along y
        ((1.3, 1.5, 0.0), False),  # 0.5 m
        ((1.3, 1.0, 0.19), True),
        ((1.3, 1.0, -0.21), False),
        ((1.3, 1.0, 0.5), False),
    ],
)
def test_a_weak_lead_holds_within_two_decimetres_and_radians_of_where_it_is_expected(
    square: Localizer, found: XYA, same: bool
) -> None:
    loc = square
    loc.pending = None
    assert loc._accept(weak((1.0, 1.0, 0.0)), (2.0, 3.0, 0.0)) is None
    # the robot drove 0.3 m along x (a new view): the lead is expected at (1.3, 1.0, 0)
    assert loc._accept(weak(found), (2.3, 3.0, 0.0)) is None
    assert loc.pending is not None and loc.pending[2] == (2 if same else 1)


def test_a_view_is_new_after_the_move_measured_from_where_it_was_counted(
    square: Localizer,
) -> None:
    then = (1.0, 3.0, 0.0)
    assert not square._new_view(then, (1.1, 3.0, 0.0))
    assert not square._new_view(then, (1.0, 3.1, 0.0))
    assert not square._new_view(then, (1.12, 3.12, 0.1))
    assert square._new_view(then, (1.0, 3.2, 0.0))


def test_a_weak_lead_in_the_start_area_is_confirmed_there_from_new_views(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the robot turns on the spot in the start area; its search there (scripted) leads, but
    # weakly, at the robot's pose each time
    loc = Localizer(ROOM)
    searched: list[FloatArray] = []
    truth = IN_START

    def leads(
        scan: LaserScan, points: FloatArray, positions: FloatArray, params: SearchParams
    ) -> SearchResult:
        searched.append(positions)
        return weak(truth)

    monkeypatch.setattr(loc, "_run_search", leads)
    statuses = []
    for stamp, turned in ((0.0, 0.0), (0.25, 0.2), (0.5, 0.4), (1.0, 0.8)):
        truth = (IN_START[0], IN_START[1], IN_START[2] + turned)
        odom = (0.0, 0.0, turned)
        statuses.append(loc.step(stamp, scan_at(truth), odom).status)
        assert not loc.start_area_failed  # a lead there: not the whole map yet
    assert statuses == ["initializing", "initializing", "initializing", "tracking"]
    assert len(searched) == 3  # every retry_s (0.5 s), in the start area each time
    assert ROOM.start_area is not None
    p = loc.params.search
    area = positions_in_polygon(loc.field, ROOM.start_area, p.position_step, p.clearance)
    for positions in searched:
        np.testing.assert_array_equal(positions, area)
    assert near(loc.mu, truth)


def test_a_start_area_fit_refined_past_the_slack_is_not_taken_one_within_it_is() -> None:
    # the area ends at y = -0.5, its slack is 0.3 m: the robot 0.45 m and 0.2 m beyond it
    loc = Localizer(ROOM)
    beyond = (-1.0, -0.05, 0.5)
    first = loc.step(0.0, scan_at(beyond), ODOM)
    assert first.status == "initializing" and loc.last_search is None
    assert first.mu.tolist() == [0.0, 0.0, 0.0]  # no guess at all
    assert loc.start_area_failed and loc.searches == 1
    assert loc.step(1 / 30, scan_at(beyond), ODOM).status == "tracking"
    assert near(loc.mu, beyond)
    within = (-1.0, -0.3, 0.5)
    assert Localizer(ROOM).step(0.0, scan_at(within), ODOM).status == "tracking"


def test_a_lead_of_exactly_min_fit_or_weak_margin_is_kept_for_confirmation() -> None:
    loc = Localizer(square_room(4.0), LocalizerParams(weak_margin=0.25))  # min_fit 0.7
    assert loc._accept(SearchResult((1.0, 1.0, 0.0), 0.7, 0.25, None, False, 10), ODOM) is None
    assert loc.pending is not None and loc.pending[2] == 1
    loc.pending = None
    assert loc._accept(SearchResult((1.0, 1.0, 0.0), 0.75, 0.5, None, False, 10), ODOM) is None
    assert loc.pending is not None and loc.pending[2] == 1


@pytest.mark.parametrize("found", [(1.25, 0.2, 0.0), (1.25, 0.0, 0.2), (1.25, 0.0, -0.2)])
def test_a_weak_lead_exactly_two_decimetres_or_radians_off_is_another_pose(
    square: Localizer, found: XYA
) -> None:
    square.pending = None
    square._accept(weak((1.0, 0.0, 0.0)), (2.0, 3.0, 0.0))
    square._accept(weak(found), (2.25, 3.0, 0.0))  # expected at (1.25, 0, 0): a new view
    assert square.pending is not None and square.pending[2] == 1


def test_lost_a_weak_lead_around_the_estimate_waits_for_confirmation_on_odometry_alone(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the box's search (scripted) leads weakly, and the whole map agrees with it
    loc = Localizer(ROOM)
    lost_at(loc, IN_START, since=5.0, driven=0.0)
    lead = SearchResult((-0.9, -1.0, 0.5), 0.95, 0.9, None, False, 10)
    monkeypatch.setattr(loc, "_run_search", lambda scan, points, positions, params: lead)
    scripted_whole_map(loc, monkeypatch, SearchResult(lead.pose, 0.95, 0.5, None, True, 10))
    estimate = loc.step(5.0, scan_at(lead.pose), ODOM)
    assert estimate.status == "lost" and loc.last_search is lead and loc.pending is not None
    assert estimate.mu.tolist() == list(IN_START)  # not the lead: it is not confirmed yet
