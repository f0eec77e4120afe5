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
    compose,
    footprint_clearance,
    point_in_polygon,
    wrap_angle,
)
from common.raycast import cast
from common.tick import DT
from common.world import World
from services.sim.actors import Door, MoverState
from services.sim.odometry import DriftingOdometry

BEAMS = 1000
ANGLE_MIN, ANGLE_MAX = -2.0, 2.0
ANGLE_INCREMENT = (ANGLE_MAX - ANGLE_MIN) / (BEAMS - 1)
RANGE_MIN, RANGE_MAX = 0.01, 10.0
CONTACT_SEARCH_STEPS = 10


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
    """The simulated world and robot; deterministic for a given world and seed."""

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
        self.rng = np.random.default_rng(self.seed)
        self.seq = 0
        start = sim.start
        if start is not None:
            self.truth = (start.x, start.y, wrap_angle(start.a))
        elif self.world.start_area is not None:
            centre = self.world.start_area.mean(axis=0)
            self.truth = (float(centre[0]), float(centre[1]), 0.0)
        else:
            self.truth = (0.0, 0.0, 0.0)
        closed = set(sim.doors_closed)
        self.doors = [Door(segs, closed=i in closed) for i, segs in enumerate(self.world.doors)]
        self.movers = [MoverState.start(m) for m in sim.movers]
        self.odometry = DriftingOdometry(sim.noise, self.rng)
        self.command = (0.0, 0.0, 0.0)
        self.command_stamp = -math.inf
        self.braking = False  # the watchdog is bringing the base to a stop
        self.collisions = 0
        self.in_contact = False
        self._obstacles_of: tuple[Any, ...] | None = None
        self.obstacles = self._obstacles()
        self.min_clearance = footprint_clearance(self.truth, self.obstacles)
        self.distance = 0.0
        self.teleports = 0
        self._scheduled = sorted(sim.teleports, key=lambda t: t.at_s)  # the world's kidnappings

    @property
    def stamp(self) -> float:
        return self.seq * DT

    def set_command(self, vx: float, vy: float, va: float) -> None:
        """A new velocity command (robot frame), clipped to the caps; it holds until the next,
        or until the watchdog's ``cmd_timeout_s`` has passed."""
        self.command = clip_command(vx, vy, va)
        self.command_stamp = self.stamp
        self.braking = False

    def _watchdog(self, events: list[SimEvent]) -> None:
        """No command for ``cmd_timeout_s``: brake the base one tick's worth towards zero."""
        if self.stamp - self.command_stamp <= self.base.cmd_timeout_s + 1e-9:
            return
        if not self.braking and any(self.command):
            self.braking = True
            text = f"no command for {self.base.cmd_timeout_s} s: braking"
            events.append(SimEvent("watchdog", text, {"command": list(self.command)}))
        self.command = brake(self.command, self.base, DT)

    def teleport(self, pose: tuple[float, float, float]) -> None:
        """Move the robot to ``pose`` at once, telling no sensor (a kidnapping: odometry goes
        on from where it was). ``ValueError`` if the footprint would touch anything there."""
        if not all(math.isfinite(v) for v in pose):
            raise ValueError(f"teleport pose must be finite, got {pose}")
        clearance = footprint_clearance(pose, self._obstacles())
        if clearance <= 0.0:
            raise ValueError(f"teleport to ({pose[0]:.2f}, {pose[1]:.2f}) would touch an obstacle")
        self.truth = (pose[0], pose[1], wrap_angle(pose[2]))
        self.in_contact = False
        self.teleports += 1

    def open_doors_near_robot(self) -> list[int]:
        """Start opening every closed door whose line is within 1 m; their indices."""
        opened = []
        for i, door in enumerate(self.doors):
            if door.within_reach(self.truth[:2]) and not door.opening:
                door.opening = True
                opened.append(i)
        return opened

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

    def _move_robot(self, motion: tuple[float, float, float]) -> tuple[bool, float]:
        """Move by ``motion``, or as far as possible without touching: (contact, clearance)."""
        target = compose(self.truth, motion)
        clearance = footprint_clearance(target, self.obstacles)
        if clearance > 0.0:
            self.truth = target
            return False, clearance
        free, blocked = 0.0, 1.0
        for _ in range(CONTACT_SEARCH_STEPS):
            mid = (free + blocked) / 2
            trial = compose(self.truth, tuple(m * mid for m in motion))  # type: ignore[arg-type]
            if footprint_clearance(trial, self.obstacles) > 0.0:
                free = mid
            else:
                blocked = mid
        self.truth = compose(self.truth, tuple(m * free for m in motion))  # type: ignore[arg-type]
        return True, footprint_clearance(self.truth, self.obstacles)

    def scan(self) -> np.ndarray:
        """The laser from the current pose: float32[1000], uniform noise, 0.0 for no return."""
        ranges = cast(self.truth, self.obstacles, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)
        noise = self.world.sim.noise.laser
        noisy = ranges + self.rng.uniform(-noise, noise, size=BEAMS)
        return np.where(ranges <= RANGE_MAX, noisy, 0.0).astype(np.float32)

    def observe(self) -> Tick:
        """The current state as a tick, without advancing (tick 0 after a reset)."""
        return Tick(self.seq, self.stamp, self.scan(), self.odometry.pose, self.truth, [])

    def step(self) -> Tick:
        """Advance one tick of 1/30 s and return what the sensors see afterwards."""
        events: list[SimEvent] = []
        while self._scheduled and self._scheduled[0].at_s <= self.stamp + 1e-9:
            jump = self._scheduled.pop(0)
            try:
                self.teleport((jump.x, jump.y, jump.a))
            except ValueError as exc:  # a mover or a door stands there now: the robot stays
                events.append(SimEvent("teleport", f"teleport refused: {exc}", {"at_s": jump.at_s}))
        self._watchdog(events)
        for mover in self.movers:
            mover.step(DT, self.truth[:2])
        for door in self.doors:
            door.step(DT)
        self.obstacles = self._obstacles()
        before = self.truth
        contact, clearance = self._move_robot(body_motion(*self.command, DT))
        if contact and not self.in_contact:
            self.collisions += 1
            events.append(
                SimEvent(
                    "collision",
                    f"contact at ({self.truth[0]:.2f}, {self.truth[1]:.2f})",
                    {
                        "x": self.truth[0],
                        "y": self.truth[1],
                        "a": self.truth[2],
                        "count": self.collisions,
                    },
                )
            )
        self.in_contact = contact
        self.min_clearance = min(self.min_clearance, clearance)
        dx, dy, da = _relative_motion(before, self.truth)
        self.distance += math.hypot(dx, dy)
        self.odometry.update(dx, dy, da)
        self.seq += 1
        return Tick(self.seq, self.stamp, self.scan(), self.odometry.pose, self.truth, events)

    def state(self) -> dict[str, Any]:
        """A msgpack-ready summary for ``pico/sim/state``."""
        return {
            "world": self.world.name,
            "seq": self.seq,
            "stamp": self.stamp,
            "truth": list(self.truth),
            "odom": list(self.odometry.pose),
            "command": list(self.command),
            "collisions": self.collisions,
            "min_clearance_m": self.min_clearance,
            "distance_m": self.distance,
            "teleports": self.teleports,
            "doors": [d.state for d in self.doors],
            "movers": [[m.x, m.y, m.a] for m in self.movers],
            "in_start_area": self.world.start_area is not None
            and point_in_polygon(self.truth[:2], self.world.start_area),
        }


def _relative_motion(
    before: tuple[float, float, float], after: tuple[float, float, float]
) -> tuple[float, float, float]:
    c, s = math.cos(before[2]), math.sin(before[2])
    dx, dy = after[0] - before[0], after[1] - before[1]
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(after[2] - before[2]))
