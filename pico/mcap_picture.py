"""``pico info F.mcap --picture P.png [--at S]``: the scene at simulated time S drawn from the
recording's Foxglove channels alone (``/world``, ``/map``, ``/plan``, ``/scan`` and ``/tf``), the
way Foxglove's 3D panel composes them: the scan is placed through ``map -> odom -> base_link``.

What it draws is a check of the channels as much as a picture: a scan placed through a wrong
transform lands beside the walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from common.geometry import XYA, compose

PX_PER_M = 60
TICK_SPREAD_NS = 999_999  # the messages of one stamp are logged a nanosecond apart from it on
MARGIN_M = 0.5


def proto_decoder(name: str, descriptors: bytes) -> Any:
    """The protobuf message class of schema ``name`` from its FileDescriptorSet bytes."""
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(descriptors).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def _seconds(stamp: Any) -> float:
    return float(stamp.seconds + stamp.nanos / 1e9)


def _yaw(q: Any) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


@dataclass
class Scene:
    """The newest message of each channel up to a time, and every transform by its stamp."""

    latest: dict[str, Any] = field(default_factory=dict)
    edges: dict[tuple[str, str], dict[float, XYA]] = field(default_factory=dict)

    def edge(self, parent: str, child: str, at: float) -> XYA | None:
        """The newest transform ``parent -> child`` stamped at or before ``at`` (s)."""
        stamps = [t for t in self.edges.get((parent, child), {}) if t <= at + 1e-9]
        return self.edges[parent, child][max(stamps)] if stamps else None

    def pose(self, child: str, at: float = math.inf) -> XYA | None:
        """Where ``child`` (``base_link`` or ``truth``) is in ``map`` at ``at`` (s), as
        Foxglove looks a frame up: each transform of the chain at that time."""
        if child == "truth":
            return self.edge("map", "truth", at)
        odom, base = self.edge("map", "odom", at), self.edge("odom", "base_link", at)
        return None if odom is None or base is None else compose(odom, base)


def scene_at(path: Path, at_s: float) -> Scene:
    """The Foxglove channels of ``path`` read up to log time ``at_s``."""
    scene = Scene()
    decoders: dict[str, Any] = {}
    with path.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(
            ending_at=round(at_s * 1e9) + TICK_SPREAD_NS, log_time_order=True
        ):
            if not channel.topic.startswith("/") or schema is None:
                continue
            if schema.name not in decoders:
                decoders[schema.name] = proto_decoder(schema.name, schema.data)
            decoded = decoders[schema.name].FromString(message.data)
            if channel.topic == "/tf":
                for t in decoded.transforms:
                    edge = scene.edges.setdefault((t.parent_frame_id, t.child_frame_id), {})
                    pose = (t.translation.x, t.translation.y, _yaw(t.rotation))
                    edge[_seconds(t.timestamp)] = pose
            else:
                scene.latest[channel.topic] = decoded
    return scene


def _lines_of(update: Any) -> list[tuple[np.ndarray, Any]]:
    """Each line primitive of a SceneUpdate as an (N, 2) array of points, with its primitive."""
    out = []
    for entity in update.entities:
        for line in entity.lines:
            points = np.array([(p.x, p.y) for p in line.points], dtype=float)
            out.append((points, line))
    return out


def picture(path: Path, out: Path, at_s: float | None) -> float:
    """Draw ``path`` at ``at_s`` (None: its end) into the PNG ``out``; the time drawn."""
    if at_s is None:
        with path.open("rb") as stream:
            summary = make_reader(stream).get_summary()
        stats = None if summary is None else summary.statistics
        at_s = 0.0 if stats is None else stats.message_end_time / 1e9
    if not cv2.imwrite(str(out), draw(scene_at(path, at_s))):
        raise OSError(f"{out}: cannot write a PNG there")
    return at_s


def draw(scene: Scene) -> np.ndarray:
    """The scene as a BGR image, north up, ``PX_PER_M`` pixels per metre."""
    world = _lines_of(scene.latest["/world"]) if "/world" in scene.latest else []
    every = np.vstack([p for p, _ in world]) if world else np.zeros((1, 2))
    low, high = every.min(axis=0) - MARGIN_M, every.max(axis=0) + MARGIN_M
    width, height = ((high - low) * PX_PER_M).astype(int) + 1
    image = np.full((height, width, 3), 255, np.uint8)

    def px(points: np.ndarray) -> np.ndarray:
        scaled = (points - low) * PX_PER_M
        return np.stack([scaled[:, 0], height - 1 - scaled[:, 1]], axis=1).round().astype(np.int32)

    if "/map" in scene.latest:
        _draw_grid(image, scene.latest["/map"], px)
    for points, line in world:
        colour = tuple(int(255 * c) for c in (line.color.b, line.color.g, line.color.r))
        closed = line.type == 1  # LINE_LOOP
        if line.type == 2:  # LINE_LIST: pairs
            for a, b in px(points).reshape(-1, 2, 2):
                cv2.line(image, tuple(map(int, a)), tuple(map(int, b)), colour, 2)
        else:
            cv2.polylines(image, [px(points)], closed, colour, 2)
    if "/plan" in scene.latest:
        for points, _ in _lines_of(scene.latest["/plan"]):
            cv2.polylines(image, [px(points)], False, (200, 160, 0), 2)
    robot = scene.pose("base_link")
    scan = scene.latest.get("/scan")
    placed = None if scan is None else scene.pose("base_link", _seconds(scan.timestamp))
    if scan is not None and placed is not None:  # where the robot was when it scanned
        for x, y in px(scan_points(scan, placed)):
            cv2.circle(image, (int(x), int(y)), 1, (0, 0, 220), -1)
    for pose, colour in ((scene.pose("truth"), (0, 160, 0)), (robot, (200, 0, 0))):
        if pose is not None:
            centre = px(np.array([pose[:2]]))[0]
            ahead = (pose[0] + 0.3 * math.cos(pose[2]), pose[1] + 0.3 * math.sin(pose[2]))
            tip = px(np.array([ahead]))[0]
            cv2.circle(image, tuple(map(int, centre)), 6, colour, 2)
            cv2.line(image, tuple(map(int, centre)), tuple(map(int, tip)), colour, 2)
    return image


def scan_points(scan: Any, robot: XYA) -> np.ndarray:
    """The scan's returns in ``map``, placed at ``robot`` (beams with no return left out)."""
    ranges = np.asarray(scan.ranges, dtype=float)
    angles = np.linspace(scan.start_angle, scan.end_angle, len(ranges))
    keep = ranges > 0.01
    x, y, a = robot
    heading = a + angles[keep]
    r = ranges[keep]
    return np.stack([x + r * np.cos(heading), y + r * np.sin(heading)], axis=1)


def _draw_grid(image: np.ndarray, grid: Any, px: Any) -> None:
    """Occupied cells (over 50) dark grey, free ones light; unknown ones left white."""
    columns = grid.column_count
    cells = np.frombuffer(grid.data, dtype=np.uint8).reshape(-1, columns)
    size = grid.cell_size.x
    rows, cols = np.nonzero(cells < 255)
    centres = np.stack(
        [grid.pose.position.x + (cols + 0.5) * size, grid.pose.position.y + (rows + 0.5) * size],
        axis=1,
    )
    shade = np.where(cells[rows, cols] > 50, 90, 235)
    half = max(1, int(size * PX_PER_M / 2))
    for (x, y), value in zip(px(centres), shade, strict=True):
        v = int(value)
        corner, opposite = (int(x) - half, int(y) - half), (int(x) + half, int(y) + half)
        cv2.rectangle(image, corner, opposite, (v, v, v), -1)
