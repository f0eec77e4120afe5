"""The pose search's parts (services.localizer.search) on hand-worked cases: the likelihood
field's raster, cells and kernel, the candidate grid, scores against a brute force on exact
cells, points to the world, the inlier fraction, each beam's evidence, the subsample, what is
distinct, and search's refusals and decision."""

import math

import numpy as np
import pytest

from common.geometry import point_segment_distance
from common.raycast import cast
from services.localizer.search import (
    LaserScan,
    LikelihoodField,
    SearchParams,
    beam_agreement,
    beam_evidence,
    distinct,
    grid_positions,
    inlier_fraction,
    positions_in_polygon,
    refine,
    score_poses,
    search,
    subsample,
    to_world,
)

# a 4 x 2 m room with walls on its border
ROOM = np.array(
    [[0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 2.0], [4.0, 2.0, 0.0, 2.0], [0.0, 2.0, 0.0, 0.0]]
)


def test_the_field_is_the_distance_to_the_nearest_wall_on_its_raster() -> None:
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    assert field.origin.tolist() == [-1.0, -1.0] and field.resolution == 0.25
    assert field.distance.shape == (17, 25)  # (2 + 2) / 0.25 + 1 rows, (4 + 2) / 0.25 + 1 cols
    assert field.distance.dtype == np.float32


@pytest.mark.parametrize("shift", [(0.0, 0.0), (0.5, 1.25), (-2.0, -1.0)])
def test_every_cell_holds_the_exact_distance_to_the_walls(shift: tuple[float, float]) -> None:
    # the room as it is, moved off the diagonal (its lowest x and y differ), and centred on
    # the origin (walls from x = -2 to 2: x1 + x2 = 0)
    room = ROOM + np.array([*shift, *shift])
    field = LikelihoodField(room, resolution=0.25, margin=1.0)
    rows, cols = np.indices(field.distance.shape)
    centres = field.origin + np.column_stack([cols.ravel(), rows.ravel()]) * 0.25
    exact = point_segment_distance(centres, room).min(axis=1)
    np.testing.assert_allclose(field.distance.ravel(), exact, atol=1e-6)


def test_cells_round_to_the_nearest_and_clip_to_the_raster() -> None:
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    cols = field.distance.shape[1]
    xy = np.array([[-1.0, -1.0], [-0.9, -1.1], [0.13, 0.37], [50.0, -50.0], [-50.0, 50.0]])
    flat = field.cells(xy)
    assert flat.dtype == np.int64
    assert flat.tolist() == [0, 0, 5 * cols + 5, cols - 1, 16 * cols]
    assert field.lookup(np.array([[1.0, 0.5]])).tolist() == [0.5]
    assert field.lookup(np.array([[1.0, 0.5]])).dtype == np.float32


def test_the_kernel_is_computed_once_per_width() -> None:
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    kernel = field.kernel(0.5)
    assert field.kernel(0.5) is kernel and field.kernel(0.25) is not kernel
    d = field.distance.ravel().astype(float)
    np.testing.assert_allclose(kernel, np.exp(-0.5 * (d / 0.5) ** 2), rtol=1e-6)
    assert kernel.dtype == np.float32


def test_the_candidate_grid_keeps_its_clearance_inclusive() -> None:
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    grid = grid_positions(field, np.array([0.5, 0.5]), np.array([3.5, 1.5]), 0.5, 0.5)
    # x 0.5 .. 3.5, y 0.5 .. 1.5 by 0.5; 0.5 m from the walls at least: all but none
    assert {tuple(p) for p in grid.tolist()} == {
        (x, y) for x in (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5) for y in (0.5, 1.0, 1.5)
    }
    narrow = grid_positions(field, np.array([0.5, 0.5]), np.array([3.5, 1.5]), 0.5, 0.75)
    assert {tuple(p) for p in narrow.tolist()} == {(x, 1.0) for x in (1.0, 1.5, 2.0, 2.5, 3.0)}


def test_positions_inside_a_polygon_only() -> None:
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    triangle = np.array([[0.5, 0.5], [3.5, 0.5], [0.5, 1.5]])
    inside = positions_in_polygon(field, triangle, 0.5, 0.0)
    for x, y in inside.tolist():
        assert y - 0.5 <= (3.5 - x) / 3.0 + 1e-9  # below the hypotenuse
    assert (2.0, 1.5) not in {tuple(p) for p in inside.tolist()}
    assert (1.0, 1.0) in {tuple(p) for p in inside.tolist()}
    empty = positions_in_polygon(field, triangle, 0.5, 5.0)  # no position that far from walls
    assert empty.shape == (0, 2)


def test_scores_are_the_mean_kernel_of_the_points_at_each_candidate() -> None:
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    # points and positions on whole cells, yaws of quarter turns: no rounding anywhere
    points = np.array([[0.5, 0.0], [0.0, 0.75], [-0.25, -0.5], [1.0, 0.25]])
    positions = np.array([[1.0, 1.0], [2.5, 0.5], [3.75, 1.75]])
    yaws = np.array([0.0, math.pi / 2, math.pi])
    got = score_poses(field, points, positions, yaws, kernel=0.3)
    kernel = field.kernel(0.3)
    for i, (x, y) in enumerate(positions):
        for k, yaw in enumerate(yaws):
            world = to_world(points, (x, y, yaw))
            expected = kernel[field.cells(world)].mean()
            assert got[i, k] == pytest.approx(expected, rel=1e-6), (i, k)
    # chunked one position at a time: the same
    np.testing.assert_allclose(score_poses(field, points, positions, yaws, 0.3, chunk=1), got)


def test_points_to_the_world_of_a_pose() -> None:
    world = to_world(np.array([[1.0, 0.0], [0.0, 2.0]]), (1.0, -1.0, math.pi / 2))
    np.testing.assert_allclose(world, [[1.0, 0.0], [-1.0, -1.0]], atol=1e-12)


def test_the_inlier_fraction_counts_points_within_the_distance_inclusive() -> None:
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    pose = (1.0, 1.0, 0.0)
    # to (1, 0), (1, 2), (3, 1.75) and (2, 1): 0, 0, 0.25 and 1 m from a wall
    points = np.array([[0.0, -1.0], [0.0, 1.0], [2.0, 0.75], [1.0, 0.0]])
    assert inlier_fraction(field, points, pose, 0.25) == 0.75
    assert inlier_fraction(field, points, pose, 0.1) == 0.5
    assert inlier_fraction(field, np.zeros((0, 2)), pose, 0.25) == 0.0


def room_scan(ranges: list[float], range_max: float = 5.0) -> LaserScan:
    """Beams at -pi / 2, 0, pi / 2 and pi from (1, 1) in the room: the walls at 1, 3, 1, 1."""
    return LaserScan(np.array(ranges), -math.pi / 2, math.pi / 2, 0.05, range_max)


def test_each_beams_evidence() -> None:
    pose = (1.0, 1.0, 0.0)
    # all four as the map has them
    assert beam_evidence(room_scan([1.0, 3.0, 1.0, 1.0]), ROOM, pose, 0.05) == (1.0, 0.0)
    # within the tolerance (inclusive) still agrees; a shorter beam is neither; a longer one
    # reaches through the wall; no return (0) where the map has a wall counts as beyond
    agree, beyond = beam_evidence(room_scan([0.0, 3.0625, 0.5, 1.5]), ROOM, pose, 0.0625)
    assert (agree, beyond) == (0.25, 0.5)
    # every second beam only: beams 0 and 2 (-pi / 2 and pi / 2)
    assert beam_evidence(room_scan([0.0, 3.0, 1.0, 1.5]), ROOM, pose, 0.05, stride=2) == (
        0.5,
        0.5,
    )


def test_beyond_the_lasers_range_agrees_with_no_return() -> None:
    # range_max 2: the wall 3 m ahead is out of range; no return there agrees
    pose = (1.0, 1.0, 0.0)
    assert beam_evidence(room_scan([1.0, 0.0, 1.0, 1.0], 2.0), ROOM, pose, 0.05) == (1.0, 0.0)
    # 2.5 is beyond range_max: no return too
    assert beam_evidence(room_scan([1.0, 2.5, 1.0, 1.0], 2.0), ROOM, pose, 0.05) == (1.0, 0.0)
    # a beam below range_min is no return
    assert beam_evidence(room_scan([1.0, 0.01, 1.0, 1.0], 2.0), ROOM, pose, 0.05) == (1.0, 0.0)
    # exactly range_min and range_max are returns: 2.0 where the map has nothing in range
    # reaches beyond it; 0.05 where the wall is at 1 is shorter (neither)
    assert beam_evidence(room_scan([1.0, 2.0, 1.0, 1.0], 2.0), ROOM, pose, 0.05) == (0.75, 0.0)
    assert beam_evidence(room_scan([0.05, 0.0, 1.0, 1.0], 2.0), ROOM, pose, 0.05) == (0.75, 0.0)


def test_a_door_agrees_open_or_shut_and_only_what_passes_its_wall_counts_against() -> None:
    door = np.array([[2.0, 0.0, 2.0, 2.0]])  # across the room at x = 2
    pose = (1.0, 1.0, 0.0)
    shut = room_scan([1.0, 1.0, 1.0, 1.0])
    opened = room_scan([1.0, 3.0, 1.0, 1.0])
    assert beam_evidence(shut, ROOM, pose, 0.05, door) == (1.0, 0.0)
    assert beam_evidence(opened, ROOM, pose, 0.05, door) == (1.0, 0.0)
    assert beam_evidence(shut, ROOM, pose, 0.05, np.zeros((0, 4))) == (0.75, 0.0)
    assert beam_agreement(shut, ROOM, pose, 0.05, door) == 1.0
    assert beam_agreement(shut, ROOM, pose, 0.05) == 0.75


def test_a_subsample_spreads_about_count_points() -> None:
    points = np.arange(20.0).reshape(10, 2)
    assert subsample(points, 5).tolist() == points[::2].tolist()
    assert subsample(points, 3).tolist() == points[::3].tolist()
    assert subsample(points, 50).tolist() == points.tolist()


def test_distinct_is_strictly_farther_in_position_or_yaw() -> None:
    params = SearchParams(distinct_position=0.5, distinct_yaw=0.25)
    here = (1.0, 1.0, 0.0)
    assert not distinct(here, [(1.5, 1.0, 0.0)], params)  # exactly 0.5 m: the same
    assert distinct(here, [(1.5, 1.125, 0.0)], params)
    assert not distinct(here, [(1.0, 1.0, 0.25)], params)
    assert distinct(here, [(1.0, 1.0, 0.375)], params)
    assert distinct(here, [(1.0, 1.0, -0.375)], params)
    assert not distinct(here, [(9.0, 9.0, 0.0), (1.0, 1.25, 0.125)], params)
    assert distinct(here, [], params)


def test_search_needs_positions_and_ten_points() -> None:
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    scan = room_scan([1.0, 3.0, 1.0, 1.0])
    points = np.column_stack([np.linspace(-0.5, 2.0, 10), np.full(10, 1.0)])
    params = SearchParams()
    yaws = np.array([0.0])
    assert search(field, ROOM, scan, points, np.zeros((0, 2)), yaws, params) is None
    assert search(field, ROOM, scan, points[:9], np.array([[1.0, 1.0]]), yaws, params) is None
    result = search(field, ROOM, scan, points, np.array([[1.0, 1.0], [3.0, 1.0]]), yaws, params)
    assert result is not None and result.candidates == 2


def robot_frame(world_points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """World points in the frame of ``pose`` (the inverse of ``to_world``)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = world_points - np.array(pose[:2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


TRUTH = (1.5, 1.0, 0.2)
# points on the four walls
ON_WALLS = np.array(
    [[x, 0.0] for x in (0.5, 1.0, 2.0, 3.0)] + [[4.0, y] for y in (0.5, 1.5)]
    + [[x, 2.0] for x in (0.5, 2.5, 3.5)] + [[0.0, y] for y in (0.4, 1.6)]
)  # fmt: skip


def test_refine_finds_the_pose_exactly_and_ignores_a_point_far_from_every_wall() -> None:
    # a point in the middle of the room (1 m from every wall) is beyond the trim throughout
    points = robot_frame(np.vstack([ON_WALLS, [[2.0, 1.0]]]), TRUTH)
    got = refine(points, ROOM, (1.6, 0.92, 0.26), 12)
    np.testing.assert_allclose(got, TRUTH, atol=1e-6)
    # a point 0.2 m off a wall is within the first trim (0.3 m) and pulls the pose off
    near = robot_frame(np.vstack([ON_WALLS, [[2.5, 0.2]]]), TRUTH)
    off = refine(near, ROOM, (1.6, 0.92, 0.26), 12)
    assert abs(off[1] - TRUTH[1]) > 1e-3


def test_refine_with_three_points_and_with_fewer() -> None:
    three = robot_frame(np.array([[0.0, 1.0], [2.0, 0.0], [4.0, 1.5]]), TRUTH)
    got = refine(three, ROOM, (1.55, 1.03, 0.21), 12)
    np.testing.assert_allclose(got, TRUTH, atol=1e-6)
    two = three[:2]
    assert refine(two, ROOM, (1.55, 1.03, 0.21), 12) == (1.55, 1.03, 0.21)


def test_beam_agreement_is_the_agreement_less_what_reaches_beyond_with_the_doors_given() -> None:
    door = np.array([[2.0, 0.0, 2.0, 2.0]])
    pose = (1.0, 1.0, 0.0)
    opened = room_scan([1.0, 3.0, 1.0, 1.0])
    assert beam_agreement(opened, ROOM, pose, 0.05, door) == 1.0
    # no door given: 3 m ahead is what the map has too
    assert beam_agreement(opened, ROOM, pose, 0.05) == 1.0
    # a beam through the wall: 0.75 agree, 0.25 beyond
    through = room_scan([1.0, 3.5, 1.0, 1.0])
    assert beam_agreement(through, ROOM, pose, 0.05) == 0.5


def scan_from(pose: tuple[float, float, float], segments: np.ndarray) -> LaserScan:
    ranges = cast(pose, segments, -2.0, 4.0 / 199, 200)
    return LaserScan(np.where(np.isfinite(ranges), ranges, 0.0), -2.0, 4.0 / 199, 0.01, 10.0)


def room_with_an_inner_wall() -> tuple[
    np.ndarray, LikelihoodField, tuple[float, float, float], LaserScan
]:
    """The 4 x 2 room with a short wall inside it (x = 3, y 1.5 to 2), its likelihood field,
    and the scan from (1, 0.8) facing +x."""
    walls = np.vstack([ROOM, np.array([[3.0, 1.5, 3.0, 2.0]])])
    field = LikelihoodField(walls, resolution=0.05, margin=11.0)
    truth = (1.0, 0.8, 0.0)
    return walls, field, truth, scan_from(truth, walls)


def test_search_picks_the_pose_the_beams_agree_with_and_names_the_runner_up() -> None:
    # a 4 x 2 room looks the same turned half round: the two poses are told apart only by
    # what lies off-centre, here a short wall inside it
    walls, field, truth, scan = room_with_an_inner_wall()
    angles = -2.0 + np.arange(200) * (4.0 / 199)
    valid = scan.ranges > 0
    points = np.column_stack(
        [scan.ranges[valid] * np.cos(angles[valid]), scan.ranges[valid] * np.sin(angles[valid])]
    )
    positions = np.array([[1.0, 0.8], [3.0, 1.2]])  # the truth and its mirror image
    yaws = np.array([0.0, math.pi])
    params = SearchParams(refine_candidates=4)
    result = search(field, walls, scan, points, positions, yaws, params)
    assert result is not None and result.candidates == 4
    np.testing.assert_allclose(result.pose, truth, atol=1e-3)
    assert result.fit > 0.95
    assert result.runner_up_pose is not None
    assert result.runner_up < result.fit
    assert result.confident == (
        result.fit >= params.min_fit and result.fit - result.runner_up >= params.margin
    )
    # a margin as large as the lead: not confident
    tight = SearchParams(refine_candidates=4, margin=result.fit - result.runner_up + 1e-9)
    assert not search(field, walls, scan, points, positions, yaws, tight).confident  # type: ignore[union-attr]


def test_a_search_with_one_candidate_has_no_runner_up() -> None:
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    scan = room_scan([1.0, 3.0, 1.0, 1.0])
    points = np.column_stack([np.linspace(-0.5, 2.0, 10), np.full(10, 1.0)])
    found = search(
        field, ROOM, scan, points, np.array([[1.0, 1.0]]), np.array([0.0]), SearchParams()
    )
    assert found is not None and found.runner_up == 0.0 and found.runner_up_pose is None
    assert found.candidates == 1


def test_a_wall_shorter_than_a_quarter_cell_is_still_on_the_raster() -> None:
    # 5 cm of wall at (2, 1) in the middle of the room, a fifth of a 0.25 m cell: its cell
    # holds 0 (the room's walls are 1 m away)
    stub = np.array([[2.0, 1.0, 2.05, 1.0]])
    field = LikelihoodField(np.vstack([ROOM, stub]), resolution=0.25, margin=1.0)
    assert field.lookup(np.array([[2.0, 1.0]])).tolist() == [0.0]
    assert field.lookup(np.array([[2.5, 1.0]])).tolist() == [0.5]


def test_positions_in_a_polygon_lie_on_its_own_lattice() -> None:
    # a box whose lowest x (1.2) is not its lowest coordinate (0.4): the lattice starts at
    # (1.2, 0.4) and steps by 0.5, every point strictly inside
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    box = np.array([[1.2, 0.4], [3.3, 0.4], [3.3, 1.6], [1.2, 1.6]])
    got = sorted(tuple(p) for p in np.round(positions_in_polygon(field, box, 0.5, 0.0), 9))
    want = sorted((x, y) for x in (1.2, 1.7, 2.2, 2.7, 3.2) for y in (0.4, 0.9, 1.4))
    np.testing.assert_allclose(got, want, atol=1e-9)


@pytest.mark.parametrize("point", [(-50.0, -50.0), (50.0, 50.0)])
def test_a_point_off_the_raster_scores_as_its_nearest_corner_cell(
    point: tuple[float, float],
) -> None:
    # the raster runs from (-1, -1) to (5, 3); both corners are sqrt 2 from the room's
    # corners (0, 0) and (4, 2), so a kernel of width 1 gives exp(-1)
    field = LikelihoodField(ROOM, resolution=0.25, margin=1.0)
    got = score_poses(field, np.array([point]), np.array([[1.0, 1.0]]), np.array([0.0]), 1.0)
    assert got.shape == (1, 1)
    assert got[0, 0] == pytest.approx(math.exp(-1.0), rel=1e-6)


# the truth at the room's centre; points symmetric about x = 2 and y = 1, with side-wall points
# 0.1 m from each corner (a seed off along the walls takes them for points of the other wall)
CENTRE = (2.0, 1.0, 0.0)
SYMMETRIC = np.array(
    [[1.0, 0.0], [3.0, 0.0], [1.0, 2.0], [3.0, 2.0], [0.0, 1.0], [4.0, 1.0],
     [0.0, 0.1], [4.0, 0.1], [0.0, 1.9], [4.0, 1.9],
     [0.1, 0.0], [3.9, 0.0], [0.1, 2.0], [3.9, 2.0]]
) - np.array(CENTRE[:2])  # fmt: skip


@pytest.mark.parametrize(
    "seed", [(2.0, 0.75, 0.0), (1.75, 1.0, 0.0), (2.0, 1.0, 0.3)], ids=["y", "x", "yaw"]
)
def test_refine_goes_on_until_both_the_step_and_the_turn_are_small(
    seed: tuple[float, float, float],
) -> None:
    # a seed off along one axis only: by the symmetry the first step moves along that axis
    # alone, and falls short of it (the points by the corners are matched to the wrong wall at
    # first, the turn is not linear), so one step with the others nought is not the end
    got = refine(SYMMETRIC, ROOM, seed, 12)
    np.testing.assert_allclose(got, CENTRE, atol=1e-9)


def test_refine_trims_down_to_its_last_limit_on_the_last_iteration() -> None:
    # a point 0.2 m above the bottom wall: at the first iteration (limit 0.3) it is one of 9
    # that fix y, and pulls y down by 0.2 / 9; at the second (limit 0.08, the last of two) it
    # is left out and the step comes back to the truth
    points = np.vstack([SYMMETRIC, [[0.0, -0.8]]])
    seed = (2.0, 1.05, 0.0)
    once = refine(points, ROOM, seed, 1)
    np.testing.assert_allclose(once, (2.0, 1.0 - 0.2 / 9, 0.0), atol=1e-9)
    np.testing.assert_allclose(refine(points, ROOM, seed, 2), CENTRE, atol=1e-9)


def points_of(scan: LaserScan) -> np.ndarray:
    """The scan's returns as robot-frame points."""
    angles = scan.angle_min + np.arange(len(scan.ranges)) * scan.angle_increment
    valid = scan.ranges > 0
    r = scan.ranges[valid]
    return np.column_stack([r * np.cos(angles[valid]), r * np.sin(angles[valid])])


def test_a_search_refines_against_a_shut_door_and_scores_its_beams_with_it() -> None:
    # a door across the room at x = 2, shut; from (1, 1) facing it the beams see the floor's
    # walls and the door, never the wall at x = 0 behind (|angle| <= 2 < 3 pi / 4): only the
    # door tells x, so a seed 0.1 m off in x is brought onto the truth only against the door,
    # and every beam agrees with the map only with the door shut
    door = np.array([[2.0, 0.0, 2.0, 2.0]])
    truth = (1.0, 1.0, 0.0)
    scan = scan_from(truth, np.vstack([ROOM, door]))
    field = LikelihoodField(np.vstack([ROOM, door]), resolution=0.05, margin=11.0)
    found = search(
        field, ROOM, scan, points_of(scan), np.array([[1.1, 1.0]]), np.array([0.0]),
        SearchParams(), door,
    )  # fmt: skip
    assert found is not None
    np.testing.assert_allclose(found.pose, truth, atol=1e-6)
    assert found.fit == 1.0


def test_the_pose_the_beams_agree_with_wins_over_the_best_coarse_score() -> None:
    # the room with a short inner wall (as above) seen from (1, 0.8): its mirror image
    # (3, 1.2, pi) is on the coarse grid exactly, the truth only 0.11 m off (1.1, 0.85), so the
    # mirror scores first and the truth's seed second; refined, the truth's beams all agree
    # and the mirror's do not (the inner wall), so the truth is the answer
    walls, field, truth, scan = room_with_an_inner_wall()
    points = points_of(scan)
    positions = np.array([[1.1, 0.85], [3.0, 1.2]])
    yaws = np.array([0.0, math.pi])
    params = SearchParams(refine_candidates=4)
    coarse = score_poses(field, subsample(points, params.score_points), positions, yaws, 0.12)
    assert coarse[1, 1] > coarse[0, 0] > max(coarse[0, 1], coarse[1, 0])  # the premise
    found = search(field, walls, scan, points, positions, yaws, params)
    assert found is not None
    np.testing.assert_allclose(found.pose, truth, atol=1e-6)
    assert found.fit == 1.0
    assert found.runner_up_pose is not None
    np.testing.assert_allclose(found.runner_up_pose[:2], (3.0, 1.2), atol=0.01)
    assert found.runner_up < 1.0
