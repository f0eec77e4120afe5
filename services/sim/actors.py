"""Things in the world that move: sliding doors and walking movers (pure, no I/O)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common.geometry import FloatArray, box_polygon, point_segment_distance, polygon_segments
from common.world import Mover

DOOR_SPEED = 0.3
DOOR_REACH = 1.0
MOVER_PAUSE_MARGIN = 0.3


@dataclass
class Door:
    """A door: its segments while closed, and how far (m) it has slid open."""

    segments: FloatArray
    closed: bool
    opening: bool = False
    slid: float = 0.0

    @property
    def state(self) -> str:
        return (
            "closed" if self.closed and not self.opening else ("opening" if self.closed else "open")
        )

    def within_reach(self, xy: tuple[float, float]) -> bool:
        return bool(
            self.closed and point_segment_distance(np.array(xy), self.segments).min() <= DOOR_REACH
        )

    def step(self, dt: float) -> None:
        if not self.opening:
            return
        self.slid += DOOR_SPEED * dt
        lengths = np.hypot(
            self.segments[:, 2] - self.segments[:, 0], self.segments[:, 3] - self.segments[:, 1]
        )
        if self.slid >= lengths.max():
            self.closed, self.opening = False, False

    def solid(self) -> FloatArray:
        """The part of the door still in the opening: each panel slides from its first end."""
        if not self.closed:
            return np.zeros((0, 4))
        if self.slid == 0.0:
            return self.segments
        a, b = self.segments[:, 0:2], self.segments[:, 2:4]
        length = np.linalg.norm(b - a, axis=1)
        keep = self.slid < length
        frac = np.minimum(self.slid / length, 1.0)[:, None]
        remaining: FloatArray = np.hstack([a + (b - a) * frac, b])[keep]
        return remaining


@dataclass
class MoverState:
    """A box walking from init to final pose once the robot comes near, pausing beside it."""

    spec: Mover
    x: float
    y: float
    a: float
    triggered: bool = False
    heading_to_final: bool = True
    done: bool = False

    @classmethod
    def start(cls, spec: Mover) -> MoverState:
        return cls(spec, *spec.init_pose)

    @property
    def pause_distance(self) -> float:
        return math.hypot(self.spec.length, self.spec.width) / 2 + MOVER_PAUSE_MARGIN

    def step(
        self,
        dt: float,
        robot_xy: tuple[float, float],
        others: Sequence[tuple[float, float]] = (),
    ) -> None:
        """Walk for ``dt`` s; the robot at ``robot_xy``, or the nearest of it and ``others``
        (a fleet), is the one that triggers the walk and makes it pause."""
        distance = min(math.hypot(x - self.x, y - self.y) for x, y in (robot_xy, *others))
        if not self.triggered:
            self.triggered = distance <= self.spec.trigger_radius
        if not self.triggered or self.done or distance <= self.pause_distance:
            return
        target = self.spec.final_pose if self.heading_to_final else self.spec.init_pose
        dx, dy = target[0] - self.x, target[1] - self.y
        remaining = math.hypot(dx, dy)
        stride = self.spec.velocity * dt
        if stride < remaining:
            self.x += dx / remaining * stride
            self.y += dy / remaining * stride
            return
        self.x, self.y, self.a = target
        if self.spec.repeat:
            self.heading_to_final = not self.heading_to_final
        else:
            self.done = True

    def segments(self) -> FloatArray:
        return polygon_segments(
            box_polygon(self.x, self.y, self.a, self.spec.length, self.spec.width)
        )
