"""One robot's keys on the simulator (its Zenoh edge): the robot's sensors go out there, its
commands and door requests come in, and in lockstep its stack's tocks and liveliness tokens are
heard there.

A world with one robot has one port on the namespace itself (``<ns>/scan``, ...); a fleet has
one per robot of ``sim.robots``, on ``<ns>/<robot>/scan``, ..., so that each robot's stack
runs unchanged with ``--namespace <ns>/<robot>``.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np
import zenoh

from common.keys import Keys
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
from services.sim.core import ANGLE_INCREMENT, ANGLE_MAX, ANGLE_MIN, RANGE_MAX, RANGE_MIN, Tick

if TYPE_CHECKING:
    from services.sim.service import SimService

MAX_LATENCY_SAMPLES = 1_000_000
METRICS_KEPT = 1800  # ticks of collisions, clearance and distance kept for ``metrics``


class RobotPort:
    """Robot ``index`` of the simulator's core, on the keys ``keys``. ``cond`` is the
    simulator's one condition: every port's tocks and tokens wake the same wait."""

    def __init__(self, sim: SimService, index: int, keys: Keys, cond: threading.Condition) -> None:
        self.sim = sim
        self.index = index
        self.robot = sim.core.bodies[index].name
        self.keys = keys
        self._cond = cond
        self.commands = sim.subscribe(keys.cmd_vel, Twist, on_message=self._measure_latency)
        self.door_requests = sim.reader(keys.open_door, OpenDoor)
        self.put_scan = sim.publisher(keys.scan)
        self.put_odom = sim.publisher(keys.odom)
        self.put_truth = sim.publisher(keys.truth)
        self.seen_command = 0
        self.seen_door = 0
        self.commands_applied = 0
        self.late_odometry: deque[Odometry] = deque()
        self.dropped_scans = 0
        self.dropped_seq = -1  # the last scan that did not go out: nothing answers it
        self.odom_out = -1  # the newest odometry reading out
        self.metrics: dict[int, dict[str, Any]] = {}
        self._latency_lock = threading.Lock()
        self._scan_sent: dict[int, float] = {}
        self.latencies_ms: list[float] = []
        # lockstep: the robot's services seen alive once, up now, and back after a loss with
        # no tock of the new life yet; while one is gone the simulator waits for it
        self.seen_alive: set[str] = set()
        self.alive: set[str] = set()
        self.fresh: set[str] = set()
        self.gate = TickGate(LockstepConfig())  # the tocks of the robot's lockstep services
        self.tocks_awaited: list[str] = []
        self.claims_out = 0  # how many of the fleet's traffic claims went out in this one's scans
        self.retired = False  # a fleet's robot whose stack is gone for good: nothing waits for it

    def listen_lockstep(self, session: zenoh.Session) -> list[Any]:
        """The liveliness and tock subscriptions of lockstep (the declared entities)."""
        tokens = session.liveliness().declare_subscriber(
            self.keys.all_alive, self._on_token, history=True
        )
        return [tokens, session.declare_subscriber(self.keys.all_lockstep, self._on_tock)]

    def enable_lockstep(self, config: LockstepConfig, run: frozenset[str]) -> None:
        with self._cond:
            self.gate = TickGate(config, run)

    # --- callbacks (Zenoh's threads: store and wake, nothing more) -------------------------
    def _measure_latency(self, twist: Twist) -> None:
        """Wall time from publishing scan k to receiving the Twist that answers it."""
        with self._latency_lock:
            sent = self._scan_sent.pop(twist.seq, None)
        if sent is not None and len(self.latencies_ms) < MAX_LATENCY_SAMPLES:
            self.latencies_ms.append((time.perf_counter() - sent) * 1e3)

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        if name not in LOCKSTEP_SERVICES:
            return
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                if name in self.seen_alive and name not in self.alive:
                    self.fresh.add(name)
                    if name == "supervisor":  # a new one: every claim again, for its table
                        self.claims_out = 0
                self.alive.add(name)
                self.seen_alive.add(name)
            else:
                self.alive.discard(name)
            self._cond.notify_all()

    def _on_tock(self, sample: zenoh.Sample) -> None:
        try:
            tock = decode(sample.payload.to_bytes(), Tock)
        except MessageError as exc:
            self.sim.reject(self.keys.all_lockstep, str(exc))
            return
        if str(sample.key_expr) != self.keys.lockstep(tock.service):  # whoever may put the key
            self.sim.reject(
                self.keys.all_lockstep, f"a tock of {tock.service} on {sample.key_expr}"
            )
            return
        with self._cond:
            self.gate.put(tock.service, tock_info(tock))
            if tock.seq >= 0:  # (a tock of -1 says "ready", not that a tick was handled)
                self.fresh.discard(tock.service)
            self._cond.notify_all()

    # --- the loop's side -------------------------------------------------------------------
    def gone(self) -> list[str]:
        """Lockstep: the robot's services that were up and are gone now."""
        return sorted(self.seen_alive - self.alive)

    def take_inputs(self) -> tuple[Twist | None, bool]:
        """The command that arrived since the last tick (None: none), and whether a door was
        asked to open."""
        self.seen_command, twist = self.commands.take(self.seen_command)
        if twist is not None:
            self.commands_applied += 1
        self.seen_door, door_request = self.door_requests.take(self.seen_door)
        return twist, door_request is not None

    def answered(self, seq: int, timeout: float) -> bool:
        """Whether the Twist answering scan ``seq`` has come (waiting up to ``timeout`` s), or
        the scan never went out (the last command holds for that tick)."""
        if seq == self.dropped_seq:
            return True
        return self.commands.wait_for(lambda twist: twist.seq == seq, timeout) is not None

    def publish(
        self,
        tick: Tick,
        core_metrics: dict[str, Any],
        rng: np.random.Generator,
        claims: list[dict[str, Any]],
    ) -> None:
        """Odometry, then the scan (services pair a scan with the odometry of its tick), then
        what no service waits on: the truth and the events. A lossy link (``drop_scans``,
        ``odom_delay_s`` of the simulator's config, drawn from ``rng``) holds odometry back
        and leaves scans out. ``claims`` is the fleet's log of traffic claims: a scan carries
        those its robot has not been sent yet."""
        config = self.sim.config
        self.late_odometry.append(
            Odometry(seq=tick.seq, stamp=tick.stamp, x=tick.odom[0], y=tick.odom[1], a=tick.odom[2])
        )
        while self.late_odometry[0].stamp <= tick.stamp - config.odom_delay_s + 1e-9:
            odom = self.late_odometry.popleft()
            self.put_odom(odom)
            self.odom_out = odom.seq
            if not self.late_odometry:
                break
        self._keep_metrics(tick.seq, core_metrics)
        if rng.random() < config.drop_scans:
            self.dropped_scans += 1
            self.dropped_seq = tick.seq
        else:
            self._put_scan(tick, claims)
        self.put_truth(Pose(stamp=tick.stamp, x=tick.truth[0], y=tick.truth[1], a=tick.truth[2]))
        for event in tick.events:
            self.sim.publish_event(event.kind, event.text, tick.stamp, event.data, self.keys)

    def _keep_metrics(self, seq: int, metrics: dict[str, Any]) -> None:
        if seq == 0:
            self.metrics.clear()
        self.metrics[seq] = metrics
        if len(self.metrics) > METRICS_KEPT:
            del self.metrics[min(self.metrics)]

    def _put_scan(self, tick: Tick, claims: list[dict[str, Any]]) -> None:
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
                clock=self._clock(tick.seq, claims),
            )
        )

    def _clock(self, seq: int, claims: list[dict[str, Any]]) -> Clock | None:
        """Lockstep: what the scan of ``seq`` lets its tick see (the gate's tocks, the
        requests that became due and the fleet's claims not sent yet), and note that it went
        out."""
        if self.sim.clock != "lockstep":
            return None
        with self._cond:
            self.gate.sent(seq)
            clock = self.gate.clock(seq)
        clock["claims"], self.claims_out = claims[self.claims_out :], len(claims)
        return Clock.model_validate(clock)

    def new_claims(self, seq: int) -> list[dict[str, Any]]:
        """Lockstep: the traffic claims of this robot's stack that became visible at ``seq``,
        each with the robot's name."""
        with self._cond:
            return [{"robot": self.robot, **claim} for claim in self.gate.claims(seq)]

    def restart(self) -> None:
        """The tick sequence starts again from 0."""
        self.late_odometry.clear()
        with self._cond:
            self.gate.reset()
        self.odom_out = -1
        self.claims_out = 0

    def state(self) -> dict[str, Any]:
        return {
            "commands_applied": self.commands_applied,
            "dropped_scans": self.dropped_scans,
            "retired": self.retired,
            "latency_ms": percentiles(self.latencies_ms),
        }


def percentiles(samples: list[float]) -> dict[str, float | int | None]:
    if not samples:
        return {"p50": None, "p99": None, "count": 0}
    p50, p99 = np.percentile(samples, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "count": len(samples)}
