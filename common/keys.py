"""Key expressions of the contract (section 2) under a configurable namespace."""

from __future__ import annotations

import re
from dataclasses import dataclass

from common.messages import (
    Event,
    Goal,
    Grid,
    Message,
    Odometry,
    OpenDoor,
    Path,
    Pose,
    PoseEstimate,
    Scan,
    Speak,
    Twist,
)
from common.roster import OPERATOR, ROBOT


@dataclass(frozen=True)
class Topic:
    """A data key of the contract (section 2): the key relative to the namespace (``**``: a
    family, ``event/<kind>``), the message type on it, and the identities that put it (the
    secure deployment grants them, ``common.topics``)."""

    key: str
    model: type[Message]
    publishers: tuple[str, ...]


# The one table of the contract's data keys: what a recording takes unless told otherwise,
# what the viewer and Foxglove decode, who may put what. Debug data is not among them: a
# service computes it only while someone listens.
TOPICS: tuple[Topic, ...] = (
    Topic("scan", Scan, ("sim",)),
    Topic("odom", Odometry, ("sim",)),
    Topic("truth", Pose, ("sim",)),
    Topic("pose", PoseEstimate, ("localizer",)),
    Topic("grid", Grid, ("mapper",)),
    Topic("goal", Goal, ("supervisor",)),
    Topic("path", Path, ("planner",)),
    Topic("cmd_vel", Twist, ("controller",)),
    Topic("open_door", OpenDoor, ("supervisor", "controller")),
    Topic("speak", Speak, ("supervisor",)),
    Topic("event/**", Event, (*ROBOT, OPERATOR)),  # the contract: any (the viewer only watches)
)
DATA_KEYS = tuple(t.key for t in TOPICS)


_EXACT = {t.key: t for t in TOPICS if not t.key.endswith("**")}
_FAMILIES = tuple((t.key.removesuffix("**"), t) for t in TOPICS if t.key.endswith("**"))


def topic_of(relative_key: str) -> Topic | None:
    """The data key that ``relative_key`` (under the namespace) is, or None (a dictionary
    lookup first: recordings and Foxglove ask it for every message)."""
    topic = _EXACT.get(relative_key)
    if topic is not None:
        return topic
    return next((t for family, t in _FAMILIES if relative_key.startswith(family)), None)


_NAMESPACE = re.compile(r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$")


def check_namespace(namespace: str) -> str:
    """Return the namespace if it is a plain key path such as ``pico`` or ``ward3/pico2``."""
    if not _NAMESPACE.match(namespace):
        raise ValueError(
            f"namespace {namespace!r} must be words of letters, digits, '_' or '-' joined by '/'"
        )
    return namespace


@dataclass(frozen=True)
class Keys:
    """Every key of the contract, e.g. ``Keys("ward3/pico2").scan == "ward3/pico2/scan"``."""

    namespace: str = "pico"

    def __post_init__(self) -> None:
        check_namespace(self.namespace)

    def _key(self, *parts: str) -> str:
        return "/".join((self.namespace, *parts))

    def of(self, relative_key: str) -> str:
        """``relative_key`` under the namespace: ``Keys().of("scan") == "pico/scan"``."""
        return self._key(relative_key)

    @property
    def scan(self) -> str:
        return self._key("scan")

    @property
    def odom(self) -> str:
        return self._key("odom")

    @property
    def truth(self) -> str:
        return self._key("truth")

    @property
    def pose(self) -> str:
        return self._key("pose")

    @property
    def grid(self) -> str:
        return self._key("grid")

    @property
    def goal(self) -> str:
        return self._key("goal")

    @property
    def path(self) -> str:
        return self._key("path")

    @property
    def cmd_vel(self) -> str:
        return self._key("cmd_vel")

    @property
    def open_door(self) -> str:
        return self._key("open_door")

    @property
    def speak(self) -> str:
        return self._key("speak")

    @property
    def sim_control(self) -> str:
        return self._key("sim", "control")

    def control(self, service: str) -> str:
        """``<ns>/<service>/control``: requests to a running service (reset, replan, ...)."""
        return self._key(service, "control")

    @property
    def supervisor_tasks(self) -> str:
        return self._key("supervisor", "tasks")

    def event(self, kind: str) -> str:
        return self._key("event", kind)

    def debug(self, service: str, topic: str) -> str:
        return self._key("debug", service, topic)

    def state(self, service: str) -> str:
        return self._key(service, "state")

    def alive(self, service: str) -> str:
        return self._key("alive", service)

    def lockstep(self, service: str) -> str:
        """``<ns>/lockstep/<service>``: the service's tocks (exact lockstep)."""
        return self._key("lockstep", service)

    @property
    def all_lockstep(self) -> str:
        return self._key("lockstep", "*")

    def relative(self, key: str) -> str:
        """``key`` without the namespace: ``pico/event/reached`` -> ``event/reached``."""
        return key[len(self.namespace) + 1 :] if key.startswith(self.namespace + "/") else key

    @property
    def all_states(self) -> str:
        return self._key("*", "state")

    @property
    def all_alive(self) -> str:
        return self._key("alive", "*")
