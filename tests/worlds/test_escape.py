"""Escape rooms: the seeded generator and the three shipped rooms, checked with own geometry."""

import math

import numpy as np
import pytest

from common.geometry import footprint_clearance
from common.raycast import cast
from common.world import world_from_dict
from worlds import load_world
from worlds.escape import POCKET_DEPTH, POCKET_GAP, POCKET_WIDTH, random_escape_room

SEEDS = range(200)
ROBOT_WIDTH = 0.2  # the footprint's narrow side: a gap narrower than this cannot be driven through
ON_LINE = 1e-3  # coordinates are rounded to 0.1 mm


def _cross(u, v):
    return float(u[0] * v[1] - u[1] * v[0])


def _sides(corners):
    return [(corners[i], corners[(i + 1) % 4]) for i in range(4)]


def _interior_angles_deg(corners):
    angles = []
    for i in range(4):
        prev, nxt = corners[i - 1] - corners[i], corners[(i + 1) % 4] - corners[i]
        angles.append(math.degrees(math.atan2(abs(_cross(prev, nxt)), float(prev @ nxt))))
    return angles


def _inside_convex_ccw(point, corners):
    return all(_cross(b - a, point - a) > 0 for a, b in _sides(corners))


def _outward_normal(a, b):
    """For a counter-clockwise polygon the outside of side a->b is on the right."""
    d = (b - a) / np.linalg.norm(b - a)
    return np.array([d[1], -d[0]])


def _walls_on_side(walls, a, b):
    """Intervals (along a->b, in metres) covered by the walls that lie on the side a->b."""
    length = float(np.linalg.norm(b - a))
    d = (b - a) / length
    n = np.array([-d[1], d[0]])
    intervals = []
    for w in walls:
        p, q = w[0:2], w[2:4]
        if abs((p - a) @ n) > ON_LINE or abs((q - a) @ n) > ON_LINE:
            continue
        t = sorted([float((p - a) @ d), float((q - a) @ d)])
        if t[0] < -ON_LINE or t[1] > length + ON_LINE:
            continue
        intervals.append(t)
    return sorted(intervals), length


def _gaps(walls, a, b):
    """Uncovered stretches (start, end) of the side a->b, in metres from a."""
    intervals, length = _walls_on_side(walls, a, b)
    gaps, covered = [], 0.0
    for lo, hi in intervals:
        if lo > covered + ON_LINE:
            gaps.append((covered, lo))
        covered = max(covered, hi)
    if covered < length - ON_LINE:
        gaps.append((covered, length))
    return gaps


def _assert_closed_at(world, corners, side, at, depth):
    """A beam from just inside the room, out through the point ``at`` m along ``side``, hits a
    wall ``depth`` m beyond the side: the pocket is closed there."""
    a, b = corners[side], corners[(side + 1) % 4]
    d, out = (b - a) / np.linalg.norm(b - a), _outward_normal(a, b)
    origin = a + d * at - out * 0.05
    heading = math.atan2(out[1], out[0])
    (reach,) = cast((origin[0], origin[1], heading), world.walls, 0.0, 1.0, 1)
    assert reach == pytest.approx(depth + 0.05, abs=0.01)


def _room(data):
    meta = data["_room"]
    return np.array(meta["corners"], dtype=float), meta


# ---------------------------------------------------------------------------------------------
# the generator


def test_generator_is_deterministic_per_seed():
    assert random_escape_room(7) == random_escape_room(7)
    assert random_escape_room(0) == random_escape_room(0)


def test_generator_differs_across_seeds():
    corners = {str(random_escape_room(seed)["_room"]["corners"]) for seed in range(20)}
    assert len(corners) == 20
    assert random_escape_room(1)["points"] != random_escape_room(2)["points"]


@pytest.mark.parametrize("seed", SEEDS)
def test_random_room(seed):
    data = random_escape_room(seed)
    world = world_from_dict(data, f"escape_random_{seed}")
    corners, meta = _room(data)
    assert corners.shape == (4, 2)

    # a counter-clockwise quadrilateral, sides 3..10 m, corners 88..92 degrees
    area = 0.5 * sum(_cross(a, b) for a, b in _sides(corners))
    assert area > 0
    for a, b in _sides(corners):
        assert 3.0 - ON_LINE <= np.linalg.norm(b - a) <= 10.0 + ON_LINE
    for angle in _interior_angles_deg(corners):
        assert 88.0 - 0.01 <= angle <= 92.0 + 0.01  # 0.01 deg: rounding of the corners
    assert 0.5 <= meta["exit_width"] <= 1.5
    assert meta["corridor_length"] >= 3.0

    # the finish line: as wide as the exit, parallel to the exit side, 3 m outside it
    a, b = corners[meta["exit_side"]], corners[(meta["exit_side"] + 1) % 4]
    f0, f1 = np.array(data["sim"]["finish"], dtype=float)
    assert np.linalg.norm(f1 - f0) == pytest.approx(meta["exit_width"], abs=ON_LINE)
    assert abs(_cross(f1 - f0, b - a)) / np.linalg.norm(b - a) < ON_LINE
    outward = _outward_normal(a, b)
    mid = (f0 + f1) / 2
    assert (mid - a) @ outward == pytest.approx(3.0, abs=ON_LINE)
    assert (corners.mean(axis=0) - a) @ outward < 0

    # the exit is open: the finish line projected back onto the side has no wall near it
    gap_centre = mid - 3.0 * outward
    t = float((gap_centre - a) @ (b - a) / np.linalg.norm(b - a))
    gaps = _gaps(world.walls, a, b)
    exit_gaps = [g for g in gaps if g[0] - ON_LINE <= t <= g[1] + ON_LINE]
    assert len(exit_gaps) == 1
    lo, hi = exit_gaps[0]
    assert lo <= t - meta["exit_width"] / 2 + ON_LINE
    assert hi >= t + meta["exit_width"] / 2 - ON_LINE
    # every other gap in the room's walls is too narrow for the robot, or a pocket's mouth
    others = [(i, g) for i, (p, q) in enumerate(_sides(corners)) for g in _gaps(world.walls, p, q)]
    others.remove((meta["exit_side"], exit_gaps[0]))
    for side, start, width, depth in meta["pockets"]:
        found = [  # (a block wall may leave a gap narrower than the robot next to it)
            g
            for i, g in others
            if i == side and g[0] <= start + ON_LINE and g[1] >= start + width - ON_LINE
        ]
        assert found and found[0][1] - found[0][0] < width + ROBOT_WIDTH
        others.remove((side, found[0]))
        _assert_closed_at(world, corners, side, start + width / 2, depth)
    assert all(hi - lo < ROBOT_WIDTH for _, (lo, hi) in others), others

    # the corridor: two walls leaving the ends of the exit, perpendicular to the side
    corridor = [w for w in world.walls if max((w[0:2] - a) @ outward, (w[2:4] - a) @ outward) > 1]
    assert len(corridor) == 2
    for w in corridor:
        assert np.linalg.norm(w[2:4] - w[0:2]) == pytest.approx(meta["corridor_length"], abs=0.01)
        assert abs(_cross(w[2:4] - w[0:2], outward)) < 0.01 * meta["corridor_length"]

    # the start: inside the room, the footprint well clear of every wall
    start = data["sim"]["start"]
    assert _inside_convex_ccw(np.array([start["x"], start["y"]]), corners)
    assert footprint_clearance((start["x"], start["y"], start["a"]), world.walls) > 0.2


def test_rooms_have_0_1_or_2_pockets_apart_from_the_exit_and_each_other():
    counts = set()
    for seed in SEEDS:
        data = random_escape_room(seed)
        corners, meta = _room(data)
        counts.add(len(meta["pockets"]))
        taken = [(meta["exit_side"], *_exit_interval(data, corners, meta))]
        for side, start, width, depth in meta["pockets"]:
            assert POCKET_WIDTH[0] <= width <= POCKET_WIDTH[1] and POCKET_DEPTH[0] <= depth
            assert depth <= POCKET_DEPTH[1]
            length = float(np.linalg.norm(corners[(side + 1) % 4] - corners[side]))
            assert start >= POCKET_GAP - ON_LINE and start + width <= length - POCKET_GAP + ON_LINE
            for other, lo, hi in taken:
                assert (
                    other != side
                    or start >= hi + POCKET_GAP - ON_LINE
                    or (start + width <= lo - POCKET_GAP + ON_LINE)
                ), seed
            taken.append((side, start, start + width))
    assert counts == {0, 1, 2}


def test_a_room_without_its_pockets_is_the_same_room():
    for seed in range(20):
        full, bare = random_escape_room(seed), random_escape_room(seed, pockets=False)
        assert full["sim"] == bare["sim"] and full["_room"]["corners"] == bare["_room"]["corners"]
        assert bare["_room"]["pockets"] == []


def _exit_interval(data, corners, meta):
    a, b = corners[meta["exit_side"]], corners[(meta["exit_side"] + 1) % 4]
    f0, f1 = np.array(data["sim"]["finish"], dtype=float)
    d, out = (b - a) / np.linalg.norm(b - a), _outward_normal(a, b)
    ends = sorted(float((f - 3.0 * out - a) @ d) for f in (f0, f1))
    return ends[0], ends[1]


def test_some_random_rooms_have_block_walls():
    wall_counts = [len(random_escape_room(seed, pockets=False)["walls"]) for seed in SEEDS]
    assert any(n > 8 for n in wall_counts)
    assert any(n <= 8 for n in wall_counts)


def test_solid_random_rooms_without_their_pockets_have_only_the_exit_gap():
    for seed in SEEDS:
        data = random_escape_room(seed, pockets=False)
        if len(data["walls"]) > 8:
            continue
        corners, meta = _room(data)
        walls = world_from_dict(data).walls
        gaps = [g for p, q in _sides(corners) for g in _gaps(walls, p, q)]
        assert len(gaps) == 1, seed
        assert gaps[0][1] - gaps[0][0] == pytest.approx(meta["exit_width"], abs=ON_LINE)


# ---------------------------------------------------------------------------------------------
# the shipped rooms


def _shipped(name):
    world = load_world(name)
    corners, meta = _room(world.raw)
    return world, corners, meta


def test_escape_small_exit():
    world, corners, meta = _shipped("escape_small_exit")
    f0, f1 = np.array(world.sim.finish, dtype=float)
    assert np.linalg.norm(f1 - f0) == pytest.approx(0.5)
    a, b = corners[meta["exit_side"]], corners[(meta["exit_side"] + 1) % 4]
    gaps = [g for p, q in _sides(corners) for g in _gaps(world.walls, p, q)]
    assert len(gaps) == 1
    assert gaps[0][1] - gaps[0][0] == pytest.approx(0.5)
    assert _gaps(world.walls, a, b) == gaps


def test_escape_block_walls():
    world, corners, meta = _shipped("escape_block_walls")
    exit_side = meta["exit_side"]
    narrow = []
    for i, (a, b) in enumerate(_sides(corners)):
        gaps = _gaps(world.walls, a, b)
        widths = [hi - lo for lo, hi in gaps]
        if i == exit_side:
            wide = [w for w in widths if w >= ROBOT_WIDTH]
            assert len(wide) == 1
            assert wide[0] >= meta["exit_width"] - ON_LINE
            widths.remove(wide[0])
        assert all(w < ROBOT_WIDTH for w in widths), (i, widths)
        narrow += widths
    # the walls really are blocks: many small gaps, not solid sides
    assert len(narrow) >= 8
    assert all(w > 0.01 for w in narrow)


def test_escape_large_parallel_exit():
    world, corners, meta = _shipped("escape_large_parallel_exit")
    on_room = [
        w for w in world.walls if any(_walls_on_side([w], a, b)[0] for a, b in _sides(corners))
    ]
    corridor = [w for w in world.walls if not any(np.array_equal(w, r) for r in on_room)]
    assert len(corridor) == 2
    assert meta["exit_width"] >= 1.0

    def collinear(w, r):
        d = r[2:4] - r[0:2]
        return all(abs(_cross(d, p - r[0:2])) / np.linalg.norm(d) < 1e-6 for p in (w[0:2], w[2:4]))

    flush = [(w, r) for w in corridor for r in on_room if collinear(w, r)]
    assert flush, "no corridor wall continues a room wall"
    w, r = flush[0]
    # they meet end to end: the corridor wall starts at a corner of the room
    ends = {tuple(np.round(p, 6)) for p in (r[0:2], r[2:4])}
    assert {tuple(np.round(p, 6)) for p in (w[0:2], w[2:4])} & ends
