"""The viewer's timeline and scene state (pure)."""

import math

import numpy as np

from common.messages import Event, Odometry, PoseEstimate
from services.viewer.timeline import SceneState, Timeline
from tests.conftest import square_room


def odom(seq, x, y=0.0, a=0.0):
    return Odometry(seq=seq, stamp=seq / 30, x=x, y=y, a=a)


def pose(stamp, x, y, a=0.0, status="tracking"):
    return PoseEstimate(stamp=stamp, x=x, y=y, a=a, cov=np.eye(3) * 1e-4, status=status)


def test_messages_come_out_by_stamp_then_sensors_first_and_events_last():
    timeline = Timeline()
    reached = Event(stamp=1.0, kind="reached", text="", data={"cabinet": 0})
    timeline.add("reached", reached)  # arrives first, but is the last of its tick
    timeline.add("pose", pose(1.0, 0.0, 0.0))
    timeline.add("odom", Odometry(seq=27, stamp=0.9, x=0.0, y=0.0, a=0.0))
    timeline.add("odom", Odometry(seq=33, stamp=1.1, x=0.0, y=0.0, a=0.0))
    timeline.add("debug/supervisor", {"state": "EXECUTING"})  # no stamp: as of the newest
    assert timeline.newest == 1.1
    out = timeline.pop_until(1.0)
    assert [(t, kind) for t, kind, _ in out] == [(0.9, "odom"), (1.0, "pose"), (1.0, "reached")]
    assert timeline.next_stamp() == 1.1
    assert [kind for _, kind, _ in timeline.pop_until(5.0)] == ["odom", "debug/supervisor"]
    assert timeline.next_stamp() is None


def test_the_odometry_pose_is_anchored_where_tracking_began():
    state = SceneState(square_room(4.0))
    state.apply("odom", odom(0, 0.0))
    state.apply("pose", pose(0.0, 1.0, 1.0, math.pi / 2, status="initializing"))
    assert state.anchor is None  # not tracking yet
    state.apply("pose", pose(0.0, 1.0, 1.0, math.pi / 2))
    state.apply("odom", odom(1, 0.5))  # 0.5 m forward in the odometry frame
    scene = state.scene()
    # forward for a robot facing +y in the map is +y: (1, 1) + (0, 0.5)
    assert np.allclose(scene.odometry, (1.0, 1.5, math.pi / 2))
    assert scene.estimate == (1.0, 1.0, math.pi / 2) and scene.status == "tracking"
