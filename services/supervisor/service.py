"""The supervisor's Zenoh shell: runs the mission's state machine and publishes its goals.

``--mission escape``: the escape room, on odometry. ``--mission hospital``: the cabinets of
``--cabinets`` (or of a put on ``<ns>/supervisor/tasks``) in order, on the localizer's pose.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path as FilePath
from typing import Any

import msgpack
import zenoh

from common.config import StrictModel
from common.features import FeatureParams
from common.messages import Event, Goal, Odometry, Path, PoseEstimate, Scan, Speak, pack
from common.roster import MISSIONS
from common.service import ScanService, Service, encoding_for
from common.session import SessionOptions
from common.store import ProgressStore
from common.traffic import RobotTraffic, TrafficParams, door_passages
from common.world import World
from services.supervisor.escape import (
    Beams,
    EscapeFSM,
    EscapeParams,
    ExitParams,
    Target,
    decide,
)
from services.supervisor.faults import FaultClock
from services.supervisor.hospital import Actions, HospitalFSM, HospitalParams, PathNews
from services.supervisor.snapshots import SnapshotFolder
from worlds import add_robot_world_arguments, robot_world

GOAL_CHANGE_M = 0.01
FSM_DEBUG_EVERY = 10  # scans between repeats of an unchanged hospital state
WAIT_GOAL_IDS = 1_000_000  # a traffic wait's waypoint goals count up from here (the FSM's: 1...)
GOAL_CHANGE_RAD = 0.1
# the services the hospital supervisor watches: the rest of its mission
NEEDED = frozenset(MISSIONS["hospital"]) - {"supervisor"}


class SupervisorConfig(StrictModel):
    features: FeatureParams = FeatureParams()
    exits: ExitParams = ExitParams()
    escape: EscapeParams = EscapeParams()
    hospital: HospitalParams = HospitalParams()
    traffic: TrafficParams = TrafficParams()  # a fleet's robot: doorways one at a time


def parse_tasks(payload: bytes, world: World) -> list[int]:
    """A put on ``<ns>/supervisor/tasks``: a msgpack list of cabinet ids of ``world``, or a
    ValueError that says what is wrong."""
    try:
        ids = msgpack.unpackb(payload)
    except Exception as exc:  # msgpack raises several unrelated exception types
        raise ValueError(f"tasks: not msgpack ({exc})") from None
    if not isinstance(ids, list) or not all(type(i) is int for i in ids):
        raise ValueError("tasks must be a list of cabinet ids")
    return world.check_cabinets(ids)


class SupervisorService(ScanService[SupervisorConfig]):
    """The mission's state machine; ``--mission`` picks which (``from_args`` builds it)."""

    name = "supervisor"
    description = "PICO supervisor: the mission's state machine (escape room or hospital)."
    Config = SupervisorConfig
    mission = "none"

    def __init__(self, options: SessionOptions, config: SupervisorConfig | None = None) -> None:
        super().__init__(options, config)
        self.put_goal = self.publisher(self.keys.goal)
        self.goal: Goal | None = None

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--mission", choices=["escape", "hospital"], default="hospital", help="which mission"
        )
        add_robot_world_arguments(parser, "hospital: the map with the cabinets")
        parser.add_argument(
            "--cabinets", type=int, nargs="*", default=[], help="hospital: cabinet ids in order"
        )
        parser.add_argument(
            "--snapshots", type=FilePath, help="hospital: save a PNG at each cabinet here"
        )
        parser.add_argument(
            "--progress",
            type=FilePath,
            help="hospital: keep the queue and progress in this JSON file, and go on from it",
        )

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: SupervisorConfig
    ) -> Service[SupervisorConfig]:
        if args.mission == "escape":
            return EscapeSupervisor(options, config)
        world = robot_world(args)
        return HospitalSupervisor(
            options,
            config,
            world=world,
            cabinets=world.check_cabinets(args.cabinets),
            snapshots=args.snapshots,
            progress=args.progress,
            robot=args.robot,
        )

    def transition_event(self, stamp: float, before: str, after: str, label: str = "") -> None:
        self.logger.info("t=%.2f s: %s -> %s %s", stamp, before, after, label)
        kind = "reached" if after == "REACHED" else "state"
        data = {"state": after, "transition": label}
        self.publish_event(kind, f"{before} -> {after}", stamp, data)

    def publish_goal(self, goal: Goal) -> None:
        self.goal = goal
        self.put_goal(goal)


class EscapeSupervisor(SupervisorService):
    """The escape room: find the exit with the laser, drive out (goals in the odometry frame)."""

    mission = "escape"

    def __init__(self, options: SessionOptions, config: SupervisorConfig | None = None) -> None:
        super().__init__(options, config)
        self.fsm = EscapeFSM(params=self.config.escape)
        self.goal_id = 0

    def tock_state(self) -> str | None:
        return self.fsm.state

    def _changed(self, target: Target) -> bool:
        if self.goal is None:
            return True
        moved = math.hypot(target.x - self.goal.x, target.y - self.goal.y)
        was, look = self.goal.look, target.look
        looks = (was is None) != (look is None) or (
            was is not None and look is not None and _apart(look, was) > GOAL_CHANGE_RAD
        )
        return moved > GOAL_CHANGE_M or _apart(target.a, self.goal.a) > GOAL_CHANGE_RAD or looks

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        if odom is None:
            return
        pose = (odom.x, odom.y, odom.a)
        whole = Beams.of(
            scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
        )
        before, changes = self.fsm.state, len(self.fsm.changes)
        target = decide(self.fsm, scan.stamp, pose, whole, self.config.features, self.config.exits)
        for stamp, reason in self.fsm.changes[changes:]:
            self.logger.info("t=%.2f s: %s", stamp, reason)
            self.publish_event("exit_dropped", reason, stamp, {"reason": reason})
        if self.fsm.state != before:
            self.transition_event(scan.stamp, before, self.fsm.state)
        if self._changed(target):
            self.goal_id += 1
            self.publish_goal(
                Goal(
                    stamp=scan.stamp,
                    id=self.goal_id,
                    x=target.x,
                    y=target.y,
                    a=target.a,
                    kind="waypoint",
                    cabinet=None,
                    seq=self.tick,
                    look=target.look,
                )
            )
        self.publish_debug("fsm", {"stamp": scan.stamp, "seq": scan.seq, "state": self.fsm.state})

    def state(self) -> dict[str, Any]:
        mouth = self.fsm.mouth
        return {
            **super().state(),
            "mission": self.mission,
            "state": self.fsm.state,
            "transitions": [[t, a, b] for t, a, b in self.fsm.transitions],
            "goal_id": self.goal_id,
            "mouth": None
            if mouth is None
            else {"near": mouth.near.tolist(), "far": mouth.far.tolist()},
        }


class HospitalSupervisor(SupervisorService):
    """The hospital: visit the cabinets of the queue in order, on the localizer's pose."""

    mission = "hospital"
    odometry = "none"  # the FSM works on the localizer's pose

    def __init__(
        self,
        options: SessionOptions,
        config: SupervisorConfig | None = None,
        *,
        world: World,
        cabinets: list[int],
        snapshots: FilePath | None = None,
        progress: FilePath | None = None,
        robot: str | None = None,
    ) -> None:
        super().__init__(options, config)
        self.world = world
        # a fleet's robot takes doorways one at a time (in lockstep: the claims ride the clock)
        self.traffic = (
            None
            if robot is None
            else RobotTraffic(
                robot, door_passages(world.doors, self.config.traffic), self.config.traffic
            )
        )
        self.takes_claims = self.traffic is not None
        self.fsm_goal: Goal | None = None  # the state machine's goal (a wait's is not)
        self.cabinet_path: Path | None = None  # the newest plan for it
        self.waiting_since: float | None = None  # s: since when the robot waits for a doorway
        self.wait_goals = 0
        by_id = {c.id: c for c in world.cabinets}
        self.store = ProgressStore(progress)
        saved = self.store.load()
        if saved is not None:
            self.fsm = HospitalFSM.resumed(by_id, saved, self.config.hospital)
            self.logger.info("going on from %s: queue %s", progress, self.fsm.queue)
        else:
            self.fsm = HospitalFSM(by_id, list(cabinets), self.config.hospital)
        self.store.save(self.fsm.progress())
        self.clock = FaultClock(NEEDED)
        self._declared.append(
            self.session.liveliness().declare_subscriber(
                self.keys.all_alive, self._on_token, history=True
            )
        )
        self.snapshots = None if snapshots is None else SnapshotFolder(snapshots)
        self.poses = self.reader(self.keys.pose, PoseEstimate)
        self.paths = self.reader(self.keys.path, Path)
        self.stops = self.reader(self.keys.event("emergency_stop"), Event)
        self.seen_stops = 0
        self.tasks = self.requests(self.keys.supervisor_tasks)
        self._declared.append(
            self.session.declare_subscriber(self.keys.supervisor_tasks, self._on_tasks)
        )
        self.new_tasks: list[int] | None = None
        self.put_speak = self.publisher(self.keys.speak)

    def tock_state(self) -> str | None:
        return self.fsm.state

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        self.clock.token(name, sample.kind == zenoh.SampleKind.PUT)  # (read in the loop)

    def _services_gone(self, stamp: float) -> bool:
        """Whether a service the mission needs has lost its token (``FaultClock``): then the
        mission waits (the controller stops the robot without a fresh pose or path). When it
        is back, the wait is taken off the state's clocks, the goal goes out again and a new
        plan is asked for."""
        step = self.clock.step(stamp)
        if step.returned:
            self.logger.info("t=%.2f s: %s came back", stamp, ", ".join(step.returned))
        if step.began:
            text = f"{', '.join(step.missing)} gone: waiting"
            self.logger.warning("t=%.2f s: %s", stamp, text)
            self._event(stamp, "fault", text, -1 if self.fsm.current is None else self.fsm.current)
        if step.waited_s is not None:
            self.fsm.shift(step.waited_s)
            self.logger.info("t=%.2f s: every service is back", stamp)
        if step.resend:
            self._resend_goal()
        return step.waiting

    def _resend_goal(self) -> None:
        """The goal again (a restarted planner or controller has not seen it), and a new plan:
        a robot waiting for a doorway its waiting point's (the next tick's traffic sends it)."""
        if self.waiting_since is not None:
            self.waiting_since = None  # (the wait's goal goes out again at the next tick)
            self.request("planner", {"cmd": "replan"})
            return
        if self.goal is not None:
            self.publish_goal(self.goal.model_copy(update={"seq": self.tick}))
            self.request("planner", {"cmd": "replan"})

    def _on_tasks(self, sample: zenoh.Sample) -> None:
        """A put of a list of cabinet ids replaces the queue (checked here, applied in the loop)."""
        try:
            self.new_tasks = parse_tasks(sample.payload.to_bytes(), self.world)
        except ValueError as exc:
            self.reject(self.keys.supervisor_tasks, str(exc))

    def between_scans(self) -> None:
        if self.new_tasks is not None:
            self.fsm.replace_queue(self.new_tasks)
            self.logger.info("new task queue: %s", self.new_tasks)
            self.new_tasks = None
        while (query := self.tasks.try_recv()) is not None:
            query.reply(
                self.keys.supervisor_tasks,
                pack({"queue": self._queue()}),
                encoding=encoding_for(None),
            )

    def _queue(self) -> list[int]:
        current = [] if self.fsm.current is None else [self.fsm.current]
        return current + list(self.fsm.queue)

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        if self.traffic is not None:  # every claim, in every tick, whatever comes after
            self.traffic.take(self.clock_claims)
            self.clock_claims = []
        if self._services_gone(scan.stamp):
            if scan.seq % FSM_DEBUG_EVERY == 0:
                self._publish_fsm(scan)
            return
        if self._traffic_wait(scan):
            return
        pose, tracking, news, stopped = self._fsm_inputs(scan)
        before = len(self.fsm.transitions)
        act = self.fsm.update(scan.stamp, pose, tracking, news, stopped)
        for stamp, a, b, label in self.fsm.transitions[before:]:
            self.transition_event(stamp, a, b, label)
        self._send_goal(scan, act)
        self._send_requests(scan, act)
        self._report_cabinet(scan, act)
        self.store.save(self.fsm.progress())
        if len(self.fsm.transitions) != before or scan.seq % FSM_DEBUG_EVERY == 0:
            self._publish_fsm(scan)

    def _traffic_wait(self, scan: Scan) -> bool:
        """A fleet's robot: take the claims its clock brought, claim what its plan needs,
        and whether it waits for a doorway now (then its goal is the waiting point, and the
        wait is taken off the state machine's clocks; the FSM's goal goes out again after)."""
        if self.traffic is None or self.lockstep is None:  # (at real time no claim goes out)
            return False
        path = self.paths.get()
        if path is not None and self.fsm_goal is not None and path.goal_id == self.fsm_goal.id:
            self.cabinet_path = path
        estimate = self.poses.get()
        if estimate is None or self.fsm_goal is None or self.cabinet_path is None:
            return False
        decision = self.traffic.step((estimate.x, estimate.y), self.cabinet_path.points)
        for passage, op in decision.claims:
            self.claim(passage, op)
        if decision.wait_at is None:
            if self.waiting_since is not None:
                self.fsm.shift(scan.stamp - self.waiting_since)
                self.waiting_since = None
                self.publish_goal(self.fsm_goal.model_copy(update={"seq": self.tick}))
                self.request("planner", {"cmd": "replan"})
            return False
        if self.waiting_since is None:
            self.waiting_since = scan.stamp
            self.wait_goals += 1
            x, y = decision.wait_at
            wait = Goal(stamp=scan.stamp, id=WAIT_GOAL_IDS + self.wait_goals, x=x, y=y,
                        a=estimate.a, kind="waypoint", cabinet=None, seq=self.tick)  # fmt: skip
            self.put_goal(wait)
            text = f"waiting at ({x:.2f}, {y:.2f}) for a doorway"
            self._event(scan.stamp, "traffic", text, self.fsm_goal.cabinet or -1)
        return True

    def _fsm_inputs(
        self, scan: Scan
    ) -> tuple[tuple[float, float, float] | None, bool, PathNews | None, bool]:
        """What the state machine needs at this scan: the localizer's pose (if any), whether it
        tracks (and is no older than ``plan_timeout_s``), the newest path's news, and whether
        the controller stopped for an obstacle since the last scan."""
        estimate = self.poses.get()
        tracking = (
            estimate is not None
            and estimate.status == "tracking"
            and scan.stamp - estimate.stamp <= self.config.hospital.plan_timeout_s
        )
        pose = None if estimate is None else (estimate.x, estimate.y, estimate.a)
        path = self.paths.get()
        news = (
            None
            if path is None
            else PathNews(path.goal_id, len(path.points) == 0, self.paths.count)
        )
        stops, self.seen_stops = self.stops.count - self.seen_stops, self.stops.count
        return pose, tracking, news, stops > 0

    def _send_goal(self, scan: Scan, act: Actions) -> None:
        """Publish the new goal of ``act``, if any: its cabinet's target."""
        if act.goal is not None:
            goal_id, goal_cabinet = act.goal
            tx, ty, ta = goal_cabinet.target
            self.cabinet_path = None  # the plan for the former goal no longer counts
            self.fsm_goal = Goal(
                stamp=scan.stamp,
                id=goal_id,
                x=tx,
                y=ty,
                a=ta,
                kind="cabinet",
                cabinet=goal_cabinet.id,
                seq=self.tick,
            )
            self.publish_goal(self.fsm_goal)

    def _send_requests(self, scan: Scan, act: Actions) -> None:
        """Ask the other services for what ``act`` wants: a map reset (mapper), a replan
        (planner), stepping away or turning on the spot (controller, seconds)."""
        if act.reset_map:
            self.logger.info("t=%.2f s: no path: the map goes back to its prior", scan.stamp)
            self.request("mapper", {"cmd": "reset"})
        if act.replan_fine:
            self.request("planner", {"cmd": "replan", "fine": True})
        if act.replan_coarse:
            self.request("planner", {"cmd": "replan", "fine": False})
        if act.repel_s:
            self.request("controller", {"cmd": "repel", "seconds": act.repel_s})
        if act.turn_s:
            self.request("controller", {"cmd": "turn", "seconds": act.turn_s})

    def _report_cabinet(self, scan: Scan, act: Actions) -> None:
        """Tell of a skipped cabinet, and announce a reached one (progress saved before)."""
        if act.skipped is not None:
            cabinet, reason = act.skipped
            self.logger.warning("cabinet %d skipped: %s", cabinet, reason)
            self._event(scan.stamp, "skipped", f"cabinet {cabinet} skipped: {reason}", cabinet)
        if act.reached is not None:
            # committed before it is said: if this process dies in between, the next one
            # visits the cabinet again and says it with the same visit number
            self.fsm.announcing = act.reached
            self.store.save(self.fsm.progress())
            self._arrived(scan, act.reached, act.speak or "", act.visit)
            self.fsm.announcing = None

    def _publish_fsm(self, scan: Scan) -> None:
        # the state holds between these: readers keep the last one (the run's trace does)
        self.publish_debug(
            "fsm",
            {
                "stamp": scan.stamp,
                "seq": scan.seq,
                "state": self.fsm.state,
                "queue": self._queue(),
                "waiting_for": self.clock.waiting_for(),
            },
        )

    def _event(self, stamp: float, kind: str, text: str, cabinet: int, **data: int | str) -> None:
        self.publish_event(kind, text, stamp, {"cabinet": cabinet, **data})

    def _arrived(self, scan: Scan, cabinet: int, text: str, visit: int) -> None:
        self.put_speak(Speak(text=text))
        self.logger.info("t=%.2f s: %s", scan.stamp, text)
        self._event(scan.stamp, "reached", text, cabinet, visit=visit)
        if self.snapshots is not None:
            path = self.snapshots.save(scan, cabinet, self.poses.get(), time.time())
            self._event(scan.stamp, "snapshot", str(path), cabinet)

    def state(self) -> dict[str, Any]:
        return {
            **super().state(),
            "mission": self.mission,
            "state": self.fsm.state,
            "queue": self._queue(),
            "current": self.fsm.current,
            "goal": None if self.goal is None else self.goal.model_dump(),
            "transitions": [list(t) for t in self.fsm.transitions],
            "visited": [list(v) for v in self.fsm.visited],
            "skipped": [list(v) for v in self.fsm.skipped],
            "faults": self.clock.faults,
            "waiting_for": self.clock.waiting_for(),
        }


def _apart(a: float, b: float) -> float:
    """How far apart two headings are (rad, 0..pi)."""
    return abs(math.remainder(a - b, 2 * math.pi))
