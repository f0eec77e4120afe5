"""The hospital supervisor's fault clock: which of the services the mission needs are up, from
their liveliness tokens, and how long the mission waited while one was gone (pure).

A service that the supervisor has never seen up is not waited for: it is starting. One that
was up and lost its token is waited for; while it is gone the FSM stands still, and when every
service is back the wait is taken off the FSM's clocks (its timeouts count mission time, not
the time a restart took). A service that went and came back between two ticks left nothing
to wait for, but it lost what it had been told: the goal goes out again.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class FaultStep:
    """What a tick of the fault clock asks of the supervisor."""

    missing: tuple[str, ...]  # needed services that were up and are gone, sorted
    began: bool = False  # a wait began at this tick: a fault Event
    waited_s: float | None = None  # the wait ended at this tick after this long (s)
    returned: tuple[str, ...] = ()  # gone and back since the last tick, with no wait
    resend: bool = False  # send the goal again and ask for a new plan

    @property
    def waiting(self) -> bool:
        return bool(self.missing)


@dataclass
class FaultClock:
    """Liveliness of the ``needed`` services, and the wait they cost (s, simulated).

    ``token`` runs on a Zenoh callback thread and only changes the sets; ``step`` runs in the
    service's loop, once per tick."""

    needed: frozenset[str]
    alive: set[str] = field(default_factory=set)
    seen_alive: set[str] = field(default_factory=set)
    # came back since the last tick: in lockstep the simulator holds the ticks while one is
    # gone, so no tick may ever see it missing
    returned: set[str] = field(default_factory=set)
    since: float | None = None  # when the current wait began (s), None: no wait
    faults: int = 0  # waits so far

    def token(self, name: str, alive: bool) -> None:
        """A liveliness token of ``name`` was put (``alive``) or deleted."""
        if alive:
            if name in self.seen_alive and name not in self.alive:
                self.returned.add(name)
            self.alive.add(name)
            self.seen_alive.add(name)
        else:
            self.alive.discard(name)

    def waiting_for(self) -> list[str]:
        """The needed services that were up and whose tokens are gone, sorted."""
        return sorted((self.seen_alive & self.needed) - self.alive)

    def step(self, stamp: float) -> FaultStep:
        """The tick at ``stamp`` (s): whether to wait, and what changed."""
        missing = tuple(self.waiting_for())
        returned = tuple(sorted(self.returned & self.needed))
        self.returned -= set(returned)
        if missing and self.since is None:
            self.since, self.faults = stamp, self.faults + 1
            return FaultStep(missing, began=True)
        if not missing and self.since is not None:
            waited, self.since = stamp - self.since, None
            return FaultStep((), waited_s=waited, resend=True)
        if returned and not missing:  # (and no wait: it began and ended above)
            return FaultStep((), returned=returned, resend=True)
        return FaultStep(missing)
