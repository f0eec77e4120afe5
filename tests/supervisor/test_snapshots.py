"""The supervisor's snapshots at a cabinet (services.supervisor.snapshots)."""

import cv2
import numpy as np

from common.messages import PoseEstimate, Scan
from common.render import Scene, render_pov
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


def test_the_picture_is_the_point_of_view_of_the_valid_beams_captioned_with_the_pose():
    # beams 0 to 9 at 1.5 m, beam 20 just at range_max, beam 30 past it, the rest below range_min
    ranges = np.zeros(BEAMS, dtype=np.float32)
    ranges[:10] = 1.5
    ranges[20] = RANGE_MAX
    ranges[30] = RANGE_MAX + 1.0
    valid = [*range(10), 20]
    angles = ANGLE_MIN + np.array(valid) * ANGLE_INCREMENT
    r = ranges[valid].astype(float)
    points = np.column_stack([r * np.cos(angles), r * np.sin(angles)])
    estimate = PoseEstimate(stamp=7.5, x=1.004, y=-2.0, a=-0.5, cov=np.eye(3), status="tracking")
    got = snapshot_image(scan(ranges, 7.5), 4, estimate)
    assert got.dtype == np.uint8
    caption = "cabinet 4 at (1.00, -2.00, -0.50)"
    expected = render_pov(Scene(scan_points=points, stamp=7.5, state=caption))
    assert np.array_equal(got, expected)
    # without an estimate only the cabinet; another caption is another picture
    bare = render_pov(Scene(scan_points=points, stamp=7.5, state="cabinet 4"))
    assert np.array_equal(snapshot_image(scan(ranges, 7.5), 4, None), bare)
    assert not np.array_equal(bare, expected)
    other = render_pov(
        Scene(scan_points=points, stamp=7.5, state="cabinet 4 at (1.00, 2.00, -0.50)")
    )
    assert not np.array_equal(other, expected)


def test_the_folder_is_made_with_its_parents_and_the_name_pads_the_stamp(tmp_path):
    folder = SnapshotFolder(tmp_path / "a" / "b")
    SnapshotFolder(tmp_path / "a" / "b")  # already there: fine
    ranges = np.full(BEAMS, 2.0, dtype=np.float32)
    estimate = PoseEstimate(stamp=7.5, x=3.0, y=4.0, a=1.0, cov=np.eye(3), status="tracking")
    path = folder.save(scan(ranges, 7.5), 12, estimate, 1700000000.9)
    assert path == tmp_path / "a" / "b" / "cabinet12_t0007.50_1700000000.png"
    image = cv2.imread(str(path))
    assert image is not None  # the picture with its caption, losslessly
    assert np.array_equal(image, snapshot_image(scan(ranges, 7.5), 12, estimate))
    assert not np.array_equal(image, snapshot_image(scan(ranges, 7.5), 12, None))
