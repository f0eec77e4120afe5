"""The seed's potential-field motion, on one scan at a time (pure numpy, robot frame).

- attractive vector: unit vector towards the goal;
- repulsive vector (``repulsion="mean"``; ``"seed_sum"`` is the seed's, ``summed_repulsion``):
  every laser point within ``influence`` of the footprint pushes away from it
  with weight ``1/d - 1/influence``; the weighted *mean* of the push directions is used, so its
  length is 1 when everything near is on one side and near 0 between two walls (the seed
  normalised the sum to length 1, which in a corridor amplifies noise into a random push), and it
  fades in over ``influence``..``d_min_t`` so that a wall 0.5 m away does not steer as hard as
  one 0.1 m away;
- the seed's Dmin weighting: when the footprint's nearest point ``d_min`` is closer than
  ``d_min_t``, attractive * (d_min / d_min_t) and repulsive * (d_min_t / d_min) are averaged,
  otherwise they are added;
- magnitude capped at 1, then scaled by the speed caps; heading turned towards the (low-pass
  filtered) attractive vector; the filter's bandwidth drops when the goal switches rapidly;
- or, given a *look* heading (a holonomic robot looking around on its way), turned to that,
  but never so far that the travel leaves ``look_reach`` of it: the laser (+-2 rad) keeps
  seeing the way ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from common.config import StrictModel
from common.geometry import (
    FOOTPRINT_HALF_DIAGONAL,
    FOOTPRINT_HALF_LENGTH,
    FOOTPRINT_HALF_WIDTH,
    MAX_VA,
    MAX_VX,
    MAX_VY,
    FloatArray,
    footprint_extent,
    from_frame,
    relative,
    to_frame,
    wrap_angle,
)


class FieldParams(StrictModel):
    influence: float = Field(
        0.5, gt=0
    )  # m from the footprint within which points in the way repel ...
    side_influence: float = Field(0.07, gt=0)  # ... and points beside the swept strip
    # m: a point beside the strip pushes at full strength within this of the footprint, less
    # in proportion out to ``side_influence`` (``side_strength``), so that a robot a little off
    # a narrow door's middle is pushed back a little; None: full strength within all of
    # ``side_influence``
    side_full: float | None = Field(None, ge=0)
    d_min_t: float = Field(0.25, gt=0)  # the seed's Dmint
    heading_gain: float = 6.0  # rad/s per rad of heading error, with nothing near (``turn_gain``)
    # ... with something within ``turn_clearance`` (m) of the footprint, whose corners a turn
    # swings out; None: ``heading_gain`` everywhere (the seed's one gain)
    near_heading_gain: float | None = Field(2.5, gt=0)
    turn_clearance: float = Field(0.3, ge=0)
    # s and m: while moving, no turn that would bring the footprint within ``turn_margin`` of a
    # point within ``turn_horizon`` (``turn_guard``); a margin of 0: none (the seed's)
    turn_horizon: float = Field(0.1, gt=0)
    turn_margin: float = Field(0.05, ge=0)
    fast_alpha: float = 0.6  # low-pass weight of a new attractive vector, normally
    slow_alpha: float = 0.15  # ... and while the goal switches rapidly
    switch_window: float = Field(1.0, gt=0)  # s: goals that jump this often are "switching rapidly"
    switch_count: int = 3
    switch_jump: float = Field(0.3, gt=0)  # m: a new goal this far from the last one is a switch
    goal_tolerance: float = Field(0.02, gt=0)  # m: closer than this the goal counts as reached
    slow_down: float = Field(
        0.06, gt=0
    )  # m: the attractive vector shrinks linearly within this of the goal
    horizon: float = Field(0.4, gt=0)  # m: only what is this close ahead is in the way
    strip_margin: float = (
        0.01  # m beyond the footprint's swept strip that still counts as in the way
    )
    look_reach: float = Field(
        1.8, ge=0, le=1.9
    )  # rad: a look heading keeps the travel at most this far off it (in the laser's view)
    # "mean": the weighted mean above; "seed_sum": the seed's sum of every push within
    # ``influence``, scaled to length 1 (``summed_repulsion``)
    repulsion: Literal["mean", "seed_sum"] = "mean"
    # m: the escape mission's influence, if not ``influence`` (the seed used every laser point
    # in the escape room, 1.5 m in the hospital)
    escape_influence: float | None = Field(None, gt=0)
    # the speeds the field's vector maps to (``envelope_velocity``): "box", the caps' whole box,
    # up to 0.71 m/s along the robot's diagonal; "disc", at most 0.5 m/s in any direction (the
    # seed's "scaled by the speed caps")
    envelope: Literal["box", "disc"] = "box"
    # where the robot faces without a look heading: "diagonal", 45 degrees off the travel, so
    # that both axes run at their caps (``diagonal_error``); "travel", the travel (the seed's)
    heading: Literal["diagonal", "travel"] = "diagonal"
    side_switch: float = Field(
        0.35, ge=0
    )  # rad: the diagonal's other side must be this much nearer to be taken
    # m: a passage narrower than the diagonal's swept strip within this far ahead turns the
    # robot to face its travel (``travel_offset``)
    narrow_reach: float = Field(0.8, ge=0)
    narrow_margin: float = Field(0.05, ge=0)  # m kept free beside the swept strip
    # m: a flank this near, nearer than the other by ``flank_margin``, is kept in the laser's
    # view (``flank_side``, a swap of the diagonal's side); 0: none, as ``memory_s`` keeps a
    # flank behind the laser's view in the field without the swaps
    flank_near: float = Field(0.0, ge=0)
    flank_margin: float = Field(0.1, ge=0)
    # the speed's factor while the travel is more than ``blind_angle`` off the heading, behind
    # the laser's view (a turn to face a travel behind takes 1 s or more); 1: none (the seed's)
    blind_scale: float = Field(0.6, gt=0, le=1)
    blind_angle: float = Field(2.0, gt=0)  # rad: the laser's edge
    # what the diagonal is set against, given the path's direction ahead (``step``'s ``way``):
    # "path", that direction, so that a corner is turned by swapping the diagonal's side with
    # the heading held; "travel", the filtered travel, which the heading follows round a corner
    # (the seed's: it faces the travel)
    diagonal_to: Literal["path", "travel"] = "path"
    # s: laser points this recent, within ``memory_reach`` (m) of the robot, stay in the field
    # once they lie behind the laser's view (``recall``): the wall beside and behind the robot
    # that a turn or the diagonal puts in the blind sector; 0: the current scan alone (the seed's)
    memory_s: float = Field(0.6, ge=0)
    memory_reach: float = Field(1.0, gt=0)
    # s: the escape mission's memory_s, if not ``memory_s``: in a corridor barely wider than
    # the diagonal's strip the remembered walls behind prolong the side pushes' zigzag
    escape_memory_s: float | None = Field(0.0, ge=0)

    @model_validator(mode="after")
    def _influence_beyond_d_min_t(self) -> FieldParams:
        if self.influence <= self.d_min_t:
            raise ValueError(
                f"influence ({self.influence}) must be larger than d_min_t ({self.d_min_t})"
            )
        return self


def for_mission(params: FieldParams, mission: Literal["escape", "hospital"]) -> FieldParams:
    """The field's parameters in ``mission``: the escape room's own ``escape_influence`` and
    ``escape_memory_s`` where they are set."""
    if mission != "escape":
        return params
    update: dict[str, float] = {}
    if params.escape_influence is not None:
        update["influence"] = params.escape_influence
    if params.escape_memory_s is not None:
        update["memory_s"] = params.escape_memory_s
    return params.model_copy(update=update)


@dataclass(frozen=True)
class Fields:
    attractive: FloatArray
    repulsive: FloatArray
    velocity: FloatArray
    d_min: float


def repulsive_field(
    points: FloatArray, heading: FloatArray, params: FieldParams, reach: float = math.inf
) -> tuple[FloatArray, float]:
    """The repulsive vector (length <= 1) for travel along the unit vector ``heading`` to a goal
    ``reach`` metres away, and the distance from the footprint to the nearest point in its way.

    A point beside the strip the footprint sweeps along ``heading`` pushes only sideways: the
    walls next to a doorway keep the robot centred in it instead of holding it back (the seed's
    field stalls in front of a 0.5 m exit), and only what is in the way slows the robot down.
    """
    if len(points) == 0:
        return np.zeros(2), math.inf
    offset, distance = footprint_offsets(points)
    side = np.array([-heading[1], heading[0]])
    strip, front = swept_half_widths(heading)
    lateral = points @ side
    ahead = points @ heading
    in_way = (
        (np.abs(lateral) <= strip + params.strip_margin) & (ahead > 0) & (ahead < reach + front)
    )
    d_min = float(distance[in_way].min()) if in_way.any() else math.inf
    radius = np.where(in_way, params.influence, params.side_influence)
    near = distance < radius
    if not near.any():
        return np.zeros(2), d_min
    d = np.maximum(distance[near], 1e-3)
    weight = 1.0 / d - 1.0 / radius[near]
    push = -offset[near] / d[:, None]
    beside = ~in_way[near]
    strength = side_strength(distance[near][beside], params)
    push[beside] = (strength * (push[beside] @ side))[:, None] * side
    # what is in the way also pushes towards the side it is not on, so the robot slides round it
    # instead of stopping where attraction and repulsion cancel
    dodge = push[~beside] - np.sign(lateral[near][~beside])[:, None] * side
    push[~beside] = dodge / np.maximum(np.hypot(dodge[:, 0], dodge[:, 1]), 1e-9)[:, None]
    mean = (weight[:, None] * push).sum(axis=0) / weight.sum()
    closest = float(d.min())
    fade = float(
        np.clip((params.influence - closest) / (params.influence - params.d_min_t), 0.0, 1.0)
    )
    return np.asarray(mean * fade), d_min


def side_strength(distance: FloatArray, params: FieldParams) -> FloatArray:
    """The factor (0 to 1) of the push of points beside the swept strip, ``distance`` (m)
    from the footprint: 1 within ``side_full``, falling linearly to 0 at ``side_influence``."""
    if params.side_full is None or params.side_full >= params.side_influence:
        return np.ones(len(distance))
    span = params.side_influence - params.side_full
    return np.asarray(np.clip((params.side_influence - distance) / span, 0.0, 1.0))


def footprint_offsets(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Each point's offset (m, robot frame) from the nearest point of the footprint, and its
    length: 0 inside the footprint."""
    half = np.array([FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH])
    offset = points - np.clip(points, -half, half)
    return offset, np.hypot(offset[:, 0], offset[:, 1])


def summed_repulsion(points: FloatArray, influence: float) -> tuple[FloatArray, float]:
    """The seed's repulsive field (robot frame) and ``Dmin``, the distance (m) from the
    footprint to the nearest point in any direction.

    Every point within ``influence`` of the footprint pushes straight away from it with the
    gradient of a ``1/d`` potential (length ``1/d^2``); the sum is then scaled to length 1, "to
    avoid that the field is stronger when PICO observes more points". So the field is as strong
    two metres from a wall as next to it; only the Dmin weighting (``combine``) makes it stronger
    near one. Zero with no point within reach.
    """
    if len(points) == 0:
        return np.zeros(2), math.inf
    offset, distance = footprint_offsets(points)
    d_min = float(distance.min())
    near = distance < influence
    if not near.any():
        return np.zeros(2), d_min
    d = np.maximum(distance[near], 1e-3)
    total = (-offset[near] / d[:, None] ** 3).sum(axis=0)
    norm = float(np.hypot(*total))
    return (np.asarray(total / norm) if norm > 1e-12 else np.zeros(2)), d_min


def combine(
    attractive: FloatArray, repulsive: FloatArray, d_min: float, params: FieldParams
) -> FloatArray:
    """The seed's Dmin weighting, then the magnitude capped at 1."""
    if d_min < params.d_min_t:
        ratio = max(d_min, 1e-3) / params.d_min_t
        v = (attractive * ratio + repulsive / ratio) / 2
    else:
        v = attractive + repulsive
    norm = float(np.hypot(*v))
    return np.asarray(v / norm if norm > 1.0 else v)


def nearest_to_footprint(points: FloatArray) -> float:
    """The distance (m) from the footprint to the nearest of ``points`` (robot frame); inf
    with none."""
    return float(footprint_offsets(points)[1].min()) if len(points) else math.inf


def turn_gain(nearest: float, params: FieldParams) -> float:
    """The heading gain (rad/s per rad) with the nearest laser point ``nearest`` (m) from the
    footprint: the brisk ``heading_gain`` in the open, where the heading settles on the
    diagonal in a sixth of a second instead of 0.4 s (the speed is 18 % lower 15 degrees off
    it); the gentler ``near_heading_gain`` within ``turn_clearance``."""
    if params.near_heading_gain is None or nearest >= params.turn_clearance:
        return params.heading_gain
    return params.near_heading_gain


def turn_guard(points: FloatArray, nearest: float, va: float, params: FieldParams) -> float:
    """``va`` (rad/s), or 0 where turning at it for ``turn_horizon`` (s) would bring the
    footprint nearer than ``turn_margin`` (m) to a laser point (robot frame) than it is now
    (``nearest``, m): a turn swings the corners out by up to 0.22 m per rad, which is how a
    door's jamb beside the robot gets touched as it turns back to the diagonal. Travel goes on,
    and the turn follows once the jamb is behind."""
    if params.turn_margin <= 0 or len(points) == 0 or va == 0.0:
        return va
    angle = -va * params.turn_horizon  # the points as the turned robot would see them
    c, s = math.cos(angle), math.sin(angle)
    then = nearest_to_footprint(points @ np.array([[c, s], [-s, c]]))
    return 0.0 if then < params.turn_margin and then < nearest else va


def envelope_velocity(v: FloatArray, envelope: Literal["box", "disc"]) -> tuple[float, float]:
    """Robot-frame velocity (m/s) of the field's vector ``v`` (length <= 1): ``"disc"``, each
    component times its cap (0.5 m/s at length 1 in any direction); ``"box"``, ``|v|`` times
    the fastest speed the caps allow along ``v``'s direction, ``min(MAX_VX / |cos|, MAX_VY /
    |sin|)``: 0.5 m/s along an axis, 0.71 m/s on the diagonal."""
    if envelope == "disc":
        return float(v[0]) * MAX_VX, float(v[1]) * MAX_VY
    norm = float(np.hypot(v[0], v[1]))
    if norm < 1e-12:
        return 0.0, 0.0
    scale = min(MAX_VX / max(abs(float(v[0])), 1e-12), MAX_VY / max(abs(float(v[1])), 1e-12))
    return float(v[0]) * scale * norm, float(v[1]) * scale * norm


def swept_half_widths(direction: FloatArray) -> tuple[float, float]:
    """Half the width (m) of the strip the footprint sweeps along the unit vector
    ``direction`` (robot frame), and how far (m) its front reaches along it."""
    dx, dy = abs(float(direction[0])), abs(float(direction[1]))
    return (
        FOOTPRINT_HALF_LENGTH * dy + FOOTPRINT_HALF_WIDTH * dx,
        FOOTPRINT_HALF_LENGTH * dx + FOOTPRINT_HALF_WIDTH * dy,
    )


def strip_half_width(offset: float) -> float:
    """Half the width (m) of the strip the footprint sweeps when it travels ``offset`` (rad)
    off its heading: 0.2 m straight ahead, 0.21 m on the diagonal, 0.1 m sideways."""
    return footprint_extent(offset)


def flanks(points: FloatArray, travel: FloatArray, reach: float) -> tuple[float, float]:
    """How far (m) the nearest laser point lies from the line of travel along the unit vector
    ``travel`` (robot frame) on its left and on its right (inf: none), of the points from beside
    the robot (as far back as its corners reach, which a turn swings out) to ``reach`` ahead."""
    ahead = points @ travel
    lateral = points @ np.array([-travel[1], travel[0]])
    near = lateral[(ahead > -FOOTPRINT_HALF_DIAGONAL) & (ahead < reach)]
    left, right = near[near >= 0], -near[near < 0]
    return (
        float(left.min()) if len(left) else math.inf,
        float(right.min()) if len(right) else math.inf,
    )


def travel_offset(left: float, right: float, params: FieldParams) -> float:
    """How far (rad) off the heading to travel, given the ``flanks`` (m): on the diagonal (45
    degrees: 0.71 m/s) where its swept strip, ``narrow_margin`` wider, is free; else facing
    the travel (0.5 m/s), whose strip is 1.2 cm narrower a side and whose laser sees both
    flanks (on the diagonal, one flank from 70 degrees back is behind the laser's +-2 rad)."""
    free = strip_half_width(math.pi / 4) + params.narrow_margin
    return math.pi / 4 if min(left, right) > free else 0.0


def flank_side(left: float, right: float, params: FieldParams) -> int:
    """Which side of the heading (``diagonal_error``'s ``side``) keeps the nearer flank in the
    laser's view: -1 (the travel to the robot's right, its blind sector on the right) for a
    left flank within ``flank_near`` (m) and nearer than the right by ``flank_margin``, +1 the
    other way round, 0 to leave it free."""
    if min(left, right) > params.flank_near or abs(left - right) <= params.flank_margin:
        return 0
    return -1 if left < right else 1


def diagonal_error(
    travel: float, side: int, switch: float, offset: float = math.pi / 4, prefer: int = 0
) -> tuple[float, int]:
    """The heading error (rad, robot frame) that puts the ``travel`` direction (rad, robot
    frame) ``offset`` off the heading (45 degrees: both speed caps add up), and on which
    ``side``: +1 with the travel to the robot's left of its heading, -1 to its right:
    ``prefer`` if not 0 (``flank_side``); else the side it had, unless the other's turn is
    shorter by more than ``switch`` (rad), so that a travel straight ahead does not swap sides
    every scan."""
    errors = {s: wrap_angle(travel - s * offset) for s in (1, -1)}
    if prefer in errors:
        side = prefer
    elif side not in errors or abs(errors[-side]) < abs(errors[side]) - switch:
        side = min(errors, key=lambda s: abs(errors[s]))
    return errors[side], side


@dataclass(frozen=True)
class Memory:
    """Laser points of earlier scans (``points``, the frame of the poses given to ``step``,
    m) and the stamps (s) of the scans they came from."""

    points: FloatArray
    stamps: FloatArray

    @classmethod
    def empty(cls) -> Memory:
        return cls(np.zeros((0, 2)), np.zeros(0))


def recall(
    memory: Memory,
    stamp: float,
    pose: tuple[float, float, float],
    points: FloatArray,
    params: FieldParams,
) -> tuple[FloatArray, Memory]:
    """The remembered points (robot frame at ``pose``) that the scan of ``stamp`` (s) cannot
    see: behind ``blind_angle``, within ``memory_reach`` and ``memory_s``; and the memory to
    keep: those, and this scan's ``points`` (robot frame) within reach.

    The laser sees +-2 rad, so on the diagonal the flank on the travel's side lies in the
    blind sector from about 70 degrees off the travel back; a remembered wall there still
    pushes, and a turn still sees the jamb its rear corner would swing into."""
    if params.memory_s <= 0:
        return np.zeros((0, 2)), memory
    local = to_frame(memory.points, pose)
    keep = (
        (stamp - memory.stamps <= params.memory_s)
        & (np.hypot(local[:, 0], local[:, 1]) <= params.memory_reach)
        & (np.abs(np.arctan2(local[:, 1], local[:, 0])) > params.blind_angle)
    )
    near = np.hypot(points[:, 0], points[:, 1]) <= params.memory_reach
    kept = Memory(
        np.vstack([memory.points[keep], from_frame(points[near], pose)]),
        np.concatenate([memory.stamps[keep], np.full(int(near.sum()), stamp)]),
    )
    return local[keep], kept


@dataclass
class PotentialField:
    """Potential-field controller with its filter state; ``step`` runs once per scan."""

    params: FieldParams = field(default_factory=FieldParams)
    filtered: FloatArray | None = None  # the attractive vector, low-pass filtered, odometry frame
    last_goal: tuple[float, float] | None = None
    switches: list[float] = field(default_factory=list)
    side: int = 0  # the diagonal's side of the last step (``diagonal_error``), 0 before any
    memory: Memory = field(default_factory=Memory.empty)  # earlier scans' points (``recall``)

    def _alpha(self, stamp: float, goal: tuple[float, float]) -> float:
        if self.last_goal is not None and math.dist(goal, self.last_goal) > self.params.switch_jump:
            self.switches.append(stamp)
        self.last_goal = goal
        self.switches = [t for t in self.switches if stamp - t <= self.params.switch_window]
        return (
            self.params.slow_alpha
            if len(self.switches) >= self.params.switch_count
            else self.params.fast_alpha
        )

    def step(
        self,
        stamp: float,
        pose: tuple[float, float, float],
        goal: tuple[float, float, float] | None,
        points: FloatArray,
        look: float | None = None,
        way: float | None = None,
    ) -> tuple[tuple[float, float, float], Fields]:
        """Command ``(vx, vy, va)`` from the odometry ``pose``, an odometry-frame ``goal`` and the
        scan ``points`` (robot frame); ``look`` is the heading (odometry frame) to hold on the
        way, None to face the travel; ``way``, the path's direction (rad, the pose's frame) at
        the goal, if it is a point on a path (``diagonal_to``). No goal: stand still."""
        behind, self.memory = recall(self.memory, stamp, pose, points, self.params)
        if len(behind):
            points = np.vstack([points, behind])
        if goal is None:
            return (0.0, 0.0, 0.0), Fields(np.zeros(2), np.zeros(2), np.zeros(2), math.inf)
        gx, gy, ga = relative(pose, goal)
        distance = math.hypot(gx, gy)
        alpha = self._alpha(stamp, (goal[0], goal[1]))
        if distance < self.params.goal_tolerance:
            self.filtered = None
            gain = turn_gain(nearest_to_footprint(points), self.params)
            va = float(np.clip(gain * ga, -MAX_VA, MAX_VA))
            return (0.0, 0.0, va), Fields(np.zeros(2), np.zeros(2), np.zeros(2), math.inf)
        attractive = np.array([gx, gy]) / distance
        # filter in the odometry frame, so that turning does not make the filtered vector lag
        c, s = math.cos(pose[2]), math.sin(pose[2])
        to_odom = np.array([[c, -s], [s, c]])
        seen = to_odom @ attractive
        self.filtered = (
            seen if self.filtered is None else self.filtered + alpha * (seen - self.filtered)
        )
        smoothed = to_odom.T @ self.filtered
        travel = smoothed / max(float(np.hypot(*smoothed)), 1e-9)
        if self.params.repulsion == "seed_sum":
            repulsive, d_min = summed_repulsion(points, self.params.influence)
        else:
            # what the robot reaches within the horizon's time at the speed it can go this way
            fast = math.hypot(*envelope_velocity(travel, self.params.envelope)) / MAX_VX
            horizon = min(distance, self.params.horizon * fast)
            repulsive, d_min = repulsive_field(points, travel, self.params, horizon)
        scale = min(1.0, distance / self.params.slow_down)
        v = combine(smoothed * scale, repulsive, d_min, self.params)
        error = self._heading_error(smoothed, travel, pose, look, points, distance, way)
        nearest = nearest_to_footprint(points)
        va = float(np.clip(turn_gain(nearest, self.params) * error, -MAX_VA, MAX_VA))
        va = turn_guard(points, nearest, va, self.params)
        if abs(math.atan2(v[1], v[0])) > self.params.blind_angle:
            v = v * self.params.blind_scale
        vx, vy = envelope_velocity(v, self.params.envelope)
        return (vx, vy, va), Fields(attractive, repulsive, np.array([vx, vy]), d_min)

    def _heading_error(
        self,
        smoothed: FloatArray,
        travel_unit: FloatArray,
        pose: tuple[float, float, float],
        look: float | None,
        points: FloatArray,
        distance: float,
        way: float | None,
    ) -> float:
        """The heading error (rad) to turn by: to the look heading (``look_error``), else to
        the travel (``smoothed``, or its unit vector ``travel_unit``) or off it
        (``travel_offset``, ``diagonal_error``); off it, none within
        ``slow_down`` of the goal (``distance``, m), where the travel's direction is noise and
        a turn would only swing the footprint's corners out. The diagonal is set against the
        path's direction ``way`` (pose frame) where given and ``diagonal_to`` says so."""
        travel = math.atan2(smoothed[1], smoothed[0])
        if look is not None or self.params.heading == "travel":
            return wrap_angle(
                look_error(
                    travel,
                    None if look is None else wrap_angle(look - pose[2]),
                    self.params.look_reach,
                )
            )
        if distance < self.params.slow_down:
            return 0.0
        left, right = flanks(points, travel_unit, self.params.narrow_reach)
        if way is not None and self.params.diagonal_to == "path":
            travel = wrap_angle(way - pose[2])
        error, self.side = diagonal_error(
            travel,
            self.side,
            self.params.side_switch,
            travel_offset(left, right, self.params),
            flank_side(left, right, self.params),
        )
        return error


def look_error(travel: float, look: float | None, reach: float) -> float:
    """The heading error (rad, robot frame) to turn by: towards ``look`` (robot frame), but
    only so far that ``travel`` (robot frame) stays within ``reach`` of the new heading; with
    no ``look``, towards the travel."""
    if look is None:
        return travel
    return travel + float(np.clip(wrap_angle(look - travel), -reach, reach))


CONTROLLERS = {"potential_field": PotentialField}
