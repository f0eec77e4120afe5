"""The fleet manager's Zenoh shell: shares the cabinets out among the robots, watches them,
and gives a gone robot's cabinets to the others.

At the start it allocates the cabinets (greedy insertion on the makespan, on the shortest
paths of the map) and answers them in its state (``<ns>/fleet/state``: ``routes``, ``done``,
``pending``, ``retired``), where ``pico run --robots`` takes each robot's cabinets from. Then
it follows each robot's ``reached`` events. A robot whose supervisor's liveliness token has
been gone ``grace_s`` (wall seconds) is retired: the simulator no longer waits for it, and its
cabinets left go into the others' queues (a put on ``<ns>/<robot>/supervisor/tasks``). The
state is kept in ``--progress`` as the supervisor's is, and a fleet manager started again
goes on from it.
"""

from __future__ import annotations

import argparse
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import zenoh
from pydantic import Field

from common.config import StrictModel
from common.geometry import FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH, polygon_segments
from common.keys import Keys
from common.messages import Event, PoseEstimate, pack, unpack_map
from common.paths import path_costs
from common.service import Service
from common.session import SessionOptions
from common.store import ProgressStore
from common.world import World
from services.fleet.allocation import Timing, allocate
from services.fleet.manager import Fleet, from_points, reassign
from worlds import load_world

LOOP_S = 0.05  # wall seconds between two looks at the robots
BEST_SPEED = 0.7071  # m/s on the diagonal, each axis at its cap (the contract's bound's)


class FleetConfig(StrictModel):
    grace_s: float = Field(2.0, gt=0, description="wall s a robot's supervisor may be gone")
    visit_s: float = Field(1.0, ge=0, description="s a cabinet takes beyond the drive")


class FleetService(Service[FleetConfig]):
    name = "fleet"
    description = "PICO fleet manager: shares out the cabinets, takes a gone robot's to others."
    Config = FleetConfig

    def __init__(
        self,
        options: SessionOptions,
        config: FleetConfig | None = None,
        *,
        world: World,
        robots: list[str],
        cabinets: list[int],
        progress: Path | None = None,
    ) -> None:
        super().__init__(options, config)
        self.world, self.robots, self.cabinets = world, robots, cabinets
        self.timing = Timing(BEST_SPEED, self.config.visit_s)
        self.targets = {c.id: c.target[:2] for c in world.cabinets}
        self.solid = np.vstack(
            [world.walls, *(polygon_segments(c.polygon) for c in world.cabinets)]
        )
        self.radius = min(FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH)
        points = [self.targets[c] for c in cabinets]
        self.between = path_costs(points[:1], points, self.solid, self.radius)[1]
        self.store = ProgressStore(progress)
        saved = self.store.load()
        self.fleet = Fleet.resumed(saved) if saved is not None else self._allocate()
        self.store.save(self.fleet.progress())
        self._lock = threading.Lock()  # what the callbacks store
        self._state_lock = threading.Lock()  # the fleet's state, read by the state queryable
        self.alive: dict[str, set[str]] = {r: set() for r in robots}  # services up, by robot
        self.up_once: set[str] = set()  # robots whose supervisor has been up
        self.gone_since: dict[str, float] = {}
        self.robot_keys = {r: Keys(f"{self.keys.namespace}/{r}") for r in robots}
        self.arrivals: list[tuple[str, Event]] = []  # every robot's, as they came (a FIFO)
        for robot, keys in self.robot_keys.items():
            self.subscribe(keys.event("reached"), Event, self._arrived_callback(robot))
        self.poses = {r: self.reader(k.pose, PoseEstimate) for r, k in self.robot_keys.items()}
        self._declared.append(
            self.session.liveliness().declare_subscriber(
                f"{self.keys.namespace}/*/alive/*", self._on_token, history=True
            )
        )

    def _start(self, robot: str) -> tuple[float, float]:
        """Where ``robot`` starts, as its stack knows it: the middle of its start area (its
        start, when it has no area of its own)."""
        spec = next(r for r in self.world.sim.robots if r.name == robot)
        if spec.start_area is None:
            (start,) = [s for s in self.world.robot_starts() if s.name == robot]
            return start.pose[0], start.pose[1]
        middle = np.asarray(spec.start_area, dtype=float).mean(axis=0)
        return float(middle[0]), float(middle[1])

    def _allocate(self) -> Fleet:
        starts = [self._start(r) for r in self.robots]
        points = [self.targets[c] for c in self.cabinets]
        start = path_costs(starts, points, self.solid, self.radius)[0]
        allocation = allocate(list(range(len(self.cabinets))), start, self.between, self.timing)
        routes = {
            robot: [self.cabinets[i] for i in route]
            for robot, route in zip(self.robots, allocation.routes, strict=True)
        }
        return Fleet(routes)

    def _on_token(self, sample: zenoh.Sample) -> None:
        parts = self.keys.relative(str(sample.key_expr)).split("/")
        if len(parts) != 3 or parts[0] not in self.alive:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive[parts[0]].add(parts[2])
                if parts[2] == "supervisor":
                    self.up_once.add(parts[0])
            else:
                self.alive[parts[0]].discard(parts[2])

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--world", required=True, help="the fleet's world (its sim.robots)")
        parser.add_argument("--robots", required=True, help="the fleet's robots: r1,r2,...")
        parser.add_argument("--cabinets", type=int, nargs="+", required=True, help="cabinet ids")
        parser.add_argument("--progress", type=Path, help="keep the fleet's state in this file")

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: FleetConfig
    ) -> Service[FleetConfig]:
        world = load_world(args.world)
        robots = [r for r in args.robots.split(",") if r]
        for robot in robots:
            world.for_robot(robot)  # a robot the world does not have is refused here
        return cls(
            options,
            config,
            world=world,
            robots=robots,
            cabinets=world.check_cabinets(args.cabinets),
            progress=args.progress,
        )

    # --- the loop ---------------------------------------------------------------------
    def run(self) -> None:
        while not self.stopping.wait(LOOP_S):
            self.drain_readers()
            self._take_visits()
            for robot in self.robots:
                if robot not in self.fleet.retired and self._gone_for_good(robot):
                    self._retire(robot)
            self.store.save(self.fleet.progress())

    def _arrived_callback(self, robot: str) -> Callable[[Event], None]:
        def arrived(event: Event) -> None:
            with self._lock:
                self.arrivals.append((robot, event))

        return arrived

    def _take_visits(self) -> None:
        """Each robot's cabinets announced since the last look (a repeat of an announcement,
        from a supervisor started again, counts once)."""
        with self._lock:
            arrivals, self.arrivals = self.arrivals, []
        for robot, event in arrivals:
            cabinet = event.data.get("cabinet")
            if isinstance(cabinet, int) and cabinet not in self.fleet.done.get(robot, []):
                with self._state_lock:
                    self.fleet.visited(robot, cabinet)

    def _gone_for_good(self, robot: str) -> bool:
        """Whether the robot's supervisor, up once, has been gone ``grace_s`` (wall)."""
        with self._lock:
            up, once = "supervisor" in self.alive[robot], robot in self.up_once
        if up or not once:
            self.gone_since.pop(robot, None)
            return False
        since = self.gone_since.setdefault(robot, time.monotonic())
        return time.monotonic() - since >= self.config.grace_s

    def _retire(self, robot: str) -> None:
        """Give the robot's cabinets left to the others (their queues go out before the state
        says so), then have the simulator stop waiting for it; a refused ``retire`` is asked
        again at the next look."""
        self.logger.warning("robot %s is gone: its cabinets %s go to the others", robot,
                            self.fleet.queue(robot))  # fmt: skip
        working = [r for r in self.robots if r not in self.fleet.retired and r != robot]
        here = {r: self._where(r) for r in working}
        points = [self.targets[c] for c in self.cabinets]
        start = path_costs(from_points(working, self.fleet, here, self.targets), points,
                           self.solid, self.radius)[0]  # fmt: skip
        with self._state_lock:
            changed = reassign(self.fleet, robot, self.cabinets, start, self.between, self.timing)
            for other, queue in changed.items():
                self.session.put(self.robot_keys[other].supervisor_tasks, pack(queue))
                self.logger.info("robot %s: queue now %s", other, queue)
        self.store.save(self.fleet.progress())
        self._tell_sim(robot)

    def _tell_sim(self, robot: str) -> None:
        request = pack({"cmd": "retire", "robot": robot})
        for reply in self.session.get(self.keys.sim_control, payload=request, timeout=5.0):
            if reply.ok is not None and unpack_map(reply.ok.payload.to_bytes()).get("ok"):
                return
        self.logger.warning("the simulator did not take robot %s's retirement", robot)

    def _where(self, robot: str) -> tuple[float, float]:
        pose = self.poses[robot].get()
        return self._start(robot) if pose is None else (pose.x, pose.y)

    def state(self) -> dict[str, Any]:
        with self._state_lock:
            progress = self.fleet.progress()
        return {**super().state(), **progress}
