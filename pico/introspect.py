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


STATE_COLUMNS = ("service", "alive", "state", "tick", "handled", "p50 ms", "rejected", "errors")
MORE_WIDTH = 70  # characters of the last column, the remaining plain values


def _plain(value: Any) -> bool:
    return isinstance(value, str | int | float | bool) or value is None


def state_row(name: str, alive: bool, data: dict[str, Any]) -> list[str]:
    """One service's row of ``pico state``: the columns every service has, then its other
    plain values as ``key=value``, so that the table stays one line per service."""
    found = data.get("lockstep")
    lockstep: dict[str, Any] = found if isinstance(found, dict) else {}
    status = data.get("state", data.get("status"))
    if status is None and "paused" in data:
        status = "paused" if data["paused"] else str(data.get("clock", "running"))
    timing = data.get("handle_ms")
    p50 = f"{timing['p50']:.2f}" if isinstance(timing, dict) else "-"
    waiting = data.get("waiting_for") or lockstep.get("waiting_for") or []
    shown = {
        "service", "state", "status", "handled", "handle_ms", "rejected", "rejected_total",
        "errors", "lockstep", "waiting_for", "paused",
    }  # fmt: skip
    more = [f"{k}={v}" for k, v in data.items() if k not in shown and _plain(v)]
    if waiting:
        more.insert(0, "waiting_for=" + ",".join(map(str, waiting)))
    text = " ".join(more)
    cells = [
        name,
        "yes" if alive else "no",
        "-" if status is None else str(status),
        str(lockstep.get("tick", "-")),
        str(data.get("handled", "-")),
        p50,
        str(data.get("rejected_total", "-")),
        str(data.get("errors", "-")),
        text if len(text) <= MORE_WIDTH else text[: MORE_WIDTH - 3] + "...",
    ]
    return cells


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """Rows as aligned columns (the last one left ragged), a header line first."""
    widths = [max(len(row[k]) for row in [header, *rows]) for k in range(len(header) - 1)]
    lines = []
    for row in [header, *rows]:
        padded = [cell.ljust(width) for cell, width in zip(row, widths, strict=False)]
        lines.append("  ".join([*padded, row[-1]]).rstrip())
    return lines
