"""What the views show, folded from messages (pure: no Zenoh, no clock).

``SceneState`` keeps the newest message of every input and builds a ``Scene`` from them.
``Timeline`` orders messages by their simulated ``stamp`` and hands them out up to a time, so
that a frame *at* time t shows exactly the messages stamped up to t, whatever order Zenoh
delivered them in and however busy the machine was: a replayed recording gives the same frames
as the live run (the video and the snapshots are drawn this way; the live page is not).
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

from common.features import scan_points
from common.geometry import compose, relative
from common.messages import Goal, Grid, Odometry, Pose, PoseEstimate, Scan
from common.messages import Path as PathMessage
from common.render import Scene
from common.world import World

# the order of inputs with the same stamp: sensors first, what is computed from them after,
# events last (a snapshot at a `reached` event shows everything of its tick)
KINDS = (
    "odom",
    "scan",
    "truth",
    "pose",
    "grid",
    "goal",
    "path",
    "debug/localizer",
    "debug/controller",
    "debug/supervisor",
    "reached",
)
RANK = {kind: rank for rank, kind in enumerate(KINDS)}
Message = Any  # a validated message model, or a debug map


def stamp_of(message: Message) -> float | None:
    """The simulated time a message carries, if any (debug maps may lack one)."""
    stamp = message.get("stamp") if isinstance(message, dict) else getattr(message, "stamp", None)
    return float(stamp) if isinstance(stamp, (int, float)) and math.isfinite(stamp) else None


@dataclass
class SceneState:
    """The newest message of each input; ``apply`` one, ``scene()`` to draw."""

    world: World
    latest: dict[str, Message] = field(default_factory=dict)
    anchor: tuple[Pose, Odometry] | None = None  # (estimate, odometry) where tracking began

    def apply(self, kind: str, message: Message) -> None:
        self.latest[kind] = message
        odom = self.latest.get("odom")
        if kind == "pose" and self.anchor is None and message.status == "tracking" and odom:
            self.anchor = (message, odom)

    def scene(self) -> Scene:
        get = self.latest.get
        scene = Scene(world=self.world)
        scan: Scan | None = get("scan")
        if scan is not None:
            scene.scan_points = scan_points(
                scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
            )[0]
            scene.stamp = scan.stamp
        pose: PoseEstimate | None = get("pose")
        if pose is not None:
            scene.estimate, scene.status = (pose.x, pose.y, pose.a), pose.status
        odom: Odometry | None = get("odom")
        if odom is not None and self.anchor is not None:
            estimate, then = self.anchor
            scene.odometry = compose(
                (estimate.x, estimate.y, estimate.a),
                relative((then.x, then.y, then.a), (odom.x, odom.y, odom.a)),
            )
        truth: Pose | None = get("truth")
        if truth is not None:
            scene.truth = (truth.x, truth.y, truth.a)
        grid: Grid | None = get("grid")
        if grid is not None:
            scene.occupancy = grid.occupancy
            scene.grid_origin = (grid.origin_x, grid.origin_y)
            scene.grid_resolution = grid.resolution
        path: PathMessage | None = get("path")
        scene.path = None if path is None or len(path.points) < 2 else path.points
        goal: Goal | None = get("goal")
        scene.goal = None if goal is None else (goal.x, goal.y, goal.a)
        scene.features = get("debug/localizer") or {}
        scene.fields = get("debug/controller") or {}
        supervisor = get("debug/supervisor") or {}
        scene.state = str(supervisor.get("state", ""))
        queue = supervisor.get("queue")
        scene.queue = [int(c) for c in queue] if isinstance(queue, list) else []
        return scene


@dataclass
class Timeline:
    """Messages waiting in stamp order until every message up to a time can be expected."""

    _heap: list[tuple[float, int, int, str, Message]] = field(default_factory=list)
    _arrival: itertools.count[int] = field(default_factory=itertools.count)
    newest: float = -math.inf  # the latest stamp seen

    def add(self, kind: str, message: Message) -> None:
        """Queue ``message``; one without a stamp counts as of the newest stamp seen."""
        stamp = stamp_of(message)
        if stamp is None:
            stamp = self.newest if math.isfinite(self.newest) else 0.0
        self.newest = max(self.newest, stamp)
        heapq.heappush(self._heap, (stamp, RANK[kind], next(self._arrival), kind, message))

    def next_stamp(self) -> float | None:
        return self._heap[0][0] if self._heap else None

    def pop_until(self, stamp: float) -> list[tuple[float, str, Message]]:
        """Every queued message stamped up to ``stamp``, in order: (stamp, kind, message)."""
        out = []
        while self._heap and self._heap[0][0] <= stamp:
            t, _, _, kind, message = heapq.heappop(self._heap)
            out.append((t, kind, message))
        return out

    def clear(self) -> None:
        """Forget what is queued (the simulator restarted: stamps begin again)."""
        self._heap.clear()
        self.newest = -math.inf
