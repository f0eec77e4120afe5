"""``pico record FILE.mcap`` and ``pico replay FILE.mcap``: every message under the namespace, kept
in an MCAP file that Foxglove opens, and published again with its timing.

Each key is an MCAP channel with message encoding ``json`` and a JSON schema named after the
message type (``pico.Scan``, ``pico.Pose``, ...; ``pico.Message`` for debug data and the rest).
A msgpack payload becomes JSON as it is, except that bytes (the ``data`` of the wire arrays,
``{dtype, shape, data}``) become ``{"base64": ...}``; replay turns the JSON back into the same
msgpack bytes.
"""

from __future__ import annotations

import argparse
import base64
import json
import queue
import sys
import threading
import time
from pathlib import Path
from typing import Any

import msgpack
from mcap.reader import make_reader
from mcap.writer import Writer

from common import messages
from pico.operator import connected

TYPES = {
    "scan": "Scan", "odom": "Odometry", "truth": "Pose", "pose": "PoseEstimate", "grid": "Grid",
    "goal": "Goal", "path": "Path", "cmd_vel": "Twist", "speak": "Speak",
}  # fmt: skip
ARRAY_SCHEMA = {
    "type": "object",
    "properties": {
        "dtype": {"type": "string"},
        "shape": {"type": "array", "items": {"type": "integer"}},
        "data": {"type": "object", "properties": {"base64": {"type": "string"}}},
    },
}


def to_json(value: Any) -> Any:
    """A decoded msgpack value as JSON-ready data (bytes as ``{"base64": ...}``)."""
    if isinstance(value, bytes):
        return {"base64": base64.b64encode(value).decode()}
    if isinstance(value, dict):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [to_json(v) for v in value]
    return value


def from_json(value: Any) -> Any:
    """The inverse of ``to_json``."""
    if isinstance(value, dict):
        if set(value) == {"base64"}:
            return base64.b64decode(value["base64"])
        return {k: from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_json(v) for v in value]
    return value


def schema_of(relative_key: str) -> tuple[str, dict[str, Any]]:
    """The schema name and JSON schema for a key under the namespace."""
    name = TYPES.get(relative_key) or ("Event" if relative_key.startswith("event/") else "")
    model = getattr(messages, name, None) if name else None
    if model is None:
        return "pico.Message", {"type": "object", "title": "pico.Message"}
    fields = {}
    for field, info in model.model_fields.items():
        annotation = str(info.annotation)
        if "ndarray" in annotation:
            fields[info.alias or field] = ARRAY_SCHEMA
        elif info.annotation in (float, int, bool, str):
            kind = {float: "number", int: "integer", bool: "boolean", str: "string"}
            fields[info.alias or field] = {"type": kind[info.annotation]}  # type: ignore[index]
        else:
            fields[info.alias or field] = {}
    return f"pico.{name}", {"type": "object", "title": f"pico.{name}", "properties": fields}


class Recorder:
    """Every message under ``namespace`` into the MCAP file ``path``, from now until ``stop()``.

    The subscriber only queues what arrives; a thread of its own converts and writes it.
    """

    def __init__(self, session: Any, namespace: str, path: Path, limit: int = 0) -> None:
        self.prefix = f"{namespace}/"
        self.limit = limit  # stop after this many messages (0: no limit)
        self.full = threading.Event()
        self.written = 0
        self._samples: queue.Queue[tuple[str, bytes, int]] = queue.Queue()
        self._stream = Path(path).open("wb")  # noqa: SIM115 (closed by stop())
        self._writer = Writer(self._stream)
        self._writer.start(profile="", library="pico")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._stopping = threading.Event()
        self._subscriber = session.declare_subscriber(
            f"{namespace}/**",
            lambda s: self._samples.put((str(s.key_expr), s.payload.to_bytes(), time.time_ns())),
        )
        self._thread = threading.Thread(target=self._write_all, daemon=True)
        self._thread.start()

    @property
    def channels(self) -> int:
        return len(self._channels)

    def _write_all(self) -> None:
        while not (self._stopping.is_set() and self._samples.empty()):
            try:
                self._write(*self._samples.get(timeout=0.1))
            except queue.Empty:
                continue

    def _write(self, key: str, payload: bytes, stamp: int) -> None:
        if self.full.is_set():
            return
        try:
            data = json.dumps(to_json(msgpack.unpackb(payload))).encode()
        except (ValueError, TypeError, msgpack.UnpackException):
            return  # not msgpack: not one of ours
        if key not in self._channels:
            name, schema = schema_of(key.removeprefix(self.prefix))
            if name not in self._schemas:
                self._schemas[name] = self._writer.register_schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                )
            self._channels[key] = self._writer.register_channel(
                topic=key, message_encoding="json", schema_id=self._schemas[name]
            )
        self._writer.add_message(self._channels[key], log_time=stamp, data=data, publish_time=stamp)
        self.written += 1
        if self.written == self.limit:
            self.full.set()

    def stop(self) -> int:
        """Stop listening, write what is still queued, close the file; the message count."""
        self._subscriber.undeclare()
        self._stopping.set()
        self._thread.join()
        self._writer.finish()
        self._stream.close()
        return self.written


def record(args: argparse.Namespace) -> int:
    """Write every message under the namespace to ``args.file`` until Ctrl-C, ``--duration``
    seconds or ``--count`` messages."""
    with connected(args) as session:
        recorder = Recorder(session, args.namespace, Path(args.file), limit=args.count)
        end = time.monotonic() + args.duration if args.duration else float("inf")
        try:
            while time.monotonic() < end and not recorder.full.wait(0.05):
                pass
        except KeyboardInterrupt:
            pass
        finally:
            written = recorder.stop()
    print(f"pico record: {written} messages on {recorder.channels} keys in {args.file}")
    return 0 if written else 1


def replay(args: argparse.Namespace) -> int:
    """Publish the messages of ``args.file`` again, in order, with their timing over
    ``--speed``."""
    path = Path(args.file)
    if not path.is_file():
        print(f"pico: {path}: no such recording", file=sys.stderr)
        return 2
    sent = 0
    with connected(args) as session, path.open("rb") as stream:
        first_log: int | None = None
        started = time.monotonic()
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            first_log = message.log_time if first_log is None else first_log
            due = started + (message.log_time - first_log) / 1e9 / args.speed
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            payload = msgpack.packb(from_json(json.loads(message.data)))
            session.put(channel.topic, payload)
            sent += 1
    print(f"pico replay: {sent} messages from {path}")
    return 0
