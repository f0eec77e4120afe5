"""The simulation itself, one 30 Hz tick at a time (pure: no Zenoh, no clock).

``SimCore.step()`` applies the current command for one tick: movers walk, doors slide, the base
moves unless that would make the footprint touch anything (then it stops at contact and the
contact is counted), odometry measures the motion, and the laser is cast from the new pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import Field

from common.config import StrictModel
from common.geometry import (
    MAX_VA,
    MAX_VX,
    MAX_VY,
    FloatArray,
    footprint_clearance,
    point_in_polygon,
    wrap_angle,
)
from common.raycast import cast
from common.tick import DT
from common.world import RobotStart, World
from services.sim.actors import Door, MoverState
from services.sim.body import Body, Pose3, move_until_contact, outlines
from services.sim.odometry import DriftingOdometry

BEAMS = 1000
ANGLE_MIN, ANGLE_MAX = -2.0, 2.0
ANGLE_INCREMENT = (ANGLE_MAX - ANGLE_MIN) / (BEAMS - 1)
RANGE_MIN, RANGE_MAX = 0.01, 10.0


class BaseParams(StrictModel):
    """The base's watchdog, as on a real robot base: with no command for ``cmd_timeout_s``
    (simulated seconds) it brakes to zero, by ``brake_linear`` m/s^2 and ``brake_angular``
    rad/s^2. A controller that dies then costs at most 0.1 m at 0.71 m/s, the diagonal's best
    (two of its periods at 30 Hz, then three ticks of braking). In lockstep every tick waits
    for its command, so the watchdog fires only when a command is lost."""

    cmd_timeout_s: float = Field(0.067, gt=0, le=5.0)
    brake_linear: float = Field(10.0, gt=0)
    brake_angular: float = Field(10.0, gt=0)


@dataclass(frozen=True)
class SimEvent:
    kind: str
    text: str
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Tick:
    """What the simulator publishes for one tick."""

    seq: int
    stamp: float
    ranges: np.ndarray  # float32[1000], 0.0 for no return
    odom: tuple[float, float, float]
    truth: tuple[float, float, float]
    events: list[SimEvent]


def clip_command(vx: float, vy: float, va: float) -> tuple[float, float, float]:
    """The contract's speed caps, each component clipped on its own."""
    return (
        min(max(vx, -MAX_VX), MAX_VX),
        min(max(vy, -MAX_VY), MAX_VY),
        min(max(va, -MAX_VA), MAX_VA),
    )


def brake(
    command: tuple[float, float, float], base: BaseParams, dt: float
) -> tuple[float, float, float]:
    """``command`` slowed by one step of ``dt`` at the base's braking limits: the linear
    velocity along its own direction, the turn rate on its own; never past zero."""
    vx, vy, va = command
    speed = math.hypot(vx, vy)
    scale = max(0.0, speed - base.brake_linear * dt) / speed if speed > 0 else 0.0
    turn = max(0.0, abs(va) - base.brake_angular * dt)
    return (vx * scale, vy * scale, math.copysign(turn, va))


def body_motion(vx: float, vy: float, va: float, dt: float) -> tuple[float, float, float]:
    """Exact displacement ``(dx, dy, da)`` in the start frame for a constant body twist over dt."""
    da = va * dt
    if abs(da) < 1e-9:
        return (vx * dt, vy * dt, da)
    s, c = math.sin(da), math.cos(da)
    return ((vx * s - vy * (1 - c)) / va, (vx * (1 - c) + vy * s) / va, da)


class SimCore:
    """The simulated world and its robots; deterministic for a given world and seed.

    A world has one robot unless its ``sim.robots`` lists several (a fleet). The first robot's
    noise comes from the seed itself, robot i's from ``(seed, i)``, so that the first robot's
    run does not depend on how many others share the world. ``step`` and the attributes
    ``truth``, ``odometry``, ``command``, ``collisions``, ... are the first robot's; a fleet's
    shell uses ``step_all`` and ``bodies``.
    """

    def __init__(
        self, world: World, seed: int | None = None, base: BaseParams | None = None
    ) -> None:
        self.world = world
        self.base = base if base is not None else BaseParams()
        self.seed = seed if seed is not None else (world.sim.seed or 0)
        self.static = world.static_segments()
        self.reset()

    def reset(self) -> None:
        """Back to the world's initial state, tick 0."""
        sim = self.world.sim
        self.seq = 0
        self.bodies = [self._body(i, start) for i, start in enumerate(self.world.robot_starts())]
        self.rng = self.bodies[0].rng
        closed = set(sim.doors_closed)
        self.doors = [Door(segs, closed=i in closed) for i, segs in enumerate(self.world.doors)]
        self.movers = [MoverState.start(m) for m in sim.movers]
        self._obstacles_of: tuple[Any, ...] | None = None
        self.obstacles = self._obstacles()
        for i, body in enumerate(self.bodies):
            body.min_clearance = footprint_clearance(body.truth, self.obstacles)
            body.min_robot_clearance = footprint_clearance(body.truth, outlines(self.bodies, i))
        self._scheduled = sorted(sim.teleports, key=lambda t: t.at_s)  # the world's kidnappings

    def _body(self, index: int, start: RobotStart) -> Body:
        rng = np.random.default_rng(self.seed if index == 0 else (self.seed, index))
        odometry = DriftingOdometry(self.world.sim.noise, rng)
        return Body(start.name, start.pose, rng, odometry)

    # --- the first robot, for a world of one ---------------------------------------------
    @property
    def truth(self) -> Pose3:
        return self.bodies[0].truth

    @truth.setter
    def truth(self, pose: Pose3) -> None:
        self.bodies[0].truth = pose

    @property
    def odometry(self) -> DriftingOdometry:
        return self.bodies[0].odometry

    @property
    def command(self) -> Pose3:
        return self.bodies[0].command

    @property
    def collisions(self) -> int:
        return self.bodies[0].collisions

    @property
    def in_contact(self) -> bool:
        return self.bodies[0].in_contact

    @property
    def min_clearance(self) -> float:
        return self.bodies[0].min_clearance

    @property
    def distance(self) -> float:
        return self.bodies[0].distance

    @property
    def teleports(self) -> int:
        return self.bodies[0].teleports

    @property
    def stamp(self) -> float:
        return self.seq * DT

    # --- commands and requests -----------------------------------------------------------
    def set_command(self, vx: float, vy: float, va: float, robot: int = 0) -> None:
        """A new velocity command (robot frame) for robot ``robot``, clipped to the caps; it
        holds until the next, or until the watchdog's ``cmd_timeout_s`` has passed."""
        body = self.bodies[robot]
        body.command = clip_command(vx, vy, va)
        body.command_stamp = self.stamp
        body.braking = False

    def _watchdog(self, body: Body, events: list[SimEvent]) -> None:
        """No command for ``cmd_timeout_s``: brake the base one tick's worth towards zero."""
        if self.stamp - body.command_stamp <= self.base.cmd_timeout_s + 1e-9:
            return
        if not body.braking and any(body.command):
            body.braking = True
            text = f"no command for {self.base.cmd_timeout_s} s: braking"
            events.append(SimEvent("watchdog", text, {"command": list(body.command)}))
        body.command = brake(body.command, self.base, DT)

    def teleport(self, pose: Pose3, robot: int = 0) -> None:
        """Move robot ``robot`` to ``pose`` at once, telling no sensor (a kidnapping: odometry
        goes on from where it was). ``ValueError`` if the footprint would touch anything there."""
        if not all(math.isfinite(v) for v in pose):
            raise ValueError(f"teleport pose must be finite, got {pose}")
        self._obstacles()
        if footprint_clearance(pose, self._solids_for(robot)) <= 0.0:
            raise ValueError(f"teleport to ({pose[0]:.2f}, {pose[1]:.2f}) would touch an obstacle")
        body = self.bodies[robot]
        body.truth = (pose[0], pose[1], wrap_angle(pose[2]))
        body.in_contact = body.in_robot_contact = False
        body.teleports += 1

    def open_doors_near_robot(self, robot: int = 0) -> list[int]:
        """Start opening every closed door whose line is within 1 m of robot ``robot``; their
        indices."""
        opened = []
        for i, door in enumerate(self.doors):
            if door.within_reach(self.bodies[robot].truth[:2]) and not door.opening:
                door.opening = True
                opened.append(i)
        return opened

    # --- the world -----------------------------------------------------------------------
    def _obstacles(self) -> FloatArray:
        """Walls, objects, doors and movers as segments, built again only when a door or a
        mover has moved since the last tick."""
        now = tuple((d.closed, d.slid) for d in self.doors) + tuple(
            (m.x, m.y, m.a) for m in self.movers
        )
        if now != self._obstacles_of:
            moving = [d.solid() for d in self.doors] + [m.segments() for m in self.movers]
            self.obstacles = np.vstack([self.static, *moving]) if moving else self.static
            self._obstacles_of = now
        return self.obstacles

    def _solids_for(self, robot: int) -> FloatArray:
        """What robot ``robot`` can touch or see: the obstacles (as of the last tick or
        ``_obstacles``) and the other robots where they are."""
        others = outlines(self.bodies, robot)
        return np.vstack([self.obstacles, others]) if len(others) else self.obstacles

    def _move(self, robot: int, events: list[SimEvent]) -> None:
        """Move robot ``robot`` by its command for one tick, stopping at contact; count and
        tell a new contact, with a wall or the like or with another robot."""
        body = self.bodies[robot]
        others = outlines(self.bodies, robot)
        solids = np.vstack([self.obstacles, others]) if len(others) else self.obstacles
        before = body.truth
        motion = move_until_contact(before, body_motion(*body.command, DT), solids)
        body.truth = motion.pose
        hit_robot = motion.blocked is not None and len(others) > 0
        if hit_robot and motion.blocked is not None:
            hit_robot = footprint_clearance(motion.blocked, self.obstacles) > 0.0
        if motion.contact and not hit_robot and not body.in_contact:
            body.collisions += 1
            events.append(_contact_event("collision", body, body.collisions))
        if hit_robot and not body.in_robot_contact:
            body.robot_contacts += 1
            events.append(_contact_event("robot_contact", body, body.robot_contacts))
        body.in_contact, body.in_robot_contact = motion.contact and not hit_robot, hit_robot
        if len(others):
            body.min_clearance = min(
                body.min_clearance, footprint_clearance(body.truth, self.obstacles)
            )
            body.min_robot_clearance = min(
                body.min_robot_clearance, footprint_clearance(body.truth, others)
            )
        else:
            body.min_clearance = min(body.min_clearance, motion.clearance)
        dx, dy, da = _relative_motion(before, body.truth)
        body.distance += math.hypot(dx, dy)
        body.odometry.update(dx, dy, da)

    def scan(self, robot: int = 0) -> np.ndarray:
        """Robot ``robot``'s laser from its pose: float32[1000], uniform noise, 0.0 for no
        return."""
        body = self.bodies[robot]
        ranges = cast(body.truth, self._solids_for(robot), ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
        noise = self.world.sim.noise.laser
        noisy = ranges + body.rng.uniform(-noise, noise, size=BEAMS)
        return np.where(ranges <= RANGE_MAX, noisy, 0.0).astype(np.float32)

    def _tick(self, robot: int, events: list[SimEvent]) -> Tick:
        body = self.bodies[robot]
        return Tick(self.seq, self.stamp, self.scan(robot), body.odometry.pose, body.truth, events)

    def observe(self) -> Tick:
        """The first robot's tick as things are now, without advancing (tick 0 after a reset)."""
        return self.observe_all()[0]

    def observe_all(self) -> list[Tick]:
        """Every robot's tick as things are now, without advancing."""
        return [self._tick(i, []) for i in range(len(self.bodies))]

    def step(self) -> Tick:
        """Advance one tick of 1/30 s; what the first robot's sensors see afterwards."""
        return self.step_all()[0]

    def step_all(self) -> list[Tick]:
        """Advance one tick of 1/30 s: movers walk (they see the nearest robot), doors slide,
        the robots move in their order (each against the others where they are by then), and
        each robot's sensors see the world afterwards. Every robot's tick, in order."""
        events: list[list[SimEvent]] = [[] for _ in self.bodies]
        while self._scheduled and self._scheduled[0].at_s <= self.stamp + 1e-9:
            jump = self._scheduled.pop(0)
            try:
                self.teleport((jump.x, jump.y, jump.a))
            except ValueError as exc:  # a mover or a door stands there now: the robot stays
                text = f"teleport refused: {exc}"
                events[0].append(SimEvent("teleport", text, {"at_s": jump.at_s}))
        for body, said in zip(self.bodies, events, strict=True):
            self._watchdog(body, said)
        robots = [body.truth[:2] for body in self.bodies]
        for mover in self.movers:
            mover.step(DT, robots[0], robots[1:])
        for door in self.doors:
            door.step(DT)
        self.obstacles = self._obstacles()
        for i, said in enumerate(events):
            self._move(i, said)
        self.seq += 1
        return [self._tick(i, said) for i, said in enumerate(events)]

    def state(self) -> dict[str, Any]:
        """A msgpack-ready summary for ``pico/sim/state`` (the first robot's; a fleet's
        world's every robot's under ``robots``)."""
        out = {
            "world": self.world.name,
            "seq": self.seq,
            "stamp": self.stamp,
            **_body_state(self.bodies[0]),
            "doors": [d.state for d in self.doors],
            "movers": [[m.x, m.y, m.a] for m in self.movers],
            "in_start_area": self.world.start_area is not None
            and point_in_polygon(self.truth[:2], self.world.start_area),
        }
        if self.world.sim.robots:
            out["robots"] = [_body_state(body) | _contacts(body) for body in self.bodies]
        return out


def _contacts(body: Body) -> dict[str, Any]:
    """A fleet's robot's name and what it touched of the other robots."""
    return {
        "name": body.name,
        "robot_contacts": body.robot_contacts,
        "min_robot_clearance_m": body.min_robot_clearance,
    }


def _body_state(body: Body) -> dict[str, Any]:
    state: dict[str, Any] = {
        "truth": list(body.truth),
        "odom": list(body.odometry.pose),
        "command": list(body.command),
        "collisions": body.collisions,
        "min_clearance_m": body.min_clearance,
        "distance_m": body.distance,
        "teleports": body.teleports,
    }
    return state


def _contact_event(kind: str, body: Body, count: int) -> SimEvent:
    x, y, a = body.truth
    what = "contact with another robot" if kind == "robot_contact" else "contact"
    return SimEvent(kind, f"{what} at ({x:.2f}, {y:.2f})", {"x": x, "y": y, "a": a, "count": count})


def _relative_motion(
    before: tuple[float, float, float], after: tuple[float, float, float]
) -> tuple[float, float, float]:
    c, s = math.cos(before[2]), math.sin(before[2])
    dx, dy = after[0] - before[0], after[1] - before[1]
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(after[2] - before[2]))
