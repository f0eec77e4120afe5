"""The supervisor's own snapshot at each cabinet: what its laser sees, with the pose it
believes, drawn as the viewer's point of view (``common.render``) and kept as a PNG."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from common.features import scan_points
from common.messages import PoseEstimate, Scan
from common.render import Scene, render_pov


def snapshot_image(scan: Scan, cabinet: int, estimate: PoseEstimate | None) -> NDArray[np.uint8]:
    """The point-of-view picture of ``scan`` at ``cabinet``, captioned with the pose (m, rad)."""
    points, _ = scan_points(
        scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
    )
    pose = "" if estimate is None else f" at ({estimate.x:.2f}, {estimate.y:.2f}, {estimate.a:.2f})"
    scene = Scene(scan_points=points, stamp=scan.stamp, state=f"cabinet {cabinet}{pose}")
    return np.asarray(render_pov(scene), dtype=np.uint8)


@dataclass
class SnapshotFolder:
    """Where the snapshots go (made if missing); one file per announcement."""

    folder: Path

    def __post_init__(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)

    def save(
        self, scan: Scan, cabinet: int, estimate: PoseEstimate | None, wall_time: float
    ) -> Path:
        """Write the snapshot; ``wall_time`` (s since the epoch) keeps two runs' files apart."""
        path = self.folder / f"cabinet{cabinet}_t{scan.stamp:07.2f}_{int(wall_time)}.png"
        cv2.imwrite(str(path), snapshot_image(scan, cabinet, estimate))
        return path
