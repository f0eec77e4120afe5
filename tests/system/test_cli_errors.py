"""Bad input to ``pico run``: one clear line on stderr, exit code 2, nothing left running."""

from __future__ import annotations

import json
import socket

import pytest

from pico.stack import free_port
from tests.conftest import processes_on, refused


@pytest.fixture
def busy_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        yield sock.getsockname()[1]


def run_refused(tmp_path, *args: str) -> str:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    line = refused(["-m", "pico.cli", "run", *args, "--endpoint", endpoint, "--timeout", "5"])
    assert not processes_on(endpoint)  # nothing half-started is left
    return line


def test_a_missing_world_file_is_named(tmp_path):
    line = run_refused(tmp_path, str(tmp_path / "nowhere.json"))
    assert "nowhere.json" in line and "cannot read" in line


def test_a_malformed_world_names_the_field(tmp_path):
    world = tmp_path / "bad.json"
    world.write_text(json.dumps({"points": [{"x": 0, "y": 0}], "walls": [[0, 7]]}))
    line = run_refused(tmp_path, str(world))
    assert "bad.json" in line and "walls" in line


def test_an_unknown_config_key_gets_a_did_you_mean(tmp_path):
    config = tmp_path / "stack.json"
    config.write_text(json.dumps({"sim": {"drop_scan": 0.1}}))
    line = run_refused(tmp_path, "hospital", "--config", str(config))
    assert "sim did not start" in line and "drop_scan" in line and "drop_scans" in line


def test_a_router_port_in_use_is_refused(busy_port):
    line = refused(["-m", "pico.cli", "run", "--endpoint", f"tcp/127.0.0.1:{busy_port}"])
    assert f"127.0.0.1:{busy_port}" in line and "in use" in line


def test_a_viewer_port_in_use_is_refused(tmp_path, busy_port):
    line = run_refused(tmp_path, "hospital", "--http", f"127.0.0.1:{busy_port}")
    assert "viewer did not start" in line


def test_an_unknown_lockstep_service_is_named_before_any_session_opens():
    # no router listens on this port: the flag is checked before the service waits for one
    port = free_port()
    line = refused(["-m", "services.planner", "--lockstep", "planer,mapper",
                    "--connect", f"tcp/127.0.0.1:{port}"])  # fmt: skip
    assert "--lockstep: unknown service 'planer' (did you mean 'planner'?)" in line


def test_a_start_order_must_name_each_service_of_the_run_once(tmp_path):
    line = run_refused(tmp_path, "hospital", "--start-order", "sim,planer")
    assert "--start-order: 'planer' is not in this run (did you mean 'planner'?)" in line
    line = run_refused(tmp_path, "escape_small_exit", "--start-order", "sim,controller")
    assert "--start-order: name each of sim, controller, supervisor once" in line


def test_a_foxglove_address_that_is_not_host_port_is_refused(tmp_path):
    line = run_refused(tmp_path, "hospital", "--foxglove", "localhost:ws")
    assert "--foxglove" in line and "localhost:ws" in line


def test_a_foxglove_port_in_use_is_refused(tmp_path, busy_port):
    line = run_refused(tmp_path, "hospital", "--foxglove", str(busy_port))
    assert "--foxglove" in line and str(busy_port) in line and "in use" in line


def test_more_kills_of_a_service_than_it_is_restarted_are_refused(tmp_path):
    kills = [arg for t in (1, 2, 3, 4) for arg in ("--kill", f"planner@{t}")]
    line = run_refused(tmp_path, "hospital", *kills)
    assert "--kill: planner is started again at most 3 times" in line


def test_a_recording_into_a_missing_folder_is_refused_before_anything_starts(tmp_path):
    line = run_refused(tmp_path, "hospital", "--record", str(tmp_path / "no" / "run.mcap"))
    assert "--record" in line and "no such folder" in line


def test_an_unknown_profile_is_refused_with_a_did_you_mean(tmp_path):
    line = run_refused(tmp_path, "hospital", "--profile", "sed")
    assert "--profile: no profile 'sed'" in line and "did you mean 'seed'" in line
