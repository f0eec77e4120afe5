"""The simulator's Zenoh shell: publishes each tick, takes commands, answers control requests."""

from __future__ import annotations

import argparse
import threading
import time
from typing import Any, Literal

import numpy as np
from pydantic import Field

from common.config import StrictModel, did_you_mean
from common.keys import Keys
from common.lockstep import LockstepConfig
from common.service import Service
from common.session import SessionOptions
from common.tick import DT
from common.world import World, WorldError
from services.sim.core import BaseParams, SimCore, SimEvent, Tick
from services.sim.ports import RobotPort
from worlds import DEFAULT_WORLD, load_world

WAIT_SLICE_S = 0.02
MAX_LAG_S = 0.25


def pace(
    next_time: float, now: float, period: float, max_lag: float = MAX_LAG_S
) -> tuple[float, float]:
    """The realtime clock: when the tick after the one due at ``next_time`` is due, and how long
    (s, wall) to wait for it at ``now``. Ticks are due every ``period`` (``DT / speed``); a clock
    that fell behind catches up tick by tick, but after a stall longer than ``max_lag`` it goes
    on from ``now`` instead of bursting through the ticks it missed."""
    due = next_time + period
    delay = due - now
    if delay < -max_lag:
        return now, 0.0
    return due, max(delay, 0.0)


class SimConfig(StrictModel):
    # wall seconds to wait for a Twist: longer than a consumer waits for its producers
    # (``lockstep.wait_timeout_s``), so that a slow service delays the run but never changes it
    lockstep_timeout_s: float = Field(20.0, gt=0, description="wall seconds to wait for a Twist")
    # a lossy link, for testing: scans that never go out, odometry that comes late
    drop_scans: float = Field(0.0, ge=0.0, lt=1.0)  # probability per tick
    odom_delay_s: float = Field(0.0, ge=0.0, le=1.0)  # simulated seconds
    link_seed: int = 0
    base: BaseParams = BaseParams()  # the base's watchdog


class ControlRequest(StrictModel):
    """``metrics``: the collisions, minimum clearance and distance as they were at tick
    ``at`` (a lockstep run ends at a tick the simulator has gone past)."""

    cmd: Literal["reset", "pause", "resume", "step", "set_world", "metrics", "teleport", "retire"]
    n: int = Field(1, ge=1, le=100_000)
    x: float | None = None  # teleport (extension): where the robot is carried, telling no one
    y: float | None = None
    a: float = 0.0
    world: str | None = None
    seed: int | None = None
    at: int | None = None
    robot: str | None = None  # teleport, metrics, retire (extension): a fleet's robot by name


class SimService(Service[SimConfig]):
    name = "sim"
    description = "PICO simulator: holonomic base, laser, drifting odometry, doors and movers."
    Config = SimConfig

    def __init__(
        self,
        options: SessionOptions,
        config: SimConfig | None = None,
        *,
        world: World,
        clock: Literal["realtime", "lockstep"] = "realtime",
        speed: float = 1.0,
        seed: int | None = None,
        paused: bool = False,
    ) -> None:
        if speed <= 0:
            raise ValueError(f"--speed must be positive, got {speed}")
        super().__init__(options, config)
        self.core = SimCore(world, seed, self.config.base)
        self.clock = clock
        self.speed = speed
        self.paused = paused
        self.lockstep_timeouts = 0
        self._core_lock = threading.Lock()
        self._gate_cond = threading.Condition()
        self.ports = [
            RobotPort(self, i, keys, self._gate_cond) for i, keys in enumerate(self._robot_keys())
        ]
        self.commands = self.ports[0].commands  # the one robot's (a fleet's first robot's)
        self.control = self.requests(self.keys.sim_control)
        self._link = np.random.default_rng(self.config.link_seed)
        self._tocks_awaited: list[str] = []
        self._claims: list[dict[str, Any]] = []  # the fleet's traffic claims, in the order due
        if clock == "lockstep":
            for port in self.ports:
                self._declared += port.listen_lockstep(self.session)

    def _robot_keys(self) -> list[Keys]:
        """Each robot's keys: the namespace's own for a world of one robot, ``<ns>/<robot>``
        for each robot of a fleet's ``sim.robots``."""
        if not self.core.world.sim.robots:
            return [self.keys]
        return [Keys(f"{self.keys.namespace}/{r.name}") for r in self.core.world.sim.robots]

    def enable_lockstep(self, config: LockstepConfig, run: frozenset[str] = frozenset()) -> None:
        """The latency model and the run's lockstep services (each robot's), whose tocks each
        tick waits for from the first on (other services' once they have sent one)."""
        if self.clock != "lockstep":
            raise ValueError("--lockstep needs --clock lockstep")
        self.lockstep = config
        for port in self.ports:
            port.enable_lockstep(config, run)

    def waiting_for(self) -> list[str]:
        """Lockstep: the services of the run that are gone (the next tick waits for them);
        a fleet's as ``<robot>/<service>``."""
        if self.clock != "lockstep":
            return []
        live = [port for port in self.ports if not port.retired]
        return [name for port in live for name in self._named(port, port.gone())]

    def _named(self, port: RobotPort, services: list[str]) -> list[str]:
        if port.keys == self.keys:
            return services
        robot = self.keys.relative(port.keys.namespace)
        return [f"{robot}/{name}" for name in services]

    def serve(self) -> None:
        """As every service; a fleet's simulator also says it is alive in each robot's
        namespace, where each robot's stack looks for it."""
        for port in self.ports:
            if port.keys != self.keys:
                token = self.session.liveliness().declare_token(port.keys.alive(self.name))
                self._declared.append(token)
        super().serve()

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--world", default=DEFAULT_WORLD, help="world file or shipped name (default: hospital)"
        )
        parser.add_argument("--clock", choices=["realtime", "lockstep"], default="realtime")
        parser.add_argument(
            "--speed", type=float, default=1.0, help="realtime speed factor (default 1.0)"
        )
        parser.add_argument(
            "--seed", type=int, default=None, help="noise seed (default: the world's)"
        )
        parser.add_argument(
            "--paused", action="store_true", help="wait for a 'resume' on <ns>/sim/control first"
        )

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: SimConfig
    ) -> Service[SimConfig]:
        world = load_world(args.world)
        return cls(
            options,
            config,
            world=world,
            clock=args.clock,
            speed=args.speed,
            seed=args.seed,
            paused=args.paused,
        )

    # --- publishing ---------------------------------------------------------------------
    def _publish(self, ticks: list[Tick]) -> None:
        """Every robot's tick on its port, in the robots' order, after the traffic claims of
        every robot that became due at it (each robot is sent every claim, in one order)."""
        if self.clock == "lockstep":
            for port in self.ports:
                claims = port.new_claims(ticks[0].seq)  # (handed out, whether relayed or not)
                self._claims += [] if port.retired else claims
        for port, tick in zip(self.ports, ticks, strict=True):
            body = self.core.bodies[port.index]
            metrics = {
                "collisions": body.collisions,
                "min_clearance_m": body.min_clearance,
                "distance_m": body.distance,
            }
            port.publish(tick, metrics, self._link, self._claims)

    def _advance(self) -> list[Tick]:
        """Apply what arrived since the last tick, step once, publish."""
        ticks = self._step()
        self._publish(ticks)
        return ticks

    def _step(self) -> list[Tick]:
        """Apply what arrived since the last tick and step once (not published yet)."""
        self.tick = self.core.seq + 1
        opened: list[list[int]] = []
        with self._core_lock:
            for port in self.ports:
                twist, door = port.take_inputs()
                if twist is not None:
                    self.core.set_command(twist.vx, twist.vy, twist.va, robot=port.index)
                opened.append(self.core.open_doors_near_robot(port.index) if door else [])
            ticks = self.core.step_all()
        for tick, doors in zip(ticks, opened, strict=True):
            for index in doors:
                tick.events.append(SimEvent("door", f"door {index} is opening", {"door": index}))
        return ticks

    def _restart(self) -> list[Tick]:
        self._claims = []
        for port in self.ports:
            port.restart()
        with self._core_lock:
            ticks = self.core.observe_all()
        self._publish(ticks)
        return ticks

    # --- control ------------------------------------------------------------------------
    def _serve_control(self) -> bool:
        """Answer waiting control requests; True if the tick sequence restarted."""
        restarted = [False]

        def handle(request: ControlRequest) -> dict[str, Any]:
            reply, restart = self._control(request)
            restarted[0] |= restart
            return reply

        self.answer_requests(self.control, self.keys.sim_control, ControlRequest, handle)
        return restarted[0]

    def _control(self, request: ControlRequest) -> tuple[dict[str, Any], bool]:
        """One control request's reply, and whether it restarted the tick sequence."""
        error: str | None = None
        restart = False
        if request.cmd == "pause":
            self.paused = True
        elif request.cmd == "resume":
            self.paused = False
        elif request.cmd == "step":
            for _ in range(request.n):
                self._advance()
        elif request.cmd == "teleport":
            error = self._teleport(request)
        elif request.cmd == "metrics":
            return self._metrics_reply(request), False
        elif request.cmd == "retire":
            error = self._retire(request)
        elif request.cmd in ("reset", "set_world"):
            error = self._reload(request)
            restart = error is None
        if error is not None:
            return {"ok": False, "error": error}, False
        return {
            "ok": True,
            "seq": self.core.seq,
            "paused": self.paused,
            "world": self.core.world.name,
        }, restart

    def _robot(self, name: str | None) -> int | str:
        """The index of robot ``name`` (None: the first robot), or what is wrong."""
        if name is None:
            return 0
        names = [body.name for body in self.core.bodies]
        if name not in names:
            return (
                f"no robot '{name}' (the world has {', '.join(names)}){did_you_mean(name, names)}"
            )
        return names.index(name)

    def _teleport(self, request: ControlRequest) -> str | None:
        """Carry the robot (``robot``, a fleet's) to ``x, y, a`` (m, rad), telling no one;
        what is wrong, or None."""
        if request.x is None or request.y is None:
            return "teleport needs 'x' and 'y'"
        robot = self._robot(request.robot)
        if isinstance(robot, str):
            return robot
        try:
            with self._core_lock:
                self.core.teleport((request.x, request.y, request.a), robot)
        except ValueError as exc:
            return str(exc)
        return None

    def _retire(self, request: ControlRequest) -> str | None:
        """A fleet's robot whose stack is gone for good (the fleet manager took its tasks):
        the ticks no longer wait for it, and the doorways it held or waited for are free. Its
        body stays where it stopped, an obstacle to the others."""
        if request.robot is None:
            return "retire needs 'robot'"
        robot = self._robot(request.robot)
        if isinstance(robot, str):
            return robot
        port = self.ports[robot]
        if not port.retired:
            port.retired = True
            leave = {"robot": port.robot, "seq": self.core.seq, "passage": -1, "op": "leave"}
            self._claims.append(leave)
            self.logger.info("robot %s retired at tick %d", port.robot, self.core.seq)
        return None

    def _metrics_reply(self, request: ControlRequest) -> dict[str, Any]:
        """The metrics kept for tick ``at`` (the current tick by default), of the robot
        ``robot`` (a fleet's; the first robot by default)."""
        robot = self._robot(request.robot)
        if isinstance(robot, str):
            return {"ok": False, "error": robot}
        at = self.core.seq if request.at is None else request.at
        kept = self.ports[robot].metrics
        if at not in kept:
            return {"ok": False, "error": f"no metrics kept for tick {at}"}
        return {"ok": True, "seq": at, **kept[at]}

    def _reload(self, request: ControlRequest) -> str | None:
        """``reset`` (with a new seed, if given) or ``set_world``, then restart the tick
        sequence; what is wrong (nothing changed then), or None."""
        if request.cmd == "set_world":
            if request.world is None:
                return "set_world needs 'world'"
            try:
                world = load_world(request.world)
            except WorldError as exc:
                return str(exc)
            robots = [start.name for start in world.robot_starts()]
            running = [body.name for body in self.core.bodies]
            if robots != running:
                return f"set_world: its robots ({', '.join(robots)}) are not the running ones"
            with self._core_lock:
                self.core = SimCore(world, request.seed, self.config.base)
        else:
            with self._core_lock:
                if request.seed is not None:
                    self.core.seed = request.seed
                self.core.reset()
        self._restart()
        return None

    # --- loop -----------------------------------------------------------------------------
    def _wait_for_answer(self, seq: int) -> bool:
        """Lockstep: wait for every robot's Twist answering scan ``seq``; False on a restart
        or pause (a timeout is counted and goes on)."""
        pending = list(self.ports)
        deadline = time.monotonic() + self.config.lockstep_timeout_s
        while not self.stopping.is_set():
            pending = [p for p in pending if not p.retired and not p.answered(seq, WAIT_SLICE_S)]
            if not pending:
                return True
            if self._serve_control() or self.paused:
                return False
            if self.waiting_for():  # a service is gone: wait for it, then go on without
                return self._wait_for_services()
            if time.monotonic() >= deadline:
                self.lockstep_timeouts += 1
                of = ", ".join(
                    name.removesuffix("/controller")
                    for p in pending
                    for name in self._named(p, ["controller"])
                )
                self.log.warning(
                    "lockstep",
                    f"no Twist ({of}) answering scan {seq} within"
                    f" {self.config.lockstep_timeout_s} s",
                )
                return True
        return False

    def _lockstep_tick(self) -> None:
        """Lockstep: once the Twists answering this tick have come, step (while the services
        finish this tick), and send the next tick once every tock due at it has come."""
        if not self._wait_for_answer(self.core.seq) or not self._wait_for_services():
            return
        ticks = self._step()
        self._wait_for_tocks(ticks[0].seq)
        if self.core.seq == ticks[0].seq:  # not restarted meanwhile (a pause still sends it)
            self._publish(ticks)

    def _unheard(self) -> list[str]:
        live = [port for port in self.ports if not port.retired]
        return [name for port in live for name in self._named(port, port.gate.unheard())]

    def _tocks_due(self, tick: int) -> list[str]:
        return [
            name
            for port in self.ports
            if not port.retired
            for name in self._named(port, port.gate.waiting(tick, frozenset(port.fresh)))
        ]

    def _wait_until_heard(self) -> bool:
        """Lockstep: before tick 0, wait until every service of the run has said it is ready
        (False on a control request that restarted or paused the simulation)."""
        deadline = time.monotonic() + self.config.lockstep_timeout_s
        while not self.stopping.is_set():
            with self._gate_cond:
                self._tocks_awaited = self._unheard()
                if not self._tocks_awaited:
                    return True
                self._gate_cond.wait(WAIT_SLICE_S)
            if self._serve_control() or self.paused:
                return False
            if time.monotonic() >= deadline:
                self.lockstep_timeouts += 1
                self.log.warning("lockstep", f"no word from {', '.join(self._tocks_awaited)}")
                self._tocks_awaited = []
                return True
        return False

    def _wait_for_tocks(self, tick: int) -> None:
        """Lockstep: wait until every tock due at ``tick`` has come (those of services that
        are back but not heard from yet are not waited for), or a control request restarted
        or paused the simulation, or ``lockstep_timeout_s`` went by."""
        deadline = time.monotonic() + self.config.lockstep_timeout_s
        while not self.stopping.is_set():
            with self._gate_cond:
                self._tocks_awaited = self._tocks_due(tick)
                if not self._tocks_awaited:
                    return
                self._gate_cond.wait(WAIT_SLICE_S)
            if self._serve_control() or self.paused:
                self._tocks_awaited = []
                return
            if self.waiting_for():
                if not self._wait_for_services():
                    self._tocks_awaited = []
                    return
                deadline = time.monotonic() + self.config.lockstep_timeout_s
            if time.monotonic() >= deadline:
                self.lockstep_timeouts += 1
                self.log.warning(
                    "lockstep", f"tick {tick}: no tock from {', '.join(self._tocks_awaited)}"
                )
                self._tocks_awaited = []
                return

    def _wait_for_services(self) -> bool:
        """Lockstep: hold the next tick while a service of the run is gone; False when a
        control request restarted or paused the simulation meanwhile."""
        while self.waiting_for() and not self.stopping.is_set():
            if self._serve_control() or self.paused:
                return False
            self.stopping.wait(WAIT_SLICE_S)
        return True

    def run(self) -> None:
        started = False
        next_time = time.monotonic()
        while not self.stopping.is_set():
            self.drain_readers()
            if self._serve_control():
                started, next_time = True, time.monotonic()
            if self.paused:
                self.stopping.wait(WAIT_SLICE_S)
                continue
            if not started:  # tick 0 goes out when the simulation first runs
                if self.clock == "lockstep" and not self._wait_until_heard():
                    continue
                self._restart()
                started, next_time = True, time.monotonic()
                continue
            if self.clock == "lockstep":
                self._lockstep_tick()
                continue
            else:
                next_time, delay = pace(next_time, time.monotonic(), DT / self.speed)
                if delay > 0:
                    self.stopping.wait(delay)
            if not self.stopping.is_set() and not self.paused:
                self._advance()

    def state(self) -> dict[str, Any]:
        with self._core_lock:
            core = self.core.state()
        for robot, port in zip(core.get("robots", []), self.ports, strict=False):
            robot |= port.state()
        return {
            **super().state(),
            **core,
            "clock": self.clock,
            "speed": self.speed,
            "paused": self.paused,
            "lockstep_timeouts": self.lockstep_timeouts,
            "waiting_for": sorted({*self.waiting_for(), *self._tocks_awaited}),
            **self.ports[0].state(),
            "odom_delay_s": self.config.odom_delay_s,
        }
