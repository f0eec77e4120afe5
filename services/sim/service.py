"""The simulator's Zenoh shell: publishes each tick, takes commands, answers control requests."""

from __future__ import annotations

import argparse
import threading
import time
from collections import deque
from typing import Any, Literal

import numpy as np
import zenoh
from pydantic import Field

from common.config import StrictModel
from common.lockstep import LOCKSTEP_SERVICES, LockstepConfig, TickGate, tock_info
from common.messages import (
    Clock,
    MessageError,
    Odometry,
    OpenDoor,
    Pose,
    Scan,
    Tock,
    Twist,
    decode,
)
from common.service import Service
from common.session import SessionOptions
from common.tick import DT
from common.world import World, WorldError
from services.sim.core import (
    ANGLE_INCREMENT,
    ANGLE_MAX,
    ANGLE_MIN,
    RANGE_MAX,
    RANGE_MIN,
    BaseParams,
    SimCore,
    SimEvent,
    Tick,
)
from worlds import DEFAULT_WORLD, load_world

WAIT_SLICE_S = 0.02
MAX_LATENCY_SAMPLES = 1_000_000
MAX_LAG_S = 0.25
METRICS_KEPT = 1800  # ticks of collisions, clearance and distance kept for ``metrics``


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

    cmd: Literal["reset", "pause", "resume", "step", "set_world", "metrics", "teleport"]
    n: int = Field(1, ge=1, le=100_000)
    x: float | None = None  # teleport (extension): where the robot is carried, telling no one
    y: float | None = None
    a: float = 0.0
    world: str | None = None
    seed: int | None = None
    at: int | None = None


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
        self.commands_applied = 0
        self._core_lock = threading.Lock()
        self._scan_sent: dict[int, float] = {}
        self._latency_lock = threading.Lock()
        self.latencies_ms: list[float] = []
        self.commands = self.subscribe(self.keys.cmd_vel, Twist, on_message=self._measure_latency)
        self.door_requests = self.reader(self.keys.open_door, OpenDoor)
        self.put_scan = self.publisher(self.keys.scan)
        self.put_odom = self.publisher(self.keys.odom)
        self.put_truth = self.publisher(self.keys.truth)
        self.control = self.requests(self.keys.sim_control)
        self._seen_command = 0
        self._seen_door = 0
        self._link = np.random.default_rng(self.config.link_seed)
        self._late_odometry: deque[Odometry] = deque()
        self.dropped_scans = 0
        self.dropped_seq = -1  # the last scan that did not go out: nothing answers it
        self.odom_out = -1  # the newest odometry reading out
        self.metrics: dict[int, dict[str, Any]] = {}
        # lockstep: the services of the run (seen alive once) and those up now; while one is
        # gone the simulator waits for it
        self.seen_alive: set[str] = set()
        self.alive: set[str] = set()
        self.fresh: set[str] = set()  # back after a loss, no tock of the new life yet
        self.gate = TickGate(LockstepConfig())  # the tocks of the lockstep services
        self._gate_cond = threading.Condition()
        self._tocks_awaited: list[str] = []
        if clock == "lockstep":
            self._declared.append(
                self.session.liveliness().declare_subscriber(
                    self.keys.all_alive, self._on_token, history=True
                )
            )
            self._declared.append(
                self.session.declare_subscriber(self.keys.all_lockstep, self._on_tock)
            )

    def enable_lockstep(self, config: LockstepConfig, run: frozenset[str] = frozenset()) -> None:
        """The latency model and the run's lockstep services, whose tocks each tick waits for
        from the first on (other services' once they have sent one)."""
        if self.clock != "lockstep":
            raise ValueError("--lockstep needs --clock lockstep")
        self.lockstep = config
        with self._gate_cond:
            self.gate = TickGate(config, run)

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        if name not in LOCKSTEP_SERVICES:
            return
        with self._gate_cond:
            if sample.kind == zenoh.SampleKind.PUT:
                if name in self.seen_alive and name not in self.alive:
                    self.fresh.add(name)
                self.alive.add(name)
                self.seen_alive.add(name)
            else:
                self.alive.discard(name)
            self._gate_cond.notify_all()

    def _on_tock(self, sample: zenoh.Sample) -> None:
        try:
            tock = decode(sample.payload.to_bytes(), Tock)
        except MessageError as exc:
            self.reject(self.keys.all_lockstep, str(exc))
            return
        if str(sample.key_expr) != self.keys.lockstep(tock.service):  # whoever may put the key
            self.reject(self.keys.all_lockstep, f"a tock of {tock.service} on {sample.key_expr}")
            return
        with self._gate_cond:
            self.gate.put(tock.service, tock_info(tock))
            if tock.seq >= 0:  # (a tock of -1 says "ready", not that a tick was handled)
                self.fresh.discard(tock.service)
            self._gate_cond.notify_all()

    def waiting_for(self) -> list[str]:
        """Lockstep: the services of the run that are gone (the next tick waits for them)."""
        return sorted(self.seen_alive - self.alive) if self.clock == "lockstep" else []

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

    def _measure_latency(self, twist: Twist) -> None:
        """Wall time from publishing scan k to receiving the Twist that answers it."""
        with self._latency_lock:
            sent = self._scan_sent.pop(twist.seq, None)
        if sent is not None and len(self.latencies_ms) < MAX_LATENCY_SAMPLES:
            self.latencies_ms.append((time.perf_counter() - sent) * 1e3)

    # --- publishing ---------------------------------------------------------------------
    def _publish(self, tick: Tick) -> None:
        """Odometry, then the scan (services pair a scan with the odometry of its tick), then
        what no service waits on: the truth and the events. A lossy link (``drop_scans``,
        ``odom_delay_s``) holds odometry back and leaves scans out."""
        self._late_odometry.append(
            Odometry(seq=tick.seq, stamp=tick.stamp, x=tick.odom[0], y=tick.odom[1], a=tick.odom[2])
        )
        while self._late_odometry[0].stamp <= tick.stamp - self.config.odom_delay_s + 1e-9:
            odom = self._late_odometry.popleft()
            self.put_odom(odom)
            self.odom_out = odom.seq
            if not self._late_odometry:
                break
        self._keep_metrics(tick.seq)
        if self._link.random() < self.config.drop_scans:
            self.dropped_scans += 1
            self.dropped_seq = tick.seq
        else:
            self._put_scan(tick)
        self.put_truth(Pose(stamp=tick.stamp, x=tick.truth[0], y=tick.truth[1], a=tick.truth[2]))
        for event in tick.events:
            self.publish_event(event.kind, event.text, tick.stamp, event.data)

    def _keep_metrics(self, seq: int) -> None:
        if seq == 0:
            self.metrics.clear()
        self.metrics[seq] = {
            "collisions": self.core.collisions,
            "min_clearance_m": self.core.min_clearance,
            "distance_m": self.core.distance,
        }
        if len(self.metrics) > METRICS_KEPT:
            del self.metrics[min(self.metrics)]

    def _put_scan(self, tick: Tick) -> None:
        with self._latency_lock:
            self._scan_sent[tick.seq] = time.perf_counter()
            if len(self._scan_sent) > 64:
                del self._scan_sent[min(self._scan_sent)]
        self.put_scan(
            Scan(
                seq=tick.seq,
                stamp=tick.stamp,
                angle_min=ANGLE_MIN,
                angle_max=ANGLE_MAX,
                angle_increment=ANGLE_INCREMENT,
                range_min=RANGE_MIN,
                range_max=RANGE_MAX,
                ranges=tick.ranges,
                odom_seq=None if self.odom_out == tick.seq else self.odom_out,
                clock=self._clock(tick.seq),
            )
        )

    def _clock(self, seq: int) -> Clock | None:
        """Lockstep: what the scan of ``seq`` lets its tick see (the gate's tocks and the
        requests that became due), and note that it went out."""
        if self.clock != "lockstep":
            return None
        with self._gate_cond:
            self.gate.sent(seq)
            return Clock.model_validate(self.gate.clock(seq))

    def _advance(self) -> Tick:
        """Apply what arrived since the last tick, step once, publish."""
        tick = self._step()
        self._publish(tick)
        return tick

    def _step(self) -> Tick:
        """Apply what arrived since the last tick and step once (not published yet)."""
        self.tick = self.core.seq + 1
        with self._core_lock:
            self._seen_command, twist = self.commands.take(self._seen_command)
            if twist is not None:
                self.core.set_command(twist.vx, twist.vy, twist.va)
                self.commands_applied += 1
            self._seen_door, door_request = self.door_requests.take(self._seen_door)
            opened = self.core.open_doors_near_robot() if door_request is not None else []
            tick = self.core.step()
        for index in opened:
            tick.events.append(SimEvent("door", f"door {index} is opening", {"door": index}))
        return tick

    def _restart(self) -> Tick:
        self._late_odometry.clear()
        with self._gate_cond:
            self.gate.reset()
        self.odom_out = -1
        with self._core_lock:
            tick = self.core.observe()
        self._publish(tick)
        return tick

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

    def _teleport(self, request: ControlRequest) -> str | None:
        """Carry the robot to ``x, y, a`` (m, rad), telling no one; what is wrong, or None."""
        if request.x is None or request.y is None:
            return "teleport needs 'x' and 'y'"
        try:
            with self._core_lock:
                self.core.teleport((request.x, request.y, request.a))
        except ValueError as exc:
            return str(exc)
        return None

    def _metrics_reply(self, request: ControlRequest) -> dict[str, Any]:
        """The metrics kept for tick ``at`` (the current tick by default)."""
        at = self.core.seq if request.at is None else request.at
        if at not in self.metrics:
            return {"ok": False, "error": f"no metrics kept for tick {at}"}
        return {"ok": True, "seq": at, **self.metrics[at]}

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
        """Lockstep: wait for a Twist answering scan ``seq``; False on timeout or restart."""
        if seq == self.dropped_seq:
            return True  # the scan never went out: the last command holds for this tick
        deadline = time.monotonic() + self.config.lockstep_timeout_s
        while not self.stopping.is_set():
            if self.commands.wait_for(lambda twist: twist.seq == seq, WAIT_SLICE_S) is not None:
                return True
            if self._serve_control() or self.paused:
                return False
            if self.waiting_for():  # a service is gone: wait for it, then go on without
                return self._wait_for_services()
            if time.monotonic() >= deadline:
                self.lockstep_timeouts += 1
                self.log.warning(
                    "lockstep",
                    f"no Twist answering scan {seq} within {self.config.lockstep_timeout_s} s",
                )
                return True
        return False

    def _lockstep_tick(self) -> None:
        """Lockstep: once the Twist answering this tick has come, step (while the services
        finish this tick), and send the next tick once every tock due at it has come."""
        if not self._wait_for_answer(self.core.seq) or not self._wait_for_services():
            return
        tick = self._step()
        self._wait_for_tocks(tick.seq)
        if self.core.seq == tick.seq:  # not restarted meanwhile (a pause still sends it)
            self._publish(tick)

    def _wait_until_heard(self) -> bool:
        """Lockstep: before tick 0, wait until every service of the run has said it is ready
        (False on a control request that restarted or paused the simulation)."""
        deadline = time.monotonic() + self.config.lockstep_timeout_s
        while not self.stopping.is_set():
            with self._gate_cond:
                self._tocks_awaited = self.gate.unheard()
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
                self._tocks_awaited = self.gate.waiting(tick, frozenset(self.fresh))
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
        return {
            **super().state(),
            **core,
            "clock": self.clock,
            "speed": self.speed,
            "paused": self.paused,
            "lockstep_timeouts": self.lockstep_timeouts,
            "waiting_for": sorted({*self.waiting_for(), *self._tocks_awaited}),
            "commands_applied": self.commands_applied,
            "dropped_scans": self.dropped_scans,
            "odom_delay_s": self.config.odom_delay_s,
            "latency_ms": _percentiles(self.latencies_ms),
        }


def _percentiles(samples: list[float]) -> dict[str, float | int | None]:
    if not samples:
        return {"p50": None, "p99": None, "count": 0}
    p50, p99 = np.percentile(samples, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "count": len(samples)}
