"""``pico run WORLD --robots N``: a fleet's hospital mission end to end, every service of every
robot its own process, in exact lockstep.

The world's ``sim.robots`` names the robots (its first N run). Before anything starts, the
cabinets are shared out by greedy insertion on the makespan (``services.fleet.allocation``),
on the shortest paths of the robot-side map (walls and cabinets). One simulator serves every
robot; each robot's stack runs under ``<ns>/<robot>`` and takes doorways one at a time. The run
is judged from the truth: each robot's cabinets by the contract's test at the tick it announced
each, and no contact of any kind.
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from common.geometry import (
    FOOTPRINT_HALF_LENGTH,
    FOOTPRINT_HALF_WIDTH,
    wrap_angle,
)
from common.keys import Keys
from common.messages import Event, MessageError, Pose, Tock, decode, pack
from common.paths import path_costs
from common.roster import mission_services
from common.tick import RATE_HZ
from common.world import World, world_from_dict
from pico.evaluation import BEST_SPEED
from pico.progress import sayer
from pico.stack import Stack, free_port, query
from pico.stack_bench import cpu_seconds
from pico.verdict import judge_cabinets
from services.fleet.allocation import Timing, makespan_lower_bound
from worlds import load_world

STALL_S = 45.0  # wall seconds without a tick: the run has stalled
MOVED_M, TURNED_RAD = 0.02, 0.05  # how far a robot goes or turns that counts as progress
VISIT_S = 1.0  # s a cabinet takes beyond the drive (positioning, the announcement): the rule's


@dataclass(frozen=True, kw_only=True)
class FleetOptions:
    """One fleet mission as ``pico run --robots`` asks for it (times in simulated seconds)."""

    world: str
    robots: int
    cabinets: Sequence[int] | None = None  # None or empty: every cabinet of the world
    kill_robot: tuple[str, float] | None = None  # kill -9 a robot's whole stack at t (s)
    timeout: float = 300.0
    deadlock_s: float = 30.0  # s simulated without progress by any robot still at work
    seed: int | None = None
    endpoint: str | None = None
    report: Path | None = None
    quiet: bool = False


@dataclass(frozen=True)
class FleetPlan:
    """A fleet run checked before anything starts, with its bounds (the fleet manager shares
    the cabinets out once it runs)."""

    world: World  # with only the robots that run
    robots: list[str]
    cabinets: list[int]
    makespan_bound_s: float  # no fleet can finish sooner (the true world's shortest paths)
    one_robot_bound_s: float  # nor one robot alone (the first robot)


def _costs(world: World, cabinets: list[int], solid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``path_costs`` from the robots' starts to the cabinets' targets, around ``solid``, for a
    disc of the footprint's smallest half-extent (the judge's bound's)."""
    by_id = {c.id: c for c in world.cabinets}
    starts = [s.pose[:2] for s in world.robot_starts()]
    targets = [by_id[c].target[:2] for c in cabinets]
    return path_costs(starts, targets, solid, min(FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH))


def plan_fleet(options: FleetOptions) -> FleetPlan:
    """The fleet run ``options`` ask for, checked; ValueError with one line naming the option."""
    world = load_world(options.world)
    have = [r.name for r in world.sim.robots]
    if options.robots < 1:
        raise ValueError(f"--robots: at least 1, got {options.robots}")
    if len(have) < options.robots:
        raise ValueError(
            f"--robots {options.robots}: {world.source} has {len(have)} robots in sim.robots"
            " (pico world fleet makes a hospital for a fleet)"
        )
    raw = copy.deepcopy(world.raw)
    raw["sim"]["robots"] = raw["sim"]["robots"][: options.robots]
    world = world_from_dict(raw, str(world.source))
    cabinets = world.check_cabinets(list(options.cabinets or [c.id for c in world.cabinets]))
    if options.kill_robot is not None and options.kill_robot[0] not in have[: options.robots]:
        raise ValueError(f"--kill-robot: no robot '{options.kill_robot[0]}' in this run")
    timing = Timing(BEST_SPEED, VISIT_S)
    truth = np.vstack([world.static_segments(), *(world.doors[i] for i in world.sim.doors_closed)])
    true_start, true_between = _costs(world, cabinets, truth)
    reach = list(range(len(cabinets)))
    bound = makespan_lower_bound(reach, true_start, true_between, timing)
    alone = makespan_lower_bound(reach, true_start[:1], true_between, timing)
    return FleetPlan(world, [r.name for r in world.sim.robots], cabinets, bound, alone)


@dataclass
class FleetRecording:
    """What the run's client hears of each robot: truths, arrivals, the supervisor's states."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    truths: dict[str, list[Pose]] = field(default_factory=dict)
    reached: dict[str, list[Event]] = field(default_factory=dict)
    states: dict[str, dict[int, str]] = field(default_factory=dict)
    moved: dict[str, tuple[float, Pose]] = field(default_factory=dict)  # when, and from where

    def listen(self, session: Any, namespace: str, robot: str) -> list[Any]:
        keys = Keys(f"{namespace}/{robot}")
        self.truths[robot], self.reached[robot], self.states[robot] = [], [], {}

        def keep(model: type[Any], store: Any) -> Any:
            def callback(sample: Any) -> None:
                try:
                    message = decode(sample.payload.to_bytes(), model)
                except MessageError:
                    return
                with self.lock:
                    store(message)

            return callback

        def state(tock: Tock) -> None:
            if tock.state is not None:
                self.states[robot][tock.seq] = tock.state

        return [
            session.declare_subscriber(keys.truth, keep(Pose, self.truths[robot].append)),
            session.declare_subscriber(
                keys.event("reached"), keep(Event, self.reached[robot].append)
            ),
            session.declare_subscriber(keys.lockstep("supervisor"), keep(Tock, state)),
        ]

    def finished_at(self, robot: str) -> float | None:
        """When (s) the robot's supervisor said FINISHED for the last time, if that is its
        state now (a new queue from the fleet takes it out of FINISHED again)."""
        with self.lock:
            ticks = sorted(self.states[robot])
            if not ticks or self.states[robot][ticks[-1]] != "FINISHED":
                return None
            first = ticks[-1]
            for seq in reversed(ticks):
                if self.states[robot][seq] != "FINISHED":
                    break
                first = seq
        return first / RATE_HZ

    def stamp(self) -> float:
        with self.lock:
            return max((t[-1].stamp for t in self.truths.values() if t), default=0.0)

    def still_since(self, robots: list[str]) -> float | None:
        """Since when (s) no robot still at work has moved, None while one is moving or all
        have finished."""
        working = [r for r in robots if self.finished_at(r) is None]
        since: list[float] = []
        with self.lock:
            for robot in working:
                if not self.truths[robot]:
                    return None
                now = self.truths[robot][-1]
                stamp, there = self.moved.get(robot, (now.stamp, now))
                far = math.hypot(now.x - there.x, now.y - there.y) > MOVED_M
                if far or abs(wrap_angle(now.a - there.a)) > TURNED_RAD:
                    stamp, there = now.stamp, now
                self.moved[robot] = (stamp, there)
                since.append(stamp)
        return max(since) if since else None


def _flags(
    plan: FleetPlan, options: FleetOptions, world_file: Path, routes: dict[str, list[int]]
) -> dict[str, list[str]]:
    """Every process's flags: the simulator, then each robot's services (``<robot>/<name>``),
    each supervisor with the cabinets the fleet manager gave its robot."""
    services = mission_services("hospital")
    exact = ["--lockstep", ",".join(sorted(services))]
    seed = [] if options.seed is None else ["--seed", str(options.seed)]
    w = ["--world", str(world_file)]
    flags = {"sim": [*w, "--clock", "lockstep", "--paused", *exact, *seed]}
    for robot in plan.robots:
        mine = [*w, "--robot", robot, *exact]
        flags[f"{robot}/localizer"] = mine
        flags[f"{robot}/mapper"] = [*w, *exact]
        flags[f"{robot}/planner"] = list(exact)
        flags[f"{robot}/controller"] = ["--mission", "hospital", *exact]
        cabinets = ["--cabinets", *map(str, routes[robot])]
        flags[f"{robot}/supervisor"] = ["--mission", "hospital", *mine, *cabinets]
    return flags


def _follow(
    stack: Stack, session: Any, rec: FleetRecording, robots: list[str], options: FleetOptions
) -> str | None:
    """Wait until every robot still at work has finished (None), or why the run ended: a
    process exited, the timeout, a deadlock (no robot at work moved for ``deadlock_s``), or
    no tick for ``STALL_S`` of wall time. ``kill_robot`` is carried out on the way."""
    last, quiet_since = -1.0, time.monotonic()
    killed: list[str] = []
    retired: list[str] = []
    while True:
        working = [r for r in robots if r not in retired and r not in killed]
        if all(rec.finished_at(r) is not None for r in working):
            # done only when the fleet has nothing pending: a queue it has just given out
            # may not have reached its robot yet
            fleet = query(session, Keys().state("fleet"))
            retired = list(fleet.get("retired", []))
            pending = fleet.get("pending", {})
            if set(killed) <= set(retired) and not any(pending.get(r) for r in working):
                return None
        dead = [n for n in stack.dead() if n.partition("/")[0] not in killed]
        if dead:
            return f"{dead[0]} exited (log: {stack.log_path(dead[0])})"
        stamp = rec.stamp()
        kill = options.kill_robot
        if kill is not None and not killed and stamp >= kill[1]:
            for name in [n for n in stack.processes if n.startswith(f"{kill[0]}/")]:
                stack.kill(name)
            killed.append(kill[0])
        if stamp >= options.timeout:
            return "timeout"
        still = rec.still_since(working)
        if still is not None and stamp - still >= options.deadlock_s:
            return f"deadlock: no robot at work moved for {options.deadlock_s:g} s"
        if stamp > last:
            last, quiet_since = stamp, time.monotonic()
        elif time.monotonic() - quiet_since > STALL_S:
            return f"no simulator tick for {STALL_S} s of wall time"
        time.sleep(0.05)


def _robot_report(
    plan: FleetPlan, robot: str, route: list[int], rec: FleetRecording, body: dict[str, Any]
) -> dict[str, Any]:
    """One robot's figures: the cabinets it was given in the end, each it announced judged on
    the truth of that tick, when it finished, and what the simulator counted."""
    announced = [int(e.data.get("cabinet", -1)) for e in rec.reached[robot]]
    visited = list(dict.fromkeys(announced))
    judged = judge_cabinets(plan.world, visited, rec.truths[robot], rec.reached[robot], {})
    return {
        "name": robot,
        "route": route,
        "cabinets": judged,
        "time_s": rec.finished_at(robot),
        "distance_m": body.get("distance_m"),
        "collisions": body.get("collisions", 0),
        "robot_contacts": body.get("robot_contacts", 0),
        "min_clearance_m": body.get("min_clearance_m"),
        "min_robot_clearance_m": body.get("min_robot_clearance_m"),
    }


def fleet_report(
    plan: FleetPlan,
    rec: FleetRecording,
    sim_state: dict[str, Any],
    fleet_state: dict[str, Any],
    ended: str | None,
    wall: float,
) -> dict[str, Any]:
    """The run's report: per robot, and the fleet's makespan (the robots still at work at
    the end) against its lower bound. A success: every cabinet reached by some robot, on the
    truth, and no contact of any kind."""
    bodies = {b.get("name"): b for b in sim_state.get("robots", [])}
    routes, retired = fleet_state.get("routes", {}), list(fleet_state.get("retired", []))
    robots = [
        _robot_report(plan, r, list(routes.get(r, [])), rec, bodies.get(r, {})) for r in plan.robots
    ]
    times = [r["time_s"] for r in robots if r["name"] not in retired]
    makespan = max(times) if times and all(t is not None for t in times) else None
    contacts = sum(r["collisions"] + r["robot_contacts"] for r in robots)
    reached = {c["id"] for r in robots for c in r["cabinets"] if c["reached"]}
    missed = [c for c in plan.cabinets if c not in reached]
    reason = ended or (
        f"{contacts} contact(s)"
        if contacts
        else (f"cabinets {missed} not reached" if missed else "finished")
    )
    return {
        "world": plan.world.name,
        "mission": "hospital",
        "robots_count": len(plan.robots),
        "allocation": "greedy insertion on the makespan",
        "success": reason == "finished",
        "reason": reason,
        "makespan_s": makespan,
        "makespan_lower_bound_s": plan.makespan_bound_s,
        "one_robot_lower_bound_s": plan.one_robot_bound_s,
        "ratio": None if makespan is None else makespan / plan.makespan_bound_s,
        "collisions": sum(r["collisions"] for r in robots),
        "robot_contacts": sum(r["robot_contacts"] for r in robots),
        "retired": retired,
        "sim_time_s": rec.stamp(),
        "wall_time_s": wall,
        "robots": robots,
    }


def run_fleet(options: FleetOptions) -> dict[str, Any]:
    """Run a fleet mission and return its report (also written to ``options.report``)."""
    plan = plan_fleet(options)
    say = sayer(options.quiet)
    endpoint = options.endpoint or f"tcp/127.0.0.1:{free_port()}"
    log_dir = Path(tempfile.mkdtemp(prefix="pico-fleet-"))
    world_file = log_dir / "world.json"
    world_file.write_text(json.dumps(plan.world.raw))
    rec = FleetRecording()
    stack = Stack(endpoint, log_dir=log_dir)
    keys = Keys()
    with stack:
        say(f"pico run: {plan.world.name}, {len(plan.robots)} robots, lockstep, router {endpoint}")
        stack.start_router()
        fleet = ["--world", str(world_file), "--robots", ",".join(plan.robots)]
        fleet += ["--cabinets", *map(str, plan.cabinets)]
        stack.start_service("fleet", *fleet, "--progress", str(log_dir / "fleet-progress.json"))
        with contextlib.closing(stack.session()) as session:
            routes = query(session, keys.state("fleet")).get("routes", {})
            for robot in plan.robots:
                say(f"pico run: {robot} visits {routes.get(robot) or 'nothing'}")
            stack.start_services(_flags(plan, options, world_file, routes))
            subscribers = [s for r in plan.robots for s in rec.listen(session, keys.namespace, r)]
            started = time.monotonic()
            query(session, keys.sim_control, pack({"cmd": "resume"}))
            ended = _follow(stack, session, rec, plan.robots, options)
            query(session, keys.sim_control, pack({"cmd": "pause"}))
            wall = time.monotonic() - started
            cpu = sum(process_cpu_s(p.pid) for p in stack.processes.values())
            sim_state = query(session, keys.state("sim"))
            fleet_state = query(session, keys.state("fleet"))
            for subscriber in subscribers:
                subscriber.undeclare()
    result = fleet_report(plan, rec, sim_state, fleet_state, ended, wall)
    simulated = max(result["sim_time_s"], 1e-9)
    result["cpu_s"] = cpu
    result["cpu_per_robot"] = cpu / simulated / len(plan.robots)  # CPU-s per simulated s
    if options.report is not None:
        options.report.write_text(json.dumps(result, indent=2) + "\n")
    if result["success"]:
        shutil.rmtree(log_dir, ignore_errors=True)
    else:
        say(f"pico run: the services' logs are in {log_dir}")
    _summary(result, say)
    return result


def process_cpu_s(pid: int) -> float:
    """User plus system CPU time (s) of process ``pid`` so far; 0.0 if it is gone."""
    try:
        text = (Path("/proc") / str(pid) / "stat").read_text()
    except OSError:
        return 0.0
    return cpu_seconds(text, os.sysconf("SC_CLK_TCK"))


def _summary(result: dict[str, Any], say: Any) -> None:
    for robot in result["robots"]:
        done = [c["id"] for c in robot["cabinets"] if c["reached"]]
        t = "-" if robot["time_s"] is None else f"{robot['time_s']:.1f} s"
        say(
            f"  {robot['name']}: cabinets {done} in {t}, {robot['distance_m'] or 0:.1f} m,"
            f" contacts {robot['collisions']} + {robot['robot_contacts']} with robots"
        )
    span = result["makespan_s"]
    shown = "-" if span is None else f"{span:.1f} s"
    ratio = "" if result["ratio"] is None else f" (ratio {result['ratio']:.2f})"
    verdict = "SUCCESS" if result["success"] else f"FAILED ({result['reason']})"
    say(
        f"pico run: {verdict}: makespan {shown}{ratio}, lower bound"
        f" {result['makespan_lower_bound_s']:.1f} s ({result['robots_count']} robots;"
        f" one robot at least {result['one_robot_lower_bound_s']:.1f} s)"
    )


# what a fleet run does not take (yet): the option and the argument it is in
_NOT_FOR_FLEETS = (
    ("--mission", "mission"), ("--speed", "speed"), ("--trace", "trace"),
    ("--snapshots", "snapshots"), ("--video", "video"), ("--http", "http"),
    ("--record", "record"), ("--foxglove", "foxglove"), ("--config", "config"),
    ("--profile", "profile"), ("--secure", "secure"), ("--start-order", "start_order"),
    ("--kill", "kill"),
)  # fmt: skip


def main_fleet(args: Any) -> int:
    """``pico run --robots N``: exit 0 on SUCCESS, 1 on a failed run, 2 on a bad option."""
    from pico.run import exit_code

    for flag, name in _NOT_FOR_FLEETS:
        if getattr(args, name, None):
            print(f"pico: {flag} is not for a fleet run (--robots)", file=sys.stderr)
            return 2
    kill = None
    if args.kill_robot:
        robot, _, at = args.kill_robot.partition("@")
        try:
            kill = (robot, float(at))
        except ValueError:
            print(f"pico: --kill-robot: '{args.kill_robot}' is not ROBOT@SECONDS", file=sys.stderr)
            return 2
    options = FleetOptions(
        world=args.world,
        robots=args.robots,
        kill_robot=kill,
        cabinets=args.cabinets,
        timeout=args.timeout,
        seed=args.seed,
        endpoint=args.endpoint,
        report=args.report,
    )
    return exit_code(run_fleet, options)
