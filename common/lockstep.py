"""Exact lockstep: the declared latency model and the bookkeeping that makes a run a pure
function of its seed (pure: no Zenoh, no clock).

Every lockstep service handles every tick in order. Whatever it publishes while handling tick k
carries ``seq = k``, and when it is done with tick k it publishes a ``Tock`` to the simulator:
the tick, how many messages it has put on each of its output keys so far, and the control
requests it made. Its output of tick k becomes visible to a consumer at tick ``k + d``, where
``d`` is the producer's latency in ticks (the ``lockstep`` section of the stack's config file).

The simulator is the clock: it sends the scan of tick j only once every producer's tock of
tick ``j - d`` has come (``TickGate``), and the scan carries those tocks and the control
requests that became due (its ``clock``). A consumer then waits only for the messages that the
clock counts and are still on their way, and sees exactly those with ``seq <= j - d``, whatever
arrived early or late. So every input of every tick is fixed by the model, not by which
process ran first, and no service listens to another's tocks.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from pydantic import Field

from common.config import StrictModel
from common.messages import Tock
from common.roster import ROBOT, SIM
from common.topics import controlled_by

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
# replan, makes the controller back off): in lockstep they travel in the sender's tocks. From
# the topic table, like the router's access control: a request the table does not grant is
# left out of the relay as the router leaves out such a query.
CONTROLLED_BY: dict[str, tuple[str, ...]] = controlled_by()
# every service of the robot tocks but the simulator, which keeps the clock (and reads the tocks)
LOCKSTEP_SERVICES = tuple(name for name in ROBOT if name != SIM)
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
        10.0, gt=0, description="wall seconds a consumer waits for counted messages on their way"
    )

    def latency(self, service: str) -> int:
        value: int = getattr(self, service)
        return value


@functools.cache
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
    claims: tuple[dict[str, Any], ...] = ()  # a fleet's traffic claims: {passage, op}


def _claim(raw: dict[str, Any]) -> dict[str, Any] | None:
    """A traffic claim as a tock carries it, or None if it is not one."""
    passage, op = raw.get("passage"), raw.get("op")
    if type(passage) is not int or op not in ("acquire", "release"):
        return None
    return {"passage": passage, "op": op}


def tock_info(tock: Tock) -> TockInfo:
    """The bookkeeping's view of a tock message (malformed requests, and those to a service
    that the tock's sender does not control, are left out)."""
    requests = tuple(
        (str(r.get("service")), r.get("request", {}))
        for r in tock.requests
        if isinstance(r.get("request"), dict)
        and tock.service in CONTROLLED_BY.get(str(r.get("service")), ())
    )
    # a fleet's robot's doorways are its supervisor's to claim
    raw = tock.claims if tock.service == "supervisor" else []
    claims = tuple(c for c in map(_claim, raw) if c is not None)
    return TockInfo(tock.seq, dict(tock.sent), requests, claims)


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
    claims_done: int = -(1 << 62)  # claims of tocks up to this tick were handed out
    # A tock counts every message since the producer started; ``offset`` is how many of those
    # could never reach this consumer (sent before it listened, or by the producer's former
    # life). None: to be fixed at the next ``complete``, from what has arrived by then.
    offset: dict[str, int] | None = field(default_factory=dict)
    _last: TockInfo | None = None

    def put(self, tock: TockInfo) -> None:
        if self.tocks and tock.seq < max(self.tocks) - HISTORY_TICKS:
            self.tocks.clear()  # the simulator restarted from tick 0
            self.requests_done = self.claims_done = -(1 << 62)
        went_back = self._last is not None and any(
            n < self._last.sent.get(k, 0) for k, n in tock.sent.items()
        )
        if went_back or (self._last is None and tock.seq > 0):
            self.offset = None  # the producer restarted, or this consumer came in late
        self._last = tock
        self.tocks[tock.seq] = tock
        if len(self.tocks) > HISTORY_TICKS:
            del self.tocks[min(self.tocks)]

    @property
    def heard(self) -> bool:
        """Whether any tock has come (a service says it is ready with a tock of tick -1)."""
        return self._last is not None

    def due(self, tick: int) -> TockInfo | None:
        """The producer's newest tock visible at ``tick`` (of ``tick - latency`` or before)."""
        limit = tick - self.latency
        for seq in reversed(self.tocks):  # they come in order: the newest is last
            if seq <= limit:
                return self.tocks[seq]
        return None

    def resync(self, received: dict[str, int]) -> None:
        """What has arrived (``received``, per key) is all of the newest tock's messages that
        ever will: the rest was lost (put before the producer's session knew of this
        consumer, say, after either restarted). Without this, each lost message would keep
        every later tick waiting out its timeout."""
        if self._last is not None:
            self.offset = {k: self._last.sent.get(k, 0) - n for k, n in received.items()}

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

    def new_requests(self, tick: int) -> list[tuple[str, dict[str, Any]]]:
        """The control requests, as ``(service, request)``, in the tocks that became visible
        at ``tick``, oldest first; each is handed out once."""
        limit = tick - self.latency
        new = []
        for seq in reversed(self.tocks):
            if seq <= self.requests_done:
                break
            if seq <= limit:
                new.append(seq)
        out = [request for seq in reversed(new) for request in self.tocks[seq].requests]
        self.requests_done = max(self.requests_done, limit)
        return out

    def new_claims(self, tick: int) -> list[dict[str, Any]]:
        """The traffic claims, each with the tick it was made at (``seq``), in the tocks that
        became visible at ``tick``, oldest first; each is handed out once."""
        limit = tick - self.latency
        seqs = sorted(s for s in self.tocks if self.claims_done < s <= limit)
        self.claims_done = max(self.claims_done, limit)
        return [{"seq": s, **claim} for s in seqs for claim in self.tocks[s].claims]


@dataclass
class TickGate:
    """The simulator's side of lockstep: which producers the next tick waits for, and the
    clock that goes out with its scan.

    ``run`` names the run's lockstep services, waited for from the first tick; any other
    service is waited for once a tock of it has come. ``ran`` holds the ticks whose scans went
    out (a scan the link dropped is a tick that no one handles, so no tock of it will come).
    """

    config: LockstepConfig
    run: frozenset[str] = frozenset()
    clocks: dict[str, ProducerClock] = field(default_factory=dict)
    ran: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name in sorted(self.run):
            self._clock(name)

    def _clock(self, name: str) -> ProducerClock:
        if name not in self.clocks:
            self.clocks[name] = ProducerClock(name, self.config.latency(name))
        return self.clocks[name]

    def put(self, service: str, tock: TockInfo) -> None:
        """A tock has come (from a lockstep service; others are ignored)."""
        if service in LOCKSTEP_SERVICES:
            self._clock(service).put(tock)

    def unheard(self) -> list[str]:
        """The run's services not heard from yet: tick 0 waits for them, so that each is
        sure to get every scan (a tock reaches the simulator after the declarations its
        sender made before it)."""
        return [name for name, clock in self.clocks.items() if not clock.heard]

    def sent(self, tick: int) -> None:
        """The scan of ``tick`` went out."""
        if self.ran and tick <= self.ran[-1]:
            self.ran.clear()
        self.ran.append(tick)
        del self.ran[:-HISTORY_TICKS]

    def waiting(self, tick: int, skip: frozenset[str] = frozenset()) -> list[str]:
        """The producers (but ``skip``: gone, or back and not heard from yet) whose tock due
        at ``tick`` has not come."""
        out = []
        for name, clock in self.clocks.items():
            due = tick - clock.latency
            ran = next((t for t in reversed(self.ran) if t <= due), -1)
            if name not in skip and not clock.complete(tick, {}, ran):
                out.append(name)
        return out

    def clock(self, tick: int) -> dict[str, Any]:
        """What the scan of ``tick`` tells its consumers: each producer's tock visible at
        ``tick`` (its ``seq`` and ``sent``) and the control requests that became visible."""
        tocks, requests = {}, []
        for name, clock in self.clocks.items():
            due = clock.due(tick)
            if due is not None:
                tocks[name] = {"seq": due.seq, "sent": dict(due.sent)}
            requests += [{"service": to, "request": r} for to, r in clock.new_requests(tick)]
        return {"tocks": tocks, "requests": requests}

    def claims(self, tick: int) -> list[dict[str, Any]]:
        """The traffic claims that became visible at ``tick``, of every producer."""
        return [claim for clock in self.clocks.values() for claim in clock.new_claims(tick)]

    def reset(self) -> None:
        """The simulation went back to tick 0: tocks of the former run do not count."""
        for clock in self.clocks.values():
            clock.tocks.clear()
            clock.requests_done = clock.claims_done = -(1 << 62)
        self.ran.clear()
