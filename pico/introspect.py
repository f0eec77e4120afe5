"""What ``pico list``, ``pico hz`` and ``pico echo --field`` compute, without any I/O: the
statistics of arrival times, a message type from a Zenoh encoding, a field of a decoded map."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

MSGPACK = "application/msgpack"


@dataclass(frozen=True)
class Periods:
    """The gaps between consecutive arrivals (s): mean, min, max and standard deviation, over
    ``count`` gaps; ``rate_hz`` is one over the mean gap."""

    count: int
    mean: float
    min: float
    max: float
    std: float

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.mean if self.mean > 0 else float("inf")


def periods(times: Sequence[float]) -> Periods | None:
    """The periods between ``times`` (s, in arrival order); None with fewer than two."""
    if len(times) < 2:
        return None
    gaps = np.diff(np.asarray(times, dtype=float))
    return Periods(
        count=len(gaps),
        mean=float(gaps.mean()),
        min=float(gaps.min()),
        max=float(gaps.max()),
        std=float(gaps.std()),
    )


def type_of(encoding: str) -> str:
    """The message type a Zenoh encoding names (``application/msgpack;pico.Scan`` ->
    ``pico.Scan``); ``msgpack`` for a free-form map, the encoding itself for anything else."""
    if encoding == MSGPACK:
        return "msgpack"
    if encoding.startswith(MSGPACK + ";"):
        return encoding.removeprefix(MSGPACK + ";")
    return encoding or "?"


class FieldError(KeyError):
    """A field path that the message does not have; ``str()`` is the line to print."""

    def __str__(self) -> str:
        return str(self.args[0])


def field(message: Any, path: str) -> Any:
    """The value at a dotted ``path`` in a decoded message (``clock.tocks.localizer.seq``; a
    number indexes a list: ``points.0``). FieldError names the first part that is missing and
    what is there instead."""
    value = message
    for depth, part in enumerate(path.split(".")):
        where = ".".join(path.split(".")[:depth]) or "the message"
        if isinstance(value, dict):
            if part not in value:
                known = ", ".join(map(str, value)) or "none"
                raise FieldError(f"no field '{part}' in {where} (it has: {known})")
            value = value[part]
        elif isinstance(value, list) and part.lstrip("-").isdigit():
            if not -len(value) <= int(part) < len(value):
                raise FieldError(f"{where} has {len(value)} items, no item {part}")
            value = value[int(part)]
        else:
            raise FieldError(f"{where} is a {type(value).__name__}, it has no field '{part}'")
    return value
