"""The seed's rope: a target on the path a rope's length ahead of the robot (pure numpy).

The robot is projected onto the path (the nearest point of any segment); the target lies
``length`` metres further along it, or at its end. A long rope suits a coarse path (corners are
cut, the repulsive field keeps the robot off walls), a short one a fine path.
"""

from __future__ import annotations

import itertools
import math
from typing import Literal

import numpy as np
from pydantic import Field

from common.config import StrictModel
from common.geometry import FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH, MAX_VX, FloatArray
from services.controller.potential_field import strip_half_width, summed_repulsion


class RopeParams(StrictModel):
    """Rope lengths and the safety thresholds of path following (metres, seconds)."""

    coarse_length: float = Field(0.7, gt=0)
    fine_length: float = Field(0.35, gt=0)
    direct_radius: float = Field(0.4, gt=0)  # this near the goal, head for it and its heading
    # m: this near the goal, turn to the goal's heading on the way (``face_goal``), so that the
    # robot arrives facing it; 0: only once there (the seed's)
    face_radius: float = Field(1.0, ge=0)
    stale_s: float = Field(0.3, gt=0)  # no pose this fresh: stand still
    stop_distance: float = Field(0.04, gt=0)  # anything this near the footprint ahead: stop
    repel_speed: float = Field(0.25, gt=0)  # m/s while following the repulsive field
    turn_speed: float = Field(0.6, gt=0)  # rad/s of a turn on the spot (a search's full view)
    turn_clearance: float = Field(0.3, gt=0)  # m: nearer than this, step away before turning
    # how a recovery's repel moves (``repel_command``): "nearest_point", straight away from the
    # nearest laser point; "field_gradient", the seed's: along its repulsive field gradient
    recovery: Literal["nearest_point", "field_gradient"] = "nearest_point"
    # m: a rope target whose straight line from the robot passes a laser point with less than
    # this to spare beside the diagonal's swept strip is pulled in along the path (halved up to
    # ``rope_halvings`` times, ``clear_rope``), so that the robot does not cut the corner into
    # a narrow door; 0: the rope's length always (the seed's)
    rope_clearance: float = Field(0.06, ge=0)
    rope_halvings: int = Field(2, ge=0)


def rope_target(
    path: FloatArray, position: FloatArray, length: float
) -> tuple[float, float, float]:
    """``(x, y, heading)`` of the point ``length`` along ``path`` ``(N >= 2, 2)`` beyond the
    robot's projection onto it; heading is the path's direction there."""
    a, b = path[:-1], path[1:]
    d = b - a
    lengths = np.hypot(d[:, 0], d[:, 1])
    safe = np.where(lengths > 0, lengths, 1.0)
    t = np.clip(np.einsum("ij,ij->i", position - a, d) / safe**2, 0.0, 1.0)
    nearest = a + t[:, None] * d
    k = int(np.argmin(np.hypot(*(nearest - position).T)))
    remaining = length + t[k] * lengths[k]  # measured from the start of segment k
    for j in range(k, len(d)):
        if remaining <= lengths[j] or j == len(d) - 1:
            s = min(remaining, lengths[j]) / safe[j]
            point = a[j] + s * d[j]
            return float(point[0]), float(point[1]), math.atan2(d[j, 1], d[j, 0])
        remaining -= lengths[j]
    raise AssertionError("unreachable")


def line_gap(points: FloatArray, line: FloatArray) -> float:
    """How far (m) beyond the diagonal's swept strip (0.21 m a side) the nearest of ``points``
    lies from the polyline ``line`` ``(N >= 2, 2)``, of the points not behind its start nor
    past its end; inf with none."""
    if len(points) == 0:
        return math.inf
    nearest = math.inf
    last = len(line) - 2
    for i, (start, end) in enumerate(itertools.pairwise(line)):
        d = end - start
        length_sq = float(d @ d)
        if length_sq <= 0.0:
            continue
        t = (points - start) @ d / length_sq
        keep = np.ones(len(points), dtype=bool)
        if i == 0:
            keep &= t > 0.0
        if i == last:
            keep &= t <= 1.0
        if not keep.any():
            continue
        off = points[keep] - start - np.clip(t[keep], 0.0, 1.0)[:, None] * d
        nearest = min(nearest, float(np.hypot(off[:, 0], off[:, 1]).min()))
    return nearest - strip_half_width(math.pi / 4)


def clear_rope(
    path: FloatArray, position: FloatArray, length: float, points: FloatArray, params: RopeParams
) -> tuple[float, float, float]:
    """``rope_target`` at ``length``, or, where the straight line to it from ``position``
    leaves less than ``rope_clearance`` (m) free beside the strip (``line_gap`` to ``points``,
    world frame), the target of the rope halved up to ``rope_halvings`` times whose way there
    and on to the full rope's target leaves the most: the first with enough, else the widest
    gap (the longer rope on a tie). Something on the path itself is no reason: every way to
    the full target passes it, and the field dodges it."""
    target = rope_target(path, position, length)
    if params.rope_clearance <= 0.0:
        return target
    far = np.array(target[:2])
    best, gap = target, line_gap(points, np.array([position, far]))
    for _ in range(params.rope_halvings):
        if gap >= params.rope_clearance:
            break
        length /= 2.0
        shorter = rope_target(path, position, length)
        way = np.array([position, shorter[:2], far])
        shorter_gap = line_gap(points, way)
        if shorter_gap > gap:
            best, gap = shorter, shorter_gap
    return best


def footprint_distance(points: FloatArray) -> FloatArray:
    """Distance (m) of robot-frame points ``(N, 2)`` from the footprint box."""
    dx = np.maximum(np.abs(points[:, 0]) - FOOTPRINT_HALF_LENGTH, 0.0)
    dy = np.maximum(np.abs(points[:, 1]) - FOOTPRINT_HALF_WIDTH, 0.0)
    return np.asarray(np.hypot(dx, dy))


def blocked_ahead(points: FloatArray, velocity: tuple[float, float], stop_distance: float) -> bool:
    """Whether a laser point lies within ``stop_distance`` of the footprint on the side the
    robot is moving to."""
    speed = math.hypot(*velocity)
    if speed < 1e-6 or len(points) == 0:
        return False
    ahead = points @ (np.array(velocity) / speed) > 0
    return bool(((footprint_distance(points) < stop_distance) & ahead).any())


def stop_distance(velocity: tuple[float, float], params: RopeParams) -> float:
    """How near (m) to the footprint a laser point ahead stops the robot at ``velocity``
    (m/s): ``stop_distance`` up to one axis' cap, and in proportion beyond it, so that the
    robot gets as many scans to stop at 0.71 m/s on the diagonal as at 0.5 m/s."""
    return params.stop_distance * max(1.0, math.hypot(*velocity) / MAX_VX)


def turn_on_spot(points: FloatArray, params: RopeParams) -> tuple[float, float, float]:
    """A turn on the spot, or a step away from the nearest laser point while anything is
    nearer than ``turn_clearance`` (the footprint's corners sweep 0.22 m from its centre).
    Needs no pose: it is what the robot does while the localizer searches."""
    if len(points) and float(np.hypot(points[:, 0], points[:, 1]).min()) < params.turn_clearance:
        vx, vy = away_from_nearest(points, params.repel_speed)
        return (vx, vy, 0.0)
    return (0.0, 0.0, params.turn_speed)


def away_from_nearest(points: FloatArray, speed: float) -> tuple[float, float]:
    """A robot-frame velocity straight away from the nearest laser point."""
    if len(points) == 0:
        return (0.0, 0.0)
    nearest = points[int(np.argmin(footprint_distance(points)))]
    norm = float(np.hypot(*nearest))
    return (-speed * nearest[0] / norm, -speed * nearest[1] / norm) if norm > 0 else (0.0, 0.0)


def repel_command(points: FloatArray, params: RopeParams, influence: float) -> tuple[float, float]:
    """The robot-frame velocity of a recovery's repel (the supervisor's ``repel`` request).

    - ``"nearest_point"``: ``repel_speed`` straight away from the nearest laser point (one
      point decides: between two walls, away from the nearer one only);
    - ``"field_gradient"``: the seed's, "follow its repulsive field gradient": the summed
      ``1/d^2`` pushes of every point within ``influence`` of the footprint, scaled to length 1
      (``summed_repulsion``), times ``repel_speed``; nothing within reach: stand still.
    """
    if params.recovery == "nearest_point":
        return away_from_nearest(points, params.repel_speed)
    field, _ = summed_repulsion(points, influence)
    return (params.repel_speed * float(field[0]), params.repel_speed * float(field[1]))


Mode = Literal["turn", "stand", "repel", "follow"]


def hospital_mode(
    stamp: float, tracked: bool, turn_until: float, repel_until: float, has_goal: bool
) -> Mode:
    """What the hospital controller does on the scan at ``stamp`` (s), safety first: turn on
    the spot while asked to and the localizer does not track (``turn_on_spot``); stand without
    a fresh tracked pose; follow the repulsive field while a recovery asks (``repel_command``);
    stand without a goal; else follow the path."""
    if stamp < turn_until and not tracked:
        return "turn"
    if not tracked:
        return "stand"
    if stamp < repel_until:
        return "repel"
    return "follow" if has_goal else "stand"


def follow_target(
    position: FloatArray,
    goal: tuple[float, float, float],
    path: FloatArray | None,
    fine: bool,
    params: RopeParams,
    points: FloatArray | None = None,
) -> tuple[float, float, float] | None:
    """Where the field pulls (world frame): the goal and its heading within ``direct_radius``
    of it, else the rope's target on ``path`` (the planner's path for this goal, the fine or the
    coarse rope; pulled in where its line passes near one of the laser ``points``, world frame,
    ``clear_rope``); None, to stand, when there is no such path of two points or more."""
    if not on_rope(position, goal, params):
        return goal
    if path is None or len(path) < 2:
        return None
    length = params.fine_length if fine else params.coarse_length
    if points is None:
        return rope_target(path, position, length)
    return clear_rope(path, position, length, points, params)


def on_rope(position: FloatArray, goal: tuple[float, float, float], params: RopeParams) -> bool:
    """Whether the robot at ``position`` follows the rope (farther than ``direct_radius``, m,
    from the goal), not the goal itself: a rope target's heading is the path's direction."""
    return math.hypot(goal[0] - position[0], goal[1] - position[1]) > params.direct_radius


def face_goal(
    position: FloatArray, goal: tuple[float, float, float], params: RopeParams
) -> float | None:
    """The heading (rad, world frame) to hold on the way: the goal's within ``face_radius``
    (m) of it, so that the last turn is made while driving; None (free) farther away."""
    near = math.hypot(goal[0] - position[0], goal[1] - position[1]) <= params.face_radius
    return goal[2] if near else None
