"""The deployment shape: a router and the services as separate processes."""

from __future__ import annotations

import contextlib
import json
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from pathlib import Path

import msgpack
import numpy as np
import pytest

from common.keys import Keys
from common.messages import Pose, Scan, Twist, decode, encode, pack, unpack_map
from pico.stack import Stack, alive_services, free_port, port_open
from tests.common.test_raycast import BEAM_ANGLES, square_range
from tests.conftest import command_line, processes_on, refused, square_room, wait_until

KEYS = Keys()
ROOT = Path(__file__).resolve().parents[2]


def test_sim_process_in_lockstep_for_60_ticks(endpoint, tmp_path):
    world = tmp_path / "room4.json"
    world.write_text(json.dumps(square_room(4.0).raw))
    with Stack(endpoint, log_dir=tmp_path) as stack:
        stack.start_router()
        stack.start_service("sim", "--world", str(world), "--clock", "lockstep", "--paused")
        session = stack.session()
        scans: queue.Queue[Scan] = queue.Queue()
        truths: dict[float, Pose] = {}
        session.declare_subscriber(
            KEYS.scan, lambda s: scans.put(decode(s.payload.to_bytes(), Scan))
        )
        session.declare_subscriber(
            KEYS.truth,
            lambda s: truths.__setitem__((p := decode(s.payload.to_bytes(), Pose)).stamp, p),
        )
        cmd = session.declare_publisher(KEYS.cmd_vel)
        (reply,) = session.get(KEYS.sim_control, payload=pack({"cmd": "resume"}), timeout=5.0)
        assert unpack_map(reply.ok.payload.to_bytes())["ok"]
        malformed = [
            b"not msgpack",
            msgpack.packb({"stamp": 0.0}),
            msgpack.packb({"stamp": 0.0, "seq": 0, "vx": float("nan"), "vy": 0.0, "va": 0.0}),
        ]
        seen = []
        for k in range(61):
            scan = scans.get(timeout=10.0)
            seen.append(scan)
            if k in (5, 30):
                for payload in malformed:
                    cmd.put(payload)
            if k < 60:
                cmd.put(encode(Twist(stamp=scan.stamp, seq=scan.seq, vx=0.3, vy=0.0, va=0.3)))
        assert [s.seq for s in seen] == list(range(61))
        np.testing.assert_allclose(np.diff([s.stamp for s in seen]), 1 / 30, atol=1e-12)
        # scan 0: the robot at the centre of the 4 x 4 m room, facing +x
        expected0 = [square_range(a, 2.0) for a in BEAM_ANGLES]
        np.testing.assert_allclose(seen[0].ranges, expected0, atol=0.0101)
        # after 60 ticks of (0.3 m/s, 0.3 rad/s): an arc of 0.6 m turning 0.6 rad
        wait_until(lambda: seen[-1].stamp in truths, what="truth of the last tick")
        last = truths[seen[-1].stamp]
        radius = 0.3 / 0.3
        assert (last.x, last.y, last.a) == pytest.approx(
            (radius * math.sin(0.6), radius * (1 - math.cos(0.6)), 0.6), abs=1e-9
        )
        expected = [square_range(last.a + a, 2.0, last.x, last.y) for a in BEAM_ANGLES]
        np.testing.assert_allclose(seen[-1].ranges, expected, atol=0.0101)
        (reply,) = session.get(KEYS.state("sim"), timeout=5.0)
        state = unpack_map(reply.ok.payload.to_bytes())
        assert state["rejected"] == {KEYS.cmd_vel: 2 * len(malformed)}
        assert state["lockstep_timeouts"] == 0
        assert stack.processes["sim"].poll() is None
        session.close()


def test_bad_world_exits_2_with_one_line_naming_the_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"points": [{"x": 0, "y": 0}], "walls": [[0, 7]]}')
    line = refused(["-m", "services.sim", "--world", str(bad), "--connect", "tcp/127.0.0.1:1"])
    assert str(bad) in line and "walls[0][1]" in line


def test_procfile_starts_every_service(endpoint):
    # the procfile says "python", as a user with the project's venv activated would run it
    path = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    env = {**os.environ, "PICO_ENDPOINT": endpoint, "PICO_HTTP": f"127.0.0.1:{free_port()}"}
    env["PATH"] = path
    procfile = str(ROOT / "deploy/procfile")
    process = subprocess.Popen(
        [sys.executable, "-m", "honcho", "start", "-f", procfile, "-d", str(ROOT)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    services = {"sim", "localizer", "mapper", "planner", "controller", "supervisor", "viewer"}
    host, port = endpoint.removeprefix("tcp/").rsplit(":", 1)
    try:
        wait_until(lambda: port_open(host, int(port)), timeout=30, what="the router")
        session = Stack(endpoint).session()
        alive: set[str] = set()

        def all_up() -> bool:
            nonlocal alive
            assert process.poll() is None, "honcho stopped early"
            alive = alive_services(session, KEYS)
            return services <= alive

        wait_until(all_up, timeout=60, what="every service's liveliness token")
        session.close()
    finally:
        os.killpg(process.pid, signal.SIGTERM)
        output = process.communicate(timeout=30)[0].decode(errors="replace")
    assert "Traceback" not in output and "ERROR" not in output, output


def test_pico_demo_drives_a_square_without_touching_anything():
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "demo", "--speed", "6", "--laps", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "corner 4" in result.stdout and "collisions 0" in result.stdout
    assert "scan rate" in result.stdout


def test_sigterm_stops_a_service_cleanly(endpoint, tmp_path):
    with Stack(endpoint, log_dir=tmp_path) as stack:
        stack.start_router()
        stack.start_service("sim", "--clock", "realtime")
        sim = stack.processes["sim"]
        sim.send_signal(signal.SIGTERM)
        assert sim.wait(10) == 0
        assert "Traceback" not in stack.log_path("sim").read_text()


def test_unknown_config_key_exits_2_with_a_suggestion(tmp_path):
    config = tmp_path / "stack.json"
    config.write_text(json.dumps({"sim": {"lockstep_timeout": 2.0}}))
    line = refused(["-m", "services.sim", "--config", str(config), "--connect", "tcp/127.0.0.1:1"])
    assert str(config) in line and "did you mean 'lockstep_timeout_s'" in line


def test_pico_up_starts_every_service_and_ctrl_c_stops_them_all(endpoint, tmp_path):
    http = f"127.0.0.1:{free_port()}"
    process = subprocess.Popen(
        [sys.executable, "-m", "pico.cli", "up", "--endpoint", endpoint, "--http", http,
         "--logs", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    lines: list[bytes] = []
    threading.Thread(target=lambda: lines.extend(process.stdout), daemon=True).start()
    services = {"sim", "localizer", "mapper", "planner", "controller", "supervisor", "viewer"}
    host, port = endpoint.removeprefix("tcp/").rsplit(":", 1)
    try:
        wait_until(lambda: port_open(host, int(port)), timeout=30, what="the router")
        session = Stack(endpoint).session()
        wait_until(lambda: services <= alive_services(session, KEYS), timeout=60, what="tokens")

        def frame_served() -> bool:
            try:
                with urllib.request.urlopen(f"http://{http}/frame.png", timeout=5) as response:
                    return response.headers["Content-Type"] == "image/png"
            except urllib.error.HTTPError:  # 503 until the first frame is drawn
                return False

        wait_until(frame_served, timeout=10, what="the viewer's first frame")
        (mapper,) = processes_on(endpoint, "mapper")
        os.kill(mapper, signal.SIGKILL)  # pico up starts it again
        wait_until(
            lambda: b"pico up: mapper exited and was started again\n" in lines,
            timeout=30,
            what="the mapper started again",
        )
        assert "mapper" in alive_services(session, KEYS)
        session.close()
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(30)
        finally:
            # nothing may outlive the test, whatever failed: a service left running would
            # connect to a later test's router that happens to get this port
            process.kill()
            left = processes_on(endpoint)
            for pid in left:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
    wait_until(lambda: b"pico up: stopping\n" in lines, timeout=5, what="the last line")
    output = b"".join(lines).decode(errors="replace")
    assert process.returncode == 0 and "Traceback" not in output, output
    assert left == [], f"still running after ctrl-c: {left}"
    assert not port_open(host, int(port))  # the router is gone with the rest


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_pico_run_leaves_no_service_running(signum):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = subprocess.Popen(
        [sys.executable, "-m", "pico.cli", "run", "--endpoint", endpoint],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        wait_until(lambda: len(processes_on(endpoint)) >= 3, timeout=30, what="services started")
        (sim,) = processes_on(endpoint, "sim")  # on one host the services are also peers
        args = command_line(sim)
        assert args[args.index("--listen") + 1] == "tcp/127.0.0.1:0"
        run.send_signal(signum)
        run.wait(30)
        wait_until(lambda: not processes_on(endpoint), timeout=30, what="every service to exit")
    finally:
        run.kill()
        for pid in processes_on(endpoint):
            os.kill(pid, signal.SIGKILL)
