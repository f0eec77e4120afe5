"""Operator commands against real services in this process (router, sim, supervisor)."""

from __future__ import annotations

import threading

import pytest

from common.keys import Keys
from common.session import SessionOptions
from pico.cli import main
from pico.stack import alive_services, free_port
from services.sim.service import SimService
from services.supervisor.service import HospitalSupervisor
from tests.conftest import stop_services, wait_until
from worlds import load_world

KEYS = Keys()


@pytest.fixture
def running(router, client):
    world = load_world("hospital")
    options = SessionOptions(connect=(router,))
    services = [
        SimService(options, world=world, clock="realtime"),
        HospitalSupervisor(options, world=world, cabinets=[]),
    ]
    threads = [threading.Thread(target=s.serve, daemon=True) for s in services]
    for thread in threads:
        thread.start()
    wait_until(lambda: {"sim", "supervisor"} <= alive_services(client, KEYS), what="the tokens")
    yield services
    stop_services(services, threads)


def test_state_prints_a_table_and_one_service_in_full(router, running, capsys):
    assert main(["state", "--endpoint", router]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = ["service", "alive", "state", "tick", "handled", "p50 ms", "rejected", "errors"]
    assert lines[0].split("  ")[0] == "service" and all(name in lines[0] for name in header)
    rows = {line.split()[0]: line.split() for line in lines[1:]}
    assert {name: row[1] for name, row in rows.items()} == {"sim": "yes", "supervisor": "yes"}
    assert rows["supervisor"][2] == "INITIALIZING"  # the FSM's state, in its own column
    start = lines[0].index("rejected")  # the columns line up
    assert all(line[start : start + 8].strip() == "0" for line in lines[1:])
    assert main(["state", "supervisor", "--endpoint", router]) == 0
    assert '"mission": "hospital"' in capsys.readouterr().out


def test_echo_prints_decoded_messages_with_arrays_summarised(router, running, capsys):
    assert main(["echo", "scan", "--count", "2", "--endpoint", router]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].startswith("pico/scan: ")
    assert '"ranges": "<float32[1000] ' in lines[0]


def test_echo_once_prints_one_field(router, running, capsys):
    assert main(["echo", "odom", "--once", "--field", "seq", "--endpoint", router]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert int(line) >= 0
    assert main(["echo", "odom", "--once", "--field", "z", "--endpoint", router]) == 1
    (line,) = capsys.readouterr().err.splitlines()
    assert "pico/odom: no field 'z' in the message (it has: seq, stamp, x, y, a)" in line


def test_list_names_each_key_with_its_type_and_rate(router, running, capsys):
    assert main(["list", "--duration", "1.5", "--endpoint", router]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["key", "type", "count", "rate", "Hz"]
    rows = {line.split()[0]: line.split()[1:] for line in lines[1:]}
    assert rows["pico/scan"][0] == "pico.Scan" and rows["pico/odom"][0] == "pico.Odometry"
    assert rows["pico/truth"][0] == "pico.Pose"
    # the simulator ticks at 30 Hz of wall time here (realtime, speed 1); a loaded machine
    # may hold a tick back, never run ahead
    assert 15 < float(rows["pico/scan"][2]) < 33


def test_hz_gives_the_period_in_wall_and_simulated_time(router, running, capsys):
    assert main(["hz", "odom", "--count", "20", "--endpoint", router]) == 0
    lines = capsys.readouterr().out.splitlines()
    simulated = next(line for line in lines if "(simulated time)" in line)
    # the stamps are exactly one tick (1/30 s) apart, whatever the wall clock did
    assert "30.00 Hz, period mean 33.3 ms, min 33.3, max 33.3, std 0.0 (19 periods)" in simulated
    assert any("(wall time, all)" in line for line in lines)


def test_echo_gives_up_on_a_silent_key(router, running, capsys):
    assert main(["echo", "nothing/here", "--timeout", "0.3", "--endpoint", router]) == 1
    assert "nothing on pico/nothing/here for 0.3 s" in capsys.readouterr().err


def test_tasks_replaces_the_queue_and_unknown_ids_are_refused(router, running, capsys):
    assert main(["tasks", "3", "0", "5", "--endpoint", router]) == 0
    assert capsys.readouterr().out.strip() == "queue: [3, 0, 5]"
    assert main(["tasks", "2", "9", "--timeout", "1", "--endpoint", router]) == 1
    assert "did not take [2, 9]" in capsys.readouterr().err
    supervisor = running[1]
    assert supervisor.rejected == {KEYS.supervisor_tasks: 1}


def test_no_router_is_one_line_and_exit_1(capsys):
    assert main(["state", "--endpoint", f"tcp/127.0.0.1:{free_port()}"]) == 1
    assert "no Zenoh router answers" in capsys.readouterr().err


def test_pico_endpoint_is_every_command_s_default(router, running, capsys, monkeypatch):
    monkeypatch.setenv("PICO_ENDPOINT", router)
    assert main(["echo", "odom", "--once", "--field", "seq"]) == 0
    assert int(capsys.readouterr().out) >= 0
    monkeypatch.setenv("PICO_ENDPOINT", f"tcp/127.0.0.1:{free_port()}")  # nobody there
    assert main(["state"]) == 1
    assert "no Zenoh router answers" in capsys.readouterr().err


def test_version(capsys):
    with pytest.raises(SystemExit) as stopped:
        main(["--version"])
    assert stopped.value.code == 0 and capsys.readouterr().out.startswith("pico 0.")
