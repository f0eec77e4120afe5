"""PICO's messages on Foxglove channels: the well-known ones (``foxglove.LaserScan``, transforms,
grid, scene, poses, log) for the 3D panel, and one JSON channel per key with the message exactly
as it came, for ``pico replay`` and the Raw Messages panel.

``Translator`` decides what each message becomes (pure, no I/O). ``Bridge`` logs that on the
channels of one ``foxglove.Context``, whose sinks (an MCAP file, a WebSocket server) are the
caller's. A channel that no sink takes (no viewer subscribed to it) costs no conversion.

Log times are the messages' simulated stamps (nanoseconds), so that a lockstep recording plays
back at its simulated speed; messages of one stamp are a nanosecond apart in their order of
arrival.
"""

from __future__ import annotations

import base64
import json
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import msgpack
from foxglove import Channel, Context, Schema
from foxglove.channels import (
    CompressedImageChannel,
    FrameTransformsChannel,
    GridChannel,
    LaserScanChannel,
    LogChannel,
    PoseInFrameChannel,
    SceneUpdateChannel,
)
from foxglove.messages import FrameTransform, FrameTransforms

from common import messages
from common.geometry import XYA
from common.keys import topic_of
from common.messages import MessageError
from common.world import World
from pico import foxglove_messages as fm

# the well-known channels: topic -> its channel class
WELL_KNOWN: dict[str, Any] = {
    "/scan": LaserScanChannel,
    "/tf": FrameTransformsChannel,
    "/map": GridChannel,
    "/world": SceneUpdateChannel,
    "/plan": SceneUpdateChannel,
    "/pose": PoseInFrameChannel,
    "/goal": PoseInFrameChannel,
    "/log": LogChannel,
    "/views/map": CompressedImageChannel,
    "/views/pov": CompressedImageChannel,
}
# the viewer's live views (JPEG): on Foxglove's image channels only, not kept as they came
VIEWS = {"debug/viewer/map": "/views/map", "debug/viewer/pov": "/views/pov"}
# keys from which only one channel is made: with no sink on it, nor on the key's own JSON
# channel, their messages are left undecoded
ONLY_FROM = {"scan": "/scan", "grid": "/map"}
WORLD_EVERY_S = 2.0  # the map's scene again, for a viewer that joins or seeks later
WARNINGS = ("collision", "fault", "recovery")
STAMPS_KEPT = 256  # stamps whose message counts are kept (late messages come within ticks)
ODOMETRY_KEPT = 600  # ticks of odometry kept to pair with a late pose estimate (20 s)
ARRAY_SCHEMA = {
    "type": "object",
    "properties": {
        "dtype": {"type": "string"},
        "shape": {"type": "array", "items": {"type": "integer"}},
        "data": {"type": "object", "properties": {"base64": {"type": "string"}}},
    },
}


def model_of(relative_key: str) -> type[messages.Message] | None:
    """The message model of a key under the namespace (``event/<kind>`` is an Event), from
    the table of data keys; None for the rest (debug data, states)."""
    topic = topic_of(relative_key)
    return None if topic is None else topic.model


def schema_of(relative_key: str) -> tuple[str, dict[str, Any]]:
    """The schema name and JSON schema for a key under the namespace."""
    model = model_of(relative_key)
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
    name = f"pico.{model.__name__}"
    return name, {"type": "object", "title": name, "properties": fields}


class Translator:
    """What each PICO message becomes on the well-known channels, and the simulated clock.

    ``feed`` takes a key (relative to the namespace) and its decoded message and returns
    ``(topic, message)`` pairs. ``wanted(topic)`` says whether anyone takes a topic; costly
    conversions (scan, grid) are skipped for topics nobody takes. The transforms: odometry gives
    ``odom -> base_link``, a pose estimate ``map -> odom`` (paired with the odometry of its tick),
    the truth ``map -> truth``. Until the first estimate (the escape mission has none), ``odom``
    is placed in ``map`` where the first truth puts it, so that scans and walls line up.
    """

    def __init__(self, world: World | None, wanted: Callable[[str], bool]) -> None:
        self.world = world
        self.wanted = wanted
        self.clock_s = 0.0  # the newest simulated stamp of the simulator's messages
        self._odometry: OrderedDict[int, XYA] = OrderedDict()
        self._estimated = False
        self._anchor: XYA | None = None  # map -> odom before the first estimate
        self._pending: dict[int, messages.PoseEstimate] = {}  # estimates ahead of odometry
        self._path: messages.Path | None = None
        self._goal: messages.Goal | None = None
        self._world_at = -float("inf")

    def feed(self, key: str, message: Any) -> list[tuple[str, Any]]:
        out: list[tuple[str, Any]] = []
        stamp = getattr(message, "stamp", None)
        if stamp is not None:  # a message of tick k comes after the simulator sent tick k
            self.clock_s = max(self.clock_s, stamp)
            if self.world is not None and self.clock_s - self._world_at >= WORLD_EVERY_S:
                self._world_at = self.clock_s
                out.append(("/world", fm.world_scene(self.world, self.clock_s)))
        if key == "scan" and isinstance(message, messages.Scan) and self.wanted("/scan"):
            out.append(("/scan", fm.laser_scan(message)))
        elif key == "odom" and isinstance(message, messages.Odometry):
            out += self._odom(message)
        elif key == "truth" and isinstance(message, messages.Pose):
            out += self._truth(message)
        elif key == "pose" and isinstance(message, messages.PoseEstimate):
            out += self._estimate(message)
        elif key == "grid" and isinstance(message, messages.Grid) and self.wanted("/map"):
            out.append(("/map", fm.occupancy_grid(message)))
        elif key in ("path", "goal"):
            out += self._plan(message)
        elif isinstance(message, messages.Event):
            out.append(("/log", fm.log_line(message.stamp, message.kind, message.text,
                                            message.kind in WARNINGS)))  # fmt: skip
        elif key in VIEWS and isinstance(message, dict) and self.wanted(VIEWS[key]):
            out += self._view(VIEWS[key], message)
        elif isinstance(message, messages.Speak):
            out.append(("/log", fm.log_line(message.stamp or self.clock_s, "speak", message.text)))
        return out

    @staticmethod
    def _view(topic: str, view: dict[str, Any]) -> list[tuple[str, Any]]:
        data, stamp = view.get("data"), view.get("stamp")
        if not isinstance(data, bytes) or not isinstance(stamp, int | float):
            return []
        return [(topic, fm.compressed_image(float(stamp), data, str(view.get("format", "jpeg"))))]

    def _odom(self, odom: messages.Odometry) -> list[tuple[str, Any]]:
        here = (odom.x, odom.y, odom.a)
        self._odometry[odom.seq] = here
        while len(self._odometry) > ODOMETRY_KEPT:
            self._odometry.popitem(last=False)
        transforms = [fm.transform(fm.ODOM, fm.BASE, odom.stamp, here)]
        if not self._estimated and self._anchor is not None:
            transforms.append(fm.transform(fm.MAP, fm.ODOM, odom.stamp, self._anchor))
        for seq in sorted(s for s in self._pending if s <= odom.seq):
            # its own tick's odometry, or, when that one never came (a lossy link), this one
            pending = self._pending.pop(seq)
            transforms.append(self._placed(pending, self._odometry.get(seq, here)))
        return [("/tf", FrameTransforms(transforms=transforms))]

    def _placed(self, pose: messages.PoseEstimate, odometry: XYA) -> FrameTransform:
        self._estimated = True
        placed = fm.map_to_odom((pose.x, pose.y, pose.a), odometry)
        return fm.transform(fm.MAP, fm.ODOM, pose.stamp, placed)

    def _truth(self, truth: messages.Pose) -> list[tuple[str, Any]]:
        here = (truth.x, truth.y, truth.a)
        if self._anchor is None and self._odometry:
            self._anchor = fm.map_to_odom(here, next(reversed(self._odometry.values())))
        transform = fm.transform(fm.MAP, fm.TRUTH, truth.stamp, here)
        return [("/tf", FrameTransforms(transforms=[transform]))]

    def _estimate(self, pose: messages.PoseEstimate) -> list[tuple[str, Any]]:
        """The estimate, and ``map -> odom`` once the odometry of its tick is here (an estimate
        can overtake the odometry it was computed with: they come from two processes)."""
        here = (pose.x, pose.y, pose.a)
        out: list[tuple[str, Any]] = [("/pose", fm.pose_in_frame(pose.stamp, here))]
        odometry = self._odometry.get(pose.seq) if pose.seq is not None else None
        if odometry is None and pose.seq is not None and pose.seq > self._newest_odometry():
            self._pending[pose.seq] = pose
            while len(self._pending) > ODOMETRY_KEPT:
                self._pending.pop(min(self._pending))
            return out
        if odometry is None and self._odometry:  # no tick said, or too old: the newest
            odometry = next(reversed(self._odometry.values()))
        if odometry is not None:
            out.append(("/tf", FrameTransforms(transforms=[self._placed(pose, odometry)])))
        return out

    def _newest_odometry(self) -> int:
        return next(reversed(self._odometry)) if self._odometry else -1

    def _plan(self, message: Any) -> list[tuple[str, Any]]:
        out: list[tuple[str, Any]] = []
        if isinstance(message, messages.Path):
            self._path = message
        elif isinstance(message, messages.Goal):
            self._goal = message
            where = (message.x, message.y, message.a)
            out.append(("/goal", fm.pose_in_frame(message.stamp, where)))
            if self._path is not None and self._path.goal_id != message.id:
                self._path = None  # the path of an older goal
        out.append(("/plan", fm.plan_scene(self._path, self._goal)))
        return out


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
    """The inverse of ``to_json``: ``msgpack.packb(from_json(...))`` gives the bytes back."""
    if isinstance(value, dict):
        if set(value) == {"base64"}:
            return base64.b64decode(value["base64"])
        return {k: from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_json(v) for v in value]
    return value


class Bridge:
    """Log PICO's messages on the channels of ``context``: the well-known channels at once, a
    JSON channel per key (its full key expression as the topic) when the key is first seen."""

    def __init__(self, context: Context, namespace: str, world: World | None) -> None:
        self.context = context
        self.prefix = f"{namespace}/"
        self.channels = {topic: kind(topic, context=context) for topic, kind in WELL_KNOWN.items()}
        self.raw: dict[str, Channel] = {}
        self.translator = Translator(world, lambda topic: self.channels[topic].has_sinks())
        self.logged = 0  # messages in, with a known type or decodable as msgpack
        self.dropped = 0  # payloads that were not PICO messages
        self.skipped = 0  # scans and grids that no sink took, not decoded
        self._at: OrderedDict[int, int] = OrderedDict()  # messages logged per stamp (ns)

    def _raw_channel(self, key: str) -> Channel:
        channel = self.raw.get(key)
        if channel is None:
            name, schema = schema_of(key.removeprefix(self.prefix))
            channel = Channel(
                key,
                schema=Schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode()),
                message_encoding="json",
                context=self.context,
            )
            self.raw[key] = channel
        return channel

    def log_time(self, stamp_s: float | None) -> int:
        """A message's log time in nanoseconds: its own stamp (the simulated clock for one
        without), one nanosecond on for each earlier message of that stamp, so that no two
        are alike and a replay in log-time order keeps their order of arrival."""
        own = stamp_s if stamp_s is not None and stamp_s >= 0 else None  # (MCAP times are >= 0)
        base = round((self.translator.clock_s if own is None else own) * 1e9)
        count = self._at.pop(base, 0)
        self._at[base] = count + 1
        while len(self._at) > STAMPS_KEPT:
            self._at.popitem(last=False)
        return base + count

    def handle(self, key: str, payload: bytes) -> None:
        """One sample: its raw JSON form, then what the translator makes of it. A scan or a
        grid that no sink takes, in either form, is not even decoded (they are the big ones,
        and nothing else is made from them)."""
        relative = key.removeprefix(self.prefix)
        view = relative in VIEWS
        raw = None if view else self._raw_channel(key)
        keep_raw = raw is not None and raw.has_sinks()
        only = ONLY_FROM.get(relative)
        if only is not None and not keep_raw and not self.channels[only].has_sinks():
            self.skipped += 1
            return
        model = model_of(relative)
        try:
            data = msgpack.unpackb(payload, raw=False, strict_map_key=True)
            message = messages.validated(data, model) if model is not None else None
        except (ValueError, TypeError, msgpack.UnpackException, MessageError):
            self.dropped += 1
            return
        view = view and isinstance(data, dict)
        out = self.translator.feed(relative, data if view else message) if view or message else []
        own = data.get("stamp") if view else getattr(message, "stamp", None)
        stamp = self.log_time(float(own) if isinstance(own, int | float) else None)
        if raw is not None and keep_raw:
            raw.log(json.dumps(to_json(data)).encode(), log_time=stamp)
        for topic, converted in out:
            channel = self.channels[topic]
            if channel.has_sinks():
                channel.log(converted, log_time=stamp)
        self.logged += 1
