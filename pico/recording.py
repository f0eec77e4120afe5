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


def record(args: argparse.Namespace) -> int:
    """Write every message under the namespace to ``args.file`` until Ctrl-C, ``--duration``
    seconds or ``--count`` messages."""
    samples: queue.Queue[tuple[str, bytes, int]] = queue.Queue()
    prefix = f"{args.namespace}/"
    written = 0
    with connected(args) as session, Path(args.file).open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="pico")
        channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        subscriber = session.declare_subscriber(
            f"{args.namespace}/**",
            lambda s: samples.put((str(s.key_expr), s.payload.to_bytes(), time.time_ns())),
        )
        end = time.monotonic() + args.duration if args.duration else float("inf")
        try:
            while time.monotonic() < end and (args.count == 0 or written < args.count):
                try:
                    key, payload, stamp = samples.get(timeout=0.1)
                except queue.Empty:
                    continue
                try:
                    data = json.dumps(to_json(msgpack.unpackb(payload))).encode()
                except (ValueError, TypeError, msgpack.UnpackException):
                    continue  # not msgpack: not one of ours
                if key not in channels:
                    name, schema = schema_of(key.removeprefix(prefix))
                    if name not in schemas:
                        schemas[name] = writer.register_schema(
                            name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                        )
                    channels[key] = writer.register_channel(
                        topic=key, message_encoding="json", schema_id=schemas[name]
                    )
                writer.add_message(channels[key], log_time=stamp, data=data, publish_time=stamp)
                written += 1
        except KeyboardInterrupt:
            pass
        finally:
            subscriber.undeclare()
            writer.finish()
    print(f"pico record: {written} messages on {len(channels)} keys in {args.file}")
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
