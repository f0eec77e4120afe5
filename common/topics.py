"""Who may do what on the keys of the contract (section 2): the one table that the secure
deployment's access control, its check and the lockstep relay of control requests all come from.

Every identity may listen to everything under its namespace (subscribe, watch liveliness, ask
for states). What it may *change* is written here, key by key, relative to the namespace:

- ``PUBLISHERS``: who puts (or deletes) a key;
- ``SERVERS``: who declares a queryable on a key and replies there;
- ``COMMANDERS``: who may query a key that changes something (a service's control);
- every service announces its own liveliness token ``alive/<service>``; the operator (the CLI,
  ``pico run``'s own session) announces none.
"""

from __future__ import annotations

from common.keys import TOPICS, check_namespace
from common.roster import OPERATOR, ROBOT, SERVICES

# the processes of a robot (common.roster), each its own identity, and the operator: a person's
# or a tool's
IDENTITIES = (*SERVICES, OPERATOR)

# key (relative to the namespace) -> the identities that put it: the data keys' from their
# table (common.keys.TOPICS), then the rest
PUBLISHERS: dict[str, tuple[str, ...]] = {
    **{topic.key: topic.publishers for topic in TOPICS},
    "supervisor/tasks": (OPERATOR,),  # a put there replaces a running mission's queue
    **{f"debug/{s}/**": (s,) for s in SERVICES},  # each its own free-form data
    **{f"lockstep/{s}": (s,) for s in ROBOT if s != "sim"},  # each its own tocks
}

# key -> the identities that answer queries on it
SERVERS: dict[str, tuple[str, ...]] = {
    **{f"{s}/state": (s,) for s in SERVICES},
    "sim/control": ("sim",),
    "mapper/control": ("mapper",),
    "planner/control": ("planner",),
    "controller/control": ("controller",),
    "supervisor/tasks": ("supervisor",),
}

# key -> the identities that may query it (a request that changes something); every other
# identity gets no answer. The supervisor resets the map, asks for a replan, makes the
# controller back off; the operator may ask anything (pico run pauses and resumes the sim).
COMMANDERS: dict[str, tuple[str, ...]] = {
    "sim/control": (OPERATOR,),
    "mapper/control": ("supervisor", OPERATOR),
    "planner/control": ("supervisor", OPERATOR),
    "controller/control": ("supervisor", OPERATOR),
}

# what every identity may query: the states and the task queue (answers that change nothing)
READ_QUERIES = ("**/state", "supervisor/tasks")


def check_identity(identity: str) -> str:
    """Return ``identity`` if it is one of ``IDENTITIES``, else ValueError naming them."""
    if identity not in IDENTITIES:
        raise ValueError(f"unknown identity {identity!r} (one of {', '.join(IDENTITIES)})")
    return identity


def _granted(table: dict[str, tuple[str, ...]], identity: str) -> tuple[str, ...]:
    return tuple(key for key, who in table.items() if identity in who)


def puts_of(identity: str) -> tuple[str, ...]:
    """The keys (relative, possibly with ``**``) that ``identity`` may put."""
    return _granted(PUBLISHERS, check_identity(identity))


def serves_of(identity: str) -> tuple[str, ...]:
    """The keys that ``identity`` may declare a queryable on and reply on."""
    return _granted(SERVERS, check_identity(identity))


def commands_of(identity: str) -> tuple[str, ...]:
    """The control keys that ``identity`` may query."""
    return _granted(COMMANDERS, check_identity(identity))


def token_of(identity: str) -> str | None:
    """The liveliness token ``identity`` announces (``alive/<service>``), None for the operator."""
    return f"alive/{identity}" if check_identity(identity) in SERVICES else None


def controlled_by() -> dict[str, tuple[str, ...]]:
    """Service -> the services that send it control requests (the operator left out): what
    the exact lockstep relays in the senders' tocks."""
    out: dict[str, tuple[str, ...]] = {}
    for key, who in COMMANDERS.items():
        services = tuple(w for w in who if w in SERVICES)
        if services:
            out[key.split("/", 1)[0]] = services
    return out


def common_name(namespace: str, identity: str) -> str:
    """The identity's name in its certificate and as a user: ``ward/pico2/controller``."""
    return f"{check_namespace(namespace)}/{check_identity(identity)}"
