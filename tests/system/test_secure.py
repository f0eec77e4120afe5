"""The secure profile of ``deploy/secure/``: a router that asks for a user and password and
applies access control, with the services' identities (in-process, over real Zenoh), and a
whole mission under it (``pico run --secure``, every service its own process)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import zenoh

from common.keys import Keys
from common.messages import Scan, Twist, decode, encode
from common.router import load_router_config, open_router
from common.session import SessionOptions, open_session
from common.world import load_world
from pico.stack import free_port, port_open
from services.sim.service import SimService
from tests.conftest import command_line, processes_on, stop_services, wait_until

SECURE = Path(__file__).resolve().parents[2] / "deploy" / "secure"
KEYS = Keys()


def identity(name: str, endpoint: str) -> SessionOptions:
    zenoh_keys = json.loads((SECURE / f"{name}.json").read_text())["zenoh"]
    return SessionOptions(connect=(endpoint,), zenoh_config=zenoh_keys)


@pytest.fixture
def secure_router():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_router([endpoint], extra=load_router_config(SECURE / "router.json"))
    yield endpoint
    router.close()


@pytest.mark.parametrize("password", ["wrong", None])
def test_a_client_without_the_right_password_cannot_connect(secure_router, password):
    keys = {} if password is None else {"transport/auth/usrpwd/user": "viewer",
                                        "transport/auth/usrpwd/password": password}  # fmt: skip
    with pytest.raises(zenoh.ZError):
        open_session(SessionOptions(connect=(secure_router,), zenoh_config=keys), wait=False)


def test_only_the_controller_moves_the_robot_and_the_viewer_may_only_listen(secure_router):
    sim = SimService(identity("sim", secure_router), world=load_world("hospital"))
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    controller = open_session(identity("controller", secure_router), wait=False)
    viewer = open_session(identity("viewer", secure_router), wait=False)
    try:
        scans: list[Scan] = []
        viewer.declare_subscriber(
            KEYS.scan, lambda s: scans.append(decode(s.payload.to_bytes(), Scan))
        )
        wait_until(lambda: len(scans) >= 3, what="scans at the viewer")  # it may listen
        twist = Twist(stamp=0.0, seq=0, vx=0.3, vy=0.0, va=0.0)
        controller.put(KEYS.cmd_vel, encode(twist))
        wait_until(lambda: sim.commands.count == 1, what="the controller's command")
        viewer.put(KEYS.cmd_vel, encode(twist.model_copy(update={"vx": -0.3})))  # denied
        controller.put(KEYS.cmd_vel, encode(twist.model_copy(update={"seq": 1})))
        wait_until(lambda: sim.commands.count >= 2, what="the controller's second command")
        (reply,) = viewer.get(KEYS.state("sim"), timeout=5.0)  # it may query
        assert reply.ok is not None
        assert sim.commands.count == 2 and sim.commands.get().vx == 0.3
        assert sim.rejected == {}  # not dropped as malformed: it never arrived
    finally:
        controller.close()
        viewer.close()
        stop_services([sim], [thread])


def secure_run(profile: Path, endpoint: str, report: Path, strangers: list[SessionOptions]):
    """``pico run --secure profile`` to cabinet 0; each stranger is refused while it runs."""
    port = int(endpoint.rsplit(":", 1)[1])
    run = subprocess.Popen(
        [sys.executable, "-m", "pico.cli", "run", "hospital", "--cabinets", "0",
         "--secure", str(profile), "--endpoint", endpoint, "--report", str(report)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        wait_until(lambda: port_open("127.0.0.1", port), timeout=30, what="the run's router")
        wait_until(lambda: processes_on(endpoint, "sim"), timeout=30, what="the simulator")
        (sim,) = processes_on(endpoint, "sim")
        assert "--listen" not in command_line(sim)  # no peer links: all through the router
        for stranger in strangers:
            with pytest.raises(zenoh.ZError):
                open_session(stranger, wait=False)
        output = run.communicate(timeout=120)[0]
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 0, output
    data = json.loads(report.read_text())
    assert data["success"] and data["collisions"] == 0 and data["cabinets"][0]["reached"]


def test_a_mission_runs_under_the_secure_profile_and_strangers_stay_out(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    no_password = SessionOptions(connect=(endpoint,))
    secure_run(SECURE, endpoint, tmp_path / "report.json", [no_password])


def make_certificates(folder: Path) -> tuple[Path, Path, Path]:
    """A test CA and a server certificate for localhost signed by it: (ca, key, certificate)."""
    ca, ca_key = folder / "ca.pem", folder / "ca.key"
    key, csr, cert, ext = (folder / n for n in ("server.key", "server.csr", "server.pem", "ext"))
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    for command in (
        ["req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", ca_key, "-out", ca,
         "-days", "1", "-subj", "/CN=pico-test-ca"],
        ["req", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", csr,
         "-subj", "/CN=localhost"],
        ["x509", "-req", "-in", csr, "-CA", ca, "-CAkey", ca_key, "-CAcreateserial",
         "-out", cert, "-days", "1", "-extfile", ext],
    ):  # fmt: skip
        subprocess.run(["openssl", *map(str, command)], check=True, capture_output=True)
    return ca, key, cert


def test_the_profile_over_tls_with_certificates_made_here(tmp_path):
    """The same profile with TLS on the router's endpoint: the mission runs, a client that does
    not trust the test CA, or speaks plain TCP, is refused."""
    ca, key, cert = make_certificates(tmp_path)
    profile = tmp_path / "secure"
    shutil.copytree(SECURE, profile)
    router = json.loads((profile / "router.json").read_text())
    router["transport/link/tls/listen_private_key"] = str(key)
    router["transport/link/tls/listen_certificate"] = str(cert)
    (profile / "router.json").write_text(json.dumps(router))
    for identity_file in profile.glob("*.json"):
        if identity_file.name != "router.json":
            data = json.loads(identity_file.read_text())
            data["zenoh"]["transport/link/tls/root_ca_certificate"] = str(ca)
            identity_file.write_text(json.dumps(data))
    port = free_port()
    endpoint = f"tls/localhost:{port}"
    viewer = json.loads((SECURE / "viewer.json").read_text())["zenoh"]  # without the test CA
    strangers = [
        SessionOptions(connect=(endpoint,), zenoh_config=viewer),
        SessionOptions(connect=(f"tcp/127.0.0.1:{port}",), zenoh_config=viewer),
    ]
    secure_run(profile, endpoint, tmp_path / "report.json", strangers)
