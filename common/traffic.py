"""Traffic: passages one robot wide (doorways) that a fleet's robots take one at a time (pure:
no Zenoh).

The scheme is Open-RMF's *mutex groups*: a passage is a mutex, and a robot may be inside a
passage's zone only while it holds that mutex. Every robot keeps the same table of who holds
what and who waits, fed by the same claims in the same order (in lockstep the simulator's clock
relays every robot's claims to every robot, as it relays control requests), so that each
decides alone and all decide alike: state machine replication.

The rule, and why it cannot deadlock:

- a robot asks for the passage its path enters next, within ``lookahead`` metres, and waits
  outside its zone (``wait_back`` metres before the zone along its path) until it holds it;
- a robot holds at most one passage, and is given a passage only while it holds none: a holder
  never waits for a passage, so no robot waits for a robot that waits (no cycle of waits);
- a free passage goes to the robot that asked first (the tick of its claim, then its name);
- a holder gives its passage back once it is out of the zone and its path no longer enters it;
- a robot inside a zone that another holds backs off to its waiting point (the holder goes on).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field

from common.config import StrictModel
from common.geometry import FloatArray, point_in_polygon

Op = Literal["acquire", "release", "leave"]  # leave: a robot that is gone gives up everything


class TrafficParams(StrictModel):
    """Where passages begin and how far ahead a robot asks for them (m)."""

    # the zone reaches this far either side of the doorway's line: a robot leaves it once its
    # footprint is out of the door, and two zones across a 1.5 m hallway leave it a lane
    depth: float = Field(0.6, gt=0)
    margin: float = Field(0.1, ge=0)  # and this far past the door's ends
    lookahead: float = Field(
        2.0, gt=0
    )  # a passage is asked for once the path enters its zone this near
    wait_back: float = Field(
        0.4, ge=0
    )  # a waiting robot stands this far before the zone, along its path


@dataclass(frozen=True)
class Passage:
    """A doorway: its index (the map's door) and its zone, a rectangle ``(4, 2)`` (m)."""

    id: int
    zone: FloatArray

    def contains(self, xy: tuple[float, float]) -> bool:
        return point_in_polygon(xy, self.zone)


def door_passages(doors: list[FloatArray], params: TrafficParams) -> list[Passage]:
    """Each door (its segments ``(K, 4)``, panels along one line) as a passage whose zone
    spans the door's ends plus ``margin`` and ``depth`` either side of its line."""
    out = []
    for i, segments in enumerate(doors):
        points = segments.reshape(-1, 2)
        first, last = points[0], points[-1]
        along = (last - first) / np.linalg.norm(last - first)
        ts = (points - first) @ along
        a = first + along * (ts.min() - params.margin)
        b = first + along * (ts.max() + params.margin)
        across = np.array([-along[1], along[0]]) * params.depth
        out.append(Passage(i, np.array([a - across, b - across, b + across, a + across])))
    return out


@dataclass(frozen=True)
class Claim:
    """A robot asks for (``acquire``) or gives back (``release``) a passage at tick ``seq``."""

    seq: int
    robot: str
    passage: int
    op: Op


@dataclass
class TrafficTable:
    """Who holds each passage and who waits for it, in the order they asked."""

    holders: dict[int, str] = field(default_factory=dict)
    waiting: dict[int, list[tuple[int, str]]] = field(default_factory=dict)
    left: set[str] = field(default_factory=set)  # robots gone: their claims count no more

    def apply(self, claims: list[Claim]) -> None:
        """Take a batch of claims (every robot's of one tick: their order within the batch
        does not matter), then hand each free passage to the first robot waiting that holds
        none."""
        for claim in sorted(claims, key=lambda c: (c.seq, c.robot, c.passage, c.op)):
            if claim.op == "leave":
                self._leave(claim.robot)
            if claim.robot in self.left:
                continue
            queue = self.waiting.setdefault(claim.passage, [])
            if claim.op == "release":
                if self.holders.get(claim.passage) == claim.robot:
                    del self.holders[claim.passage]
                queue[:] = [(s, r) for s, r in queue if r != claim.robot]
            elif self.holders.get(claim.passage) != claim.robot and claim.robot not in (
                r for _, r in queue
            ):
                queue.append((claim.seq, claim.robot))
        self._grant()

    def _leave(self, robot: str) -> None:
        """``robot`` is gone (its stack died, the fleet took its tasks): it holds nothing and
        waits for nothing, and what it claims after does not count."""
        self.left.add(robot)
        self.holders = {p: r for p, r in self.holders.items() if r != robot}
        for queue in self.waiting.values():
            queue[:] = [(s, r) for s, r in queue if r != robot]

    def _grant(self) -> None:
        for passage in sorted(self.waiting):
            if passage in self.holders:
                continue
            for entry in sorted(self.waiting[passage]):
                if self.held_by(entry[1]) is None:
                    self.holders[passage] = entry[1]
                    self.waiting[passage].remove(entry)
                    break

    def held_by(self, robot: str) -> int | None:
        """The passage ``robot`` holds, if any."""
        return next((p for p, r in self.holders.items() if r == robot), None)

    def asked(self, robot: str, passage: int) -> bool:
        return any(r == robot for _, r in self.waiting.get(passage, []))


@dataclass(frozen=True)
class Decision:
    """What a robot does about traffic at one tick: its claims, and where to wait (None: go)."""

    claims: tuple[tuple[int, Op], ...]  # (passage, op)
    wait_at: tuple[float, float] | None


def _along(path: FloatArray) -> FloatArray:
    """Cumulative length (m) at each point of ``path`` ``(N, 2)``."""
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _densify(path: FloatArray, step: float = 0.05) -> FloatArray:
    """``path`` with points at most ``step`` m apart, so that no zone is stepped over."""
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.vstack(out)


def _route(position: tuple[float, float], path: FloatArray) -> FloatArray:
    """The way still ahead: from ``position`` on along ``path`` from its point nearest to
    the robot (a plan starts near the robot, and the robot moves on along it)."""
    dense = _densify(np.asarray(path, float))
    here = np.asarray(position, float)
    nearest = int(np.argmin(np.linalg.norm(dense - here, axis=1)))
    return np.vstack([here[None, :], dense[nearest:]])


def next_passage(
    position: tuple[float, float],
    path: FloatArray,
    passages: list[Passage],
    lookahead: float,
) -> tuple[Passage, float] | None:
    """The first passage whose zone the path (from the robot's ``position`` on) enters within
    ``lookahead`` m, with the distance (m) along the path to where it enters it (0 if the
    robot is inside it)."""
    route = _route(position, path)
    length = _along(route)
    for i in np.flatnonzero(length <= lookahead):
        xy = (float(route[i, 0]), float(route[i, 1]))
        for passage in passages:
            if passage.contains(xy):
                return passage, float(length[i])
    return None


def waiting_point(
    position: tuple[float, float], path: FloatArray, passage: Passage, wait_back: float
) -> tuple[float, float]:
    """Where a robot waits for ``passage``: ``wait_back`` m before the path enters its zone
    (where it is, if that is nearer; if it is inside, back along the way it came: the nearest
    point outside the zone, pushed ``wait_back`` further out)."""
    route = _route(position, path)
    inside = np.array([passage.contains((float(x), float(y))) for x, y in route])
    if not inside[0]:
        entry = int(np.argmax(inside)) if inside.any() else len(route) - 1
        length = _along(route)
        spot = max(0, int(np.searchsorted(length, length[entry] - wait_back)) - 1)
        return float(route[spot, 0]), float(route[spot, 1])
    centre = passage.zone.mean(axis=0)
    edge = passage.zone[1] - passage.zone[0]
    normal = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
    depth = float(np.linalg.norm(passage.zone[3] - passage.zone[0])) / 2
    side = 1.0 if (np.asarray(position) - centre) @ normal >= 0 else -1.0
    offset = (np.asarray(position) - centre) @ normal
    out = np.asarray(position) + normal * side * (depth - abs(offset) + wait_back)
    return float(out[0]), float(out[1])


def decide(
    robot: str,
    position: tuple[float, float],
    path: FloatArray | None,
    passages: list[Passage],
    table: TrafficTable,
    params: TrafficParams,
) -> Decision:
    """The robot's claims and wait at one tick, from its position (m), its path (None: no
    plan) and the table as of this tick."""
    claims: list[tuple[int, Op]] = []
    held = table.held_by(robot)
    ahead = (
        None if path is None or len(path) == 0 else
        next_passage(position, path, passages, params.lookahead)
    )  # fmt: skip
    if held is not None:
        holding = next(p for p in passages if p.id == held)
        if not holding.contains(position) and (ahead is None or ahead[0].id != held):
            claims.append((held, "release"))
            held = None
    if ahead is None or ahead[0].id == held:
        return Decision(tuple(claims), None)
    passage = ahead[0]
    if not table.asked(robot, passage.id):
        claims.append((passage.id, "acquire"))
    assert path is not None
    return Decision(tuple(claims), waiting_point(position, path, passage, params.wait_back))


@dataclass
class RobotTraffic:
    """One robot's side of the traffic: its copy of the table, fed with the fleet's claims
    as its clock hands them out, and its decision at each tick."""

    robot: str
    passages: list[Passage]
    params: TrafficParams
    table: TrafficTable = field(default_factory=TrafficTable)

    def take(self, claims: list[dict[str, object]]) -> None:
        """The fleet's claims that became visible (``{robot, seq, passage, op}``), applied
        tick by tick: every robot's table goes through the same batches."""
        batches: dict[int, list[Claim]] = {}
        for raw in claims:
            seq, robot, passage, op = (raw.get(k) for k in ("seq", "robot", "passage", "op"))
            if (
                isinstance(seq, int)
                and isinstance(robot, str)
                and isinstance(passage, int)
                and (op == "acquire" or op == "release" or op == "leave")
            ):
                batches.setdefault(seq, []).append(Claim(seq, robot, passage, op))
        for seq in sorted(batches):
            self.table.apply(batches[seq])

    def step(self, position: tuple[float, float], path: FloatArray | None) -> Decision:
        """What to claim and where to wait (see ``decide``)."""
        return decide(self.robot, position, path, self.passages, self.table, self.params)
