"""Exact lockstep: the declared latency model and the bookkeeping that makes a run a pure
function of its seed (pure: no Zenoh, no clock).

Every lockstep service handles every tick in order. Whatever it publishes while handling tick k
carries ``seq = k``, and when it is done with tick k it publishes a ``Tock``: the tick, how many
messages it has put on each of its output keys so far, and the control requests it made. Its
output of tick k becomes visible to a consumer at tick ``k + d``, where ``d`` is the producer's
latency in ticks (the ``lockstep`` section of the stack's config file). Before a consumer handles
tick j it waits, for each producer, for a tock of tick ``j - d`` or later and for every message
that tock counts; then it sees exactly the messages with ``seq <= j - d``, whatever arrived
early or late. The simulator waits for the controller's answer to the scan, as always. So every
input of every tick is fixed by the model, not by which process ran first.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from pydantic import Field

from common.config import StrictModel

# Which service puts which output keys (relative to the namespace) that other services read.
# One table: the latency model, the tocks' counts and the consumers' waits all come from it.
OUTPUTS: dict[str, tuple[str, ...]] = {
    "localizer": ("pose",),
    "mapper": ("grid",),
    "planner": ("path",),
    "supervisor": ("goal",),
    "controller": ("cmd_vel", "event/emergency_stop"),
}
# Which services take control requests from which (the supervisor resets the map, asks for a
# replan, makes the controller back off): in lockstep they travel in the sender's tocks.
CONTROLLED_BY: dict[str, tuple[str, ...]] = {
    "mapper": ("supervisor",),
    "planner": ("supervisor",),
    "controller": ("supervisor",),
}
LOCKSTEP_SERVICES = tuple(OUTPUTS)
HISTORY_TICKS = 64  # tocks kept per producer (more than any latency of the model)


class LockstepConfig(StrictModel):
    """The latency model: after how many ticks each service's output is visible to others.

    The defaults are what the services take at real time on a 2-core machine (``pico bench
    latency``): every one answers within a tick (33 ms), so its output of tick k is used from
    k + 1 on. Raise one to model a slower robot computer.
    """

    localizer: int = Field(1, ge=1, le=300)
    mapper: int = Field(1, ge=1, le=300)
    planner: int = Field(1, ge=1, le=300)
    supervisor: int = Field(1, ge=1, le=300)
    controller: int = Field(1, ge=1, le=1)  # the contract: the answer to scan k acts at k + 1
    wait_timeout_s: float = Field(
        10.0, gt=0, description="wall seconds a consumer waits for a producer before going on"
    )

    def latency(self, service: str) -> int:
        value: int = getattr(self, service)
        return value


def producer_of(key: str) -> str | None:
    """The lockstep service that puts ``key`` (relative to the namespace), if any."""
    return next((s for s, keys in OUTPUTS.items() if key in keys), None)


@dataclass(frozen=True)
class TockInfo:
    """One producer's tock: done with tick ``seq``; ``sent`` counts its messages per key so far;
    ``requests`` are the control requests it made in that tick, as ``(service, request)``."""

    seq: int
    sent: dict[str, int]
    requests: tuple[tuple[str, dict[str, Any]], ...] = ()


M = TypeVar("M")


@dataclass
class Tagged(Generic[M]):
    """The messages of one input with the tick each was computed from, shown as of a tick."""

    latency: int
    received: int = 0  # valid messages that have arrived (what a tock's count is checked with)
    _items: list[tuple[int, M]] = field(default_factory=list)  # (seq, message), arrival order
    _older: int = 0  # visible messages already forgotten (for ``count``)
    _view: int = -(1 << 62)  # the newest tick whose messages are visible
    _untagged: M | None = None

    def put(self, seq: int | None, message: M) -> None:
        """A message computed at tick ``seq``; one without a tick is visible at once (a tool's)."""
        self.received += 1
        if seq is None:
            self._untagged = message
            self._items.append((self._view, message))
            return
        self._items.append((seq, message))

    def show(self, tick: int) -> None:
        """From now on, what a consumer handling ``tick`` sees: messages of ``tick - latency``
        and before. Forgets what can never be the newest visible one again."""
        self._view = tick - self.latency
        visible = [i for i, (seq, _) in enumerate(self._items) if seq <= self._view]
        if len(visible) > 1:
            keep = self._newest_index()
            self._older += len(visible) - 1
            self._items = [
                item for i, item in enumerate(self._items) if i == keep or i not in visible
            ]

    def _visible(self) -> Iterator[tuple[int, M]]:
        return (item for item in self._items if item[0] <= self._view)

    def _newest_index(self) -> int | None:
        best: int | None = None
        for i, (seq, _) in enumerate(self._items):
            if seq <= self._view and (best is None or seq >= self._items[best][0]):
                best = i
        return best

    def newest(self) -> M | None:
        """The newest visible message (the newest tick; the later arrival on a tie)."""
        best = self._newest_index()
        return None if best is None else self._items[best][1]

    @property
    def count(self) -> int:
        """How many messages are visible so far."""
        return self._older + sum(1 for _ in self._visible())

    def reset(self) -> None:
        """The simulator went back to tick 0: what was heard belongs to another run."""
        self._items.clear()
        self._older = 0


@dataclass
class ProducerClock:
    """What one consumer knows of one producer's progress: its tocks by tick."""

    name: str
    latency: int
    tocks: dict[int, TockInfo] = field(default_factory=dict)
    requests_done: int = -(1 << 62)  # requests of tocks up to this tick were applied
    # A tock counts every message since the producer started; ``offset`` is how many of those
    # could never reach this consumer (sent before it listened, or by the producer's former
    # life). None: to be fixed at the next ``complete``, from what has arrived by then.
    offset: dict[str, int] | None = field(default_factory=dict)
    _last: TockInfo | None = None

    def put(self, tock: TockInfo) -> None:
        if self.tocks and tock.seq < max(self.tocks) - HISTORY_TICKS:
            self.tocks.clear()  # the simulator restarted from tick 0
            self.requests_done = -(1 << 62)
        went_back = self._last is not None and any(
            n < self._last.sent.get(k, 0) for k, n in tock.sent.items()
        )
        if went_back or (self._last is None and tock.seq > 0):
            self.offset = None  # the producer restarted, or this consumer came in late
        self._last = tock
        self.tocks[tock.seq] = tock
        if len(self.tocks) > HISTORY_TICKS:
            del self.tocks[min(self.tocks)]

    def due(self, tick: int) -> TockInfo | None:
        """The producer's newest tock visible at ``tick`` (of ``tick - latency`` or before)."""
        limit = tick - self.latency
        for seq in reversed(self.tocks):  # they come in order: the newest is last
            if seq <= limit:
                return self.tocks[seq]
        return None

    def complete(self, tick: int, received: dict[str, int], ran: int | None = None) -> bool:
        """Whether everything the producer made for ``tick`` is here: a tock of ``tick -
        latency`` or later, and every message the visible one counts on the keys the consumer
        reads (``received``: how many have arrived, per key). ``ran`` is the newest tick up to
        ``tick - latency`` that took place at all (a scan the simulator dropped is a tick that
        no one handles, so no tock of it will come); None: ``tick - latency``."""
        due = tick - self.latency if ran is None else min(ran, tick - self.latency)
        if due < 0:
            return True  # nothing can be due before tick 0
        if not self.tocks or max(self.tocks) < due:
            return False
        if self.offset is None and self._last is not None:
            self.offset = {k: self._last.sent.get(k, 0) - n for k, n in received.items()}
        offset = self.offset or {}
        tock = self.due(tick)
        return tock is None or all(
            n >= tock.sent.get(k, 0) - offset.get(k, 0) for k, n in received.items()
        )

    def new_requests(self, tick: int, service: str) -> list[dict[str, Any]]:
        """The control requests to ``service`` in the tocks that became visible at ``tick``,
        oldest first; each is handed out once."""
        limit = tick - self.latency
        new = []
        for seq in reversed(self.tocks):
            if seq <= self.requests_done:
                break
            if seq <= limit:
                new.append(seq)
        out = [r for seq in reversed(new) for to, r in self.tocks[seq].requests if to == service]
        self.requests_done = max(self.requests_done, limit)
        return out
