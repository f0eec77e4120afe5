"""The controller's Zenoh shell: answers every scan with a ``Twist`` towards the current goal."""

from __future__ import annotations

import math
from typing import Any, Literal

from common.config import StrictModel
from common.features import scan_points
from common.messages import Goal, Odometry, Scan, Twist
from common.service import ScanService
from common.session import SessionOptions
from services.controller.potential_field import CONTROLLERS, FieldParams


class ControllerConfig(StrictModel):
    algorithm: Literal["potential_field"] = "potential_field"
    field: FieldParams = FieldParams()


class ControllerService(ScanService):
    name = "controller"
    description = "PICO controller: potential-field motion towards the supervisor's goal."
    Config = ControllerConfig

    def __init__(self, options: SessionOptions, config: ControllerConfig | None = None) -> None:
        super().__init__(options, config)
        settings: ControllerConfig = self.config  # type: ignore[assignment]
        self.algorithm = CONTROLLERS[settings.algorithm](params=settings.field)
        self.goals = self.subscribe(self.keys.goal, Goal)
        self.put_twist = self.publisher(self.keys.cmd_vel)
        self.answered = 0
        self.last: dict[str, Any] = {}

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        goal = self.goals.get()
        points, _ = scan_points(
            scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
        )
        if odom is None:
            command = (0.0, 0.0, 0.0)
        else:
            target = None if goal is None else (goal.x, goal.y, goal.a)
            command, fields = self.algorithm.step(
                scan.stamp, (odom.x, odom.y, odom.a), target, points
            )
            self.publish_debug(
                "fields",
                {
                    "stamp": scan.stamp,
                    "attractive": fields.attractive.tolist(),
                    "repulsive": fields.repulsive.tolist(),
                    "velocity": fields.velocity.tolist(),
                    "d_min": fields.d_min if math.isfinite(fields.d_min) else None,
                },
            )
        vx, vy, va = command
        self.put_twist(Twist(stamp=scan.stamp, seq=scan.seq, vx=vx, vy=vy, va=va))
        self.answered += 1
        self.last = {
            "seq": scan.seq,
            "goal_id": None if goal is None else goal.id,
            "command": list(command),
        }

    def state(self) -> dict[str, Any]:
        return {**super().state(), "answered": self.answered, **self.last}
