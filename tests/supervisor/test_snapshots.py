"""The supervisor's snapshots at a cabinet (services.supervisor.snapshots)."""

import cv2
import numpy as np

from common.messages import PoseEstimate, Scan
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS, RANGE_MAX, RANGE_MIN
from services.supervisor.snapshots import SnapshotFolder, snapshot_image


def scan(ranges: np.ndarray, stamp: float = 12.5) -> Scan:
    return Scan(
        seq=round(stamp * 30), stamp=stamp, angle_min=ANGLE_MIN,
        angle_max=ANGLE_MIN + (BEAMS - 1) * ANGLE_INCREMENT, angle_increment=ANGLE_INCREMENT,
        range_min=RANGE_MIN, range_max=RANGE_MAX, ranges=ranges,
    )  # fmt: skip


def test_a_wall_ahead_shows_in_the_snapshot_and_nothing_seen_does_not():
    wall = scan(np.full(BEAMS, 1.0, dtype=np.float32))
    nothing = scan(np.zeros(BEAMS, dtype=np.float32))  # below range_min: no return
    seen, empty = snapshot_image(wall, 3, None), snapshot_image(nothing, 3, None)
    assert seen.shape == empty.shape and seen.ndim == 3
    assert (seen != empty).any(axis=2).sum() > 100  # the points drawn


def test_each_announcement_is_a_file_named_by_cabinet_and_stamp(tmp_path):
    folder = SnapshotFolder(tmp_path / "made")  # made if missing
    estimate = PoseEstimate(stamp=12.5, x=1.0, y=2.0, a=0.5, cov=np.eye(3), status="tracking")
    first = folder.save(scan(np.full(BEAMS, 2.0, dtype=np.float32)), 3, estimate, 1000.0)
    again = folder.save(scan(np.full(BEAMS, 2.0, dtype=np.float32)), 3, estimate, 2000.0)
    assert first.name == "cabinet3_t0012.50_1000.png" and again != first
    image = cv2.imread(str(first))
    assert (
        image is not None
        and image.shape[:2]
        == snapshot_image(scan(np.full(BEAMS, 2.0, dtype=np.float32)), 3, estimate).shape[:2]
    )
