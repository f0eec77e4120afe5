"""``pico record``, ``pico replay``, ``pico info`` and ``pico foxglove``: PICO's messages into an
MCAP file or a live Foxglove connection, and a recording published again.

A recording holds, for each key, a JSON channel with every message as it came (topic: the key,
schema ``pico.<Type>``; ``pico replay`` turns it back into the same msgpack bytes), and the
Foxglove channels that ``pico.foxglove_bridge`` makes of them (``/scan``, ``/tf``, ``/map``,
``/world``, ``/plan``, ``/pose``, ``/goal``, ``/log``). Log times are simulated time.
"""

from __future__ import annotations

import argparse
import json
import queue
import struct
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import foxglove
import msgpack
import zenoh
from foxglove.websocket import ChannelView, Client, ServerListener
from mcap.exceptions import McapError
from mcap.reader import make_reader

from common.keys import DATA_KEYS, Keys
from common.service import encoding_for
from common.world import World, WorldError
from pico import mcap_picture
from pico.foxglove_bridge import VIEWS, Bridge, from_json
from pico.operator import connected
from worlds import load_world

VIEW_KEYS = "debug/viewer/*"  # the viewer's live views, JPEG


class Feed:
    """The samples of ``keys`` (key expressions under the namespace), minus those ``exclude``
    matches, handed to ``bridge`` in a thread of its own; the subscribers only queue them."""

    def __init__(
        self,
        session: zenoh.Session,
        bridge: Bridge,
        keys: Sequence[str],
        exclude: Sequence[str] = (),
        limit: int = 0,
    ) -> None:
        self.bridge = bridge
        self.limit = limit  # stop after this many messages (0: no limit)
        self.full = threading.Event()
        self.taken = 0
        prefix = bridge.prefix
        self._exclude = [zenoh.KeyExpr(prefix + pattern.strip("/")) for pattern in exclude]
        self._samples: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self._stopping = threading.Event()
        self._session = session
        self._subscribers: dict[str, Any] = {}
        for key in keys:
            self.add(key)
        self._thread = threading.Thread(target=self._drain, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while not (self._stopping.is_set() and self._samples.empty()):
            try:
                key, payload = self._samples.get(timeout=0.1)
            except queue.Empty:
                continue
            if self.full.is_set() or any(e.includes(zenoh.KeyExpr(key)) for e in self._exclude):
                continue
            try:
                self.bridge.handle(key, payload)
            except (ValueError, TypeError, OverflowError):  # a message no channel can hold
                self.bridge.dropped += 1
                continue
            self.taken += 1
            if self.taken == self.limit:
                self.full.set()

    def add(self, key: str) -> None:
        """Listen to one more key expression (under the namespace)."""
        if key not in self._subscribers:
            self._subscribers[key] = self._session.declare_subscriber(
                self.bridge.prefix + key.strip("/"),
                lambda s: self._samples.put((str(s.key_expr), s.payload.to_bytes())),
            )

    def remove(self, key: str) -> None:
        subscriber = self._subscribers.pop(key, None)
        if subscriber is not None:
            subscriber.undeclare()

    def stop(self) -> None:
        """Stop listening and hand over what is still queued."""
        for key in list(self._subscribers):
            self.remove(key)
        self._stopping.set()
        self._thread.join()


class Recorder:
    """PICO's messages under ``namespace`` into the MCAP file ``path``, until ``stop()``."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        path: Path,
        *,
        world: World | None = None,
        keys: Sequence[str] = DATA_KEYS,
        exclude: Sequence[str] = (),
        limit: int = 0,
    ) -> None:
        context = foxglove.Context()
        self._writer = foxglove.open_mcap(Path(path), allow_overwrite=True, context=context)
        self.bridge = Bridge(context, namespace, world)
        self.feed = Feed(session, self.bridge, keys, exclude, limit)

    @property
    def channels(self) -> int:
        return len(self.bridge.raw)

    def stop(self) -> int:
        """Write what is still queued, close the file; the number of messages recorded."""
        self.feed.stop()
        self._writer.close()
        return self.feed.taken


class ViewDemand(ServerListener):
    """A Foxglove server listener: the feed takes the viewer's views (which the viewer draws
    only while someone takes them) only while a client subscribes to one of them."""

    def __init__(self) -> None:
        self.feed: Feed | None = None
        self.subscribed = 0
        self._lock = threading.Lock()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        if channel.topic in VIEWS.values():
            with self._lock:
                self.subscribed += 1
                if self.subscribed == 1 and self.feed is not None:
                    self.feed.add(VIEW_KEYS)

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        if channel.topic in VIEWS.values():
            with self._lock:
                self.subscribed -= 1
                if self.subscribed == 0 and self.feed is not None:
                    self.feed.remove(VIEW_KEYS)


class LiveView:
    """The same channels served over Foxglove's WebSocket protocol at ``host:port``; nothing is
    converted or sent for a channel that no connected client subscribes to."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        host: str,
        port: int,
        *,
        world: World | None = None,
        keys: Sequence[str] = DATA_KEYS,
    ) -> None:
        context = foxglove.Context()
        self.bridge = Bridge(context, namespace, world)  # its channels, before any client
        demand = ViewDemand()
        self.server = foxglove.start_server(
            name="PICO", host=host, port=port, context=context, server_listener=demand
        )
        self.feed = Feed(session, self.bridge, keys)
        demand.feed = self.feed

    @property
    def port(self) -> int:
        return int(self.server.port)

    def stop(self) -> None:
        self.feed.stop()
        self.server.stop()


def host_port(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``[HOST:]PORT`` as ``(host, port)``; ValueError naming the text when it is not one."""
    host, _, port = text.rpartition(":")
    if not port.isdigit() or not 0 <= int(port) < 65536:
        raise ValueError(f"{text!r} is not [HOST:]PORT")
    return host or default_host, int(port)


def world_of(session: zenoh.Session, namespace: str, name: str | None) -> World | None:
    """The world to draw: ``name`` (a file or shipped name), else the running simulator's, if it
    is a shipped one; None (no walls drawn, said on stderr) when neither loads."""
    if name is None:
        replies = list(session.get(Keys(namespace).state("sim"), timeout=2.0))
        for reply in replies:
            if reply.ok is not None:
                name = msgpack.unpackb(reply.ok.payload.to_bytes()).get("world")
        if name is None:
            return None
    try:
        return load_world(name)
    except (WorldError, OSError) as exc:
        print(f"pico: the world's walls are not drawn ({exc})", file=sys.stderr)
        return None


def writable(path: Path, what: str) -> Path:
    """``path`` if a file can be made there; ValueError naming it otherwise."""
    if not path.parent.is_dir():
        raise ValueError(f"{what}: {path}: no such folder {path.parent}")
    if path.is_dir():
        raise ValueError(f"{what}: {path} is a folder")
    return path


def checked_keys(namespace: str, patterns: Sequence[str], what: str) -> list[str]:
    """``patterns`` if each is a key expression under the namespace; ValueError naming the
    first that is not (``tru*``: Zenoh wants ``tru$*``)."""
    for pattern in patterns:
        try:
            zenoh.KeyExpr(f"{namespace}/{pattern.strip('/')}")
        except zenoh.ZError as exc:
            reason = str(exc).split(" at /")[0]
            raise ValueError(f"{what}: {pattern!r} is not a key expression ({reason})") from None
    return list(patterns)


def record(args: argparse.Namespace) -> int:
    """Write PICO's messages to ``args.file`` until Ctrl-C, ``--duration`` seconds or
    ``--count`` messages."""
    try:
        keys = checked_keys(args.namespace, args.keys or DATA_KEYS, "KEYS")
        checked_keys(args.namespace, args.exclude, "--exclude")
        writable(Path(args.file), "FILE")
    except ValueError as exc:
        print(f"pico: {exc}", file=sys.stderr)
        return 2
    with connected(args) as session:
        world = world_of(session, args.namespace, args.world)
        recorder = Recorder(
            session, args.namespace, Path(args.file), world=world, keys=keys,
            exclude=args.exclude, limit=args.count,
        )  # fmt: skip
        end = time.monotonic() + args.duration if args.duration else float("inf")
        try:
            while time.monotonic() < end and not recorder.feed.full.wait(0.05):
                pass
        except KeyboardInterrupt:
            pass
        finally:
            written = recorder.stop()
    print(f"pico record: {written} messages on {recorder.channels} keys in {args.file}")
    return 0 if written else 1


def serve(args: argparse.Namespace) -> int:
    """``pico foxglove``: the live channels of a running stack at ``--port`` until Ctrl-C."""
    with connected(args) as session:
        world = world_of(session, args.namespace, args.world)
        try:
            live = LiveView(session, args.namespace, args.host, args.port, world=world)
        except RuntimeError as exc:
            print(f"pico: --port {args.port}: {exc}", file=sys.stderr)
            return 1
        print(
            f"pico foxglove: ws://{args.host}:{live.port} (in Foxglove: Open connection, Foxglove"
            " WebSocket); Ctrl-C stops",
            flush=True,
        )
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            live.stop()
    return 0


MCAP_MAGIC = b"\x89MCAP0\r\n"


def mcap_file(path: Path) -> Path:
    """``path`` if it starts as an MCAP file does; McapError otherwise."""
    with path.open("rb") as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise McapError("it does not start with MCAP's magic bytes")
    return path


def replayable(channel: Any) -> bool:
    """Whether a recorded channel holds PICO's own messages (not a Foxglove channel)."""
    return bool(channel.message_encoding == "json" and not channel.topic.startswith("/"))


def replay(args: argparse.Namespace) -> int:
    """Publish the PICO messages of ``args.file`` again, in order, with their timing over
    ``--speed``."""
    path = Path(args.file)
    if not path.is_file():
        print(f"pico: {path}: no such recording", file=sys.stderr)
        return 2
    try:
        mcap_file(path)
        return _replay(args, path)
    except (McapError, struct.error) as exc:
        print(f"pico: {path}: not a readable MCAP file ({exc})", file=sys.stderr)
        return 2


def _replay(args: argparse.Namespace, path: Path) -> int:
    sent = 0
    with connected(args) as session, path.open("rb") as stream:
        first_log: int | None = None
        started = time.monotonic()
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            if not replayable(channel):
                continue
            typed = schema is not None and schema.name not in ("", "pico.Message")
            encoding = encoding_for(schema.name.removeprefix("pico.") if schema and typed else None)
            first_log = message.log_time if first_log is None else first_log
            due = started + (message.log_time - first_log) / 1e9 / args.speed
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            payload = msgpack.packb(from_json(json.loads(message.data)))
            # the messages of a tick go out together: wait for room rather than drop one
            session.put(
                channel.topic,
                payload,
                encoding=encoding,
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            sent += 1
    print(f"pico replay: {sent} messages from {path}")
    return 0


def summary_rows(path: Path) -> tuple[float, list[tuple[str, str, int]]]:
    """A recording's duration (s, by log time) and ``(topic, schema, count)`` per channel."""
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    if summary is None or summary.statistics is None:
        raise McapError("no summary section (was the recording closed?)")
    stats = summary.statistics
    span = stats.message_end_time - stats.message_start_time
    duration = span / 1e9 if stats.message_count else 0.0
    rows = []
    for channel_id, channel in sorted(summary.channels.items(), key=lambda c: c[1].topic):
        schema = summary.schemas.get(channel.schema_id)
        name = schema.name if schema is not None else "(none)"
        rows.append((channel.topic, name, stats.channel_message_counts.get(channel_id, 0)))
    return duration, rows


def info(args: argparse.Namespace) -> int:
    """``pico info F.mcap``: channels, message counts and the duration of a recording."""
    path = Path(args.file)
    try:
        duration, rows = summary_rows(path)
    except (FileNotFoundError, IsADirectoryError):
        print(f"pico: {path}: no such recording", file=sys.stderr)
        return 2
    except (McapError, ValueError) as exc:
        print(f"pico: {path}: not a readable MCAP file ({exc})", file=sys.stderr)
        return 2
    if args.picture is not None:
        try:
            drawn = mcap_picture.picture(path, args.picture, args.at)
        except (OSError, cv2.error) as exc:
            print(f"pico: --picture: {exc}", file=sys.stderr)
            return 2
        print(f"pico info: the scene at {drawn:.2f} s drawn in {args.picture}")
    total = sum(count for _, _, count in rows)
    print(f"{path}: {total} messages on {len(rows)} channels, {duration:.2f} s")
    width = max((len(topic) for topic, _, _ in rows), default=5)
    print(f"{'topic':<{width}}  {'schema':<22} {'count':>7} {'rate Hz':>8}")
    for topic, schema, count in rows:
        rate = f"{count / duration:.1f}" if duration > 0 else "-"
        print(f"{topic:<{width}}  {schema:<22} {count:>7} {rate:>8}")
    return 0
