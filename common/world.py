"""World files (contract section 5): load, validate, and hand out geometry as numpy arrays.

A world is the course's map format (``points``, ``walls``, ``cabinets``, ``doors``, ``start_area``)
plus an optional ``sim`` block that only the simulator sees. ``read_world`` refuses a malformed
file with a ``WorldError`` whose one line names the file, the field and the entry.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    ValidationError,
)

from common.config import StrictModel, first_error, parse_json_object, read_text
from common.geometry import (
    FOOTPRINT_HALF_LENGTH,
    FOOTPRINT_HALF_WIDTH,
    FloatArray,
    box_polygon,
    footprint_clearance,
    point_in_polygon,
    polygon_segments,
    segments_cross,
    wrap_angle,
)
from common.keys import DATA_KEYS
from common.roster import SERVICES

Index = Annotated[StrictInt, Field(ge=0)]
Segment = tuple[Index, Index]
XY = tuple[StrictFloat, StrictFloat]
XYA = tuple[StrictFloat, StrictFloat, StrictFloat]
CABINET_YAW_TOLERANCE = 0.2


class WorldError(ValueError):
    """A world file that cannot be used; ``str()`` is one line naming file, field and entry."""


class _Point(BaseModel):
    model_config = ConfigDict(extra="ignore", allow_inf_nan=False)
    x: StrictFloat
    y: StrictFloat


class Noise(StrictModel):
    """Simulator noise: laser half-width (m), per-tick relative odometry noise, heading bias."""

    laser: StrictFloat = Field(0.01, ge=0)
    odom_trans: StrictFloat = Field(0.02, ge=0)
    odom_rot: StrictFloat = Field(0.02, ge=0)
    odom_bias: StrictFloat = Field(
        0.002, ge=0, description="std of the wandering heading bias, rad/m"
    )


class Pose2(StrictModel):
    x: StrictFloat
    y: StrictFloat
    a: StrictFloat = 0.0


class SimObject(StrictModel):
    polygon: list[XY] = Field(min_length=3)


class Mover(StrictModel):
    length: StrictFloat = Field(gt=0)
    width: StrictFloat = Field(gt=0)
    velocity: StrictFloat = Field(gt=0)
    trigger_radius: StrictFloat = Field(ge=0)
    repeat: StrictBool = False
    init_pose: XYA
    final_pose: XYA


class Teleport(StrictModel):
    """Extension: at ``at_s`` of simulated time the robot is carried to ``(x, y, a)``, and no
    sensor tells (a kidnapping, the standard test of global relocalization)."""

    at_s: StrictFloat = Field(ge=0)
    x: StrictFloat
    y: StrictFloat
    a: StrictFloat = 0.0


ROBOT_NAME = r"^[a-z][a-z0-9_]{0,31}$"  # a robot's name is a key segment: <ns>/<robot>/scan
SINGLE_ROBOT = "pico"  # the name of the one robot of a world without ``sim.robots``
# what follows the namespace in a key already (``<ns>/sim/state``, ``<ns>/alive/...``): no
# robot may be called so, or its keys would be another's
RESERVED_NAMES = frozenset(
    {*SERVICES, "fleet", "alive", "lockstep", "debug", *(k.split("/")[0] for k in DATA_KEYS)}
)


class RobotSpec(StrictModel):
    """Extension (a fleet): one robot of the world, its name and where it starts: at
    ``start``, or in the middle of its own ``start_area`` (facing +x) when no start is given.
    Its stack is given ``start_area`` as the map's start area, if set."""

    name: str = Field(pattern=ROBOT_NAME)
    start: Pose2 | None = None
    start_area: list[XY] | None = Field(None, min_length=3)


@dataclass(frozen=True)
class RobotStart:
    """Where one robot of the world starts (m, rad, world frame)."""

    name: str
    pose: tuple[float, float, float]


class SimBlock(StrictModel):
    start: Pose2 | None = None
    robots: list[RobotSpec] = []
    doors_closed: list[Index] = []
    objects: list[SimObject] = []
    movers: list[Mover] = []
    finish: tuple[XY, XY] | None = None
    noise: Noise = Noise()
    seed: StrictInt | None = None
    teleports: list[Teleport] = []


class _RawWorld(StrictModel):
    name: str | None = None
    points: list[_Point]
    walls: list[Segment] = []
    cabinets: list[list[Segment]] = []
    doors: list[list[Segment]] = []
    start_area: list[list[Segment]] = []
    sim: SimBlock = SimBlock()


@dataclass(frozen=True)
class Cabinet:
    """A cabinet polygon whose first edge is its front."""

    id: int
    polygon: FloatArray

    @property
    def front(self) -> FloatArray:
        return np.concatenate([self.polygon[0], self.polygon[1]])

    @property
    def front_length(self) -> float:
        return float(np.linalg.norm(self.polygon[1] - self.polygon[0]))

    @property
    def front_normal(self) -> FloatArray:
        """Unit normal of the front edge pointing away from the cabinet."""
        p0, p1 = self.polygon[0], self.polygon[1]
        d = (p1 - p0) / self.front_length
        normal = np.array([-d[1], d[0]])
        centre = self.polygon.mean(axis=0)
        return normal if np.dot(normal, (p0 + p1) / 2 - centre) > 0 else -normal

    @property
    def target(self) -> XYA:
        """The centre of the square in front of the front edge, facing the front."""
        mid = (self.polygon[0] + self.polygon[1]) / 2
        n = self.front_normal
        c = mid + n * self.front_length / 2
        return (float(c[0]), float(c[1]), math.atan2(-n[1], -n[0]))

    def reached(self, pose: XYA) -> bool:
        """Contract test: centre in the square in front of the front, facing it within 0.2 rad."""
        tx, ty, ta = self.target
        n = self.front_normal
        along = np.array([-n[1], n[0]])
        offset = np.array([pose[0] - tx, pose[1] - ty])
        half = self.front_length / 2
        inside = abs(offset @ n) <= half and abs(offset @ along) <= half
        return bool(inside and abs(wrap_angle(pose[2] - ta)) <= CABINET_YAW_TOLERANCE)


@dataclass(frozen=True)
class World:
    """A validated world. Segments are ``(N, 4)`` arrays ``[x1, y1, x2, y2]`` in metres."""

    name: str
    source: str
    points: FloatArray
    walls: FloatArray
    cabinets: list[Cabinet]
    doors: list[FloatArray]
    start_area: FloatArray | None
    sim: SimBlock
    raw: dict[str, Any] = field(repr=False)

    def check_cabinets(self, ids: list[int]) -> list[int]:
        """``ids`` if the map has each of these cabinets, else a ValueError naming the first
        one it does not have (for ``--cabinets`` and a task queue alike)."""
        known = [c.id for c in self.cabinets]
        for cabinet in ids:
            if cabinet not in known:
                raise ValueError(
                    f"--cabinets: {self.source} has no cabinet {cabinet} (it has {known})"
                )
        return ids

    def for_robot(self, name: str | None) -> World:
        """The world as robot ``name`` of a fleet (``sim.robots``) is given it: with that
        robot's own start area, if it has one, as the map's. None: the world itself. A
        ValueError names the robots for a name that is not one of them."""
        if name is None:
            return self
        robots = {r.name: r for r in self.sim.robots}
        if name not in robots:
            known = f"its robots: {', '.join(robots)}" if robots else "it has a single robot"
            raise ValueError(f"--robot: {self.source} has no robot '{name}' ({known})")
        area = robots[name].start_area
        if area is None:
            return self
        return replace(self, start_area=np.asarray(area, dtype=float))

    def robot_map(self) -> dict[str, Any]:
        """What the robot stack may know: the course-format map without the ``sim`` block."""
        return {k: v for k, v in self.raw.items() if k != "sim"}

    def robot_starts(self) -> list[RobotStart]:
        """Every robot of the world and where it starts: the ``sim.robots`` in their order, or
        the one robot (``SINGLE_ROBOT``) at ``sim.start``, else in the middle of the start
        area facing +x, else at the origin."""
        if self.sim.robots:
            return [RobotStart(r.name, _spec_start(r)) for r in self.sim.robots]
        start = self.sim.start
        if start is not None:
            return [RobotStart(SINGLE_ROBOT, (start.x, start.y, wrap_angle(start.a)))]
        if self.start_area is not None:
            centre = self.start_area.mean(axis=0)
            return [RobotStart(SINGLE_ROBOT, (float(centre[0]), float(centre[1]), 0.0))]
        return [RobotStart(SINGLE_ROBOT, (0.0, 0.0, 0.0))]

    def object_segments(self) -> FloatArray:
        """Outlines of the static objects that are not on the map."""
        parts = [polygon_segments(o.polygon) for o in self.sim.objects]
        return np.vstack(parts) if parts else np.zeros((0, 4))

    def static_segments(self) -> FloatArray:
        """Everything solid that never moves: walls, cabinets, static objects."""
        parts = [self.walls, *(polygon_segments(c.polygon) for c in self.cabinets)]
        return np.vstack([*parts, self.object_segments()])


def _spec_start(spec: RobotSpec) -> tuple[float, float, float]:
    if spec.start is not None:
        return (spec.start.x, spec.start.y, wrap_angle(spec.start.a))
    centre = np.asarray(spec.start_area, dtype=float).mean(axis=0)
    return (float(centre[0]), float(centre[1]), 0.0)


def _fail(source: str, where: str, problem: str) -> WorldError:
    return WorldError(f"{source}: {where}: {problem}")


def _segments(points: FloatArray, pairs: list[Segment], source: str, where: str) -> FloatArray:
    for j, (a, b) in enumerate(pairs):
        for k, index in enumerate((a, b)):
            if index >= len(points):
                raise _fail(
                    source,
                    f"{where}[{j}][{k}]",
                    f"point index {index} out of range ({len(points)} points)",
                )
        if np.linalg.norm(points[a] - points[b]) < 1e-9:
            raise _fail(source, f"{where}[{j}]", f"segment {a}-{b} has zero length")
    if not pairs:
        return np.zeros((0, 4))
    idx = np.asarray(pairs)
    return np.hstack([points[idx[:, 0]], points[idx[:, 1]]])


def _polygon(points: FloatArray, pairs: list[Segment], source: str, where: str) -> FloatArray:
    """A closed, simple polygon from a chain of segments; its vertices in chain order."""
    segs = _segments(points, pairs, source, where)
    if len(segs) < 3:
        raise _fail(source, where, f"a polygon needs at least 3 segments, got {len(segs)}")
    for j in range(len(segs)):
        nxt = (j + 1) % len(segs)
        if not np.allclose(segs[j, 2:4], segs[nxt, 0:2]):
            raise _fail(
                source,
                f"{where}[{nxt}]",
                f"does not start where segment {j} ends (not a closed chain)",
            )
    _check_simple(segs, source, where)
    return segs[:, 0:2].copy()


def _check_simple(segs: FloatArray, source: str, where: str) -> None:
    n = len(segs)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if segments_cross(segs[i], segs[j]):
                raise _fail(source, where, f"self-crossing polygon (segments {i} and {j} cross)")


def parse_world(text: str, source: str) -> World:
    """Validate a world given as JSON text; ``source`` names it in error messages."""
    data = parse_json_object(text, source, "world", WorldError)
    try:
        raw = _RawWorld.model_validate_json(text)
    except ValidationError as exc:
        where, problem = first_error(exc)
        raise _fail(source, where or "world", problem) from None

    points = np.array([[p.x, p.y] for p in raw.points], dtype=float).reshape(-1, 2)
    walls = _segments(points, raw.walls, source, "walls")
    cabinets = [
        Cabinet(i, _polygon(points, pairs, source, f"cabinets[{i}]"))
        for i, pairs in enumerate(raw.cabinets)
    ]
    doors = [_segments(points, pairs, source, f"doors[{i}]") for i, pairs in enumerate(raw.doors)]
    for i, door in enumerate(doors):
        if len(door) == 0:
            raise _fail(source, f"doors[{i}]", "a door needs at least one segment")
    if len(raw.start_area) > 1:
        raise _fail(source, "start_area", f"one polygon expected, got {len(raw.start_area)}")
    start_area = (
        _polygon(points, raw.start_area[0], source, "start_area[0]") if raw.start_area else None
    )
    _check_sim(raw.sim, walls, cabinets, doors, source)
    name = raw.name or Path(source).stem
    return World(name, source, points, walls, cabinets, doors, start_area, raw.sim, data)


def _check_sim(
    sim: SimBlock, walls: FloatArray, cabinets: list[Cabinet], doors: list[FloatArray], source: str
) -> None:
    for i, index in enumerate(sim.doors_closed):
        if index >= len(doors):
            raise _fail(
                source,
                f"sim.doors_closed[{i}]",
                f"door index {index} out of range ({len(doors)} doors)",
            )
    for i, obj in enumerate(sim.objects):
        _check_simple(polygon_segments(obj.polygon), source, f"sim.objects[{i}].polygon")
    for i, mover in enumerate(sim.movers):
        if np.allclose(mover.init_pose[:2], mover.final_pose[:2]):
            raise _fail(source, f"sim.movers[{i}]", "init_pose and final_pose are the same place")
    if sim.finish is not None and np.allclose(sim.finish[0], sim.finish[1]):
        raise _fail(source, "sim.finish", "the finish line has zero length")
    solids = _solids(sim, walls, cabinets, doors)
    if sim.start is not None:
        _check_free((sim.start.x, sim.start.y, sim.start.a), solids, source, "sim.start")
    _check_robots(sim, solids, source)
    for i, jump in enumerate(sim.teleports):
        _check_free((jump.x, jump.y, jump.a), solids, source, f"sim.teleports[{i}]")


Solid = tuple[str, FloatArray, FloatArray | None]  # name, segments, polygon (None: a wall)


def _solids(
    sim: SimBlock, walls: FloatArray, cabinets: list[Cabinet], doors: list[FloatArray]
) -> list[Solid]:
    """What the robot may not overlap at tick 0, by the name an error gives it."""
    solids: list[Solid] = [(f"walls[{i}]", walls[i : i + 1], None) for i in range(len(walls))]
    solids += [(f"cabinets[{c.id}]", polygon_segments(c.polygon), c.polygon) for c in cabinets]
    solids += [(f"doors[{i}]", doors[i], None) for i in sim.doors_closed]
    solids += [
        (f"sim.objects[{i}]", polygon_segments(o.polygon), np.asarray(o.polygon))
        for i, o in enumerate(sim.objects)
    ]
    for i, mover in enumerate(sim.movers):
        box = box_polygon(*mover.init_pose, mover.length, mover.width)
        solids.append((f"sim.movers[{i}]", polygon_segments(box), box))
    return solids


def _check_free(
    pose: tuple[float, float, float], solids: list[Solid], source: str, where: str
) -> None:
    for name, segs, polygon in solids:
        inside = polygon is not None and point_in_polygon((pose[0], pose[1]), polygon)
        if inside or footprint_clearance(pose, segs) <= 0.0:
            raise _fail(
                source, where, f"the robot's footprint at ({pose[0]}, {pose[1]}) overlaps {name}"
            )


def _check_robots(sim: SimBlock, solids: list[Solid], source: str) -> None:
    """Each robot of ``sim.robots`` has a name of its own and a start clear of every solid
    and of the robots before it (inside its start area, if it has one and a start)."""
    if sim.robots and sim.start is not None:
        raise _fail(source, "sim.start", "with sim.robots, each robot's start is given there")
    placed: list[Solid] = []
    for i, robot in enumerate(sim.robots):
        where = f"sim.robots[{i}]"
        if robot.start is None and robot.start_area is None:
            raise _fail(source, where, "a robot needs a start or a start_area")
        if robot.name in RESERVED_NAMES:
            raise _fail(source, f"{where}.name", f"'{robot.name}' is a key of its own: not a name")
        if any(r.name == robot.name for r in sim.robots[:i]):
            raise _fail(source, f"{where}.name", f"'{robot.name}' names two robots")
        if robot.start_area is not None:
            area = np.asarray(robot.start_area, dtype=float)
            _check_simple(polygon_segments(area), source, f"{where}.start_area")
            if robot.start is not None and not point_in_polygon(
                (robot.start.x, robot.start.y), area
            ):
                raise _fail(source, f"{where}.start", "the start is outside its start_area")
        pose = _spec_start(robot)
        _check_free(pose, solids + placed, source, where)
        box = box_polygon(*pose, 2 * FOOTPRINT_HALF_LENGTH, 2 * FOOTPRINT_HALF_WIDTH)
        placed.append((f"sim.robots[{i}] ('{robot.name}')", polygon_segments(box), box))


def read_world(path: str | Path) -> World:
    """Load and validate a world file (a shipped world by name: ``worlds.load_world``)."""
    file = Path(path)
    return parse_world(read_text(file, "world", WorldError), str(file))


def world_from_dict(data: dict[str, Any], source: str = "<world>") -> World:
    """Validate a world built in code (e.g. by the escape-room generator)."""
    return parse_world(json.dumps(data), source)
