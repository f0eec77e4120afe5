"""The hospital mission's state machine, exactly the seed's (pure: no Zenoh, no clock).

States IDLE, INITIALIZING, TASK_MANAGER, PLANNING, EXECUTING, POSITIONING, RECOVERING,
FINISHED; transitions I to X as the seed numbers them:

- I    IDLE -> INITIALIZING: the mission starts.
- II   INITIALIZING -> TASK_MANAGER: the localizer tracks.
- III  TASK_MANAGER -> PLANNING: the next cabinet of the queue becomes the goal.
- IV   PLANNING -> EXECUTING: the planner's path for this goal arrived.
- V    EXECUTING -> PLANNING: the planner reports no viable path any more.
- VI   EXECUTING -> RECOVERING: an emergency stop, or no progress for ``no_progress_s``.
- VII  RECOVERING -> PLANNING: after a fine replan (the first attempts) or, past
  ``recovery_attempts``, after following the repulsive field for ``repel_s`` (and a fine
  replan). ``recovery_plan: coarse_then_fine`` makes these recovery replans the seed's, "the
  same approach of first looking for a coarse path and only then a fine path" (the planner
  still plans fine at once when the robot is within its ``fine_near`` of an obstacle, as it
  usually is after an emergency stop); the default asks for the fine grid at once.
- VIII EXECUTING -> POSITIONING: within ``positioning_radius`` of the cabinet's target.
- IX   POSITIONING -> TASK_MANAGER: within ``position_tolerance`` of the centre of the square in
  front of the cabinet (and inside it by ``square_margin``), facing it within ``yaw_tolerance``:
  announce, take the snapshot.
- X    TASK_MANAGER -> FINISHED: the queue is empty.

While the localizer does not track (not sure yet, or lost), nothing moves on: the controller
stands still, and after ``turn_after_s`` the machine asks it to turn on the spot, ``turn_s`` at a
time, so that the localizer's search sees all around. Once it tracks again after such a wait,
the clocks of the state move on by the wait, and a goal that was under way is sent again under
a new id (``relocalized``): the path was planned from a pose that may have been wrong.

A cabinet whose plans keep failing is skipped with its reason, and the mission goes on: an
attempt is an empty path (at most one per ``retry_s``, so that a person in a doorway can walk
on) or no path within ``plan_timeout_s``; ``max_plan_attempts`` of them skip the cabinet. The
``reset_map_at``-th failure also resets the map to its prior (the seed's last resort): a person
who walked through a doorway out of sight leaves a trail in the grid that nothing clears. From
then on each failure also follows the repulsive field for ``repel_s``: a person in the way
stands still while the robot is near (contract), and waits for the robot to step back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

from pydantic import Field

from common.config import StrictModel
from common.geometry import XYA, wrap_angle
from common.world import Cabinet

State = Literal[
    "IDLE",
    "INITIALIZING",
    "TASK_MANAGER",
    "PLANNING",
    "EXECUTING",
    "POSITIONING",
    "RECOVERING",
    "FINISHED",
]


class HospitalParams(StrictModel):
    """Thresholds of the mission (metres, radians, seconds of simulated time)."""

    positioning_radius: float = Field(0.4, gt=0)
    yaw_tolerance: float = Field(0.07, gt=0)  # the contract allows 0.2
    position_tolerance: float = Field(0.06, gt=0)  # from the centre of the square
    square_margin: float = Field(0.05, ge=0)  # and this far inside the square
    plan_timeout_s: float = Field(3.0, gt=0)  # no path this long: another attempt
    retry_s: float = Field(2.0, gt=0)  # empty paths count one attempt per this long
    max_plan_attempts: int = Field(4, ge=1)
    reset_map_at: int = Field(2, ge=1)  # this failed attempt also resets the map to the prior
    no_progress_s: float = Field(6.0, gt=0)
    progress_m: float = Field(0.15, gt=0)
    recovery_attempts: int = Field(2, ge=0)  # fine replans before the repulsive field
    # what a recovery's replans ask for: "fine", the fine grid at once; "coarse_then_fine", the
    # seed's, coarse first and fine when that fails (PLANNING's retries stay fine either way)
    recovery_plan: Literal["fine", "coarse_then_fine"] = "fine"
    repel_s: float = Field(1.5, gt=0)
    positioning_timeout_s: float = Field(20.0, gt=0)
    turn_after_s: float = Field(1.0, ge=0)  # not tracking this long: turn on the spot
    turn_s: float = Field(2.0, gt=0, le=10)  # one turn request's length


@dataclass
class Actions:
    """What the service must do after one update."""

    goal: tuple[int, Cabinet] | None = None  # a new goal: its id and cabinet
    speak: str | None = None
    reached: int | None = None  # a cabinet reached: announce, snapshot, event
    visit: int = 0  # which visit of the run that is (0, 1, ...): the announcement's number
    replan_fine: bool = False  # replan on the fine grid at once
    replan_coarse: bool = False  # replan coarse first, fine when that fails
    reset_map: bool = False  # forget what was mapped (a person's trail out of sight, say)
    repel_s: float = 0.0  # follow the repulsive field this long
    turn_s: float = 0.0  # turn on the spot this long (the localizer searching)
    skipped: tuple[int, str] | None = None


@dataclass
class PathNews:
    """The newest path from the planner: its goal id, whether it has points, and how many paths
    have arrived so far (tells a new path from the same one seen again)."""

    goal_id: int
    empty: bool
    count: int


@dataclass
class HospitalFSM:
    cabinets: dict[int, Cabinet]
    queue: list[int]
    params: HospitalParams = field(default_factory=HospitalParams)
    state: State = "IDLE"
    current: int | None = None
    goal_id: int = 0
    transitions: list[tuple[float, str, str, str]] = field(default_factory=list)
    visited: list[tuple[int, float]] = field(default_factory=list)
    skipped: list[tuple[int, str]] = field(default_factory=list)
    plan_attempts: int = 0
    recoveries: int = 0
    since: float = 0.0  # when the current state was entered
    anchor: tuple[float, float, float] | None = None  # (x, y, t) of the last progress
    repel_until: float = -math.inf
    seen_paths: int = 0
    untracked_since: float | None = None  # when the localizer stopped tracking
    turn_until: float = -math.inf
    # reached, but its announcement not known to be out: a restart visits it again (and says
    # it with the same visit number, so that a repeat is recognised as one)
    announcing: int | None = None

    def _go(self, stamp: float, to: State, label: str) -> None:
        self.transitions.append((stamp, self.state, to, label))
        self.state, self.since = to, stamp

    def shift(self, seconds: float) -> None:
        """Move the clocks of the current state on by ``seconds`` (a fault it waited out), so
        that the wait counts neither as time to plan nor as time without progress."""
        self.since += seconds
        self.repel_until += seconds
        if self.anchor is not None:
            self.anchor = (self.anchor[0], self.anchor[1], self.anchor[2] + seconds)

    def progress(self) -> dict[str, Any]:
        """What a restarted supervisor needs to go on: the queue (the current cabinet first),
        what was visited and skipped, and the last goal id (new goals must be newer). A cabinet
        being announced counts as not visited yet: it comes first in the queue."""
        current = [] if self.current is None else [self.current]
        visited = list(self.visited)
        redo = []
        if self.announcing is not None and visited and visited[-1][0] == self.announcing:
            redo = [visited.pop()[0]]
        return {
            "queue": redo + current + list(self.queue),
            "visited": [list(v) for v in visited],
            "skipped": [list(v) for v in self.skipped],
            "goal_id": self.goal_id,
        }

    @classmethod
    def resumed(
        cls, cabinets: dict[int, Cabinet], progress: dict[str, Any], params: HospitalParams
    ) -> HospitalFSM:
        """A machine that goes on from ``progress`` (as ``progress()`` wrote it)."""
        return cls(
            cabinets,
            [int(c) for c in progress["queue"]],
            params,
            goal_id=int(progress["goal_id"]),
            visited=[(int(c), float(t)) for c, t in progress["visited"]],
            skipped=[(int(c), str(r)) for c, r in progress["skipped"]],
        )

    def replace_queue(self, queue: list[int]) -> None:
        """A new task list while running (ids already checked): the current goal finishes."""
        self.queue = list(queue)
        if self.state == "FINISHED":
            self.state = "TASK_MANAGER"

    def at_target(self, pose: XYA) -> bool:
        """Inside the square in front of the current cabinet (with a margin), facing it."""
        assert self.current is not None
        cabinet = self.cabinets[self.current]
        tx, ty, ta = cabinet.target
        n = cabinet.front_normal
        dx, dy = pose[0] - tx, pose[1] - ty
        half = cabinet.front_length / 2 - self.params.square_margin
        inside = abs(dx * n[0] + dy * n[1]) <= half and abs(-dx * n[1] + dy * n[0]) <= half
        centred = math.hypot(dx, dy) <= self.params.position_tolerance
        return inside and centred and abs(wrap_angle(pose[2] - ta)) <= self.params.yaw_tolerance

    def update(
        self,
        stamp: float,
        pose: XYA | None,
        tracking: bool,
        path: PathNews | None,
        emergency_stop: bool,
    ) -> Actions:
        """One step: the time, the pose (if any) and whether the localizer tracks, the newest
        path for the current goal, whether the controller stopped for an obstacle."""
        act = Actions()
        self._follow_tracking(stamp, tracking, act)
        if pose is None or not tracking or self.state in ("FINISHED", "INITIALIZING"):
            return act
        assert self.current is not None
        new, usable = self._path_news(path)
        if self.state == "PLANNING":
            self._planning(stamp, pose, new, usable, act)
        elif self.state == "EXECUTING":
            self._executing(stamp, pose, new, usable, emergency_stop, act)
        elif self.state == "RECOVERING":
            self._recovering(stamp, act)
        elif self.state == "POSITIONING":
            self._positioning(stamp, pose, act)
        return act

    def _follow_tracking(self, stamp: float, tracking: bool, act: Actions) -> None:
        """Transitions I to III (and X, FINISHED, when no task is left) and the localizer's ups
        and downs, before the pose is used: start, search while not tracking, shift the clocks
        once tracking again, and take the next task when there is none."""
        if self.state == "IDLE":
            self._go(stamp, "INITIALIZING", "I")
        if not tracking and self.state != "FINISHED":
            self._search_turn(stamp, act)
        elif tracking and self.untracked_since is not None:
            self._regained(stamp, act)
        if self.state == "INITIALIZING" and tracking:
            self._go(stamp, "TASK_MANAGER", "II")
        if self.state == "TASK_MANAGER":
            self._next_task(stamp, act)

    def _path_news(self, path: PathNews | None) -> tuple[bool, bool]:
        """Whether ``path`` is a new path for the current goal (not the one seen last time), and
        whether it is for the current goal and has points; remembers it as seen."""
        ours = path is not None and path.goal_id == self.goal_id
        new = ours and path is not None and path.count != self.seen_paths
        if path is not None:
            self.seen_paths = path.count
        usable = ours and path is not None and not path.empty
        return new, usable

    def _distance(self, pose: XYA) -> float:
        """How far (m) ``pose`` is from the current cabinet's target."""
        assert self.current is not None
        target = self.cabinets[self.current].target
        return math.hypot(pose[0] - target[0], pose[1] - target[1])

    def _planning(self, stamp: float, pose: XYA, new: bool, usable: bool, act: Actions) -> None:
        """PLANNING: IV on a usable path; an empty one (once per ``retry_s``) or none within
        ``plan_timeout_s`` is a failed attempt (``_plan_failed``)."""
        if usable:
            self._go(stamp, "EXECUTING", "IV")
            self.anchor = (pose[0], pose[1], stamp)
        elif (new and stamp - self.since >= self.params.retry_s) or (
            stamp - self.since > self.params.plan_timeout_s
        ):
            self._plan_failed(stamp, new, act)

    def _plan_failed(self, stamp: float, new: bool, act: Actions) -> None:
        """One more failed attempt to plan: skip the cabinet after ``max_plan_attempts``, else
        replan fine (resetting the map at ``reset_map_at``, stepping away from then on)."""
        self.plan_attempts += 1
        if self.plan_attempts >= self.params.max_plan_attempts:
            reason = "no path" if new else "no path in time"
            self._skip(stamp, act, f"{reason} after {self.plan_attempts} attempts")
        else:
            self.since = stamp
            act.replan_fine = True
            act.reset_map = self.plan_attempts == self.params.reset_map_at
            if self.plan_attempts >= self.params.reset_map_at:
                # a person waits while the robot stands near: step away from it
                act.repel_s = self.params.repel_s

    def _executing(
        self,
        stamp: float,
        pose: XYA,
        new: bool,
        usable: bool,
        emergency_stop: bool,
        act: Actions,
    ) -> None:
        """EXECUTING: VIII near the target, V when the planner finds no path any more, VI on
        an emergency stop or no progress (``_recover``)."""
        if self._distance(pose) <= self.params.positioning_radius:
            self._go(stamp, "POSITIONING", "VIII")
        elif new and not usable:
            self._go(stamp, "PLANNING", "V")
        elif emergency_stop or self._stalled(stamp, pose):
            self._recover(stamp, act)

    def _recover(self, stamp: float, act: Actions) -> None:
        """VI: a fine replan for the first ``recovery_attempts``, then the repulsive field for
        ``repel_s``."""
        self._go(stamp, "RECOVERING", "VI")
        self.recoveries += 1
        if self.recoveries > self.params.recovery_attempts:
            self.repel_until = stamp + self.params.repel_s
            act.repel_s = self.params.repel_s
        else:
            self._recovery_replan(act)

    def _recovering(self, stamp: float, act: Actions) -> None:
        """RECOVERING: VII once the repulsive field's time is over (and after it, a replan)."""
        if stamp >= self.repel_until:
            self._go(stamp, "PLANNING", "VII")
            if self.recoveries > self.params.recovery_attempts:
                self.recoveries = 0
                self._recovery_replan(act)

    def _positioning(self, stamp: float, pose: XYA, act: Actions) -> None:
        """POSITIONING: IX at the target (announce, next task); V when pushed away; a skip
        after ``positioning_timeout_s``."""
        assert self.current is not None
        if self.at_target(pose):
            act.visit = len(self.visited)
            self.visited.append((self.current, stamp))
            act.reached = self.current
            act.speak = f"I arrived at cabinet {self.current}"
            self._go(stamp, "TASK_MANAGER", "IX")
            self._next_task(stamp, act)
        elif self._distance(pose) > 2 * self.params.positioning_radius:
            self._go(stamp, "PLANNING", "V")  # pushed away (a person): plan again
        elif stamp - self.since > self.params.positioning_timeout_s:
            self._skip(stamp, act, "could not position in time")

    def _recovery_replan(self, act: Actions) -> None:
        """A recovery's replan: fine at once, or coarse first (``recovery_plan``)."""
        if self.params.recovery_plan == "coarse_then_fine":
            act.replan_coarse = True
        else:
            act.replan_fine = True

    def _search_turn(self, stamp: float, act: Actions) -> None:
        """Not tracking: after ``turn_after_s``, keep the robot turning on the spot."""
        if self.untracked_since is None:
            self.untracked_since = stamp
        if stamp - self.untracked_since >= self.params.turn_after_s and stamp >= self.turn_until:
            act.turn_s = self.params.turn_s
            self.turn_until = stamp + self.params.turn_s

    def _regained(self, stamp: float, act: Actions) -> None:
        """Tracking again: the wait does not count, and a goal under way is sent again."""
        assert self.untracked_since is not None
        waited, self.untracked_since = stamp - self.untracked_since, None
        self.turn_until = -math.inf
        if self.state in ("IDLE", "INITIALIZING", "FINISHED", "TASK_MANAGER"):
            return
        self.shift(waited)
        if waited >= self.params.turn_after_s and self.current is not None:
            self.goal_id += 1
            self.anchor = None
            act.goal = (self.goal_id, self.cabinets[self.current])
            self._go(stamp, "PLANNING", "relocalized")

    def _stalled(self, stamp: float, pose: XYA) -> bool:
        if self.anchor is None:
            self.anchor = (pose[0], pose[1], stamp)
        if math.hypot(pose[0] - self.anchor[0], pose[1] - self.anchor[1]) >= self.params.progress_m:
            self.anchor = (pose[0], pose[1], stamp)
            return False
        return stamp - self.anchor[2] > self.params.no_progress_s

    def _skip(self, stamp: float, act: Actions, reason: str) -> None:
        assert self.current is not None
        self.skipped.append((self.current, reason))
        act.skipped = (self.current, reason)
        self._go(stamp, "TASK_MANAGER", "skip")
        self._next_task(stamp, act)

    def _next_task(self, stamp: float, act: Actions) -> None:
        if not self.queue:
            self.current = None
            self._go(stamp, "FINISHED", "X")
            return
        self.current = self.queue.pop(0)
        self.goal_id += 1
        self.plan_attempts = self.recoveries = 0
        self.anchor = None
        act.goal = (self.goal_id, self.cabinets[self.current])
        self._go(stamp, "PLANNING", "III")
