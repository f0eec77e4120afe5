"""The service shell every PICO service runs in.

It parses the common flags, reads the service's section of ``--config``, opens the Zenoh session,
declares the queryable ``<ns>/<service>/state`` and, once the service is ready, the liveliness
token ``<ns>/alive/<service>``,
turns subscriptions into latest-value holders (Zenoh callbacks only decode, validate and store;
the work happens in the service's own loop), counts and logs (rate-limited) rejected messages,
and shuts down cleanly on SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import logging
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar, Generic, Literal, TypeVar

import numpy as np
import zenoh
from pydantic import BaseModel, ValidationError

from common.config import (
    StrictModel,
    did_you_mean,
    first_error,
    parse_config_object,
    read_text,
)
from common.deployment import resolve_paths
from common.keys import Keys
from common.lockstep import (
    LOCKSTEP_SERVICES,
    OUTPUTS,
    LockstepConfig,
    ProducerClock,
    Tagged,
    TockInfo,
    producer_of,
)
from common.messages import (
    Clock,
    Event,
    MessageError,
    Odometry,
    Scan,
    Tock,
    decode,
    encode,
    pack,
    unpack_map,
)
from common.roster import SERVICES
from common.session import SessionOptions, add_session_arguments, open_session, session_options

ODOM_WAIT_S = 0.05  # how long a scan waits for the odometry of its tick
READER_FIFO = 1024  # messages a reader holds between two reads
HANDLE_MS_KEPT = 100_000  # per-scan handling times kept for the state
DATA_POLL_S = 0.002  # lockstep: how often a wait looks for counted data still on its way
M = TypeVar("M", bound=BaseModel)
C = TypeVar("C", bound=StrictModel)  # a service's config model


def read_request(payload: bytes, model: type[M]) -> M | str:
    """A control request (a msgpack map) validated as ``model``, or why it is refused."""
    try:
        return model.model_validate(unpack_map(payload))
    except MessageError as exc:
        return str(exc)
    except ValidationError as exc:
        return ": ".join(first_error(exc))


def lockstep_services(text: str) -> frozenset[str]:
    """The services named by ``--lockstep a,b``, or a ValueError naming an unknown one."""
    names = frozenset(name for name in text.split(",") if name)
    for name in sorted(names - set(LOCKSTEP_SERVICES)):
        known = list(LOCKSTEP_SERVICES)
        raise ValueError(f"--lockstep: unknown service '{name}'{did_you_mean(name, known)}")
    return names


class ConfigError(ValueError):
    """A config file that cannot be used; one line naming file and key."""


class RateLimitedLog:
    """Logs each kind of message at most once per ``interval`` seconds (wall clock)."""

    def __init__(self, logger: logging.Logger, interval: float = 1.0) -> None:
        self.logger = logger
        self.interval = interval
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self._lock = threading.Lock()

    def warning(self, kind: str, text: str) -> None:
        now = time.monotonic()
        with self._lock:
            if now - self._last.get(kind, -1e9) < self.interval:
                self._suppressed[kind] = self._suppressed.get(kind, 0) + 1
                return
            self._last[kind] = now
            hidden = self._suppressed.pop(kind, 0)
        self.logger.warning("%s%s", text, f" (+{hidden} more like it)" if hidden else "")


MSGPACK = "application/msgpack"


@functools.cache
def encoding_for(type_name: str | None) -> zenoh.Encoding:
    """The Zenoh encoding put with every payload: msgpack, and as its schema the message type
    (``application/msgpack;pico.Scan``), so that a tool knows the type without a table. A
    free-form map (debug data, state, replies) is plain ``application/msgpack``."""
    return zenoh.Encoding(MSGPACK if type_name is None else f"{MSGPACK};pico.{type_name}")


class Latest(Generic[M]):
    """The newest valid message of one input, with a count of how many have arrived."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._value: M | None = None
        self.count = 0

    def put(self, value: M) -> None:
        with self._cond:
            self._value = value
            self.count += 1
            self._cond.notify_all()

    def get(self) -> M | None:
        return self._value

    def take(self, seen: int) -> tuple[int, M | None]:
        """``(count, value)``, the value only when something arrived after count ``seen``."""
        with self._cond:
            return self.count, (self._value if self.count != seen else None)

    def wait_for(self, accept: Callable[[M], bool], timeout: float) -> M | None:
        """Block up to ``timeout`` s for a latest value that ``accept`` takes; None on timeout."""
        with self._cond:
            ok = self._cond.wait_for(
                lambda: self._value is not None and accept(self._value), timeout
            )
            return self._value if ok else None


class Reader(Generic[M]):
    """The newest valid message of one input, taken from a Zenoh FIFO when it is read.

    No Python thread wakes per message, unlike a callback (which costs about 0.08 ms of CPU
    per message on a busy machine: the thread and the interpreter's lock change hands). Every
    message is decoded, and an invalid one counted, as the FIFO is drained; a full FIFO holds
    the network link up, so loops drain their readers often.
    """

    def __init__(self, subscriber: Any, read: Callable[[bytes], M | None], key: str) -> None:
        self._subscriber = subscriber
        self._read = read
        self.key = key  # relative to the namespace
        self._value: M | None = None
        self._count = 0
        self._lock = threading.Lock()  # the state queryable may read from another thread
        # exact lockstep: the messages by the tick they were computed at, shown as of the tick
        # being handled (None: the newest arrival is what counts)
        self.tagged: Tagged[M] | None = None

    def drain(self) -> None:
        with self._lock:
            while (sample := self._subscriber.try_recv()) is not None:
                message = self._read(sample.payload.to_bytes())
                if message is not None:
                    self._value, self._count = message, self._count + 1
                    if self.tagged is not None:
                        self.tagged.put(getattr(message, "seq", None), message)

    @property
    def count(self) -> int:
        """How many valid messages have arrived (in lockstep: are visible)."""
        self.drain()
        return self._count if self.tagged is None else self.tagged.count

    def get(self) -> M | None:
        self.drain()
        return self._value if self.tagged is None else self.tagged.newest()

    def take(self, seen: int) -> tuple[int, M | None]:
        """``(count, value)``, the value only when something arrived after count ``seen``."""
        count = self.count
        return count, (self.get() if count != seen else None)


class RecentTicks:
    """The last few scans and odometry readings by tick, so that a scan is handled with the
    reading of its own tick (the simulator publishes both per tick, odometry first; over a slow
    link the odometry can come late). A sequence number that goes back means the simulator was
    reset: what is kept is forgotten."""

    def __init__(self, keep_odometry: int = 64, keep_scans: int = 32) -> None:
        self._odometry: dict[int, Odometry] = {}
        self._scans: dict[int, Scan] = {}
        self._keep_odometry = keep_odometry
        self._keep_scans = keep_scans
        self._handled = -1  # the sequence number of the last scan handed out
        self._paired = -1  # exact lockstep: the tick of the last scan handed out as a pair
        self.late = False  # the last scan's own reading had not come in time
        self._cond = threading.Condition()

    def put_odometry(self, odom: Odometry) -> None:
        with self._cond:
            _keep(self._odometry, odom.seq, odom, self._keep_odometry)
            self._cond.notify_all()

    def put_scan(self, scan: Scan) -> None:
        with self._cond:
            if scan.seq < self._handled:
                self._handled = self._paired = -1
            _keep(self._scans, scan.seq, scan, self._keep_scans)
            self._cond.notify_all()

    def scan_at(self, stamp: float) -> Scan | None:
        """The kept scan taken at ``stamp`` (the tick of a pose estimate, say), if any."""
        with self._cond:
            return next((s for s in self._scans.values() if s.stamp == stamp), None)

    def at_stamp(self, stamp: float) -> Odometry | None:
        """The kept reading taken at ``stamp`` (the tick of a pose estimate, say), if any."""
        with self._cond:
            return next((o for o in self._odometry.values() if o.stamp == stamp), None)

    def next_scan(
        self, timeout: float, odometry_wait: float
    ) -> tuple[Scan, Odometry | None] | None:
        """The newest scan not handed out yet (None after ``timeout`` s without one), with the
        reading of its tick if that comes within ``odometry_wait`` s, else the newest reading.

        Once a wait has run out (odometry that comes late), the next scans do not wait but take
        the newest reading, until one finds its own tick's reading there.
        """
        with self._cond:
            if not self._cond.wait_for(lambda: self._newest_scan() > self._handled, timeout):
                return None
            seq = self._handled = self._newest_scan()
            if not self.late:
                self._cond.wait_for(lambda: seq in self._odometry, odometry_wait)
            self.late = seq not in self._odometry
            if not self.late:
                return self._scans[seq], self._odometry[seq]
            newest = max(self._odometry, default=None)
            return self._scans[seq], None if newest is None else self._odometry[newest]

    def next_pair(self, timeout: float) -> tuple[Scan, Odometry] | None:
        """The newest scan not handed out yet whose own tick's reading has come, with that
        reading; None after ``timeout`` s without one. Older scans are skipped."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._newest_pair() > self._handled, timeout):
                return None
            seq = self._handled = self._newest_pair()
            return self._scans[seq], self._odometry[seq]

    def next_in_order(
        self, timeout: float, exact: bool, odometry_wait: float | None
    ) -> tuple[Scan, tuple[Scan, Odometry | None] | None] | None:
        """Exact lockstep: the oldest scan not handed out yet, as ``(scan, pair)``, None after
        ``timeout`` s without one. The pair is that scan with the odometry reading out with it
        (its ``odom_seq``), waited for up to ``odometry_wait`` s (None: not at all); it is sure
        to come, the simulator sends it first, but a busy machine may hand it over late, and a
        pair must not depend on that. With ``exact``, the
        pair is that reading's own scan instead, None when that scan was dropped or handed
        out already (a late link: the newest complete pair, as at real time)."""
        with self._cond:
            ahead = lambda: [s for s in self._scans if s > self._handled]  # noqa: E731
            if not self._cond.wait_for(lambda: bool(ahead()), timeout):
                return None
            scan = self._scans[min(ahead())]
            tick = scan.seq
            reading = tick if scan.odom_seq is None else scan.odom_seq  # -1: none out yet
            if reading >= 0 and odometry_wait is not None:
                self._cond.wait_for(lambda: reading in self._odometry, odometry_wait)
            odom = self._odometry.get(reading)
            if not exact:
                self._handled = tick
                return scan, (scan, odom)
            own = self._scans.get(reading)
            done = self._paired
            self._handled, self._paired = tick, max(self._paired, reading)
            if own is None or odom is None or reading <= done:
                return scan, None
            return scan, (own, odom)

    def _newest_scan(self) -> int:
        return max(self._scans, default=-1)

    def _newest_pair(self) -> int:
        return max(self._scans.keys() & self._odometry.keys(), default=-1)


def _keep(kept: dict[int, Any], seq: int, value: Any, limit: int) -> None:
    """Store ``value`` under ``seq``, forgetting the oldest beyond ``limit`` and everything
    when ``seq`` goes back (a reset)."""
    if kept and seq < max(kept):
        kept.clear()
    kept[seq] = value
    if len(kept) > limit:
        del kept[min(kept)]


class EmptyConfig(StrictModel):
    """A service without parameters of its own."""


class Service(Generic[C]):
    """Base of every service: subclasses set ``name``, ``Config`` and implement ``run``.

    A service is generic over its config model ``C`` (``class SimService(Service[SimConfig])``
    with ``Config = SimConfig``), so that ``self.config`` has the subclass's type: its section
    of ``--config`` validated by ``Config``, or ``Config()`` by default.
    """

    name: ClassVar[str] = "service"
    description: ClassVar[str] = ""
    Config: type[C]  # the model of the service's section of the config file (EmptyConfig: none)

    def __init__(self, options: SessionOptions, config: C | None = None) -> None:
        self.options = options
        self.keys = Keys(options.namespace)
        self.config: C = config if config is not None else self.Config()
        self.logger = logging.getLogger(f"pico.{self.name}")
        self.log = RateLimitedLog(self.logger)
        self.stopping = threading.Event()
        self.rejected: dict[str, int] = {}
        self.errors = 0
        self._reject_lock = threading.Lock()
        self._declared: list[Any] = []
        self._debug_publishers: dict[str, zenoh.Publisher] = {}
        self._readers: list[Reader[Any]] = []
        self._tagged: dict[str, list[Reader[Any]]] = {}  # lockstep: readers by their producer
        self.sent: dict[str, int] = {}  # messages put per output key (relative), for the tocks
        self.tick = -1  # the tick being handled (the scan's seq)
        self.lockstep: LockstepConfig | None = None
        self.lockstep_timeouts = 0
        self.lockstep_wait_s = 0.0  # wall time spent waiting for producers
        self._clocks: dict[str, ProducerClock] = {}  # lockstep: producers' tocks, as relayed
        self._requests: list[dict[str, Any]] = []  # lockstep: this tick's control requests
        self._claims: list[dict[str, Any]] = []  # lockstep: this tick's traffic claims
        # lockstep: the fleet's traffic claims the clocks brought, until the service takes them
        # (kept only by a service that takes them: a fleet robot's supervisor)
        self.takes_claims = False
        self.clock_claims: list[dict[str, Any]] = []
        self._control_handler: tuple[type[BaseModel], Callable[[Any], dict[str, Any]]] | None = None
        self._waiting: list[str] = []
        self.session = open_session(options)
        self._declared.append(
            self.session.declare_queryable(self.keys.state(self.name), self._answer_state)
        )

    # --- inputs and outputs -------------------------------------------------------------
    def reject(self, key: str, reason: str) -> None:
        """Count a dropped message and log it, once per key per second."""
        with self._reject_lock:
            self.rejected[key] = self.rejected.get(key, 0) + 1
        self.log.warning(f"reject:{key}", f"dropped message on {key}: {reason}")

    def subscribe(
        self, key: str, model: type[M], on_message: Callable[[M], None] | None = None
    ) -> Latest[M]:
        """Keep the newest valid ``model`` message on ``key`` as it arrives (a loop can wait for
        it); invalid ones are counted."""
        holder: Latest[M] = Latest()
        read = self._decoder(key, model)

        def callback(sample: zenoh.Sample) -> None:
            message = read(sample.payload.to_bytes())
            if message is None:
                return
            holder.put(message)
            if on_message is not None:
                on_message(message)

        self._declared.append(self.session.declare_subscriber(key, callback))
        return holder

    def reader(self, key: str, model: type[M]) -> Reader[M]:
        """The newest valid ``model`` message on ``key``, read when the loop asks: for inputs
        that the loop looks at but does not wait for. Loops call ``drain_readers`` at least
        every 0.1 s."""
        subscriber = self.session.declare_subscriber(key, zenoh.handlers.FifoChannel(READER_FIFO))
        self._declared.append(subscriber)
        reader = Reader(subscriber, self._decoder(key, model), self.keys.relative(key))
        self._readers.append(reader)
        return reader

    def drain_readers(self) -> None:
        """Read what waits in every reader's FIFO, so that none fills up."""
        for reader in self._readers:
            reader.drain()

    def _decoder(self, key: str, model: type[M]) -> Callable[[bytes], M | None]:
        def read(payload: bytes) -> M | None:
            try:
                return decode(payload, model)
            except MessageError as exc:
                self.reject(key, str(exc))
                return None

        return read

    def publisher(self, key: str) -> Callable[[BaseModel], None]:
        """A function that encodes and publishes a message on ``key``. An output waits for
        room in a full send queue rather than drop (Zenoh's default): a grid of 100 kB can
        fill it, and the lockstep counts, as a robot's commands, must not lose the message
        after it."""
        pub = self.session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        self._declared.append(pub)
        relative = self.keys.relative(key)

        def put(message: BaseModel) -> None:
            pub.put(encode(message), encoding=encoding_for(type(message).__name__))
            self._count_sent(relative)

        return put

    def _count_sent(self, relative: str) -> None:
        """One more message out on ``relative`` (a key without the namespace), for the tocks."""
        self.sent[relative] = self.sent.get(relative, 0) + 1

    def publish_event(
        self, kind: str, text: str, stamp: float, data: dict[str, Any], keys: Keys | None = None
    ) -> None:
        """An ``Event`` on ``<ns>/event/<kind>`` (under ``keys``: a fleet's robot's, say),
        tagged with the tick being handled."""
        event = Event(stamp=stamp, kind=kind, text=text, data=data, seq=self.tick)
        self.session.put(
            (keys or self.keys).event(kind),
            encode(event),
            congestion_control=zenoh.CongestionControl.BLOCK,
            encoding=encoding_for("Event"),
        )
        self._count_sent(f"event/{kind}")

    def request(self, service: str, request: dict[str, Any]) -> None:
        """A control request to ``service`` that does not wait for its answer; in lockstep it
        goes in this tick's tock, so that it takes effect at the tick the model says."""
        if self.lockstep is not None:
            self._requests.append({"service": service, "request": request})
            return
        self.session.get(self.keys.control(service), payload=pack(request), timeout=1.0)

    def claim(self, passage: int, op: str) -> None:
        """A fleet's traffic claim (``acquire`` or ``release`` a passage) in this tick's tock:
        the simulator hands it to every robot of the fleet at the tick the model says."""
        if self.lockstep is not None:  # (at real time a fleet has no traffic table yet)
            self._claims.append({"passage": passage, "op": op})

    def on_control(self, model: type[M], handle: Callable[[M], dict[str, Any]]) -> None:
        """How this service handles a control request that comes in a scan's clock (another
        service's, relayed by the simulator at the tick the latency model says)."""
        self._control_handler = (model, handle)

    # --- exact lockstep -------------------------------------------------------------------
    def enable_lockstep(self, config: LockstepConfig, run: frozenset[str] = frozenset()) -> None:
        """Take part in exact lockstep (before ``serve``): readers show what the latency
        model makes visible at the tick being handled, each tick waits for the messages its
        clock counts, and a tock goes out after it (see ``common.lockstep``). ``run`` names
        the run's lockstep services; the simulator, which keeps the clock, waits for them."""
        self.lockstep = config
        for reader in self._readers:
            producer = producer_of(reader.key)
            if producer is not None and producer != self.name:
                reader.tagged = Tagged(config.latency(producer))
                self._tagged.setdefault(producer, []).append(reader)
        if self.name in LOCKSTEP_SERVICES:
            self._put_tock = self.publisher(self.keys.lockstep(self.name))

    def _received_from(self, producer: str) -> dict[str, int]:
        """How many messages have arrived on each key ``producer`` puts that this one reads."""
        tagged = self._tagged.get(producer, [])
        return {r.key: r.tagged.received for r in tagged if r.tagged is not None}

    def _missing(self, clock: Clock) -> list[str]:
        """The producers of which a message that ``clock`` counts has not come yet."""
        waiting = []
        for name, due in clock.tocks.items():
            mine = self._received_from(name)
            if not mine:
                continue
            known = self._clocks.setdefault(name, ProducerClock(name, 0))
            if due.seq not in known.tocks:
                known.put(TockInfo(due.seq, dict(due.sent)))
            if not known.complete(due.seq, mine):
                waiting.append(name)
        return waiting

    def begin_tick(self, tick: int, clock: Clock | None = None) -> None:
        """Exact lockstep: wait until every message that the scan's ``clock`` counts has come
        (they were sent before the tocks that let the simulator send the scan, so they are
        here or on their way), show what is visible at ``tick``, and apply the control
        requests that became due."""
        self.tick = tick
        if self.lockstep is None:
            return
        clock = clock or Clock(tocks={})
        started = time.monotonic()
        deadline = started + self.lockstep.wait_timeout_s
        while True:
            self.drain_readers()
            self._waiting = self._missing(clock)
            if not self._waiting or self.stopping.is_set():
                break
            if time.monotonic() >= deadline:
                self.lockstep_timeouts += 1
                self.log.warning(
                    "lockstep", f"tick {tick}: gave up waiting for {', '.join(self._waiting)}"
                )
                for name in self._waiting:  # what has not come by now never will
                    self._clocks[name].resync(self._received_from(name))
                break
            self.stopping.wait(DATA_POLL_S)
        self._waiting = []
        self.lockstep_wait_s += time.monotonic() - started
        for reader in self._readers:
            if reader.tagged is not None:
                reader.tagged.show(tick)
        for request in clock.requests:
            if request.get("service") == self.name and isinstance(request.get("request"), dict):
                self._apply_control(request["request"])
        if self.takes_claims:
            self.clock_claims += clock.claims

    def _apply_control(self, request: dict[str, Any]) -> None:
        if self._control_handler is None:
            return
        model, handle = self._control_handler
        parsed = read_request(pack(request), model)
        if isinstance(parsed, str):
            self.reject(self.keys.control(self.name), parsed)
        else:
            handle(parsed)

    def end_tick(self, state: str | None = None) -> None:
        """Exact lockstep: say that the tick being handled is done, with what was sent."""
        if self.lockstep is None or self.name not in LOCKSTEP_SERVICES:
            return
        sent = {k: n for k, n in self.sent.items() if k in OUTPUTS[self.name]}
        tock = Tock(
            service=self.name,
            seq=self.tick,
            sent=sent,
            requests=self._requests,
            claims=self._claims,
            state=state,
        )
        self._requests, self._claims = [], []
        self._put_tock(tock)

    def say_ready(self) -> None:
        """Exact lockstep: a tock of tick -1, until the first scan comes. The simulator sends
        tick 0 only once it has one from every service of the run: then the declarations
        made before it (the scan's subscriber) have reached it too."""
        if self.lockstep is not None and self.name in LOCKSTEP_SERVICES:
            self._put_tock(Tock(service=self.name, seq=-1, sent={}))

    def lockstep_reset(self) -> None:
        """The simulator went back to tick 0: forget what was heard of the other run."""
        self._clocks.clear()
        for reader in self._readers:
            if reader.tagged is not None:
                reader.tagged.reset()

    def publish_debug(self, topic: str, data: dict[str, Any]) -> None:
        """Free-form data for the viewer on ``<ns>/debug/<service>/<topic>``, if anyone listens."""
        if self.debug_wanted(topic):
            self._debug_publisher(topic).put(pack(data), encoding=encoding_for(None))

    def debug_wanted(self, topic: str) -> bool:
        """Whether anyone listens to ``<ns>/debug/<service>/<topic>``: debug data that nobody
        reads need not be made (every tick's work counts in lockstep)."""
        status = self._debug_publisher(topic).matching_status
        return bool(getattr(status, "matching", status))  # a MatchingStatus; the stubs say bool

    def _debug_publisher(self, topic: str) -> zenoh.Publisher:
        publisher = self._debug_publishers.get(topic)
        if publisher is None:
            publisher = self.session.declare_publisher(self.keys.debug(self.name, topic))
            self._debug_publishers[topic] = publisher
            self._declared.append(publisher)
        return publisher

    def requests(self, key: str) -> zenoh.Queryable[Any]:
        """A queryable whose queries wait in a FIFO for the service loop to answer."""
        queryable = self.session.declare_queryable(key, zenoh.handlers.FifoChannel(64))
        self._declared.append(queryable)
        return queryable

    def answer_requests(
        self,
        queryable: zenoh.Queryable[Any],
        key: str,
        model: type[M],
        handle: Callable[[M], dict[str, Any]],
    ) -> None:
        """Answer every waiting request: its payload (a msgpack map) validated as ``model`` and
        passed to ``handle``, whose map is the reply; a bad request is counted and answered with
        ``{"ok": False, "error": ...}``."""
        while (query := queryable.try_recv()) is not None:
            request = read_request(query.payload.to_bytes() if query.payload else b"\x80", model)
            if isinstance(request, str):
                self.reject(key, request)
                query.reply(key, pack({"ok": False, "error": request}), encoding=encoding_for(None))
                continue
            query.reply(key, pack(handle(request)), encoding=encoding_for(None))

    # --- state ----------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """The live state map; subclasses extend it (must be cheap and never block)."""
        with self._reject_lock:
            rejected = dict(self.rejected)
        base: dict[str, Any] = {
            "service": self.name,
            "rejected": rejected,
            "rejected_total": sum(rejected.values()),
            "errors": self.errors,
        }
        if self.lockstep is not None:
            base["lockstep"] = {
                "tick": self.tick,
                "waiting_for": list(self._waiting),
                "timeouts": self.lockstep_timeouts,
                "waited_s": round(self.lockstep_wait_s, 3),
            }
        return base

    def _answer_state(self, query: zenoh.Query) -> None:
        try:
            payload = pack(self.state())
        except Exception as exc:  # a state bug must not take the service down
            payload = pack({"service": self.name, "error": f"state failed: {exc}"})
        # on its own key, not the query's: replies to `<ns>/*/state` are consolidated by key
        query.reply(self.keys.state(self.name), payload, encoding=encoding_for(None))

    # --- life cycle -----------------------------------------------------------------------
    def serve(self) -> None:
        """Announce the service and run its loop until ``stop()``.

        The liveliness token goes out only now, after every subscription and queryable of the
        subclass: whoever sees the token can rely on all of them being in place.
        """
        self._declared.append(self.session.liveliness().declare_token(self.keys.alive(self.name)))
        self.run()

    def run(self) -> None:
        """The service loop; must return soon after ``self.stopping`` is set. The wait is timed:
        a SIGTERM that lands on one of Zenoh's threads only flags the main thread, and an
        endless wait would sleep through its handler."""
        while not self.stopping.wait(0.2):
            pass

    def stop(self) -> None:
        self.stopping.set()

    def close(self) -> None:
        for entity in reversed(self._declared):
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
        self._declared.clear()
        self.session.close()

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        """Flags of this service beyond the common ones."""

    @classmethod
    def from_args(cls, args: argparse.Namespace, options: SessionOptions, config: C) -> Service[C]:
        """Build the service from parsed flags; subclasses with flags override this."""
        return cls(options, config)

    @classmethod
    def parser(cls) -> argparse.ArgumentParser:
        parser = argparse.ArgumentParser(
            prog=f"python -m services.{cls.name}", description=cls.description
        )
        add_session_arguments(parser)
        parser.add_argument(
            "--config",
            type=Path,
            help="JSON or YAML file with a 'zenoh', a 'lockstep' and per-service sections",
        )
        parser.add_argument(
            "--log-level", default="INFO", help="DEBUG, INFO, WARNING (default INFO)"
        )
        parser.add_argument(
            "--lockstep",
            nargs="?",
            const="",
            default=None,
            metavar="SERVICES",
            help="exact lockstep: every tick in order, inputs as the config's lockstep section "
            "says (for a simulator in --clock lockstep); SERVICES, comma-separated, are the "
            "run's lockstep services, waited for from the first tick (others once they are seen)",
        )
        cls.add_arguments(parser)
        return parser

    @classmethod
    def main(cls, argv: Sequence[str] | None = None) -> int:
        """Parse flags, run until SIGINT/SIGTERM, close. Exit 2 on bad arguments or config."""
        args = cls.parser().parse_args(argv)
        logging.basicConfig(
            level=args.log_level.upper(),
            format=f"{cls.name}: %(levelname)s %(message)s",
            stream=sys.stderr,
        )
        try:
            zenoh_section, config = load_config(args.config, cls.name, cls.Config)
            lockstep = load_config(args.config, "lockstep", LockstepConfig)[1]
            run = None if args.lockstep is None else lockstep_services(args.lockstep)
            options = session_options(args, zenoh_section)
        except (ConfigError, ValueError) as exc:
            print(f"{cls.name}: {exc}", file=sys.stderr)
            return 2
        try:
            service = cls.from_args(args, options, config)
            if run is not None:
                service.enable_lockstep(lockstep, run)
        except (ValueError, OSError) as exc:
            print(f"{cls.name}: {exc}", file=sys.stderr, flush=True)
            os._exit(2)  # a session the half-made service opened must not keep the process up
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: service.stop())
        try:
            service.serve()
        finally:
            service.close()
        return 0


def load_config(path: Path | None, service: str, model: type[M]) -> tuple[dict[str, Any], M]:
    """The ``zenoh`` section (relative files taken from the file's folder) and the validated
    section of ``service`` from a stack config file."""
    if path is None:
        return {}, model()
    data = parse_config_object(
        read_text(path, "config", ConfigError), str(path), "config file", ConfigError
    )
    known = ["zenoh", "lockstep", *SERVICES]
    for key in data:
        comment = isinstance(key, str) and key.startswith("_")  # as in every section
        if key not in known and not comment:  # (YAML may give a key that is not a string: `on:`)
            raise ConfigError(f"{path}: unknown section '{key}'{did_you_mean(str(key), known)}")
    zenoh_section = data.get("zenoh", {})
    if not isinstance(zenoh_section, dict):
        raise ConfigError(f"{path}: zenoh: must be an object of Zenoh config keys")
    zenoh_section = resolve_paths(zenoh_section, path.parent)  # its files, from its folder
    try:
        config = model.model_validate(data.get(service, {}))
    except ValidationError as exc:
        where, problem = first_error(exc)
        raise ConfigError(f"{path}: {service}{'.' + where if where else ''}: {problem}") from None
    return zenoh_section, config


class ScanService(Service[C]):
    """A service that works once per scan, with the odometry reading of the same tick.

    It always handles the newest scan: when it falls behind, it skips scans rather than queue.
    ``odometry`` says how a scan gets its reading:

    - ``"exact"``: only scans whose own tick's reading has come are handled (a pose estimate
      needs both of one tick);
    - ``"newest"``: each scan at once, with the newest reading when its own one is late (a
      controller must answer every scan);
    - ``"none"``: no odometry at all (``on_scan`` gets None); each subscription costs CPU on
      every tick.
    """

    odometry: ClassVar[Literal["exact", "newest", "none"]] = "newest"

    def __init__(self, options: SessionOptions, config: C | None = None) -> None:
        super().__init__(options, config)
        self.ticks = RecentTicks()
        self.handle_ms: deque[float] = deque(maxlen=HANDLE_MS_KEPT)
        self.subscribe(self.keys.scan, Scan, on_message=self.ticks.put_scan)
        if self.odometry != "none":
            self.subscribe(self.keys.odom, Odometry, on_message=self.ticks.put_odometry)

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        """Handle one scan; ``odom`` is the reading of its tick (or the newest, or None)."""
        raise NotImplementedError

    def between_scans(self) -> None:
        """Called at least every 0.1 s whether scans come or not (control requests, say)."""

    def run(self) -> None:
        if self.lockstep is not None:
            self._run_lockstep()
            return
        while not self.stopping.is_set():
            if self.odometry == "exact":
                pair: tuple[Scan, Odometry | None] | None = self.ticks.next_pair(timeout=0.1)
            else:
                wait = ODOM_WAIT_S if self.odometry == "newest" else 0.0
                pair = self.ticks.next_scan(timeout=0.1, odometry_wait=wait)
            self.drain_readers()
            self.between_scans()
            if pair is None:
                continue
            scan, odom = pair
            self.tick = scan.seq
            self._handle_scan(scan, odom)

    def _handle_scan(self, scan: Scan, odom: Odometry | None) -> None:
        started = time.perf_counter()
        try:
            self.on_scan(scan, odom)
        except Exception as exc:  # one bad scan must not take the service down
            self.errors += 1
            self.log.warning("on_scan", f"scan {scan.seq} failed: {type(exc).__name__}: {exc}")
        self.handle_ms.append((time.perf_counter() - started) * 1000)

    def state(self) -> dict[str, Any]:
        """Adds the wall time a scan takes to handle (what ``pico bench latency`` reads)."""
        times = np.array(list(self.handle_ms)) if self.handle_ms else None
        timing = None
        if times is not None:
            p50, p99 = np.percentile(times, [50, 99])
            timing = {
                "p50": float(p50), "p99": float(p99), "max": float(times.max()),
                "mean": float(times.mean()),
            }  # fmt: skip
        return {**super().state(), "handle_ms": timing, "handled": len(self.handle_ms)}

    def tock_state(self) -> str | None:
        """What the tock of this tick says of the service's state (the supervisor's FSM)."""
        return None

    def _run_lockstep(self) -> None:
        """Every tick in order: wait for what is due, handle the scan, say it is done."""
        exact = self.odometry == "exact"
        while not self.stopping.is_set():
            assert self.lockstep is not None
            wait = None if self.odometry == "none" else self.lockstep.wait_timeout_s
            if self.tick < 0:
                self.say_ready()
            got = self.ticks.next_in_order(timeout=0.1, exact=exact, odometry_wait=wait)
            self.drain_readers()
            self.between_scans()
            if got is None:
                continue
            scan_of_tick, pair = got
            if scan_of_tick.seq <= self.tick:
                self.lockstep_reset()
            self.begin_tick(scan_of_tick.seq, scan_of_tick.clock)
            if pair is not None:
                scan, odom = pair
                self._handle_scan(scan, None if self.odometry == "none" else odom)
            self.end_tick(self.tock_state())
