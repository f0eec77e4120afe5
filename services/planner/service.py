"""The planner's Zenoh shell: A* from the pose to the goal on the latest grid, replanning when
the grid blocks the path. It looks at its inputs once per scan (it uses none of the scan's
data): so its decisions fall on ticks, at real time and in lockstep alike."""

from __future__ import annotations

import argparse
from typing import Any, Literal

from common.config import StrictModel
from common.messages import Goal, Grid, Odometry, Path, PoseEstimate, Scan
from common.service import ScanService, Service
from common.session import SessionOptions
from services.planner.planner import (
    CostGrid,
    Plan,
    PlannerParams,
    path_ahead,
    path_valid,
    plan,
    plan_now,
)


class ControlRequest(StrictModel):
    """``replan``: plan again now; ``fine``: on the fine grid (the controller's request)."""

    cmd: Literal["replan"]
    fine: bool = False


class PlannerService(ScanService[PlannerParams]):
    name = "planner"
    description = "PICO planner: weighted, blocking, compressed A* on the occupancy grid."
    Config = PlannerParams
    odometry = "none"

    def __init__(self, options: SessionOptions, config: PlannerParams | None = None) -> None:
        super().__init__(options, config)
        self.grids = self.reader(self.keys.grid, Grid)
        self.poses = self.reader(self.keys.pose, PoseEstimate)
        self.goals = self.reader(self.keys.goal, Goal)
        self.put_path = self.publisher(self.keys.path)
        self.control = self.requests(self.keys.control(self.name))
        self.on_control(ControlRequest, self._handle)
        self.seen_grid = self.seen_goal = 0
        self.cost: CostGrid | None = None
        self.goal: Goal | None = None
        self.last: Plan | None = None
        self.pending_fine: bool | None = None  # a replan asked for through the control key
        self.plans = 0
        self.failures = 0
        self.replans_blocked = 0
        self.reason = "no goal yet"

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: PlannerParams
    ) -> Service[PlannerParams]:
        return cls(options, config)

    def _handle(self, request: ControlRequest) -> dict[str, Any]:
        self.pending_fine = request.fine
        return {"ok": True}

    def between_scans(self) -> None:
        self.answer_requests(
            self.control, self.keys.control(self.name), ControlRequest, self._handle
        )

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        self.seen_grid, grid = self.grids.take(self.seen_grid)
        self.seen_goal, goal = self.goals.take(self.seen_goal)
        self.step(grid, goal)

    def step(self, grid: Grid | None, goal: Goal | None) -> None:
        """Plan for a new goal or a control request; on a new grid, replan if the path is
        blocked (checked on the fine grid from the robot onwards)."""
        if grid is not None:
            self.cost = CostGrid.from_occupancy(
                grid.occupancy, (grid.origin_x, grid.origin_y), grid.resolution, self.config.cost
            )
        new_goal = goal is not None and (self.goal is None or goal.id != self.goal.id)
        if new_goal:
            self.goal = goal
        had_path = self.last is not None and len(self.last.points) > 0
        asked = None if new_goal else self.pending_fine  # (a request waits for the next scan)
        decision = plan_now(
            new_goal, asked, grid is not None, self.goal is not None, had_path, self._path_clear
        )
        if decision is None:
            return
        why, fine = decision
        if why == "asked":
            self.pending_fine = None
        self.replans_blocked += why == "blocked"
        self._plan(fine=fine)

    def _path_clear(self) -> bool:
        assert self.cost is not None and self.last is not None
        cells = self.last.cells
        pose = self.poses.get()
        if pose is not None:
            cells = path_ahead(cells, self.cost.cell((pose.x, pose.y)))
        return path_valid(self.cost.blocked, cells)

    def _plan(self, fine: bool) -> None:
        pose, goal = self.poses.get(), self.goal
        if self.cost is None or pose is None or goal is None or pose.status != "tracking":
            self.reason = "waiting for " + (
                "a grid" if self.cost is None else "a goal" if goal is None else "a tracked pose"
            )
            return
        result = plan(self.cost, (pose.x, pose.y), (goal.x, goal.y), self.config, fine_only=fine)
        self.last = result
        self.plans += 1
        if len(result.points) == 0:
            self.failures += 1
            self.reason = result.reason
            self.logger.info("goal %d: %s", goal.id, result.reason)
        else:
            self.reason = ""
        self.put_path(
            Path(
                stamp=pose.stamp,
                goal_id=goal.id,
                points=result.points.reshape(-1, 2),
                fine=result.fine,
                compression=result.compression,
                seq=self.tick,
            )
        )

    def state(self) -> dict[str, Any]:
        last = self.last
        return {
            **super().state(),
            "engine": self.config.engine,
            "goal_id": None if self.goal is None else self.goal.id,
            "plans": self.plans,
            "failures": self.failures,
            "replans_blocked": self.replans_blocked,
            "reason": self.reason,
            "last_plan_ms": None if last is None else round(last.ms, 3),
            "compression": None if last is None else last.compression,
            "attempts": [] if last is None else last.attempts,
            "path_points": 0 if last is None else len(last.points),
            "nodes_expanded": None if last is None else last.expanded,
        }
