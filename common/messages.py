"""Message models of the contract (section 3) and their msgpack codec.

A numeric array travels as ``{"dtype": "<f4", "shape": [1000], "data": <bytes>}`` (little-endian,
C order). Every float must be finite. ``decode`` raises ``MessageError`` with one clear line for a
payload that does not decode or validate; services count and drop such messages.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, TypeVar

import msgpack
import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    PlainSerializer,
    ValidationError,
    model_validator,
)

from common.config import first_error

MAX_ARRAY_ELEMENTS = 1 << 24


class MessageError(ValueError):
    """A payload that does not decode or does not validate against its model."""


def array_to_wire(array: np.ndarray) -> dict[str, Any]:
    """Encode an array as the contract's ``{dtype, shape, data}`` map."""
    arr = np.ascontiguousarray(array)
    little = arr.astype(arr.dtype.newbyteorder("<"), copy=False)
    return {"dtype": little.dtype.str, "shape": list(arr.shape), "data": little.tobytes()}


def _array_validator(dtype: str, shape: tuple[int | None, ...]) -> Any:
    expected = np.dtype(dtype)

    def validate(value: Any) -> np.ndarray:
        if isinstance(value, np.ndarray):
            arr = value.astype(expected, copy=False)
        elif isinstance(value, dict):
            if set(value) != {"dtype", "shape", "data"}:
                raise ValueError("an array must be a map with exactly dtype, shape and data")
            if value["dtype"] != expected.str:
                raise ValueError(f"dtype must be '{expected.str}', got {value['dtype']!r}")
            dims = value["shape"]
            if not isinstance(dims, list) or not all(
                isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in dims
            ):
                raise ValueError("shape must be a list of non-negative integers")
            count = int(np.prod(dims, dtype=np.int64)) if dims else 1
            if count > MAX_ARRAY_ELEMENTS:
                raise ValueError(f"array of {count} elements is larger than allowed")
            data = value["data"]
            if not isinstance(data, bytes) or len(data) != count * expected.itemsize:
                raise ValueError(f"data must be {count * expected.itemsize} bytes for shape {dims}")
            arr = np.frombuffer(data, dtype=expected).reshape(dims)
        else:
            raise ValueError("an array must be a {dtype, shape, data} map")
        if arr.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
        ):
            want_text = "x".join("N" if s is None else str(s) for s in shape)
            raise ValueError(f"shape must be {want_text}, got {list(arr.shape)}")
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise ValueError("array values must be finite")
        return arr

    return validate


def _wire_array(dtype: str, *shape: int | None) -> tuple[BeforeValidator, PlainSerializer]:
    return BeforeValidator(_array_validator(dtype, shape)), PlainSerializer(array_to_wire)


RangesArray = Annotated[np.ndarray, *_wire_array("<f4", None)]
CovarianceArray = Annotated[np.ndarray, *_wire_array("<f8", 3, 3)]
PointsArray = Annotated[np.ndarray, *_wire_array("<f8", None, 2)]
OccupancyArray = Annotated[np.ndarray, *_wire_array("|u1", None, None)]


class Message(BaseModel):
    """Base of every message: strict keys, finite floats, immutable."""

    model_config = ConfigDict(
        extra="forbid", allow_inf_nan=False, frozen=True, arbitrary_types_allowed=True, strict=True
    )


class DueTock(Message):
    """Extension (exact lockstep): a producer's tock as the simulator relays it (see ``Clock``)."""

    seq: int
    sent: dict[str, int]


class Clock(Message):
    """Extension (exact lockstep), in a ``Scan``: what its tick may see. ``tocks`` holds, per
    lockstep service, its newest tock visible at this tick (of tick ``seq - d`` or before,
    ``d`` its latency), with the counts of what it had sent; ``requests`` are the control
    requests (``{service, request}``) that became visible at this tick, oldest first;
    ``claims`` a fleet's traffic claims (``{robot, seq, passage, op}``, every robot's, the
    same for every robot) that became visible since this robot's last scan, oldest first."""

    tocks: dict[str, DueTock]
    requests: list[dict[str, Any]] = []
    claims: list[dict[str, Any]] = []


class Scan(Message):
    seq: int
    stamp: float
    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: RangesArray
    # extension (exact lockstep): the newest odometry reading out with this scan, when it is not
    # this tick's own (a lossy link holds odometry back); absent means ``seq``
    odom_seq: int | None = None
    # extension (exact lockstep): the tocks and requests this tick may see (sent only once all
    # that is due at this tick has been done)
    clock: Clock | None = None


class Odometry(Message):
    seq: int
    stamp: float
    x: float
    y: float
    a: float


class Pose(Message):
    stamp: float
    x: float
    y: float
    a: float


class PoseEstimate(Message):
    stamp: float
    x: float
    y: float
    a: float
    cov: CovarianceArray
    status: Literal["initializing", "tracking", "lost"]
    seq: int | None = None  # extension: the tick it was computed at (the scan's)


class Grid(Message):
    stamp: float
    resolution: float
    origin_x: float
    origin_y: float
    width: int
    height: int
    occupancy: OccupancyArray
    seq: int | None = None  # extension: the tick it was computed at

    @model_validator(mode="after")
    def _shape_matches(self) -> Grid:
        if self.occupancy.shape != (self.height, self.width):
            raise ValueError(
                f"occupancy shape {list(self.occupancy.shape)} != [height, width] "
                f"[{self.height}, {self.width}]"
            )
        bad = (self.occupancy > 100) & (self.occupancy != 255)
        if bad.any():
            raise ValueError("occupancy values must be 0..100 or 255 (unknown)")
        if self.resolution <= 0:
            raise ValueError("resolution must be positive")
        return self


class Goal(Message):
    stamp: float
    id: int
    x: float
    y: float
    a: float
    kind: Literal["cabinet", "waypoint"]
    cabinet: int | None
    seq: int | None = None  # extension: the tick it was computed at
    look: float | None = None  # extension: the heading (rad) to hold on the way; None: the travel


class Path(Message):
    stamp: float
    goal_id: int
    points: PointsArray
    fine: bool
    compression: int
    seq: int | None = None  # extension: the tick it was computed at


class Twist(Message):
    stamp: float
    seq: int
    vx: float
    vy: float
    va: float


class Event(Message):
    stamp: float
    kind: str
    text: str
    data: dict[str, Any]
    seq: int | None = None  # extension: the tick it was computed at


class Tock(Message):
    """Extension (exact lockstep), on ``<ns>/lockstep/<service>``: ``service`` is done with
    tick ``seq``; ``sent`` counts the messages it has put on each output key so far (keys
    relative to the namespace); ``requests`` are the control requests it made in that tick;
    ``claims`` the traffic claims (``{passage, op}``) a fleet's robot made in it."""

    service: str
    seq: int
    sent: dict[str, int]
    requests: list[dict[str, Any]] = []
    claims: list[dict[str, Any]] = []
    state: str | None = None  # the service's state in that tick (the supervisor's FSM state)


class OpenDoor(Message):
    """The payload of ``pico/open_door``: ``{}`` (a stamp may be given)."""

    stamp: float | None = None


class Speak(Message):
    text: str
    stamp: float | None = None


M = TypeVar("M", bound=BaseModel)


def encode(message: BaseModel) -> bytes:
    """Serialise a message to msgpack bytes; ``MessageError`` if msgpack cannot hold a value."""
    try:
        packed: bytes = msgpack.packb(message.model_dump(mode="python"), use_bin_type=True)
    except (OverflowError, TypeError, ValueError) as exc:
        raise MessageError(f"{type(message).__name__}: cannot encode ({exc})") from None
    return packed


def decode(payload: bytes, model: type[M]) -> M:
    """Decode and validate msgpack bytes as ``model``; raise ``MessageError`` with one line."""
    try:
        data = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated exception types
        raise MessageError(f"{model.__name__}: payload is not msgpack ({exc})") from None
    return validated(data, model)


def validated(data: Any, model: type[M]) -> M:
    """A decoded msgpack value validated as ``model``; ``MessageError`` with one line (for a
    reader that has the decoded map already and needs it as it came, too)."""
    if not isinstance(data, dict):
        raise MessageError(f"{model.__name__}: payload must be a map, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        where, message = first_error(exc)
        raise MessageError(f"{model.__name__}: {where or 'message'}: {message}") from None


def pack(data: Any) -> bytes:
    """msgpack for free-form maps (state replies, control requests)."""
    packed: bytes = msgpack.packb(data, use_bin_type=True)
    return packed


def unpack_map(payload: bytes) -> dict[str, Any]:
    """Decode a free-form msgpack map, raising ``MessageError`` for anything else."""
    try:
        data = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:
        raise MessageError(f"payload is not msgpack ({exc})") from None
    if not isinstance(data, dict):
        raise MessageError(f"payload must be a map, got {type(data).__name__}")
    return data
