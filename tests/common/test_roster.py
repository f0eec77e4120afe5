"""The one list of services: the procfile, ``pico up``, ``pico run`` and the tables built on
it all agree with ``common.roster``."""

from __future__ import annotations

import re
from pathlib import Path

from common.lockstep import LOCKSTEP_SERVICES, OUTPUTS
from common.roster import MISSIONS, OPERATOR, ROBOT, SERVICES, SIM, mission_services
from common.topics import IDENTITIES
from pico.config_file import sections
from pico.operator import up_flags

PROCFILE = Path(__file__).resolve().parents[2] / "deploy/procfile"
LINE = re.compile(r"^(?P<name>[a-z]+): python -m (?P<module>[a-z_.]+)(?P<flags>.*)$")


def procfile_entries() -> dict[str, tuple[str, str]]:
    """The procfile's processes: name -> (module, flags), in the file's order."""
    entries: dict[str, tuple[str, str]] = {}
    for line in PROCFILE.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        match = LINE.match(line)
        assert match, f"deploy/procfile: not 'name: python -m module ...': {line!r}"
        entries[match["name"]] = (match["module"], match["flags"])
    return entries


def test_the_procfile_starts_the_router_and_every_service_in_order():
    entries = procfile_entries()
    assert list(entries) == ["router", *SERVICES]
    assert entries["router"][0] == "common.router"
    assert all(entries[name][0] == f"services.{name}" for name in SERVICES)


def test_every_procfile_service_talks_to_the_procfile_s_router():
    for name, (_module, flags) in procfile_entries().items():
        option = "--listen" if name == "router" else "--connect"
        assert f"{option} ${{PICO_ENDPOINT:-tcp/127.0.0.1:7447}}" in flags, name


def test_pico_up_starts_every_service_in_the_roster_s_order():
    assert list(up_flags("hospital", "127.0.0.1:8080")) == list(SERVICES)


def test_pico_run_starts_each_mission_s_services_besides_the_simulator():
    assert mission_services("hospital") == list(ROBOT[1:])
    assert mission_services("escape") == ["controller", "supervisor"]
    assert all(MISSIONS[m][0] == SIM and set(MISSIONS[m]) <= set(ROBOT) for m in MISSIONS)


def test_the_other_tables_derive_from_the_roster():
    assert (*SERVICES, OPERATOR) == IDENTITIES
    assert set(LOCKSTEP_SERVICES) == set(OUTPUTS) == set(ROBOT) - {SIM}
    assert list(sections()) == ["lockstep", *SERVICES]
