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
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar, Generic, Literal, TypeVar

import zenoh
from pydantic import BaseModel, ValidationError

from common.config import StrictModel, did_you_mean, first_error, parse_json_object, read_text
from common.keys import Keys
from common.messages import MessageError, Odometry, Scan, decode, encode, pack, unpack_map
from common.session import SessionOptions, add_session_arguments, open_session, session_options
from common.world import World, load_world
from worlds import DEFAULT_WORLD

ODOM_WAIT_S = 0.05  # how long a scan waits for the odometry of its tick
READER_FIFO = 1024  # messages a reader holds between two reads
SERVICE_NAMES = ("sim", "localizer", "mapper", "planner", "controller", "supervisor", "viewer")
M = TypeVar("M", bound=BaseModel)


def read_request(payload: bytes, model: type[M]) -> M | str:
    """A control request (a msgpack map) validated as ``model``, or why it is refused."""
    try:
        return model.model_validate(unpack_map(payload))
    except MessageError as exc:
        return str(exc)
    except ValidationError as exc:
        return ": ".join(first_error(exc))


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

    def __init__(self, subscriber: Any, read: Callable[[bytes], M | None]) -> None:
        self._subscriber = subscriber
        self._read = read
        self._value: M | None = None
        self._count = 0
        self._lock = threading.Lock()  # the state queryable may read from another thread

    def drain(self) -> None:
        with self._lock:
            while (sample := self._subscriber.try_recv()) is not None:
                message = self._read(sample.payload.to_bytes())
                if message is not None:
                    self._value, self._count = message, self._count + 1

    @property
    def count(self) -> int:
        """How many valid messages have arrived."""
        self.drain()
        return self._count

    def get(self) -> M | None:
        self.drain()
        return self._value

    def take(self, seen: int) -> tuple[int, M | None]:
        """``(count, value)``, the value only when something arrived after count ``seen``."""
        self.drain()
        return self._count, (self._value if self._count != seen else None)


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
        self.late = False  # the last scan's own reading had not come in time
        self._cond = threading.Condition()

    def put_odometry(self, odom: Odometry) -> None:
        with self._cond:
            _keep(self._odometry, odom.seq, odom, self._keep_odometry)
            self._cond.notify_all()

    def put_scan(self, scan: Scan) -> None:
        with self._cond:
            if scan.seq < self._handled:
                self._handled = -1
            _keep(self._scans, scan.seq, scan, self._keep_scans)
            self._cond.notify_all()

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


class Service:
    """Base of every service: subclasses set ``name``, ``Config`` and implement ``run``."""

    name: ClassVar[str] = "service"
    description: ClassVar[str] = ""
    Config: ClassVar[type[StrictModel]] = EmptyConfig

    def __init__(self, options: SessionOptions, config: StrictModel | None = None) -> None:
        self.options = options
        self.keys = Keys(options.namespace)
        self.config = config if config is not None else self.Config()
        self.logger = logging.getLogger(f"pico.{self.name}")
        self.log = RateLimitedLog(self.logger)
        self.stopping = threading.Event()
        self.rejected: dict[str, int] = {}
        self.errors = 0
        self._reject_lock = threading.Lock()
        self._declared: list[Any] = []
        self._debug_publishers: dict[str, zenoh.Publisher] = {}
        self._readers: list[Reader[Any]] = []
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
        reader = Reader(subscriber, self._decoder(key, model))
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
        """A function that encodes and publishes a message on ``key``."""
        pub = self.session.declare_publisher(key)
        self._declared.append(pub)

        def put(message: BaseModel) -> None:
            pub.put(encode(message))

        return put

    def publish_debug(self, topic: str, data: dict[str, Any]) -> None:
        """Free-form data for the viewer on ``<ns>/debug/<service>/<topic>``, if anyone listens."""
        if self.debug_wanted(topic):
            self._debug_publisher(topic).put(pack(data))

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
                query.reply(key, pack({"ok": False, "error": request}))
                continue
            query.reply(key, pack(handle(request)))

    # --- state ----------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """The live state map; subclasses extend it (must be cheap and never block)."""
        with self._reject_lock:
            rejected = dict(self.rejected)
        return {
            "service": self.name,
            "rejected": rejected,
            "rejected_total": sum(rejected.values()),
            "errors": self.errors,
        }

    def _answer_state(self, query: zenoh.Query) -> None:
        try:
            payload = pack(self.state())
        except Exception as exc:  # a state bug must not take the service down
            payload = pack({"service": self.name, "error": f"state failed: {exc}"})
        # on its own key, not the query's: replies to `<ns>/*/state` are consolidated by key
        query.reply(self.keys.state(self.name), payload)

    # --- life cycle -----------------------------------------------------------------------
    def serve(self) -> None:
        """Announce the service and run its loop until ``stop()``.

        The liveliness token goes out only now, after every subscription and queryable of the
        subclass: whoever sees the token can rely on all of them being in place.
        """
        self._declared.append(self.session.liveliness().declare_token(self.keys.alive(self.name)))
        self.run()

    def run(self) -> None:
        """The service loop; must return soon after ``self.stopping`` is set."""
        self.stopping.wait()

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
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: StrictModel
    ) -> Service:
        """Build the service from parsed flags; subclasses with flags override this."""
        return cls(options, config)

    @classmethod
    def parser(cls) -> argparse.ArgumentParser:
        parser = argparse.ArgumentParser(
            prog=f"python -m services.{cls.name}", description=cls.description
        )
        add_session_arguments(parser)
        parser.add_argument(
            "--config", type=Path, help="JSON file with a 'zenoh' and per-service sections"
        )
        parser.add_argument(
            "--log-level", default="INFO", help="DEBUG, INFO, WARNING (default INFO)"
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
            options = session_options(args, zenoh_section)
        except (ConfigError, ValueError) as exc:
            print(f"{cls.name}: {exc}", file=sys.stderr)
            return 2
        try:
            service = cls.from_args(args, options, config)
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


def load_config(
    path: Path | None, service: str, model: type[StrictModel]
) -> tuple[dict[str, Any], StrictModel]:
    """The ``zenoh`` section and the validated section of ``service`` from a stack config file."""
    if path is None:
        return {}, model()
    data = parse_json_object(
        read_text(path, "config", ConfigError), str(path), "config file", ConfigError
    )
    known = ["zenoh", *SERVICE_NAMES]
    for key in data:
        if key not in known:
            raise ConfigError(f"{path}: unknown section '{key}'{did_you_mean(key, known)}")
    zenoh_section = data.get("zenoh", {})
    if not isinstance(zenoh_section, dict):
        raise ConfigError(f"{path}: zenoh: must be an object of Zenoh config keys")
    try:
        config = model.model_validate(data.get(service, {}))
    except ValidationError as exc:
        where, problem = first_error(exc)
        raise ConfigError(f"{path}: {service}{'.' + where if where else ''}: {problem}") from None
    return zenoh_section, config


class ScanService(Service):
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

    def __init__(self, options: SessionOptions, config: StrictModel | None = None) -> None:
        super().__init__(options, config)
        self.ticks = RecentTicks()
        self.subscribe(self.keys.scan, Scan, on_message=self.ticks.put_scan)
        if self.odometry != "none":
            self.subscribe(self.keys.odom, Odometry, on_message=self.ticks.put_odometry)

    def on_scan(self, scan: Scan, odom: Odometry | None) -> None:
        """Handle one scan; ``odom`` is the reading of its tick (or the newest, or None)."""
        raise NotImplementedError

    def between_scans(self) -> None:
        """Called at least every 0.1 s whether scans come or not (control requests, say)."""

    def run(self) -> None:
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
            try:
                self.on_scan(scan, odom)
            except Exception as exc:  # one bad scan must not take the service down
                self.errors += 1
                self.log.warning("on_scan", f"scan {scan.seq} failed: {type(exc).__name__}: {exc}")


class MapScanService(ScanService):
    """A per-scan service that works on the robot's map, named by ``--world``."""

    def __init__(
        self, options: SessionOptions, config: StrictModel | None = None, *, world: World
    ) -> None:
        super().__init__(options, config)
        self.world = world

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--world", default=DEFAULT_WORLD, help="map file or shipped name (default: hospital)"
        )

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: StrictModel
    ) -> Service:
        return cls(options, config, world=load_world(args.world))


class Placeholder(Service):
    """A service that is not built yet: it idles with its token and state so the stack starts."""

    def state(self) -> dict[str, Any]:
        return {**super().state(), "implemented": False}


def placeholder_main(name: str) -> int:
    """``python -m services.<name>`` for a service that is not implemented yet."""
    cls: type[Placeholder] = type(
        f"{name.title()}Placeholder",
        (Placeholder,),
        {"name": name, "description": f"PICO {name} (not implemented yet: idles)"},
    )
    return cls.main()
