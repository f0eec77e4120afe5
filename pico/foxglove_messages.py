"""PICO's messages as Foxglove's well-known messages (``foxglove.messages``), for the 3D panel.

Pure functions: a validated PICO message in, a Foxglove message out. The frames follow the ROS
convention (REP 105): ``map`` (the world frame of the map file) -> ``odom`` (where the drifting
odometry integrates) -> ``base_link`` (the robot; the laser is at its origin), and ``truth``, the
simulator's true pose, as a child of ``map``. Distances are metres, angles radians, times the
simulated seconds of the stamps.
"""

from __future__ import annotations

import math

import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CompressedImage,
    FrameTransform,
    Grid,
    LaserScan,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    Pose,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    Vector2,
    Vector3,
)

from common import messages as pico
from common.geometry import XYA, compose, relative
from common.world import World

MAP, ODOM, BASE, TRUTH = "map", "odom", "base_link", "truth"
WALL = Color(r=0.55, g=0.55, b=0.6, a=1.0)
DOOR = Color(r=0.95, g=0.55, b=0.1, a=1.0)
CABINET = Color(r=0.2, g=0.45, b=0.95, a=1.0)
START = Color(r=0.3, g=0.8, b=0.3, a=0.8)
PATH = Color(r=0.1, g=0.8, b=0.9, a=1.0)
GOAL = Color(r=0.95, g=0.2, b=0.6, a=1.0)


def timestamp(seconds: float) -> Timestamp:
    """A stamp in seconds as Foxglove's ``Timestamp`` (whole seconds and nanoseconds)."""
    nanos = round(seconds * 1e9)
    return Timestamp(sec=nanos // 1_000_000_000, nsec=nanos % 1_000_000_000)


def _position(x: float, y: float, z: float = 0.0) -> Vector3:
    return Vector3(x=x, y=y, z=z)


def _yaw(a: float) -> Quaternion:
    """A rotation by ``a`` about +z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(a / 2), w=math.cos(a / 2))


def planar_pose(x: float, y: float, a: float) -> Pose:
    """A pose in the plane (yaw ``a`` about +z) as a 3D ``Pose``."""
    return Pose(position=_position(x, y), orientation=_yaw(a))


def transform(parent: str, child: str, stamp: float, pose: XYA) -> FrameTransform:
    """The transform that places frame ``child`` at ``pose`` in frame ``parent``."""
    return FrameTransform(
        timestamp=timestamp(stamp),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=_position(pose[0], pose[1]),
        rotation=_yaw(pose[2]),
    )


def map_to_odom(estimate: XYA, odometry: XYA) -> XYA:
    """Where the odometry frame lies in the map: ``estimate (-) odometry``, both of one tick, so
    that ``map -> odom -> base_link`` composes to the estimate."""
    return compose(estimate, relative(odometry, (0.0, 0.0, 0.0)))


def laser_scan(scan: pico.Scan) -> LaserScan:
    """The scan in ``base_link``, every range as it came (0.0 is a beam with no return)."""
    return LaserScan(
        timestamp=timestamp(scan.stamp),
        frame_id=BASE,
        pose=planar_pose(0.0, 0.0, 0.0),
        start_angle=scan.angle_min,
        end_angle=scan.angle_max,
        ranges=scan.ranges.astype(float).tolist(),
    )


def occupancy_grid(grid: pico.Grid) -> Grid:
    """The occupancy grid in ``map``, one ``uint8`` field ``occupancy`` (0..100, 255 unknown);
    row 0 is the row at ``origin_y``, as in PICO's grid."""
    return Grid(
        timestamp=timestamp(grid.stamp),
        frame_id=MAP,
        pose=planar_pose(grid.origin_x, grid.origin_y, 0.0),
        column_count=grid.width,
        cell_size=Vector2(x=grid.resolution, y=grid.resolution),
        row_stride=grid.width,
        cell_stride=1,
        fields=[
            PackedElementField(name="occupancy", offset=0, type=PackedElementFieldNumericType.Uint8)
        ],
        data=np.ascontiguousarray(grid.occupancy, dtype=np.uint8).tobytes(),
    )


def pose_in_frame(stamp: float, pose: XYA, frame: str = MAP) -> PoseInFrame:
    return PoseInFrame(timestamp=timestamp(stamp), frame_id=frame, pose=planar_pose(*pose))


def _lines(segments: np.ndarray, color: Color, thickness: float) -> LinePrimitive:
    """``(N, 4)`` segments ``[x1, y1, x2, y2]`` as one line list."""
    points = [Point3(x=float(x), y=float(y), z=0.0) for x, y in segments.reshape(-1, 2)]
    return LinePrimitive(
        type=LinePrimitiveLineType.LineList, thickness=thickness, points=points, color=color
    )


def _loop(polygon: np.ndarray, color: Color, thickness: float) -> LinePrimitive:
    points = [Point3(x=float(x), y=float(y), z=0.0) for x, y in polygon]
    return LinePrimitive(
        type=LinePrimitiveLineType.LineLoop, thickness=thickness, points=points, color=color
    )


def world_scene(world: World, stamp: float = 0.0) -> SceneUpdate:
    """The map's walls, doors, start area and cabinets (with their ids) in ``map``."""
    cabinets = [_loop(c.polygon, CABINET, 0.04) for c in world.cabinets]
    labels = [
        TextPrimitive(
            pose=planar_pose(float(c.polygon[:, 0].mean()), float(c.polygon[:, 1].mean()), 0.0),
            billboard=True,
            font_size=0.3,
            color=CABINET,
            text=str(c.id),
        )
        for c in world.cabinets
    ]
    lines = [_lines(world.walls, WALL, 0.05), *cabinets]
    lines += [_lines(door, DOOR, 0.05) for door in world.doors]
    if world.start_area is not None:
        lines.append(_lines(world.start_area, START, 0.02))
    entity = SceneEntity(
        timestamp=timestamp(stamp), frame_id=MAP, id="world", lines=lines, texts=labels
    )
    return SceneUpdate(entities=[entity])


def plan_scene(path: pico.Path | None, goal: pico.Goal | None) -> SceneUpdate:
    """The planner's path (a line strip) and the goal (an arrow along its heading) in ``map``."""
    lines, arrows = [], []
    if path is not None and len(path.points) >= 2:
        points = [Point3(x=float(x), y=float(y), z=0.02) for x, y in path.points]
        lines.append(
            LinePrimitive(
                type=LinePrimitiveLineType.LineStrip, thickness=0.04, points=points, color=PATH
            )
        )
    if goal is not None:
        arrows.append(
            ArrowPrimitive(
                pose=planar_pose(goal.x, goal.y, goal.a),
                shaft_length=0.3,
                shaft_diameter=0.05,
                head_length=0.15,
                head_diameter=0.12,
                color=GOAL,
            )
        )
    stamp = max(getattr(path, "stamp", 0.0), getattr(goal, "stamp", 0.0))
    entity = SceneEntity(
        timestamp=timestamp(stamp), frame_id=MAP, id="plan", lines=lines, arrows=arrows
    )
    return SceneUpdate(entities=[entity])


def compressed_image(stamp: float, data: bytes, format: str = "jpeg") -> CompressedImage:
    """An encoded image (the viewer's views) as Foxglove's ``CompressedImage``."""
    return CompressedImage(timestamp=timestamp(stamp), frame_id="", data=data, format=format)


def log_line(stamp: float, name: str, text: str, warning: bool = False) -> Log:
    """An event or a spoken sentence as a ``Log`` line from ``name``."""
    level = LogLevel.Warning if warning else LogLevel.Info
    return Log(timestamp=timestamp(stamp), level=level, message=text, name=name)
