"""Key expressions of the contract (section 2) under a configurable namespace."""

from __future__ import annotations

import re
from dataclasses import dataclass

# The data keys of the contract (section 2), relative to the namespace: what a recording takes
# unless told otherwise. Debug data is not among them, because a service computes it only while
# someone listens.
DATA_KEYS = (
    "scan", "odom", "truth", "pose", "grid", "goal", "path", "cmd_vel", "open_door", "speak",
    "event/*",
)  # fmt: skip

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
