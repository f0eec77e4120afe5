"""The viewer's scene state and timeline (services.viewer.timeline) input by input: each
message's part of the scene, the stamps read from models and maps, the order within a tick,
what an unstamped message counts as, the edge of ``pop_until`` and a cleared timeline."""

import math

import numpy as np
import pytest

from common.messages import Goal, Grid, Odometry, Path, Pose, PoseEstimate, Scan
from services.viewer.timeline import KINDS, RANK, SceneState, Timeline, stamp_of
from tests.conftest import square_room

ROOM = square_room(4.0)


def scan(stamp: float) -> Scan:
    ranges = np.zeros(5, dtype=np.float32)
    ranges[1], ranges[3] = 2.0, 20.0  # 20 m: beyond range_max, no point
    return Scan(
        seq=3, stamp=stamp, angle_min=-1.0, angle_max=1.0, angle_increment=0.5, range_min=0.1,
        range_max=10.0, ranges=ranges,
    )  # fmt: skip


def test_stamps_from_models_and_maps_and_none_when_missing_or_not_finite():
    assert stamp_of(Pose(stamp=2.5, x=0.0, y=0.0, a=0.0)) == 2.5
    assert stamp_of({"stamp": 3}) == 3.0 and isinstance(stamp_of({"stamp": 3}), float)
    assert stamp_of({"state": "EXECUTING"}) is None
    assert stamp_of({"stamp": "3.0"}) is None
    assert stamp_of({"stamp": math.inf}) is None and stamp_of({"stamp": math.nan}) is None
    assert stamp_of(object()) is None


def test_the_ranks_follow_the_kinds():
    assert [RANK[k] for k in KINDS] == list(range(len(KINDS)))
    assert KINDS[0] == "odom" and KINDS[-1] == "reached"


def test_each_input_fills_its_part_of_the_scene():
    state = SceneState(ROOM)
    empty = state.scene()
    assert empty.world is ROOM and empty.scan_points is None and empty.stamp == 0.0
    assert empty.estimate is None and empty.truth is None and empty.goal is None
    assert empty.path is None and empty.features == {} and empty.fields == {}
    assert empty.state == "" and empty.queue == [] and empty.occupancy is None
    state.apply("scan", scan(1.5))
    state.apply(
        "pose",
        PoseEstimate(stamp=1.5, x=1.0, y=2.0, a=0.5, cov=np.eye(3), status="lost"),
    )
    state.apply("truth", Pose(stamp=1.5, x=1.1, y=2.1, a=0.6))
    occupancy = np.full((2, 3), 50, dtype=np.uint8)
    state.apply(
        "grid",
        Grid(stamp=1.0, resolution=0.05, origin_x=-1.0, origin_y=-2.0, width=3, height=2,
             occupancy=occupancy),
    )  # fmt: skip
    state.apply("goal", Goal(stamp=1.0, id=4, x=3.0, y=1.0, a=0.2, kind="cabinet", cabinet=2))
    points = np.array([[0.0, 0.0], [1.0, 1.0]])
    state.apply("path", Path(stamp=1.0, goal_id=4, points=points, fine=True, compression=1))
    state.apply("debug/localizer", {"corners": 3})
    state.apply("debug/controller", {"mode": "follow"})
    state.apply("debug/supervisor", {"state": "EXECUTING", "queue": [3.0, 1]})
    scene = state.scene()
    # beam 1 at -0.5 rad, 2 m: the only valid point
    np.testing.assert_allclose(scene.scan_points, [[2 * math.cos(-0.5), 2 * math.sin(-0.5)]])
    assert scene.stamp == 1.5
    assert scene.estimate == (1.0, 2.0, 0.5) and scene.status == "lost"
    assert scene.truth == (1.1, 2.1, 0.6)
    assert scene.occupancy is not None and np.array_equal(scene.occupancy, occupancy)
    assert scene.grid_origin == (-1.0, -2.0) and scene.grid_resolution == 0.05
    assert scene.goal == (3.0, 1.0, 0.2)
    np.testing.assert_array_equal(scene.path, points)
    assert scene.features == {"corners": 3} and scene.fields == {"mode": "follow"}
    assert scene.state == "EXECUTING" and scene.queue == [3, 1]
    assert all(isinstance(c, int) for c in scene.queue)
    # a path of one point is no path; a queue that is not a list is none
    state.apply("path", Path(stamp=2.0, goal_id=4, points=points[:1], fine=True, compression=1))
    state.apply("debug/supervisor", {"queue": "3, 1"})
    scene = state.scene()
    assert scene.path is None and scene.queue == [] and scene.state == ""


def test_the_anchor_needs_odometry_and_tracking_and_is_kept_once_set():
    state = SceneState(ROOM)
    tracking = PoseEstimate(stamp=0.0, x=1.0, y=0.0, a=0.0, cov=np.eye(3), status="tracking")
    state.apply("pose", tracking)  # no odometry yet: no anchor
    assert state.anchor is None
    first = Odometry(seq=0, stamp=0.0, x=2.0, y=3.0, a=math.pi / 2)
    state.apply("odom", first)
    assert state.anchor is None  # odometry alone sets nothing
    assert state.scene().odometry is None
    state.apply("pose", tracking)
    assert state.anchor == (tracking, first)
    later = PoseEstimate(stamp=1.0, x=5.0, y=5.0, a=0.0, cov=np.eye(3), status="tracking")
    state.apply("pose", later)
    assert state.anchor == (tracking, first)  # the first tracking pose stays the anchor
    # 1 m forward in the odometry frame (facing +y there): 1 m along +x from (1, 0)
    state.apply("odom", Odometry(seq=30, stamp=1.0, x=2.0, y=4.0, a=math.pi / 2))
    assert state.scene().odometry == pytest.approx((2.0, 0.0, 0.0))


def test_an_unstamped_message_before_anything_counts_as_of_0_and_later_as_of_the_newest():
    timeline = Timeline()
    timeline.add("debug/supervisor", {"state": "IDLE"})
    assert timeline.newest == 0.0 and timeline.next_stamp() == 0.0
    timeline.add("odom", Odometry(seq=60, stamp=2.0, x=0.0, y=0.0, a=0.0))
    timeline.add("odom", Odometry(seq=30, stamp=1.0, x=0.0, y=0.0, a=0.0))
    assert timeline.newest == 2.0  # the newest, not the last added
    timeline.add("debug/controller", {"mode": "stand"})
    out = timeline.pop_until(0.0)  # exactly 0.0: included
    assert [(t, k) for t, k, _ in out] == [(0.0, "debug/supervisor")]
    out = timeline.pop_until(2.0)
    assert [(t, k) for t, k, _ in out] == [(1.0, "odom"), (2.0, "odom"), (2.0, "debug/controller")]


def test_messages_of_one_kind_and_stamp_come_out_in_arrival_order_and_clear_forgets_all():
    timeline = Timeline()
    first, second = {"stamp": 1.0, "n": 1}, {"stamp": 1.0, "n": 2}
    timeline.add("debug/localizer", first)
    timeline.add("debug/localizer", second)
    timeline.add("scan", scan(1.0))
    out = timeline.pop_until(1.0)
    assert [k for _, k, _ in out] == ["scan", "debug/localizer", "debug/localizer"]
    assert out[1][2] is first and out[2][2] is second
    timeline.add("odom", Odometry(seq=90, stamp=3.0, x=0.0, y=0.0, a=0.0))
    timeline.clear()
    assert timeline.next_stamp() is None and timeline.newest == -math.inf
    assert timeline.pop_until(10.0) == []
    timeline.add("debug/supervisor", {})
    assert timeline.newest == 0.0
