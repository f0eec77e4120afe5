"""The localizer's Zenoh shell: one pose estimate on ``<ns>/pose`` for every scan."""

from __future__ import annotations

import statistics
import time
from collections import deque
from typing import Any

from common.messages import Odometry, PoseEstimate, Scan
from common.service import MapScanService
from common.session import SessionOptions
from common.world import World
from services.localizer.localizer import Localizer, LocalizerParams
from services.localizer.search import LaserScan


class LocalizerService(MapScanService):
    name = "localizer"
    description = "PICO localizer: EKF on the map's corners and walls, search-based start."
    Config = LocalizerParams
    odometry = "exact"  # the EKF moves on by the odometry of the scan's own tick

    def __init__(
        self, options: SessionOptions, config: LocalizerParams | None = None, *, world: World
    ) -> None:
        super().__init__(options, config, world=world)
        self.localizer = Localizer(world, self.config)  # type: ignore[arg-type]
        self.put_pose = self.publisher(self.keys.pose)
        self.step_ms: deque[float] = deque(maxlen=300)
        self.published = 0

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        if odom is None:
            return
        before = self.localizer.status
        started = time.perf_counter()
        laser = LaserScan(
            scan.ranges.astype(float),
            scan.angle_min,
            scan.angle_increment,
            scan.range_min,
            scan.range_max,
        )
        estimate = self.localizer.step(scan.stamp, laser, (odom.x, odom.y, odom.a))
        if estimate.corrected and before == "tracking":
            self.step_ms.append((time.perf_counter() - started) * 1000)
        if estimate.status != before:
            self.logger.info("t=%.2f s: %s -> %s", scan.stamp, before, estimate.status)
        mu = estimate.mu
        self.put_pose(
            PoseEstimate(
                stamp=scan.stamp,
                x=float(mu[0]),
                y=float(mu[1]),
                a=float(mu[2]),
                cov=estimate.sigma,
                status=estimate.status,
                seq=self.tick,
            )
        )
        self.published += 1
        if not estimate.corrected or not self.debug_wanted("features"):
            return  # the features of the last correction still hold
        self.publish_debug(
            "features",
            {
                "stamp": scan.stamp,
                "seq": scan.seq,
                "status": estimate.status,
                "matched_lines": estimate.matched_lines,
                "matched_points": estimate.matched_points,
                "inliers": round(estimate.inliers, 3),
                **estimate.debug,
            },
        )

    def state(self) -> dict[str, Any]:
        times = list(self.step_ms)
        return {
            **super().state(),
            **self.localizer.state(),
            "world": self.world.name,
            "published": self.published,
            "correction_ms_p50": round(statistics.median(times), 3) if times else None,
        }
