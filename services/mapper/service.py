"""The mapper's Zenoh shell: folds scans into the grid at their poses, publishes the grid.

Scans are folded in at ``integrate_hz`` (simulated time), not all 30 per second: neighbouring
scans see the same thing from nearly the same place, so counting each as independent evidence
would only make the grid overconfident, and three in four would cost time for nothing. A scan
goes in at the localizer's pose of its tick once that pose has come (the newest pose the
mapper sees, in lockstep the one the latency model makes visible), so no wait is on wall time.
"""

from __future__ import annotations

import statistics
import time
from collections import deque
from typing import Any, Literal

import numpy as np
from pydantic import Field

from common.config import StrictModel
from common.messages import Grid, Odometry, PoseEstimate, Scan
from common.session import SessionOptions
from common.world import World
from services.map_scan import MapScanService
from services.mapper.grid import (
    GridGeometry,
    GridParams,
    beam_cells,
    occupancy_percent,
    prior,
    update,
)


class MapperConfig(StrictModel):
    grid: GridParams = GridParams()
    publish_hz: float = Field(4.0, ge=2.0, le=5.0)  # in simulated time
    integrate_hz: float = Field(10.0, gt=0)  # scans folded in per simulated second, at most


class ControlRequest(StrictModel):
    cmd: Literal["reset"]


class MapperService(MapScanService[MapperConfig]):
    name = "mapper"
    description = "PICO mapper: a log-odds occupancy grid from the map and every scan."
    Config = MapperConfig
    odometry = "none"  # a scan goes in at the localizer's pose of its tick

    def __init__(
        self, options: SessionOptions, config: MapperConfig | None = None, *, world: World
    ) -> None:
        super().__init__(options, config, world=world)
        p = self.config.grid
        self.geometry = GridGeometry.around(world, p.resolution, p.margin)
        self.prior = prior(world, self.geometry, p)
        self.reset()
        self.poses = self.reader(self.keys.pose, PoseEstimate)
        self.put_grid = self.publisher(self.keys.grid)
        self.control = self.requests(self.keys.control(self.name))
        self.on_control(ControlRequest, self._handle)
        self.update_ms: deque[float] = deque(maxlen=300)
        self.last_publish = -np.inf
        self.last_update = -np.inf
        self.last_pose_stamp = -np.inf
        self.updates = 0
        self.skipped = 0
        self.published = 0
        self.resets = 0

    def reset(self) -> None:
        """Back to the prior: only the map's walls and cabinets are known."""
        self.logodds = self.prior.copy()
        self.seen = (self.prior != 0).reshape(-1)

    def _handle(self, request: ControlRequest) -> dict[str, Any]:
        self.reset()
        self.resets += 1
        self.last_publish = self.last_update = -np.inf  # the next scan publishes the fresh grid
        return {"ok": True, "resets": self.resets}

    def between_scans(self) -> None:
        self.answer_requests(
            self.control, self.keys.control(self.name), ControlRequest, self._handle
        )

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        pose = self.poses.get()
        if pose is not None and pose.stamp > self.last_pose_stamp:
            self.last_pose_stamp = pose.stamp
            if _due(pose.stamp, self.last_update, self.config.integrate_hz):
                self.integrate(pose)
        elif pose is not None and pose.stamp < self.last_pose_stamp:
            self.last_pose_stamp = pose.stamp  # the simulator restarted
        if _due(scan.stamp, self.last_publish, self.config.publish_hz):
            self.last_publish = scan.stamp
            self.publish(scan.stamp)

    def integrate(self, pose: PoseEstimate) -> None:
        """Fold the scan of ``pose``'s tick in at that pose (skipped unless it tracks, or when
        that scan is no longer kept)."""
        scan = self.ticks.scan_at(pose.stamp)
        if scan is None or pose.status != "tracking":
            self.skipped += 1
            return
        started = time.perf_counter()
        angles = np.asarray(
            scan.angle_min + np.arange(len(scan.ranges)) * scan.angle_increment, dtype=np.float64
        )
        free, occupied = beam_cells(
            self.geometry,
            (pose.x, pose.y, pose.a),
            scan.ranges.astype(np.float64),
            angles,
            scan.range_max,
            self.config.grid.no_return_clear,
        )
        update(self.logodds, free, occupied, self.config.grid)
        self.last_update = scan.stamp
        self.seen[free] = True
        self.seen[occupied] = True
        self.update_ms.append((time.perf_counter() - started) * 1000)
        self.updates += 1

    def publish(self, stamp: float) -> None:
        g = self.geometry
        occupancy = occupancy_percent(self.logodds, self.seen.reshape(self.logodds.shape))
        self.put_grid(
            Grid(
                stamp=stamp,
                resolution=g.resolution,
                origin_x=g.origin_x,
                origin_y=g.origin_y,
                width=g.width,
                height=g.height,
                occupancy=occupancy,
                seq=self.tick,
            )
        )
        self.published += 1

    def state(self) -> dict[str, Any]:
        times = list(self.update_ms)
        g = self.geometry
        return {
            **super().state(),
            "world": self.world.name,
            "grid": {"width": g.width, "height": g.height, "resolution": g.resolution},
            "updates": self.updates,
            "skipped_scans": self.skipped,
            "published": self.published,
            "resets": self.resets,
            "update_ms_p50": round(statistics.median(times), 3) if times else None,
        }


def _due(stamp: float, last: float, hz: float) -> bool:
    """True once ``1/hz`` s of simulated time have passed since ``last`` (or time went back:
    the simulator restarted)."""
    gap = stamp - last
    return gap < 0 or gap >= 1.0 / hz - 1e-9
