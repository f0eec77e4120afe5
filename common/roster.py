"""The processes of a robot, in one table: their names, in the order a stack starts them, and
which missions run which.

``python -m services.<name>`` runs each. Everything that lists services takes the list from
here: the secure profile's identities (``common.topics``), the lockstep's tocking services
(``common.lockstep``), the config file's sections, the viewer's page, ``pico up`` and ``pico
run``. ``deploy/procfile`` stays a file for honcho, and a test checks it against this table.
"""

from __future__ import annotations

SERVICES = ("sim", "localizer", "mapper", "planner", "controller", "supervisor", "viewer")
ROBOT = SERVICES[:-1]  # the services that run the robot (the viewer only watches)
SIM = "sim"  # the simulator: the robot's world and the run's clock
# a person or a tool (the CLI, ``pico run``'s own session): an identity of its own, no service
OPERATOR = "operator"

# mission -> the services it runs, in start order (the viewer is optional in every mission)
MISSIONS: dict[str, tuple[str, ...]] = {
    "hospital": ROBOT,
    "escape": (SIM, "controller", "supervisor"),
}


def mission_services(mission: str) -> list[str]:
    """The services a mission runs besides the simulator (the viewer is optional)."""
    return [name for name in MISSIONS[mission] if name != SIM]
