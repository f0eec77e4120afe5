"""Escape room: find the exit from one scan, choose targets, and the mission's state machine.

Pure functions (robot or odometry frame, metres, radians); the supervisor service only feeds them.

Exit detection improves on the seed's two cases with one rule that covers both: every jump or
gap between neighbouring segments is a candidate; its nearer end ``p`` is a jamb of the entrance,
on the room wall ``S`` that ends there. The other jamb ``q`` lies further along ``S``'s line:
either where a collinear piece of the same wall starts again (both walls beside the corridor
seen: the seed's case 1), or where the line of the wall across the break meets it (one corridor
wall and the entrance seen: case 2; also an exit flush with a side wall). Gaps narrower than
``min_width`` (block walls, a corridor narrower than the robot) are not exits, and an "edge"
where the laser's range simply ends is not a jamb.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from common.config import StrictModel
from common.features import (
    FeatureParams,
    Line,
    Segment,
    intersect,
    scan_points,
    split_and_merge,
)
from common.geometry import (
    FOOTPRINT_HALF_DIAGONAL,
    FOOTPRINT_HALF_LENGTH,
    FOOTPRINT_HALF_WIDTH,
    FloatArray,
    footprint_extent,
    wrap_angle,
    wrap_angles,
)

State = Literal["INITIALIZING", "EXPLORING", "EXECUTING", "REACHED"]
Verdict = Literal["exit", "dead_end", "unknown"]
TRAIL_SCANS = 10  # the positions kept: the way the robot moved over the last 1/3 s
# rad: the most a turn goal may lie ahead of the heading (one further than half a turn would
# be reached the short way round, backwards)
MAX_TURN_AHEAD = math.pi - 0.1


class ExitParams(StrictModel):
    min_width: float = 0.42  # narrower than the robot (0.40 m) plus fit noise: not an exit
    max_width: float = 2.5
    collinear_angle: float = math.radians(8.0)
    collinear_offset: float = 0.08
    perpendicular_angle: float = math.radians(60.0)
    meet_tolerance: float = 0.3  # how far beyond a wall's seen end its line may meet the jamb line
    max_jamb_range: float = 9.5  # an edge this far away is where the laser's range ends
    break_distance: float = 0.12  # segment ends further apart than this are a jump or a gap
    corridor_reach: float = 0.3  # a corridor wall is seen at least this far out of the room
    # ... or this far, when it runs on from at least ``room_wall`` inside the room
    corner_reach: float = 0.1
    room_wall: float = 1.0
    min_overlap: float = 0.3  # two corridor walls side by side along at least this length
    exit_depth: float = 1.5  # a corridor runs on at least this far beyond its mouth; a pocket not
    band_margin: float = 0.12  # m inside each jamb's line: hits nearer to it are a corridor wall
    settle_beams: int = 3  # beams it takes to call a mouth an exit or a dead end
    jamb_slack: float = 0.1  # m beyond a jamb's line that a hit still counts as inside its mouth
    # rad off the mouth's axis beyond which a look cannot settle it a dead end: the band of an
    # estimate seen too wide from the side takes in the corridor's own side wall
    dead_end_view: float = Field(1.2, gt=0, le=math.pi)
    # "jambs": the rules above; "slopes": the seed's two cases by the slopes of the fitted lines
    # (``find_exits_by_slopes``)
    detector: Literal["jambs", "slopes"] = "jambs"
    slope_tolerance: float = Field(0.2, gt=0)  # the seed's: slopes this close are "equal"


@dataclass(frozen=True)
class Mouth:
    """The entrance of a corridor: its two jambs and the unit normal pointing out of the room."""

    near: FloatArray
    far: FloatArray
    normal: FloatArray
    verdict: Verdict = "unknown"  # what a look through it showed (``look_through``)
    depth: float = 0.0  # m beyond the mouth line the laser has seen inside it (``seen_depth``)

    @property
    def mid(self) -> FloatArray:
        return (self.near + self.far) / 2

    @property
    def width(self) -> float:
        return float(np.linalg.norm(self.far - self.near))

    @property
    def tangent(self) -> FloatArray:
        return (self.far - self.near) / self.width

    def from_frame(self, pose: tuple[float, float, float]) -> Mouth:
        """This mouth, given in the frame of ``pose``, expressed in the frame ``pose`` is in."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rot = np.array([[c, -s], [s, c]])
        shift = np.array(pose[:2])
        return replace(
            self, near=rot @ self.near + shift, far=rot @ self.far + shift, normal=rot @ self.normal
        )

    def into_frame(self, pose: tuple[float, float, float]) -> Mouth:
        """The inverse of ``from_frame``: this mouth seen from ``pose``."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rot = np.array([[c, s], [-s, c]])
        shift = np.array(pose[:2])
        return replace(
            self,
            near=rot @ (self.near - shift),
            far=rot @ (self.far - shift),
            normal=rot @ self.normal,
        )


def _other_jamb(
    segments: list[Segment],
    s: int,
    p: FloatArray,
    outward: FloatArray,
    across: int,
    params: ExitParams,
) -> float | None:
    """Distance from jamb ``p`` along ``outward`` to where the wall resumes, if it does."""
    wall = segments[s]
    away = wall.line.normal if float(wall.line.normal @ p) > 0 else -wall.line.normal
    best: float | None = None
    for t, other in enumerate(segments):
        if t == s:
            continue
        ends = np.vstack([other.start, other.end])
        along = (ends - p) @ outward
        if _carries_on(wall.line, other, params):
            if along.min() > 0.02:
                best = float(along.min()) if best is None else min(best, float(along.min()))
        elif t == across and abs(float(other.line.direction @ wall.line.direction)) <= math.cos(
            params.perpendicular_angle
        ):
            meet = intersect(wall.line, other.line)
            if meet is None:
                continue
            distance = float((meet - p) @ outward)
            extent = (ends - other.line.point) @ other.line.direction
            at = float((meet - other.line.point) @ other.line.direction)
            seen = (
                extent.min() - params.meet_tolerance <= at <= extent.max() + params.meet_tolerance
            )
            # a corridor wall reaches out of the room, beyond the jamb's wall (a side wall does
            # not); a room wall that runs on into the corridor is one however little of it the
            # laser sees past the mouth (an exit at a room's corner, seen from inside the room)
            reach = (_collinear_run(segments, t, params) - p) @ away
            out, inside = float(reach.max()), float(reach.min())
            beyond = out > params.corridor_reach or (
                out > params.corner_reach and inside < -params.room_wall
            )
            if distance > 0.02 and seen and beyond:
                best = distance if best is None else min(best, distance)
    return best


def _carries_on(line: Line, other: Segment, params: ExitParams) -> bool:
    """Whether segment ``other`` lies on ``line``: as turned as ``collinear_angle`` at most,
    both ends within ``collinear_offset`` of it (a piece of the same wall)."""
    ends = np.vstack([other.start, other.end])
    return (
        abs(float(other.line.direction @ line.direction)) >= math.cos(params.collinear_angle)
        and float(line.distance(ends).max()) <= params.collinear_offset
    )


def _collinear_run(segments: list[Segment], t: int, params: ExitParams) -> FloatArray:
    """The ends of segment ``t`` and of its neighbours in scan order that carry on its line
    across gaps narrower than an exit (``min_width``): one wall with holes in it, which the
    segmentation breaks at every hole."""
    line = segments[t].line
    run = [segments[t]]
    for step in (-1, 1):
        last, u = segments[t], t + step
        while 0 <= u < len(segments):
            other = segments[u]
            gap = min(
                float(np.linalg.norm(e - f))
                for e in (other.start, other.end)
                for f in (last.start, last.end)
            )
            if not _carries_on(line, other, params) or gap >= params.min_width:
                break
            run.append(other)
            last, u = other, u + step
    return np.vstack([np.vstack([r.start, r.end]) for r in run])


def _trimmed(
    points: FloatArray, line: Line, near: FloatArray, far: FloatArray, params: ExitParams
) -> tuple[FloatArray, FloatArray]:
    """The jambs ``near`` and ``far`` of a mouth in the room wall ``line`` (robot frame), each
    moved in past the scan ``points`` that carry the wall on from it, across holes no wider
    than ``break_distance``: a piece of wall too short to be a segment (a few points, seen
    from afar) is wall, not mouth. Without it a 0.55 m exit beside a 0.17 m piece was taken
    for 0.75 m, and its middle stood behind that piece."""
    width = float(np.linalg.norm(far - near))
    if width <= 0:
        return near, far
    outward = (far - near) / width
    on_line = points[line.distance(points) <= params.collinear_offset]
    along = np.sort((on_line - near) @ outward)
    inside = along[(along > 0) & (along < width)]

    def carried(values: FloatArray) -> float:  # how far the wall runs on from 0 along values
        edge = 0.0
        for value in values:
            if value - edge > params.break_distance:
                break
            edge = float(value)
        return edge

    start = carried(inside)
    end = width - carried((width - inside)[::-1])
    if end <= start:
        return near, far
    return near + outward * start, near + outward * end


def _corridors(segments: list[Segment], params: ExitParams) -> list[Mouth]:
    """Two parallel walls side by side, as far apart as a corridor is wide: the seed's case 1
    seen from in front of or inside the corridor. The mouth is where the later wall starts."""
    found: list[Mouth] = []
    cos_parallel = math.cos(params.collinear_angle)
    for i, a in enumerate(segments):
        for b in segments[i + 1 :]:
            if abs(float(a.line.direction @ b.line.direction)) < cos_parallel:
                continue
            u = a.line.direction
            ends_a = np.vstack([a.start, a.end]) @ u
            ends_b = np.vstack([b.start, b.end]) @ u
            if float(ends_a.sum() + ends_b.sum()) < 0:  # u points along the corridor, away from us
                u, ends_a, ends_b = -u, -ends_a, -ends_b
            overlap = min(ends_a.max(), ends_b.max()) - max(ends_a.min(), ends_b.min())
            if overlap < params.min_overlap:
                continue
            n = a.line.normal
            offset_a, offset_b = float(a.line.point @ n), float(b.line.point @ n)
            width = abs(offset_b - offset_a)
            behind = offset_a * offset_b > 0 and ends_a.max() < 0.3 and ends_b.max() < 0.3
            if behind or not params.min_width <= width <= params.max_width:
                continue
            entrance = max(float(ends_a.min()), float(ends_b.min()))
            near = u * entrance + n * offset_a
            far = u * entrance + n * offset_b
            found.append(Mouth(near, far, u))
    return found


def _ranges_towards(points: FloatArray, target: FloatArray, window: float) -> FloatArray:
    """Ranges of the scan points within ``window`` rad of the bearing of ``target``."""
    bearing = math.atan2(target[1], target[0])
    towards = np.abs(np.arctan2(points[:, 1], points[:, 0]) - bearing) < window
    return np.asarray(np.hypot(points[towards, 0], points[towards, 1]))


def sees_through(points: FloatArray, mouth: Mouth, beyond: float = 0.2) -> bool:
    """Whether the laser looks through the middle of ``mouth`` (robot frame): the beams towards
    it return nothing or something at least ``beyond`` further away."""
    ranges = _ranges_towards(points, mouth.mid, 0.01)
    return len(ranges) == 0 or float(ranges.max()) > float(np.linalg.norm(mouth.mid)) + beyond


def _inside_depths(
    ranges: FloatArray, angles: FloatArray, mouth: Mouth, slack: float
) -> FloatArray:
    """How deep beyond the mouth line (m) each beam's end lies, for the beams that end inside
    the mouth: past its line and within ``slack`` of its jambs' lines (on a corridor's walls,
    say, or a pocket's); nothing else."""
    ends = np.column_stack([np.cos(angles), np.sin(angles)]) * ranges[:, None]
    depth = (ends - mouth.mid) @ mouth.normal
    lateral = (ends - mouth.mid) @ mouth.tangent
    inside = (depth > 0) & (np.abs(lateral) <= mouth.width / 2 + slack)
    return np.asarray(depth[inside])


def look_into(
    ranges: FloatArray,
    angles: FloatArray,
    valid: NDArray[np.bool_],
    mouth: Mouth,
    params: ExitParams = ExitParams(),
) -> tuple[Verdict, float]:
    """What a look through ``mouth`` shows (``look_through``) and the deepest point (m beyond
    the mouth line) that the laser hits inside it, from the same beams (robot frame). A
    pocket's walls end at its back wall, a corridor's run on: seen at a grazing angle, a
    corridor shows its side walls deeper than a pocket of the same width can be. Beams without
    a return do not count (one through a gap in a pocket's back wall would)."""
    walls = _inside_depths(np.where(valid, ranges, 0.0), angles, mouth, params.jamb_slack)
    verdict = _verdict(ranges, angles, valid, mouth, params, walls)
    return verdict, float(walls.max()) if len(walls) else 0.0


def seen_depth(
    ranges: FloatArray,
    angles: FloatArray,
    valid: NDArray[np.bool_],
    mouth: Mouth,
    params: ExitParams = ExitParams(),
) -> float:
    """The deepest point inside ``mouth`` that the laser hits (``look_into``)."""
    return look_into(ranges, angles, valid, mouth, params)[1]


def look_through(
    ranges: FloatArray,
    angles: FloatArray,
    valid: NDArray[np.bool_],
    mouth: Mouth,
    params: ExitParams = ExitParams(),
) -> Verdict:
    """What the laser sees through ``mouth`` (``look_into``'s verdict)."""
    return look_into(ranges, angles, valid, mouth, params)[0]


def _verdict(
    ranges: FloatArray,
    angles: FloatArray,
    valid: NDArray[np.bool_],
    mouth: Mouth,
    params: ExitParams,
    walls: FloatArray,
) -> Verdict:
    """What the laser sees through ``mouth`` (robot frame), beam by beam: ``ranges`` (m) at
    ``angles`` (rad); ``valid`` says which returned (give a beam that did not the laser's
    maximum range: it saw free space that far).

    Only beams that cross the mouth line between the jambs, ``band_margin`` inside them, count.
    One that still runs inside that band ``exit_depth`` beyond the mouth sees a corridor that
    runs on: ``"exit"``. One that hits something inside the band before that depth sees a wall
    across it: ``"dead_end"`` (a corridor's own walls lie on the jambs' lines, outside the band).
    Too few beams either way (a mouth seen at a grazing angle, or out of view): ``"unknown"``;
    so is a wall across it seen from more than ``dead_end_view`` off its axis.
    A side wall hit inside the mouth (``walls``: those hits' depths) beyond the exit depth runs
    on too: no pocket is that deep.
    """
    half = mouth.width / 2 - params.band_margin
    if half <= 0:
        return "unknown"
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    along = u @ mouth.normal  # depth gained per metre of beam
    offset = float(mouth.mid @ mouth.normal)  # the mouth line's depth ahead of the robot
    out = along > 1e-6
    s_mouth = np.where(out, offset / np.where(out, along, 1.0), np.inf)
    s_deep = np.where(out, (offset + params.exit_depth) / np.where(out, along, 1.0), np.inf)

    def lateral(s: FloatArray) -> FloatArray:  # across the mouth, of the point s m along a beam
        return np.asarray((u * s[:, None] - mouth.mid) @ mouth.tangent)

    crosses = out & (s_mouth > 0) & (np.abs(lateral(np.where(out, s_mouth, 0.0))) < half)
    crosses &= ranges > s_mouth  # not stopped in the room
    deep = crosses & (ranges >= s_deep) & (np.abs(lateral(np.where(out, s_deep, 0.0))) < half)
    hit_lateral = lateral(ranges)
    across = crosses & valid & (ranges < s_deep) & (np.abs(hit_lateral) < half)
    if (
        int(deep.sum()) >= params.settle_beams
        or int((walls >= params.exit_depth).sum()) >= params.settle_beams
    ):
        return "exit"
    side_on = offset < math.cos(params.dead_end_view) * float(np.linalg.norm(mouth.mid))
    if int(across.sum()) >= params.settle_beams and not side_on:
        return "dead_end"
    return "unknown"


def slope(line: Line) -> float:
    """The coefficient ``a`` of the line written as ``y = a x + b`` (robot frame); infinite for a
    line parallel to the y axis, which that form cannot write."""
    dx, dy = float(line.direction[0]), float(line.direction[1])
    return dy / dx if abs(dx) > 1e-12 else math.copysign(math.inf, dy)


def seed_case(a: Line, b: Line, tolerance: float) -> Literal[1, 2] | None:
    """Which of the seed's two cases two fitted lines show: 1 when their slopes are equal up to
    ``tolerance`` (the walls on both sides of the corridor), 2 when ``a_j = -1 / a_k`` up to it
    (a corridor wall and the room wall across the entrance), else None."""
    aj, ak = slope(a), slope(b)
    if abs(aj - ak) <= tolerance:
        return 1

    def minus_inverse(v: float) -> float:  # -1 / v, with 1 / inf = 0 and 1 / 0 = inf
        return -math.copysign(math.inf, v) if v == 0 else -1.0 / v

    # either way round: a line parallel to the y axis has an infinite slope
    if abs(aj - minus_inverse(ak)) <= tolerance or abs(ak - minus_inverse(aj)) <= tolerance:
        return 2
    return None


def find_exits_by_slopes(segments: list[Segment], params: ExitParams = ExitParams()) -> list[Mouth]:
    """The seed's exit detection (robot frame), nearest first: a corridor is possibly seen
    where an edge lies between two subsequent segments (a jump or a gap). In case 1
    (``seed_case``) the edge furthest from the robot, in case 2 the one closest to it, is joined
    by a line perpendicular to the line fit of the opposite wall; the middle of that line is the
    target. Gaps narrower than ``min_width`` (block walls) are no exit. The mouth's normal runs
    along the opposite wall, away from the robot."""
    mouths: list[Mouth] = []
    for j in range(len(segments) - 1):
        a, b = segments[j], segments[j + 1]
        if float(np.linalg.norm(b.start - a.end)) <= params.break_distance:
            continue  # a corner, not an edge
        case = seed_case(a.line, b.line, params.slope_tolerance)
        if case is None:
            continue
        ends = [(a.end, b.line), (b.start, a.line)]  # an edge, and the wall opposite it
        ends.sort(key=lambda e: float(np.linalg.norm(e[0])), reverse=case == 1)
        edge, opposite = ends[0]
        foot = opposite.project(edge[None, :])[0]
        width = float(np.linalg.norm(foot - edge))
        if not params.min_width <= width <= params.max_width:
            continue
        along = opposite.direction
        mid = (edge + foot) / 2
        normal = along if float(along @ mid) >= 0 else -along
        mouths.append(Mouth(edge.copy(), foot, np.asarray(normal)))
    return sorted(mouths, key=lambda m: float(np.linalg.norm(m.mid)))


def _jambs(
    segments: list[Segment], j: int, params: ExitParams
) -> list[tuple[int, FloatArray, FloatArray, int]]:
    """The jambs that may bound the break between segments ``j`` and ``j + 1``, each as (its
    wall, the jamb, the wall's other end, the segment across the break): the end of either
    segment; and the end of the wall before a piece shorter than an exit that a hole parts
    from it (a gap wider than ``break_distance``, narrower than ``min_width``). Such a piece is
    a corridor's side wall seen through a hole near the room's corner, not the jamb's wall."""
    a, b = segments[j], segments[j + 1]
    found = [(j, a.end, a.start, j + 1), (j + 1, b.start, b.end, j)]
    if j >= 1 and _past_hole(segments[j - 1].end, a.start, a, params):
        found.append((j - 1, segments[j - 1].end, segments[j - 1].start, j + 1))
    if j + 2 < len(segments) and _past_hole(segments[j + 2].start, b.end, b, params):
        found.append((j + 2, segments[j + 2].start, segments[j + 2].end, j))
    return found


def _past_hole(end: FloatArray, next_to: FloatArray, piece: Segment, params: ExitParams) -> bool:
    """Whether ``piece`` is shorter than an exit, and a hole narrower than one lies between a
    wall's ``end`` and the piece's end ``next_to`` (the next point in scan order)."""
    length = float(np.linalg.norm(piece.end - piece.start))
    gap = float(np.linalg.norm(end - next_to))
    return length < params.min_width and params.break_distance < gap < params.min_width


def find_exits(
    segments: list[Segment], params: ExitParams = ExitParams(), points: FloatArray | None = None
) -> list[Mouth]:
    """Corridor entrances seen in one scan (robot frame), nearest first. With the scan's
    ``points``, a mouth the laser does not look through (a wall seen edge-on with a hole in
    its points, say) is dropped. ``params.detector = "slopes"``: the seed's detection instead
    (``find_exits_by_slopes``)."""
    if params.detector == "slopes":
        return find_exits_by_slopes(segments, params)
    mouths: list[Mouth] = _corridors(segments, params)
    for j in range(len(segments) - 1):
        a, b = segments[j], segments[j + 1]
        if float(np.linalg.norm(b.start - a.end)) <= params.break_distance:
            continue
        for s, p, other_end, across in _jambs(segments, j, params):
            if float(np.linalg.norm(p)) > params.max_jamb_range:
                continue
            outward = (p - other_end) / max(float(np.linalg.norm(p - other_end)), 1e-9)
            width = _other_jamb(segments, s, p, outward, across, params)
            if width is None or not params.min_width <= width <= params.max_width:
                continue
            normal = segments[s].line.normal
            if float(normal @ p) < 0:  # point away from the robot, out of the room
                normal = -normal
            near, far = p, p + outward * width
            if points is not None and len(points):
                near, far = _trimmed(points, segments[s].line, near, far, params)
                if float(np.linalg.norm(far - near)) < params.min_width:
                    continue
            mouth = Mouth(near.copy(), far, normal)
            if not any(float(np.linalg.norm(m.mid - mouth.mid)) < 0.2 for m in mouths):
                mouths.append(mouth)
    if points is not None and len(points):
        mouths = [m for m in mouths if sees_through(points, m)]
    return sorted(mouths, key=lambda m: float(np.linalg.norm(m.mid)))


class EscapeParams(StrictModel):
    deep: float = 4.0  # the final target this far into the corridor (the finish is at 3 m)
    approach: float = 0.35  # the entry point this far in front of the mouth
    side_margin: float = 0.3  # keep the robot's centre this far from a jamb when it crosses
    in_mouth: float = 0.1  # depth (m along the normal) beyond which the robot is in the corridor
    # rad turned on the spot to see behind at the start (the laser covers 4 of 2 pi; the seed
    # turned 2 pi)
    scan_turn: float = Field(2.4, gt=0, le=2 * math.pi)
    # m: ... towards the field of view's edge whose last ``edge_window`` rad of beams reach this
    # much further (median) than the other's: the room goes on past it, and an exit seen there
    # edge-on comes into view with the first radians; else to the left. 0: always to the left
    open_edge: float = Field(1.0, ge=0)
    edge_window: float = Field(0.3, gt=0)
    update_until: float = -0.6  # refine the mouth from new scans until this close to it
    line_up: float = 0.05  # lateral slack (m) beyond which the robot is not lined up
    turn_room: float = 0.1  # m to spare on each side to turn inside a mouth
    narrow_tilt: float = 0.3  # rad: heading error allowed when entering a narrow mouth ...
    # ... or any, while the footprint turned so clears both jambs by this much (m), and as it
    # turns to the pass heading (``turning_extent``)
    tilt_clear: float = Field(0.06, ge=0)
    # m: a mouth narrower than this is passed sideways, the footprint's short side across (0.2
    # m of 0.4: 10 cm more room a side), at 0.5 m/s as facing it; a wider one leaves room for
    # the diagonal's 0.42 m strip (0.71 m/s). 0: every mouth facing it (the way before)
    sideways_below: float = Field(0.55, ge=0)
    min_gap: float = 0.02  # m left between footprint and jamb when lined up in a narrow mouth
    lookahead: float = 1.0  # the carrot on the centre line, this far ahead of the robot
    blocked_scans: int = 5  # a mouth seen closed in this many scans running was a mistake
    same_mouth: float = 0.5  # a detection this close to the known mouth refines it
    same_width: float = 0.25  # m: and a dead end is the same one only if about as wide
    same_normal: float = 0.35  # rad: and a refined estimate faces about the same way
    pocket_depth: float = 1.0  # m: an unsettled mouth seen deeper than this is likely a corridor
    forget_after: float = 6.0  # s after which a mouth found closed may be tried again
    dead_end_scans: int = 2  # the chosen mouth seen a dead end in this many scans running: dropped
    # rad: a look this near the mouth's axis sees its back wall itself, and drops it as a dead
    # end even if seen to run on before (a wide, wrong estimate's band looks past a pocket)
    head_on: float = Field(0.5, ge=0, le=math.pi)
    stall_s: float = 6.0  # s without getting progress_m nearer the goal in the corridor: dropped
    progress_m: float = 0.1
    field_of_view: float = 2.0  # rad each side of the heading that the laser covers
    look_reach: float = 1.8  # rad: the heading may turn this far off the travel to look around
    look_margin: float = 0.3  # rad: a bearing counts as looked along this far inside the field
    look_bins: int = 72  # bearings (odometry frame) kept as looked along or not
    look_until: float = 1.0  # m from the mouth's entry point: closer, face the corridor
    view_from: float = 1.2  # m in front of a mouth not seen to run on: its entry point
    explore_reached: float = 0.5  # m: exploring has got where it headed for
    explore_s: float = 8.0  # s: or it looks again after this long on the way
    # the seed's ways, one option each (the seed profile, deploy/profiles/seed.json):
    # EXECUTING: "mouth" keeps the chosen mouth, settles it by a look, lines up and drops a
    # wrong one; "detected" is the seed's attractive field on the target detected now (the
    # last one while none is)
    targeting: Literal["mouth", "detected"] = "mouth"
    # EXPLORING: "farthest" heads for the far 30 % of the points; "straight" is the seed's
    # point ``explore_ahead`` m ahead along the way the robot moves, until a wall turns it
    explore: Literal["farthest", "straight"] = "farthest"
    explore_ahead: float = Field(1.0, gt=0)
    # REACHED: "depth" is ``deep`` - 0.3 m into the corridor; "no_walls" the seed's "the final
    # target reached (within ``reached_radius``) and no wall seen ahead"
    reached: Literal["depth", "no_walls"] = "depth"
    reached_radius: float = Field(0.3, gt=0)
    look_around: bool = True  # look where the laser has not looked on the way (``look_heading``)


def max_tilt(width: float, params: EscapeParams) -> float:
    """Largest heading error (rad) allowed when entering a mouth ``width`` wide: any in a mouth
    the footprint can turn in with room to spare, else the robot must face the corridor."""
    return (
        math.pi if width / 2 >= FOOTPRINT_HALF_DIAGONAL + params.turn_room else params.narrow_tilt
    )


def seen_head_on(position: FloatArray, mouth: Mouth, within: float) -> bool:
    """Whether ``mouth`` is seen from ``position`` within ``within`` (rad) of its axis."""
    to_mid = mouth.mid - position
    ahead = float(to_mid @ mouth.normal) / max(float(np.linalg.norm(to_mid)), 1e-9)
    return ahead >= math.cos(within)


def sideways(mouth: Mouth, params: EscapeParams) -> bool:
    """Whether ``mouth`` is passed sideways: narrower than ``sideways_below``."""
    return mouth.width < params.sideways_below


def pass_heading(heading: float, mouth: Mouth, params: EscapeParams) -> tuple[float, float]:
    """The heading (rad) to pass ``mouth`` with, from the robot's ``heading``, and the
    footprint's half extent (m) across the mouth then: facing the corridor (its half width,
    0.2 m), or in a mouth passed ``sideways``, a quarter turn off it on the side nearer
    ``heading`` (its half length, 0.1 m). A holonomic robot moves sideways as fast as ahead
    (0.5 m/s), and the laser's +-2 rad still see along the corridor both ways."""
    facing = math.atan2(mouth.normal[1], mouth.normal[0])
    if not sideways(mouth, params):
        return facing, FOOTPRINT_HALF_WIDTH
    sides = (wrap_angle(facing + math.pi / 2), wrap_angle(facing - math.pi / 2))
    return min(sides, key=lambda h: abs(wrap_angle(heading - h))), FOOTPRINT_HALF_LENGTH


def turning_extent(tilt: float, across: float, along: float) -> float:
    """The most the footprint's half extent across a mouth (m, ``footprint_extent``) reaches
    while it turns from ``tilt`` rad off its pass heading to that heading: the footprint is the
    same turned half round, and its extent grows up to the half diagonal, at atan(along /
    across)."""
    folded = abs(wrap_angle(tilt)) % math.pi
    folded = min(folded, math.pi - folded)
    return footprint_extent(min(folded, math.atan2(along, across)), across, along)


def escape_target(
    pose: tuple[float, float, float],
    mouth: Mouth,
    entering: bool,
    params: EscapeParams = EscapeParams(),
    approach: float | None = None,
) -> tuple[FloatArray, float, bool]:
    """Where to drive now, the heading to hold there, and whether the robot is entering.

    Until it is lined up with the mouth (centre and heading such that the footprint clears both
    jambs) it drives to an entry point in front of it and turns to the heading it passes with
    (``pass_heading``: facing the corridor, or sideways in a narrow mouth); then it
    follows a carrot on the corridor's centre line ``lookahead`` ahead of it, which pulls it
    back to the middle, out to ``deep`` metres in. It falls back to the entry point if it has
    drifted well off the line before reaching the mouth. ``approach`` (m) overrides how far in
    front of the mouth the entry point lies.
    """
    before = params.approach if approach is None else approach
    position = np.array(pose[:2])
    offset = position - mouth.mid
    lateral = float(offset @ mouth.tangent)
    depth = float(offset @ mouth.normal)
    facing, across = pass_heading(pose[2], mouth, params)
    allow = max(0.0, mouth.width / 2 - params.side_margin)
    # a mouth barely wider than the robot leaves less slack than line_up, and needs it aligned
    fit = mouth.width / 2 - across - params.min_gap
    slack = max(0.01, min(params.line_up, fit)) * (3.0 if entering else 1.0)
    # turned as it comes (on its diagonal, say), the footprint may clear the jambs anyway, and
    # while it turns to the pass heading: the robot then goes in without stopping to turn
    tilt = abs(wrap_angle(pose[2] - facing))
    along = FOOTPRINT_HALF_WIDTH + FOOTPRINT_HALF_LENGTH - across
    clear = mouth.width / 2 - abs(lateral) - turning_extent(tilt, across, along)
    aligned = entering or tilt <= max_tilt(mouth.width, params) or clear >= params.tilt_clear
    if depth > params.in_mouth or (abs(lateral) <= allow + slack and aligned):
        ahead = min(params.deep, max(depth, -before) + params.lookahead)
        return np.asarray(mouth.mid + mouth.normal * ahead), facing, True
    entry = (
        mouth.mid + mouth.tangent * float(np.clip(lateral, -allow, allow)) - mouth.normal * before
    )
    return np.asarray(entry), facing, False


@dataclass(frozen=True)
class Target:
    """What the supervisor asks of the controller, in the odometry frame: drive to ``(x, y)``
    and turn to ``a`` there; on the way, hold the heading ``look`` (None: face the travel)."""

    x: float
    y: float
    a: float
    look: float | None = None


def bin_bearings(bins: int) -> FloatArray:
    """The middle bearing (rad, -pi..pi) of each of ``bins`` equal sectors of the circle."""
    return np.asarray((np.arange(bins) + 0.5) * (2 * math.pi / bins) - math.pi)


def looked_along(seen: NDArray[np.bool_], heading: float, field_of_view: float) -> None:
    """Mark the sectors (``bin_bearings``) that a scan at ``heading`` covers as seen, in place."""
    seen |= np.abs(wrap_angles(bin_bearings(len(seen)) - heading)) <= field_of_view


def look_heading(
    travel: float,
    seen: NDArray[np.bool_],
    reach: float,
    field_of_view: float,
    current: float | None = None,
) -> float | None:
    """The heading (rad) that brings the most unseen sectors into the laser's view while the
    robot travels along ``travel``: at most ``reach`` off it, so that the laser still covers
    the way ahead; the one nearest ``travel`` among the best. The ``current`` look heading is
    kept while it is in reach and still has something new to show: a sweep goes on to its end
    instead of swinging to the other side as soon as this one is half seen. None when no
    heading in reach shows anything new (then the robot simply faces its travel).

    The laser covers 4 of 2 pi rad; a holonomic robot can look behind it on the way instead of
    stopping to turn."""
    unseen = bin_bearings(len(seen))[~seen]

    def shows(headings: FloatArray) -> NDArray[np.int64]:
        apart = np.abs(wrap_angles(unseen[None, :] - headings[:, None]))
        return np.asarray((apart <= field_of_view).sum(axis=1))

    if len(unseen) == 0:
        return None
    in_reach = current is not None and abs(wrap_angle(current - travel)) <= reach
    if current is not None and in_reach and shows(np.array([current]))[0] > 0:
        return current
    offsets = np.linspace(-reach, reach, 65)
    order = np.argsort(np.abs(offsets), kind="stable")  # the nearest travel wins a tie
    headings = travel + offsets[order]
    shown = shows(headings)
    best = int(np.argmax(shown))
    return None if shown[best] == 0 else float(wrap_angle(headings[best]))


@dataclass
class EscapeFSM:
    """The seed's INITIALIZING -> (EXPLORING) -> EXECUTING -> REACHED, on odometry-frame inputs."""

    params: EscapeParams = field(default_factory=EscapeParams)
    state: State = "INITIALIZING"
    mouth: Mouth | None = None
    turn_goal: float | None = None
    entering: bool = False
    blocked_scans: int = 0
    dead_end_scans: int = 0
    rejected: list[tuple[float, FloatArray]] = field(default_factory=list)
    dead_ends: list[Mouth] = field(default_factory=list)  # mouths of pockets: never again
    transitions: list[tuple[float, State, State]] = field(default_factory=list)
    changes: list[tuple[float, str]] = field(default_factory=list)  # each mind change, its reason
    seen: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    look: float | None = None  # the heading of the sweep under way (``look_heading``)
    explore: tuple[float, FloatArray] | None = None  # since when, and where, exploring heads
    turned: float = 0.0  # rad turned so far in INITIALIZING
    turn_side: int = 1  # which way INITIALIZING turns: +1 to the left, -1 to the right
    heading: float | None = None  # the heading of the last scan
    trail: list[FloatArray] = field(default_factory=list)  # the last positions, oldest first
    _progress: tuple[float, float] = (0.0, math.inf)  # (when, how far from the goal) last gained

    @property
    def choosing_turn(self) -> bool:
        """Whether the next scan is the first, which picks the first turn's side."""
        return self.state == "INITIALIZING" and self.heading is None

    def _dead(self, mouth: Mouth) -> bool:
        """Whether ``mouth`` is one seen to be a dead end: near it and as wide (a wrong, wider
        estimate that overlaps a real exit must not rule that exit out)."""
        return any(
            self._same(mouth, dead) and abs(mouth.width - dead.width) < self.params.same_width
            for dead in self.dead_ends
        )

    def _drop(self, stamp: float, reason: str, dead: bool) -> None:
        """Give up the chosen mouth, remember it, and look for another."""
        assert self.mouth is not None
        if dead:
            self.dead_ends.append(self.mouth)
        else:
            self.rejected.append((stamp, self.mouth.mid))
        self.changes.append((stamp, reason))
        self.mouth, self.entering, self.blocked_scans, self.dead_end_scans = None, False, 0, 0
        self.seen[:] = False  # look around again from here: what is behind may be the exit
        self.look = None  # and the sweep under way was for that mouth
        self._go(stamp, "EXPLORING")

    def _choose(self, stamp: float, mouth: Mouth) -> None:
        self.mouth, self.entering, self.blocked_scans, self.dead_end_scans = mouth, False, 0, 0
        self._progress = (stamp, math.inf)
        if self.state != "EXECUTING":
            self._go(stamp, "EXECUTING")

    def _check(self, stamp: float, position: FloatArray, verdict: Verdict, blocked: bool) -> None:
        """Keep checking the chosen mouth: closed, a dead end, or no nearer its goal lately.
        A mouth once seen to run on past the exit depth is no dead end by a later look from
        the side: there a wider estimate's band takes in the corridor's own walls (a 0.52 m
        exit estimated 0.67 m wide, seen 47 degrees off its axis). A look within ``head_on``
        (rad) of its axis sees the back wall itself and settles it: a wide, wrong estimate's
        band may have looked past a pocket beside it into the room."""
        assert self.mouth is not None
        # a look that sees through the mouth now overrules a wall seen in front of its middle
        # (a jamb's side wall, through the band of an estimate seen too wide from the side)
        head_on = seen_head_on(position, self.mouth, self.params.head_on)
        # ... and so does a mouth seen to run on before, but from near its axis
        settled = self.mouth.verdict == "exit" and not head_on
        counts = blocked and verdict != "exit" and not settled
        self.blocked_scans = self.blocked_scans + 1 if counts else 0
        dead = verdict == "dead_end" and (self.mouth.verdict != "exit" or head_on)
        self.dead_end_scans = self.dead_end_scans + 1 if dead else 0
        if verdict == "exit" and self.mouth.verdict != "exit":
            self.mouth = replace(self.mouth, verdict="exit")
        goal = self.mouth.mid + self.mouth.normal * self.params.deep
        distance = float(np.linalg.norm(goal - position))
        if distance < self._progress[1] - self.params.progress_m:
            self._progress = (stamp, distance)
        if self.blocked_scans >= self.params.blocked_scans:
            self._drop(stamp, "a wall stands in the mouth", dead=False)
        elif self.dead_end_scans >= self.params.dead_end_scans:
            self._drop(stamp, "a dead end: a wall across it within the exit depth", dead=True)
        elif stamp - self._progress[0] > self.params.stall_s:
            self._drop(stamp, f"no progress for {self.params.stall_s:g} s", dead=False)

    def _rejected(self, stamp: float, mouth: Mouth) -> bool:
        """Whether ``mouth`` was found closed lately (a rejection is forgotten after a while:
        a closer look may find a better estimate of the same exit)."""
        self.rejected = [(t, m) for t, m in self.rejected if stamp - t < self.params.forget_after]
        return any(
            float(np.linalg.norm(mouth.mid - mid)) < self.params.same_mouth
            for _, mid in self.rejected
        )

    def _prefer(self, stamp: float, mouths: list[Mouth]) -> None:
        """Swap the chosen, unsettled mouth for one that ranks better (``_rank``) elsewhere:
        a corridor seen to run on, or one seen deeper than a pocket can be."""
        assert self.mouth is not None
        depth = max([self.mouth.depth] + [m.depth for m in mouths if self._refines(m, self.mouth)])
        self.mouth = replace(self.mouth, depth=depth)
        better = [
            m
            for m in mouths
            if not self._same(m, self.mouth) and self._rank(m) < self._rank(self.mouth)
        ]
        if better:
            reason = (
                "a corridor that runs on, seen elsewhere"
                if better[0].verdict == "exit"
                else "a mouth seen deeper than a pocket can be, elsewhere"
            )
            self.changes.append((stamp, reason))
            self._choose(stamp, better[0])

    def _rank(self, mouth: Mouth) -> tuple[bool, bool]:
        """Exits seen to run on first, then mouths seen deeper than a pocket can be."""
        return mouth.verdict != "exit", mouth.depth <= self.params.pocket_depth

    def _refines(self, new: Mouth, old: Mouth) -> bool:
        """Whether ``new`` is a better estimate of ``old``: near it, about as wide and facing
        the same way (a corner beside the mouth seen as a jamb gives a mouth near it but
        turned, and following that would steer into the corridor's wall)."""
        turned = math.acos(float(np.clip(new.normal @ old.normal, -1.0, 1.0)))
        return (
            self._same(new, old)
            and abs(new.width - old.width) < self.params.same_width
            and turned < self.params.same_normal
        )

    def _same(self, a: Mouth, b: Mouth) -> bool:
        return float(np.linalg.norm(a.mid - b.mid)) < self.params.same_mouth

    def _go(self, stamp: float, state: State) -> None:
        self.explore = None
        self.transitions.append((stamp, self.state, state))
        self.state = state

    def update(
        self,
        stamp: float,
        pose: tuple[float, float, float],
        mouths: list[Mouth],
        centroid: FloatArray | None,
        blocked: bool = False,
        verdict: Verdict = "unknown",
        middle: float | None = None,
        walls: bool = True,
        open_side: int = 0,
    ) -> Target:
        """One scan: ``mouths`` (odometry frame) seen now, ``centroid`` of the scan points,
        whether the scan shows a wall before the mouth the robot is heading for, and what a look
        through that mouth shows now (``look_through``). Mouths seen to be dead ends are never
        taken; the chosen one is dropped when it turns out closed or a dead end, or when the
        robot gets no nearer for a while, and swapped for one seen to be an exit. On the way
        to a mouth not yet seen to be an exit, and while exploring, the robot looks where the
        laser has not looked yet (``look_heading``). Inside the corridor, ``middle`` (where the
        laser sees its middle, ``corridor_middle``) re-centres the chosen mouth. ``walls``:
        whether the scan shows a wall ahead (``reached = "no_walls"``). ``open_side``: the edge
        of the view the room goes on past (``open_edge_side``), which the first turn takes."""
        position = np.array(pose[:2])
        if self.choosing_turn and open_side:
            self.turn_side = open_side
        self._observe(pose, position)
        if self.params.targeting == "detected":
            chosen = self._detected(stamp, pose, mouths, walls)
            if chosen is not None:
                return chosen
            return self._not_executing(stamp, pose, centroid)
        mouths = self._weigh_mouths(stamp, position, mouths, verdict, blocked)
        if self.state == "EXECUTING" and self.mouth is not None:
            target = self._executing(stamp, pose, position, mouths, middle, walls)
            if target is not None:
                return target
        return self._not_executing(stamp, pose, centroid)

    def _observe(self, pose: tuple[float, float, float], position: FloatArray) -> None:
        """Note what this scan's pose tells, whatever the state: the headings the laser has now
        looked along, the turn so far (INITIALIZING, rad) and the trail of positions."""
        if len(self.seen) != self.params.look_bins:
            self.seen = np.zeros(self.params.look_bins, dtype=bool)
        looked_along(self.seen, pose[2], self.params.field_of_view - self.params.look_margin)
        if self.state == "INITIALIZING" and self.heading is not None:
            self.turned += abs(wrap_angle(pose[2] - self.heading))
        self.heading = pose[2]
        self.trail = [*self.trail[-TRAIL_SCANS + 1 :], position]

    def _weigh_mouths(
        self,
        stamp: float,
        position: FloatArray,
        mouths: list[Mouth],
        verdict: Verdict,
        blocked: bool,
    ) -> list[Mouth]:
        """Check the chosen mouth, remember the dead ends seen now, and choose a mouth (or swap
        the chosen one for a better one); returns the mouths still worth taking, best first."""
        if self.state == "EXECUTING" and self.mouth is not None:
            self._check(stamp, position, verdict, blocked)
        self.dead_ends += [m for m in mouths if m.verdict == "dead_end" and not self._dead(m)]
        mouths = [m for m in mouths if not self._rejected(stamp, m) and not self._dead(m)]
        mouths = sorted(mouths, key=self._rank)  # (stable: nearest first)
        if self.state in ("INITIALIZING", "EXPLORING") and mouths:
            self._choose(stamp, mouths[0])
        elif self.state == "EXECUTING" and self.mouth is not None and self.mouth.verdict != "exit":
            self._prefer(stamp, mouths)
        return mouths

    def _executing(
        self,
        stamp: float,
        pose: tuple[float, float, float],
        position: FloatArray,
        mouths: list[Mouth],
        middle: float | None,
        walls: bool,
    ) -> Target | None:
        """EXECUTING: refine the chosen mouth, then the target on the way through it; None once
        the robot is out (REACHED)."""
        assert self.mouth is not None
        self._refine_mouth(position, mouths, middle)
        final = self.mouth.mid + self.mouth.normal * self.params.deep
        if self._reached(position, final, walls):
            self._go(stamp, "REACHED")
            return None
        return self._through_mouth(pose, position)

    def _refine_mouth(
        self, position: FloatArray, mouths: list[Mouth], middle: float | None
    ) -> None:
        """Before ``update_until`` (m into the mouth), take a refined estimate of the chosen
        mouth seen now (an exit stays one), but not once entering it sideways: the laser then
        sees the wall behind the robot only from 0.54 m along on, and the gap looks like a
        mouth that moves on with the robot. Past ``in_mouth``, re-centre it on the corridor's
        ``middle``. Both by the depth the robot had before either."""
        assert self.mouth is not None
        depth = float((position - self.mouth.mid) @ self.mouth.normal)
        side_on = self.entering and sideways(self.mouth, self.params)
        if depth < self.params.update_until and not side_on:
            near = [m for m in mouths if self._refines(m, self.mouth)]
            if near:  # a refined estimate; once seen to be an exit, it stays one
                verified = self.mouth.verdict == "exit"
                self.mouth = replace(near[0], verdict="exit") if verified else near[0]
        if depth > self.params.in_mouth and middle is not None:
            shift = self.mouth.tangent * middle
            self.mouth = replace(
                self.mouth, near=self.mouth.near + shift, far=self.mouth.far + shift
            )

    def _through_mouth(self, pose: tuple[float, float, float], position: FloatArray) -> Target:
        """The target on the way through the chosen mouth (``escape_target``), and where to look
        on the way when the mouth is not seen to run on yet."""
        assert self.mouth is not None
        # a mouth not seen to run on is approached from in front, where a look settles
        # it, and looked round from on the way
        unsettled = self.mouth.verdict != "exit"
        before = self.params.view_from if unsettled else None
        goal, heading, self.entering = escape_target(
            pose, self.mouth, self.entering, self.params, before
        )
        far = float(np.linalg.norm(goal - position)) > self.params.look_until
        look = self._look(position, goal) if unsettled and not self.entering and far else None
        if (self.entering or not far) and sideways(self.mouth, self.params):
            look = heading  # turned to on the way in, and held through it
        return Target(float(goal[0]), float(goal[1]), heading, look)

    def _not_executing(
        self, stamp: float, pose: tuple[float, float, float], centroid: FloatArray | None
    ) -> Target:
        """REACHED: stand; INITIALIZING: turn ``scan_turn`` in all; EXPLORING as ``explore``."""
        if self.state == "REACHED":
            return Target(pose[0], pose[1], pose[2])
        if self.state == "INITIALIZING":
            left = self.params.scan_turn - self.turned
            if left < 0.1:
                self._go(stamp, "EXPLORING")
            else:
                # aim at the turn's end once it is less than half a turn away
                side = self.turn_side
                if left > MAX_TURN_AHEAD:
                    return Target(pose[0], pose[1], wrap_angle(pose[2] + side * 1.5))
                if self.turn_goal is None:
                    self.turn_goal = wrap_angle(pose[2] + side * left)
                return Target(pose[0], pose[1], self.turn_goal)
        if self.params.explore == "straight":
            return self._explore_straight(pose)
        return self._explore(stamp, pose, centroid)

    def _reached(self, position: FloatArray, final: FloatArray, walls: bool) -> bool:
        """Whether the robot is out (``reached``): ``deep`` - 0.3 m past the chosen mouth, or
        (the seed's) within ``reached_radius`` of the ``final`` target with no wall ahead."""
        if self.params.reached == "no_walls":
            near = float(np.linalg.norm(final - position)) < self.params.reached_radius
            return near and not walls
        assert self.mouth is not None
        return float((position - self.mouth.mid) @ self.mouth.normal) >= self.params.deep - 0.3

    def _detected(
        self, stamp: float, pose: tuple[float, float, float], mouths: list[Mouth], walls: bool
    ) -> Target | None:
        """The seed's EXECUTING (``targeting = "detected"``): the attractive field on the
        target detected now, on the last one while none is; None outside EXECUTING. The wiki
        does not say which of several: the one most nearly ahead (the robot turns to face its
        target, so that is the one it heads for), the nearer of two as nearly ahead."""
        position = np.array(pose[:2])

        def off_ahead(m: Mouth) -> tuple[float, float]:
            to = m.mid - position
            bearing = abs(wrap_angle(math.atan2(to[1], to[0]) - pose[2]))
            return round(bearing, 2), float(np.linalg.norm(to))

        if mouths and self.state != "REACHED":
            self.mouth = min(mouths, key=off_ahead)
            if self.state != "EXECUTING":
                self._go(stamp, "EXECUTING")
        if self.state != "EXECUTING" or self.mouth is None:
            return None
        goal = self.mouth.mid
        if self._reached(position, goal, walls):
            self._go(stamp, "REACHED")
            return None
        return Target(float(goal[0]), float(goal[1]), math.atan2(*(goal - position)[::-1]))

    def _explore_straight(self, pose: tuple[float, float, float]) -> Target:
        """The seed's EXPLORING: a point ``explore_ahead`` m ahead along the way the robot has
        moved lately (its heading while it stands), so that when a wall's repulsion turns the
        motion, the point turns with it and the robot turns away from the wall."""
        position = np.array(pose[:2])
        moved = position - self.trail[0] if self.trail else np.zeros(2)
        way = math.atan2(moved[1], moved[0]) if float(np.hypot(*moved)) > 0.02 else pose[2]
        ahead = position + self.params.explore_ahead * np.array([math.cos(way), math.sin(way)])
        look = self._look(position, ahead)
        return Target(float(ahead[0]), float(ahead[1]), way, look)

    def _explore(
        self, stamp: float, pose: tuple[float, float, float], centroid: FloatArray | None
    ) -> Target:
        """EXPLORING: look all round, then head for the far part of what is seen, which opens
        up the view of the room, and keep to that place until there (or for ``explore_s``): a
        new centroid after every look would circle in the middle of a large room."""
        position = np.array(pose[:2])
        if self.explore is not None and stamp - self.explore[0] < self.params.explore_s:
            place = self.explore[1]
            if float(np.linalg.norm(place - position)) > self.params.explore_reached:
                travel = math.atan2(*(place - position)[::-1])
                return Target(float(place[0]), float(place[1]), travel)
        self.explore = None
        if centroid is None or float(np.linalg.norm(centroid - position)) < 0.3:
            self.turn_goal = wrap_angle(pose[2] + min(self.params.scan_turn, MAX_TURN_AHEAD))
            return Target(pose[0], pose[1], self.turn_goal)
        # with no mouth in mind, look all round before setting off (what is behind may be it)
        look = self._look(position, centroid, math.pi)
        if look is not None:
            return Target(pose[0], pose[1], look)
        self.explore = (stamp, centroid)
        travel = math.atan2(*(centroid - position)[::-1])
        return Target(float(centroid[0]), float(centroid[1]), travel)

    def _look(
        self, position: FloatArray, goal: FloatArray, reach: float | None = None
    ) -> float | None:
        """The heading to look along on the way to ``goal`` (``look_heading``); ``reach``
        (rad) how far off the travel it may be (standing: pi)."""
        if not self.params.look_around:
            return None
        travel = math.atan2(*(goal - position)[::-1])
        p = self.params
        fov = p.field_of_view - p.look_margin
        off = p.look_reach if reach is None else reach
        self.look = look_heading(travel, self.seen, off, fov, self.look)
        return self.look


@dataclass(frozen=True)
class Beams:
    """One scan beam by beam, robot frame: ``reach`` (m; a beam without return gets the
    laser's maximum range), ``angles`` (rad) and which beams returned (``valid``); and the
    returns as ``features.scan_points`` gives them (``points`` and their beam ``indices``)."""

    reach: FloatArray
    angles: FloatArray
    valid: NDArray[np.bool_]
    points: FloatArray
    indices: NDArray[np.int64]

    @classmethod
    def of(
        cls, ranges: FloatArray, angle_min: float, increment: float, lo: float, hi: float
    ) -> Beams:
        r = np.asarray(ranges, dtype=float)
        valid = (r >= lo) & (r <= hi)
        angles = np.asarray(angle_min + np.arange(len(r)) * increment, dtype=float)
        points, indices = scan_points(r, angle_min, increment, lo, hi)
        return cls(np.where(valid, r, hi), angles, valid, points, indices)


def perceive(
    points: FloatArray,
    beams: NDArray[np.int64],
    pose: tuple[float, float, float],
    features: FeatureParams = FeatureParams(),
    exits: ExitParams = ExitParams(),
    scan: Beams | None = None,
    segments: list[Segment] | None = None,
) -> tuple[list[Mouth], FloatArray | None]:
    """Exits seen in one scan and the centroid of its points, both in the frame ``pose`` is in;
    with the whole ``scan``, each mouth with what a look through it shows. ``segments``: the
    scan's, if the caller has them already."""
    if segments is None:
        segments = split_and_merge(points, beams, features)
    found = find_exits(segments, exits, points)
    if scan is not None:
        found = [
            replace(m, verdict=verdict, depth=depth)
            for m in found
            for verdict, depth in [look_into(scan.reach, scan.angles, scan.valid, m, exits)]
        ]
    mouths = [m.from_frame(pose) for m in found]
    if len(points) == 0:
        return mouths, None
    # head for the far part of what is seen: what is far is what is seen worst
    reach = np.hypot(points[:, 0], points[:, 1])
    far = points[reach >= np.percentile(reach, 70)]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    centroid = np.array([[c, -s], [s, c]]) @ far.mean(axis=0) + np.array(pose[:2])
    return mouths, centroid


def decide(
    fsm: EscapeFSM,
    stamp: float,
    pose: tuple[float, float, float],
    scan: Beams,
    features: FeatureParams = FeatureParams(),
    exits: ExitParams = ExitParams(),
) -> Target:
    """One scan through perception and the state machine (``pose`` in the odometry frame):
    the exits seen and what a look through each shows, whether the chosen mouth is closed or a
    dead end, and the target that follows."""
    points = scan.points
    segments = split_and_merge(points, scan.indices, features)
    mouths, centroid = perceive(points, scan.indices, pose, features, exits, scan, segments)
    chosen = None if fsm.mouth is None else fsm.mouth.into_frame(pose)
    blocked = chosen is not None and mouth_blocked(points, chosen)
    verdict: Verdict = (
        "unknown"
        if chosen is None
        else look_through(scan.reach, scan.angles, scan.valid, chosen, exits)
    )
    inside = chosen is not None and float(-chosen.mid @ chosen.normal) > fsm.params.in_mouth
    middle = corridor_middle(points, chosen) if chosen is not None and inside else None
    walls = fsm.params.reached != "no_walls" or walls_ahead(segments)
    # only the first scan picks the turn's side: no medians on every scan after it
    params = fsm.params
    side = open_edge_side(scan, params.edge_window, params.open_edge) if fsm.choosing_turn else 0
    return fsm.update(stamp, pose, mouths, centroid, blocked, verdict, middle, walls, side)


def open_edge_side(scan: Beams, window: float, margin: float) -> int:
    """The edge of the laser's view the room goes on past: +1 the left (the last ``window``
    rad of beams), -1 the right, when the median reach there is ``margin`` m longer than at the
    other edge; 0 when neither is (or ``margin`` is 0)."""
    if margin <= 0:
        return 0
    lo, hi = float(scan.angles.min()), float(scan.angles.max())
    right = float(np.median(scan.reach[scan.angles <= lo + window]))
    left = float(np.median(scan.reach[scan.angles >= hi - window]))
    if left >= right + margin:
        return 1
    return -1 if right >= left + margin else 0


def walls_ahead(segments: list[Segment]) -> bool:
    """Whether any wall (a fitted segment, robot frame) reaches in front of the robot: the
    seed's "it no longer detects any walls" once out, with the walls behind it left out."""
    return any(float(s.start[0]) > 0 or float(s.end[0]) > 0 for s in segments)


def corridor_middle(
    points: FloatArray, mouth: Mouth, behind: float = 0.2, ahead: float = 1.0, reach: float = 1.5
) -> float | None:
    """Inside the corridor behind ``mouth`` (robot frame): where its middle lies across it
    (m along the mouth's tangent, from the mouth's middle), halfway between the nearest walls
    the laser sees on either side of the robot, from ``behind`` m behind it to ``ahead`` m
    ahead of it along the corridor and within ``reach`` m sideways; None unless both sides
    are seen. An estimate of the mouth taken from the room is off by a few centimetres to a
    decimetre, and a carrot on a centre line that runs into a wall holds the robot against it."""
    offsets = points - mouth.mid
    depth, lateral = offsets @ mouth.normal, offsets @ mouth.tangent
    here_depth, here = float(-mouth.mid @ mouth.normal), float(-mouth.mid @ mouth.tangent)
    beside = (depth > here_depth - behind) & (depth < here_depth + ahead)
    left = lateral[beside & (lateral > here) & (lateral < here + reach)]
    right = lateral[beside & (lateral < here) & (lateral > here - reach)]
    if len(left) < 3 or len(right) < 3:
        return None
    return float(left.min() + right.max()) / 2


def mouth_blocked(
    points: FloatArray, mouth: Mouth, within: float = 4.0, params: ExitParams = ExitParams()
) -> bool:
    """Whether the scan (robot frame) shows a wall between the robot and the middle of ``mouth``
    (robot frame) when that is in view: then it is no corridor entrance after all. Only points
    between the jambs' lines count, ``band_margin`` inside them: a jamb's own wall, seen at a
    grazing angle, runs along the line of sight to the mouth without standing in it."""
    distance = float(np.linalg.norm(mouth.mid))
    bearing = math.atan2(mouth.mid[1], mouth.mid[0])
    if distance > within or abs(bearing) > 1.9 or len(points) == 0:
        return False
    towards = np.abs(wrap_angles(np.arctan2(points[:, 1], points[:, 0]) - bearing)) < 0.03
    nearer = np.hypot(points[:, 0], points[:, 1]) < distance - 0.15
    between = np.abs((points - mouth.mid) @ mouth.tangent) < mouth.width / 2 - params.band_margin
    return bool(np.any(towards & nearer & between))
