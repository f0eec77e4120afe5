"""The two pictures of the stack, drawn with OpenCV (pure: from a ``Scene`` of plain values).

The viewer draws both; the supervisor saves the point of view at each cabinet. So the drawing
lives here, below every service, and neither service imports the other.

- The **world map** (the seed's left window): the map's walls, doors and cabinets, the occupancy
  grid in shades by probability, the planned path in green, PICO at its estimated pose (red),
  at its odometry pose (blue, anchored where the estimate first tracked, so the drift shows) and
  at its true pose (grey outline), the corners the localizer matched in two colours, the
  controller's attractive, repulsive and resulting vectors as arrows, the FSM state, goal and
  queue as text, and a scale bar.
- PICO's **point of view** (the seed's window saved at each cabinet): the raw scan around the
  robot, the fitted lines, corners and wall ends, in the robot frame (forward is up).

Images are BGR ``uint8`` arrays; nothing here knows about Zenoh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from common.geometry import (
    FOOTPRINT_HALF_LENGTH,
    FOOTPRINT_HALF_WIDTH,
    XYA,
    FloatArray,
    box_polygon,
    polygon_segments,
)
from common.world import World

Image = NDArray[np.uint8]

WALL = (40, 40, 40)
DOOR = (60, 140, 220)
CABINET = (30, 110, 30)
PATH = (0, 200, 0)
ESTIMATE = (0, 0, 230)
ODOMETRY = (220, 80, 0)
TRUTH = (150, 150, 150)
CONVEX = (200, 0, 200)  # magenta, as in the seed
CONCAVE = (200, 200, 0)  # cyan
UNMATCHED = (0, 0, 255)
SCAN = (200, 60, 0)
LINE = (255, 120, 0)
TEXT = (0, 0, 0)


@dataclass
class Scene:
    """The newest of everything the views show; any part may be missing (None)."""

    world: World | None = None
    occupancy: NDArray[np.uint8] | None = None  # the contract's Grid layout, row 0 at origin y
    grid_origin: tuple[float, float] = (0.0, 0.0)
    grid_resolution: float = 0.05
    estimate: XYA | None = None
    status: str = ""
    odometry: XYA | None = None  # already in the map frame
    truth: XYA | None = None
    path: FloatArray | None = None
    scan_points: FloatArray | None = None  # robot frame
    features: dict[str, Any] = field(default_factory=dict)  # the localizer's debug
    fields: dict[str, Any] = field(default_factory=dict)  # the controller's debug
    state: str = ""
    goal: XYA | None = None
    queue: list[int] = field(default_factory=list)
    stamp: float = 0.0


@dataclass(frozen=True)
class MapFrame:
    """Pixels per metre and where the world's lower-left corner lands (y points up)."""

    low: FloatArray
    high: FloatArray
    scale: float
    margin_px: int = 20

    @classmethod
    def around(cls, world: World, width_px: int = 720) -> MapFrame:
        points = world.walls.reshape(-1, 2)
        low, high = points.min(axis=0), points.max(axis=0)
        scale = (width_px - 40) / max(float(high[0] - low[0]), 1e-6)
        return cls(low, high, scale)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        w, h = (self.high - self.low) * self.scale
        return int(w) + 2 * self.margin_px, int(h) + 2 * self.margin_px + 40

    def px(self, xy: FloatArray) -> NDArray[np.int32]:
        """World points ``(..., 2)`` to pixel coordinates ``(..., 2)``."""
        xy = np.asarray(xy, dtype=float)
        height = self.size[1]
        col = self.margin_px + (xy[..., 0] - self.low[0]) * self.scale
        row = height - 40 - self.margin_px - (xy[..., 1] - self.low[1]) * self.scale
        return np.asarray(np.rint(np.stack([col, row], axis=-1)), dtype=np.int32)


def _segments(image: Image, frame: MapFrame, segments: FloatArray, colour: Any, width: int) -> None:
    for x1, y1, x2, y2 in segments:
        a, b = frame.px(np.array([x1, y1])), frame.px(np.array([x2, y2]))
        cv2.line(
            image, tuple(int(v) for v in a), tuple(int(v) for v in b), colour, width, cv2.LINE_AA
        )


def _robot(image: Image, frame: MapFrame, pose: XYA, colour: Any, filled: bool) -> None:
    outline = frame.px(box_polygon(*pose, 2 * FOOTPRINT_HALF_LENGTH, 2 * FOOTPRINT_HALF_WIDTH))
    if filled:
        cv2.fillPoly(image, [outline], colour)
    else:
        cv2.polylines(image, [outline], True, colour, 2, cv2.LINE_AA)
    tip = np.array([pose[0] + 0.2 * math.cos(pose[2]), pose[1] + 0.2 * math.sin(pose[2])])
    cv2.line(image, tuple(int(v) for v in frame.px(np.array(pose[:2]))),
             tuple(int(v) for v in frame.px(tip)), colour, 2, cv2.LINE_AA)  # fmt: skip


def _to_world(pose: XYA, local: FloatArray) -> FloatArray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack(
        [pose[0] + c * local[:, 0] - s * local[:, 1], pose[1] + s * local[:, 0] + c * local[:, 1]]
    )


def _grid(image: Image, frame: MapFrame, scene: Scene) -> None:
    """Occupancy in shades: darker the likelier, unknown (255) and free left white."""
    occupancy = scene.occupancy
    assert occupancy is not None
    p = occupancy.astype(float)
    shade = np.where((occupancy == 255) | (p < 50), 255.0, 255.0 - 2.2 * (p - 50) * 2)
    shade = np.clip(shade, 60, 255).astype(np.uint8)
    flipped = shade[::-1]  # row 0 is at the bottom of the world
    res = scene.grid_resolution
    ox, oy = scene.grid_origin
    top_left = frame.px(np.array([ox, oy + occupancy.shape[0] * res]))
    size = (
        round(occupancy.shape[1] * res * frame.scale),
        round(occupancy.shape[0] * res * frame.scale),
    )
    scaled = cv2.resize(flipped, size, interpolation=cv2.INTER_NEAREST)
    x0, y0 = int(top_left[0]), int(top_left[1])
    h, w = image.shape[:2]
    xa, ya = max(x0, 0), max(y0, 0)
    xb, yb = min(x0 + size[0], w), min(y0 + size[1], h)
    if xa >= xb or ya >= yb:
        return
    patch = scaled[ya - y0 : yb - y0, xa - x0 : xb - x0]
    region = image[ya:yb, xa:xb]
    darker = np.minimum(region, patch[..., None])
    region[...] = darker


def _arrow(image: Image, frame: MapFrame, pose: XYA, vector: list[float], colour: Any) -> None:
    if len(vector) != 2 or not all(math.isfinite(v) for v in vector):
        return
    end = _to_world(pose, np.array([[0.5 * vector[0], 0.5 * vector[1]]]))[0]
    start = frame.px(np.array(pose[:2]))
    tip = frame.px(end)
    cv2.arrowedLine(
        image, (int(start[0]), int(start[1])), (int(tip[0]), int(tip[1])), colour, 2,
        cv2.LINE_AA, tipLength=0.3,
    )  # fmt: skip


def _layout(image: Image, frame: MapFrame, world: World) -> None:
    """The map itself: walls, doors, and the cabinets with their ids."""
    _segments(image, frame, world.walls, WALL, 2)
    for door in world.doors:
        _segments(image, frame, door, DOOR, 1)
    for cabinet in world.cabinets:
        _segments(image, frame, polygon_segments(cabinet.polygon), CABINET, 2)
        label = frame.px(cabinet.polygon.mean(axis=0))
        cv2.putText(image, str(cabinet.id), (int(label[0]) - 4, int(label[1]) + 4),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, CABINET, 1, cv2.LINE_AA)  # fmt: skip


def _route(image: Image, frame: MapFrame, scene: Scene) -> None:
    """The planned path (two points or more) and the goal, as a cross."""
    if scene.path is not None and len(scene.path) >= 2:
        cv2.polylines(image, [frame.px(scene.path)], False, PATH, 2, cv2.LINE_AA)
    if scene.goal is not None:
        g = frame.px(np.array(scene.goal[:2]))
        cv2.drawMarker(image, (int(g[0]), int(g[1])), PATH, cv2.MARKER_CROSS, 14, 2)


def _estimate(image: Image, frame: MapFrame, scene: Scene, estimate: XYA) -> None:
    """PICO at its estimated pose, the corners the localizer matched (placed from that pose),
    and the controller's field vectors as arrows from it."""
    _robot(image, frame, estimate, ESTIMATE, filled=True)
    corners = scene.features.get("corners") or []
    for x, y, kind, matched in corners:
        if int(matched) < 0:
            continue
        point = frame.px(_to_world(estimate, np.array([[x, y]]))[0])
        colour = CONVEX if kind == "convex" else CONCAVE
        cv2.circle(image, (int(point[0]), int(point[1])), 4, colour, -1, cv2.LINE_AA)
    for key, colour in (
        ("attractive", PATH),
        ("repulsive", (0, 140, 255)),
        ("velocity", ESTIMATE),
    ):
        vector = scene.fields.get(key)
        if isinstance(vector, list):
            _arrow(image, frame, estimate, vector, colour)


def _caption(image: Image, frame: MapFrame, scene: Scene) -> None:
    """The time, FSM state, localizer status and queue at the bottom, and a one-metre bar."""
    width, height = frame.size
    text = f"t={scene.stamp:6.1f} s  {scene.state}  {scene.status}"
    if scene.queue:
        text += f"  queue {scene.queue}"
    cv2.putText(image, text, (10, height - 14), cv2.FONT_HERSHEY_SIMPLEX, 0.5, TEXT, 1, cv2.LINE_AA)
    bar = round(frame.scale)  # one metre
    cv2.line(image, (width - bar - 20, height - 18), (width - 20, height - 18), TEXT, 3)
    cv2.putText(image, "1 m", (width - bar // 2 - 34, height - 26), cv2.FONT_HERSHEY_SIMPLEX,
                0.4, TEXT, 1, cv2.LINE_AA)  # fmt: skip


def render_map(scene: Scene, frame: MapFrame) -> Image:
    """The world-map view."""
    width, height = frame.size
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    if scene.occupancy is not None:
        _grid(image, frame, scene)
    if scene.world is not None:
        _layout(image, frame, scene.world)
    _route(image, frame, scene)
    if scene.truth is not None:
        _robot(image, frame, scene.truth, TRUTH, filled=False)
    if scene.odometry is not None:
        _robot(image, frame, scene.odometry, ODOMETRY, filled=False)
    if scene.estimate is not None:
        _estimate(image, frame, scene, scene.estimate)
    _caption(image, frame, scene)
    return image


POV_SIZE, POV_SCALE = 480, 60.0


def render_pov(scene: Scene) -> Image:
    """PICO's point of view: the scan and the localizer's features, forward up."""
    image = np.full((POV_SIZE, POV_SIZE, 3), 255, dtype=np.uint8)
    centre = np.array([POV_SIZE / 2, POV_SIZE * 0.7])

    def px(local: FloatArray) -> NDArray[np.int32]:
        local = np.asarray(local, dtype=float).reshape(-1, 2)
        return np.rint(centre + np.column_stack([-local[:, 1], -local[:, 0]]) * POV_SCALE).astype(
            np.int32
        )

    if scene.scan_points is not None and len(scene.scan_points):
        cells = px(scene.scan_points)
        keep = (
            (cells[:, 0] >= 0)
            & (cells[:, 0] < POV_SIZE)
            & (cells[:, 1] >= 0)
            & (cells[:, 1] < POV_SIZE)
        )
        image[cells[keep, 1], cells[keep, 0]] = SCAN
    for x1, y1, x2, y2 in scene.features.get("lines") or []:
        a, b = px(np.array([x1, y1]))[0], px(np.array([x2, y2]))[0]
        cv2.line(image, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), LINE, 1, cv2.LINE_AA)
    for x, y, kind, matched in scene.features.get("corners") or []:
        p = px(np.array([x, y]))[0]
        colour = CONVEX if kind == "convex" else CONCAVE
        cv2.circle(image, (int(p[0]), int(p[1])), 5, colour if int(matched) >= 0 else UNMATCHED,
                   -1 if int(matched) >= 0 else 1, cv2.LINE_AA)  # fmt: skip
    hl, hw = FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH
    cv2.polylines(
        image, [px(np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]]))], True, ESTIMATE, 2
    )
    cv2.putText(image, f"t={scene.stamp:.1f} s  {scene.state}", (10, 22), cv2.FONT_HERSHEY_SIMPLEX,
                0.5, TEXT, 1, cv2.LINE_AA)  # fmt: skip
    cv2.line(image, (10, POV_SIZE - 15), (10 + int(POV_SCALE), POV_SIZE - 15), TEXT, 2)
    cv2.putText(image, "1 m", (14, POV_SIZE - 22), cv2.FONT_HERSHEY_SIMPLEX, 0.4, TEXT, 1)
    return image


def side_by_side(left: Image, right: Image) -> Image:
    """Both views in one picture (the right one padded to the left one's height)."""
    height = max(left.shape[0], right.shape[0])

    def pad(image: Image) -> Image:
        extra = height - image.shape[0]
        return (
            np.vstack([image, np.full((extra, image.shape[1], 3), 255, np.uint8)])
            if extra
            else image
        )

    return np.hstack([pad(left), np.full((height, 4, 3), 200, np.uint8), pad(right)])
