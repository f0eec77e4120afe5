"""Scripted drives for benchmarks and tests: follow fixed waypoints on the simulator's truth.

This is test equipment, not the robot's navigation: it drives on ground truth so that what is
measured (the localizer, say) cannot steer the drive that measures it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from common.geometry import MAX_VA, XYA, wrap_angle

# The shipped hospital: hallway, room 0, through the inner door into room 1, back to the hallway,
# into room 5, along the hallway to room 3. It keeps 0.05 m or more from the hallway's object and
# mover lane.
HOSPITAL_ROUTE: tuple[tuple[float, float], ...] = (
    (1.9, 4.65),
    (1.9, 3.0),
    (2.6, 1.4),
    (4.4, 1.4),
    (5.45, 1.4),
    (5.45, 3.3),
    (5.45, 4.65),
    (6.3, 4.65),
    (6.3, 6.6),
    (7.6, 6.6),
    (6.3, 6.6),
    (6.3, 4.65),
    (12.5, 4.65),
    (12.5, 2.6),
)


class RouteFollower:
    """Holonomic waypoint following: translate towards the next waypoint at ``speed`` (m/s)
    while turning to face the direction of travel."""

    def __init__(
        self, waypoints: Sequence[tuple[float, float]], speed: float = 0.4, reach: float = 0.05
    ) -> None:
        self.waypoints = list(waypoints)
        self.speed = speed
        self.reach = reach
        self.index = 0

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    def command(self, truth: XYA) -> tuple[float, float, float]:
        """Body velocity ``(vx, vy, va)`` for the current true pose; zero once done."""
        while not self.done:
            wx, wy = self.waypoints[self.index]
            dx, dy = wx - truth[0], wy - truth[1]
            distance = math.hypot(dx, dy)
            if distance > self.reach:
                break
            self.index += 1
        if self.done:
            return (0.0, 0.0, 0.0)
        speed = min(self.speed, 1.5 * distance)
        c, s = math.cos(truth[2]), math.sin(truth[2])
        vx = (c * dx + s * dy) / distance * speed
        vy = (-s * dx + c * dy) / distance * speed
        turn = wrap_angle(math.atan2(dy, dx) - truth[2]) if distance > 0.3 else 0.0
        return (vx, vy, max(-MAX_VA, min(MAX_VA, 2.0 * turn)))
