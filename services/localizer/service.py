"""The localizer's Zenoh shell: one pose estimate on ``<ns>/pose`` for every scan.

With ``--pose-file F`` it keeps its tracked pose and the odometry of its tick in F (once a
second of simulated time), and a localizer started again goes on from there: a restart
mid-mission finds the pose around where it was, not as if the robot stood in the start area.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import deque
from pathlib import Path
from typing import Any

from common.config import write_json_atomic
from common.messages import Odometry, PoseEstimate, Scan
from common.service import Service
from common.session import SessionOptions
from common.world import World
from services.localizer.localizer import Localizer, LocalizerParams
from services.localizer.search import LaserScan
from services.map_scan import MapScanService
from worlds import robot_world

POSE_SAVE_S = 1.0  # simulated seconds between writes of the pose file


class LocalizerService(MapScanService[LocalizerParams]):
    name = "localizer"
    description = "PICO localizer: EKF on the map's corners and walls, search-based start."
    Config = LocalizerParams
    odometry = "exact"  # the EKF moves on by the odometry of the scan's own tick

    def __init__(
        self,
        options: SessionOptions,
        config: LocalizerParams | None = None,
        *,
        world: World,
        pose_file: Path | None = None,
    ) -> None:
        super().__init__(options, config, world=world)
        self.localizer = Localizer(world, self.config)
        self.put_pose = self.publisher(self.keys.pose)
        self.step_ms: deque[float] = deque(maxlen=300)
        self.published = 0
        self.pose_file = pose_file
        self.pose_saved = -1e9  # stamp of the pose last written to ``pose_file``
        if pose_file is not None and pose_file.exists():
            saved = json.loads(pose_file.read_text())
            self.localizer.resume(tuple(saved["pose"]), tuple(saved["odom"]))
            self.logger.info("going on from %s: %s", pose_file, saved)

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        super().add_arguments(parser)
        parser.add_argument(
            "--pose-file",
            type=Path,
            help="keep the tracked pose here, and go on from it when started again",
        )

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: LocalizerParams
    ) -> Service[LocalizerParams]:
        return cls(options, config, world=robot_world(args), pose_file=args.pose_file)

    def _save_pose(self, stamp: float, pose: tuple[float, float, float], odom: Odometry) -> None:
        if self.pose_file is None or stamp - self.pose_saved < POSE_SAVE_S:
            return
        write_json_atomic(
            self.pose_file, {"stamp": stamp, "pose": list(pose), "odom": [odom.x, odom.y, odom.a]}
        )
        self.pose_saved = stamp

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
        if estimate.status == "tracking":
            self._save_pose(scan.stamp, (float(mu[0]), float(mu[1]), float(mu[2])), odom)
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
