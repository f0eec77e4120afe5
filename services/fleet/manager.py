"""The fleet manager's bookkeeping (pure: no Zenoh): each robot's cabinets, what is done, who
is gone, and where a gone robot's cabinets go.

A robot's route is the cabinets given to it, in order; its queue is what it has still to
visit. When a robot's stack is gone for good, the cabinets left in its queue are put into the
other robots' queues by the same greedy insertion as at the start, each robot going on from
the cabinet it is driving to (its supervisor finishes that one before it takes a new queue).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from services.fleet.allocation import DEFAULT_TIMING, Costs, Timing, allocate


@dataclass
class Fleet:
    """Each robot's route and visits (cabinet ids), and the robots that are gone."""

    routes: dict[str, list[int]]
    done: dict[str, list[int]] = field(default_factory=dict)
    retired: list[str] = field(default_factory=list)

    def queue(self, robot: str) -> list[int]:
        """What ``robot`` has still to visit, in order."""
        left = list(self.done.get(robot, []))
        out = []
        for cabinet in self.routes[robot]:
            if cabinet in left:
                left.remove(cabinet)
            else:
                out.append(cabinet)
        return out

    def visited(self, robot: str, cabinet: int) -> None:
        self.done.setdefault(robot, []).append(cabinet)

    def progress(self) -> dict[str, Any]:
        """The state as JSON-ready data (what is persisted and answered)."""
        pending = {r: self.queue(r) for r in self.routes if r not in self.retired}
        return {
            "routes": self.routes,
            "done": self.done,
            "retired": self.retired,
            "pending": pending,
        }

    @classmethod
    def resumed(cls, saved: dict[str, Any]) -> Fleet:
        return cls(
            {str(r): [int(c) for c in cs] for r, cs in saved["routes"].items()},
            {str(r): [int(c) for c in cs] for r, cs in saved.get("done", {}).items()},
            [str(r) for r in saved.get("retired", [])],
        )


def reassign(
    fleet: Fleet,
    gone: str,
    cabinets: list[int],
    start: Costs,
    between: Costs,
    timing: Timing = DEFAULT_TIMING,
) -> dict[str, list[int]]:
    """Retire ``gone`` and insert its queue into the others'; the new queue of each robot
    whose queue changed, after the cabinet it is driving to (which it keeps).

    ``cabinets`` are the mission's cabinet ids (the matrices' index); ``start[i, c]`` is the
    cost from the i-th robot still at work (in ``fleet.routes`` order, ``gone`` left out) to
    cabinet c, from where it goes on: the cabinet it drives to, or where it is if none."""
    if gone in fleet.retired:
        return {}
    orphans = fleet.queue(gone)
    fleet.retired.append(gone)
    robots = [r for r in fleet.routes if r not in fleet.retired]
    if not orphans or not robots:
        return {}
    index = {c: i for i, c in enumerate(cabinets)}
    current = {r: fleet.queue(r)[:1] for r in robots}
    committed = tuple(tuple(index[c] for c in fleet.queue(r)[1:]) for r in robots)
    allocation = allocate([index[c] for c in orphans], start, between, timing, committed)
    changed: dict[str, list[int]] = {}
    for robot, route, before in zip(robots, allocation.routes, committed, strict=True):
        if route != before:
            tail = [cabinets[i] for i in route]
            fleet.routes[robot] = fleet.done.get(robot, []) + current[robot] + tail
            changed[robot] = tail
    lost = [cabinets[i] for i in allocation.unassigned]
    fleet.routes[gone] = [c for c in fleet.routes[gone] if c not in orphans or c in lost]
    return changed


def from_points(
    robots: list[str], fleet: Fleet, here: dict[str, tuple[float, float]],
    targets: dict[int, tuple[float, float]],
) -> list[tuple[float, float]]:  # fmt: skip
    """Where each robot of ``robots`` goes on from: its current cabinet's target, or where it
    is (``here``) when its queue is empty."""
    out = []
    for robot in robots:
        queue = fleet.queue(robot)
        out.append(targets[queue[0]] if queue else here[robot])
    return out
