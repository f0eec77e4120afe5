"""The supervisor's Zenoh shell: runs the mission's state machine and publishes its goals."""

from __future__ import annotations

import argparse
import math
from typing import Any, Literal

from common.config import StrictModel
from common.features import FeatureParams, scan_points
from common.messages import Event, Goal, Odometry, Scan, encode
from common.service import ScanService, Service
from common.session import SessionOptions
from services.supervisor.escape import EscapeFSM, EscapeParams, ExitParams, mouth_blocked, perceive

GOAL_CHANGE_M = 0.01
GOAL_CHANGE_RAD = 0.1


class SupervisorConfig(StrictModel):
    features: FeatureParams = FeatureParams()
    exits: ExitParams = ExitParams()
    escape: EscapeParams = EscapeParams()


class SupervisorService(ScanService):
    name = "supervisor"
    description = "PICO supervisor: the mission's state machine (escape room)."
    Config = SupervisorConfig

    def __init__(
        self,
        options: SessionOptions,
        config: SupervisorConfig | None = None,
        *,
        mission: Literal["escape"] = "escape",
    ) -> None:
        super().__init__(options, config)
        self.settings: SupervisorConfig = self.config  # type: ignore[assignment]
        self.mission = mission
        self.fsm = EscapeFSM(params=self.settings.escape)
        self.put_goal = self.publisher(self.keys.goal)
        self.goal: Goal | None = None
        self.goal_id = 0

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--mission", choices=["escape"], default="escape", help="which mission to run"
        )

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: StrictModel
    ) -> Service:
        return cls(options, config, mission=args.mission)  # type: ignore[arg-type]

    def _changed(self, x: float, y: float, a: float) -> bool:
        if self.goal is None:
            return True
        moved = math.hypot(x - self.goal.x, y - self.goal.y)
        return (
            moved > GOAL_CHANGE_M
            or abs(math.remainder(a - self.goal.a, 2 * math.pi)) > GOAL_CHANGE_RAD
        )

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        if odom is None:
            return
        pose = (odom.x, odom.y, odom.a)
        points, beams = scan_points(
            scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
        )
        mouths, centroid = perceive(
            points, beams, pose, self.settings.features, self.settings.exits
        )
        blocked = self.fsm.mouth is not None and mouth_blocked(
            points, self.fsm.mouth.into_frame(pose)
        )
        before = self.fsm.state
        target = self.fsm.update(scan.stamp, pose, mouths, centroid, blocked)
        if self.fsm.state != before:
            self.logger.info("t=%.2f s: %s -> %s", scan.stamp, before, self.fsm.state)
            kind = "reached" if self.fsm.state == "REACHED" else "state"
            event = Event(
                stamp=scan.stamp,
                kind=kind,
                text=f"{before} -> {self.fsm.state}",
                data={"state": self.fsm.state},
            )
            self.session.put(self.keys.event(kind), encode(event))
        if self._changed(target.x, target.y, target.a):
            self.goal_id += 1
            self.goal = Goal(
                stamp=scan.stamp,
                id=self.goal_id,
                x=target.x,
                y=target.y,
                a=target.a,
                kind="waypoint",
                cabinet=None,
            )
            self.put_goal(self.goal)
        self.publish_debug("fsm", {"stamp": scan.stamp, "seq": scan.seq, "state": self.fsm.state})

    def state(self) -> dict[str, Any]:
        mouth = self.fsm.mouth
        return {
            **super().state(),
            "mission": self.mission,
            "state": self.fsm.state,
            "transitions": [[t, a, b] for t, a, b in self.fsm.transitions],
            "goal_id": self.goal_id,
            "mouth": None
            if mouth is None
            else {"near": mouth.near.tolist(), "far": mouth.far.tolist()},
        }
