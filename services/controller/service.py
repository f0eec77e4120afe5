"""The controller's Zenoh shell: answers every scan with a ``Twist``.

- ``--mission escape``: towards the supervisor's goal, in the odometry frame.
- ``--mission hospital``: along the planner's path with the seed's rope, on the localizer's pose
  (the pose of an earlier scan moved on by the odometry of this one, so that the answer never
  waits for the localizer), straight to the goal and its heading near it; zero without a fresh
  pose or a path for the current goal; an emergency stop (and event) when something is right
  ahead; the repulsive field alone for a while when the supervisor asks (recovery).
"""

from __future__ import annotations

import argparse
import math
from typing import Any, Literal

import numpy as np
from pydantic import Field

from common.config import StrictModel
from common.features import scan_points
from common.geometry import compose, from_frame, relative
from common.messages import Goal, Odometry, Path, PoseEstimate, Scan, Twist
from common.service import ScanService, Service
from common.session import SessionOptions
from services.controller.potential_field import CONTROLLERS, FieldParams, for_mission
from services.controller.rope import (
    RopeParams,
    blocked_ahead,
    face_goal,
    follow_target,
    hospital_mode,
    on_rope,
    repel_command,
    stop_distance,
    turn_on_spot,
)

STOP_EVENT_EVERY_S = 1.0


class ControllerConfig(StrictModel):
    algorithm: Literal["potential_field"] = "potential_field"
    field: FieldParams = FieldParams()
    rope: RopeParams = RopeParams()


class ControlRequest(StrictModel):
    """``repel``: follow the repulsive field for ``seconds`` of simulated time; ``turn``
    (extension): turn on the spot for ``seconds``, pose or not (the localizer searching)."""

    cmd: Literal["repel", "turn"]
    seconds: float = Field(1.5, gt=0, le=10)


class ControllerService(ScanService[ControllerConfig]):
    name = "controller"
    description = "PICO controller: potential-field motion to the goal, along the path."
    Config = ControllerConfig

    def __init__(
        self,
        options: SessionOptions,
        config: ControllerConfig | None = None,
        *,
        mission: Literal["escape", "hospital"] = "hospital",
    ) -> None:
        super().__init__(options, config)
        self.mission = mission
        field = for_mission(self.config.field, mission)
        self.algorithm = CONTROLLERS[self.config.algorithm](params=field)
        self.goals = self.reader(self.keys.goal, Goal)
        self.poses = self.reader(self.keys.pose, PoseEstimate)
        self.paths = self.reader(self.keys.path, Path)
        self.put_twist = self.publisher(self.keys.cmd_vel)
        self.control = self.requests(self.keys.control(self.name))
        self.on_control(ControlRequest, self._handle)
        self.repel_seconds = 0.0
        self.repel_until = -math.inf
        self.turn_seconds = 0.0
        self.turn_until = -math.inf
        self.last_stop_event = -math.inf
        self.fields: dict[str, Any] | None = None  # debug data of the last step, sent after it
        self.answered = 0
        self.emergency_stops = 0
        self.last: dict[str, Any] = {}

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--mission", choices=["escape", "hospital"], default="hospital", help="which mission"
        )

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: ControllerConfig
    ) -> Service[ControllerConfig]:
        return cls(options, config, mission=args.mission)

    def _handle(self, request: ControlRequest) -> dict[str, Any]:
        # counted from the next scan
        if request.cmd == "turn":
            self.turn_seconds = request.seconds
        else:
            self.repel_seconds = request.seconds
        return {"ok": True}

    def between_scans(self) -> None:
        self.answer_requests(
            self.control, self.keys.control(self.name), ControlRequest, self._handle
        )

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        goal = self.goals.get()
        points, _ = scan_points(
            scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
        )
        if self.repel_seconds:
            self.repel_until, self.repel_seconds = scan.stamp + self.repel_seconds, 0.0
        if self.turn_seconds:
            self.turn_until, self.turn_seconds = scan.stamp + self.turn_seconds, 0.0
        if odom is None:
            command = (0.0, 0.0, 0.0)
        elif self.mission == "escape":
            target = None if goal is None else (goal.x, goal.y, goal.a)
            look = None if goal is None else goal.look
            command = self._field(scan, (odom.x, odom.y, odom.a), target, points, look)
        else:
            command = self._hospital(scan, odom, goal, points)
        vx, vy, va = command
        self.put_twist(Twist(stamp=scan.stamp, seq=scan.seq, vx=vx, vy=vy, va=va))
        if self.fields is not None:  # after the answer: nothing waits for the debug data
            self.publish_debug("fields", self.fields)
            self.fields = None
        self.answered += 1
        self.last = {
            "seq": scan.seq,
            "goal_id": None if goal is None else goal.id,
            "command": list(command),
        }

    def _field(
        self,
        scan: Scan,
        pose: tuple[float, float, float],
        target: tuple[float, float, float] | None,
        points: Any,
        look: float | None = None,
        way: float | None = None,
    ) -> tuple[float, float, float]:
        command, fields = self.algorithm.step(scan.stamp, pose, target, points, look, way)
        if not self.debug_wanted("fields"):
            return command
        self.fields = {
            "stamp": scan.stamp,
            "attractive": fields.attractive.tolist(),
            "repulsive": fields.repulsive.tolist(),
            "velocity": fields.velocity.tolist(),
            "d_min": fields.d_min if math.isfinite(fields.d_min) else None,
        }
        return command

    def _pose_now(self, scan: Scan, odom: Odometry) -> tuple[float, float, float] | None:
        """The newest tracked pose, moved on to this scan's tick by the odometry."""
        pose = self.poses.get()
        rope = self.config.rope
        if pose is None or pose.status != "tracking" or scan.stamp - pose.stamp > rope.stale_s:
            return None
        then = self.ticks.at_stamp(pose.stamp)
        estimate = (pose.x, pose.y, pose.a)
        if then is None or then.seq == odom.seq:
            return estimate
        return compose(estimate, relative((then.x, then.y, then.a), (odom.x, odom.y, odom.a)))

    def _hospital(
        self, scan: Scan, odom: Odometry, goal: Goal | None, points: Any
    ) -> tuple[float, float, float]:
        rope = self.config.rope
        pose = self._pose_now(scan, odom)
        mode = hospital_mode(
            scan.stamp, pose is not None, self.turn_until, self.repel_until, goal is not None
        )
        if mode == "turn":
            return turn_on_spot(points, rope)
        if mode == "repel":
            vx, vy = repel_command(points, rope, self.config.field.influence)
            return (vx, vy, 0.0)
        if mode == "stand" or pose is None or goal is None:
            return (0.0, 0.0, 0.0)
        path = self.paths.get()
        ours = path is not None and path.goal_id == goal.id
        position, end = np.array(pose[:2]), (goal.x, goal.y, goal.a)
        target = follow_target(
            position,
            end,
            path.points if ours and path is not None else None,
            ours and path is not None and path.fine,
            rope,
            from_frame(points, pose),
        )
        if target is None:
            return (0.0, 0.0, 0.0)
        look = face_goal(position, end, rope)
        way = target[2] if on_rope(position, end, rope) else None
        command = self._field(scan, pose, target, points, look, way)
        if blocked_ahead(points, command[:2], stop_distance(command[:2], rope)):
            self.emergency_stops += 1
            if scan.stamp - self.last_stop_event >= STOP_EVENT_EVERY_S:
                self.last_stop_event = scan.stamp
                self.publish_event(
                    "emergency_stop",
                    "something right ahead: stopped",
                    scan.stamp,
                    {"goal_id": goal.id},
                )
            return (0.0, 0.0, command[2])
        return command

    def state(self) -> dict[str, Any]:
        return {
            **super().state(),
            "mission": self.mission,
            "answered": self.answered,
            "emergency_stops": self.emergency_stops,
            **self.last,
        }
