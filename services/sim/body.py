"""One robot's body in the simulated world (pure: no Zenoh, no clock).

A ``Body`` is what the simulator knows of one robot: its true pose, the odometry it measures
with its own noise, the command it was last given, and what it touched. ``move_until_contact``
is the motion of one tick against the solids around it. A world with several robots (a fleet)
has one body each, and each body's footprint is a solid to the others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.geometry import (
    FOOTPRINT_HALF_LENGTH,
    FOOTPRINT_HALF_WIDTH,
    FloatArray,
    box_polygon,
    compose,
    polygon_segments,
)
from common.geometry import footprint_clearance as clearance_to
from services.sim.odometry import DriftingOdometry

Pose3 = tuple[float, float, float]
CONTACT_SEARCH_STEPS = 10  # bisections: the contact is found to 1/1024 of a tick's motion


@dataclass
class Body:
    """One robot: its true pose (world frame, m and rad), its odometry and noise generator,
    its command (robot frame, m/s and rad/s) since ``command_stamp`` (s), and its counts.

    ``collisions`` counts contacts with walls, doors, objects and movers; ``robot_contacts``
    those with another robot's footprint (the body that moved into the other counts it).
    ``min_clearance`` (m) is to the world's solids, ``min_robot_clearance`` to other robots.
    """

    name: str
    truth: Pose3
    rng: np.random.Generator
    odometry: DriftingOdometry
    command: Pose3 = (0.0, 0.0, 0.0)
    command_stamp: float = -math.inf
    braking: bool = False  # the watchdog is bringing the base to a stop
    collisions: int = 0
    robot_contacts: int = 0
    in_contact: bool = False
    in_robot_contact: bool = False
    min_clearance: float = math.inf
    min_robot_clearance: float = math.inf
    distance: float = 0.0  # m driven
    teleports: int = 0

    def outline(self) -> FloatArray:
        """The footprint's four sides as segments ``(4, 4)``: what the other robots see."""
        box = box_polygon(*self.truth, 2 * FOOTPRINT_HALF_LENGTH, 2 * FOOTPRINT_HALF_WIDTH)
        return polygon_segments(box)


@dataclass(frozen=True)
class Motion:
    """One tick's motion: where the body ends, its clearance (m) to the solids there, and
    whether (and where) it was stopped."""

    pose: Pose3
    clearance: float
    contact: bool
    blocked: Pose3 | None  # the first pose found touching, when stopped


def move_until_contact(pose: Pose3, motion: Pose3, solids: FloatArray) -> Motion:
    """``pose`` moved by ``motion`` (robot frame), or as far along it as the footprint goes
    without touching ``solids`` (segments ``(N, 4)``), found by bisection."""
    target = compose(pose, motion)
    clearance = clearance_to(target, solids)
    if clearance > 0.0:
        return Motion(target, clearance, False, None)
    free, blocked = 0.0, 1.0
    for _ in range(CONTACT_SEARCH_STEPS):
        mid = (free + blocked) / 2
        trial = compose(pose, (motion[0] * mid, motion[1] * mid, motion[2] * mid))
        if clearance_to(trial, solids) > 0.0:
            free = mid
        else:
            blocked = mid
    stop = compose(pose, (motion[0] * free, motion[1] * free, motion[2] * free))
    touch = compose(pose, (motion[0] * blocked, motion[1] * blocked, motion[2] * blocked))
    return Motion(stop, clearance_to(stop, solids), True, touch)


def outlines(bodies: list[Body], but: int) -> FloatArray:
    """The footprints of every body but the one at index ``but``, as segments ``(4 (N - 1), 4)``."""
    parts = [body.outline() for i, body in enumerate(bodies) if i != but]
    return np.vstack(parts) if parts else np.zeros((0, 4))
