"""Secure deployments made by ``pico secure init``, on real Zenoh over mutual TLS: strangers are
refused at the router, the viewer's identity cannot move the robot, two namespaces of one
deployment cannot put each other's keys (a router and identities in this process), and whole
missions run under a generated deployment and under ``pico run --secure`` alone (every service
its own process).

One deployment (two namespaces) and one router serve the module; another deployment, with a
CA of its own, provides the strangers.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from common.deployment import identity_file, load_identity
from common.keys import Keys
from common.messages import Scan, Twist, decode, encode, pack
from common.router import load_router_config, open_router
from common.session import SessionOptions, open_session
from pico.cli import main
from pico.secure import init_deployment
from pico.stack import free_port, port_open
from services.sim.service import SimService
from tests.conftest import command_line, processes_on, stop_services, wait_until
from worlds import load_world

OTHER = "ward/pico2"
TRIES = 20  # puts per refused identity and key


@pytest.fixture(scope="module")
def deployment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("secure") / "deployment"
    init_deployment(folder, ["pico", OTHER])
    return folder


@pytest.fixture(scope="module")
def strangers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Another deployment: the same identities, certified by another CA."""
    folder = tmp_path_factory.mktemp("secure") / "strangers"
    init_deployment(folder, ["pico"])
    return folder


@pytest.fixture(scope="module")
def router(deployment: Path) -> Iterator[str]:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    session = open_router([endpoint], extra=load_router_config(deployment / "router.json"))
    yield endpoint
    session.close()


def keys_of(folder: Path, name: str, namespace: str = "pico") -> dict[str, Any]:
    return load_identity(identity_file(folder, namespace, name))


def identity(
    folder: Path, endpoint: str, name: str, namespace: str = "pico"
) -> SessionOptions:  # fmt: skip
    return SessionOptions(
        namespace=namespace, connect=(endpoint,), zenoh_config=keys_of(folder, name, namespace)
    )


def connect(folder: Path, endpoint: str, name: str, namespace: str = "pico") -> zenoh.Session:
    return open_session(identity(folder, endpoint, name, namespace), wait=False)


TLS = "transport/link/tls/"
PASSWORD = "transport/auth/usrpwd/password"


def stranger_keys(deployment: Path, strangers: Path, case: str) -> dict[str, Any]:
    """The zenoh keys of a client that must be refused, by case."""
    ours, theirs = keys_of(deployment, "sim"), keys_of(strangers, "sim")
    if case == "certificate from another CA":  # trusts our router, knows our password even
        return {**theirs, TLS + "root_ca_certificate": ours[TLS + "root_ca_certificate"],
                PASSWORD: ours[PASSWORD]}  # fmt: skip
    if case == "no certificate":
        mine = (TLS + "connect_private_key", TLS + "connect_certificate")
        return {k: v for k, v in ours.items() if k not in mine}
    if case == "our certificate, wrong password":
        return {**ours, PASSWORD: "not-" + ours[PASSWORD]}
    if case == "nothing at all":
        return {}
    raise AssertionError(case)


@pytest.mark.parametrize(
    "case",
    [
        "certificate from another CA",
        "no certificate",
        "our certificate, wrong password",
        "nothing at all",
    ],
)
def test_a_client_without_the_deployments_credentials_is_refused(
    router: str, deployment: Path, strangers: Path, case: str
) -> None:
    connect(deployment, router, "sim").close()  # the identity itself gets in
    options = SessionOptions(
        connect=(router,), zenoh_config=stranger_keys(deployment, strangers, case)
    )
    with pytest.raises(zenoh.ZError):
        open_session(options, wait=False).close()


def test_plain_tcp_to_the_router_is_refused(router: str, deployment: Path) -> None:
    port = router.rsplit(":", 1)[1]
    options = SessionOptions(
        connect=(f"tcp/127.0.0.1:{port}",), zenoh_config=keys_of(deployment, "sim")
    )
    with pytest.raises(zenoh.ZError):
        open_session(options, wait=False).close()


def flushed(sender: zenoh.Session, listener: zenoh.Session, key: str) -> None:
    """Wait until a put of ``sender`` on ``key`` (which it may put) reaches ``listener``: what
    ``sender`` put before it has been through the router by then."""
    heard = threading.Event()
    subscriber = listener.declare_subscriber(key, lambda _: heard.set())
    try:
        wait_until(lambda: (sender.put(key, b"{}"), heard.wait(0.1))[1], what=f"a put on {key}")
    finally:
        subscriber.undeclare()


def test_the_viewer_may_listen_but_cannot_move_the_robot(router: str, deployment: Path) -> None:
    keys = Keys()
    sim = SimService(identity(deployment, router, "sim"), world=load_world("hospital"))
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    controller = connect(deployment, router, "controller")
    viewer = connect(deployment, router, "viewer")
    operator = connect(deployment, router, "operator")
    try:
        scans: list[Scan] = []
        viewer.declare_subscriber(
            keys.scan, lambda s: scans.append(decode(s.payload.to_bytes(), Scan))
        )
        wait_until(lambda: len(scans) >= 3, what="scans at the viewer")  # it may listen
        (reply,) = viewer.get(keys.state("sim"), timeout=5.0)  # and ask for states
        assert reply.ok is not None
        twist = Twist(stamp=0.0, seq=0, vx=-0.3, vy=0.0, va=0.0)
        for seq in range(TRIES):
            viewer.put(keys.cmd_vel, encode(twist.model_copy(update={"seq": seq})))
        teleport = pack({"cmd": "teleport", "x": 1.0, "y": 1.0})
        assert list(viewer.get(keys.sim_control, payload=teleport, timeout=1.0)) == []
        flushed(viewer, controller, keys.debug("viewer", "probe"))
        controller.put(keys.cmd_vel, encode(twist.model_copy(update={"vx": 0.3})))
        wait_until(lambda: sim.commands.count >= 1, what="the controller's command")
        assert sim.commands.count == 1 and sim.commands.get().vx == 0.3  # 0 of TRIES
        assert sim.core.teleports == 0 and sim.rejected == {}  # never arrived, not dropped
        (answer,) = operator.get(keys.sim_control, payload=pack({"cmd": "pause"}), timeout=5.0)
        assert answer.ok is not None  # the operator may command the simulator
    finally:
        for session in (controller, viewer, operator):
            session.close()
        stop_services([sim], [thread])


def test_two_namespaces_cannot_put_each_others_keys(router: str, deployment: Path) -> None:
    heard: dict[str, list[str]] = {"pico": [], OTHER: []}
    sessions: list[zenoh.Session] = []

    def session(name: str, namespace: str) -> zenoh.Session:
        sessions.append(connect(deployment, router, name, namespace))
        return sessions[-1]

    try:
        for namespace in heard:
            listener = session("operator", namespace)
            for watched in heard:  # its own keys, and the other robot's: it hears only its own
                listener.declare_subscriber(
                    f"{watched}/**", lambda s, ns=namespace: heard[ns].append(str(s.key_expr))
                )
        attempts = 0
        for mine, theirs in (("pico", OTHER), (OTHER, "pico")):
            for name, key in (("controller", "cmd_vel"), ("sim", "scan"), ("supervisor", "goal"),
                              ("operator", "supervisor/tasks")):  # fmt: skip
                sender = session(name, mine)
                for _ in range(TRIES):
                    sender.put(f"{theirs}/{key}", b"\x80")
                    attempts += 1
                flushed(sender, sessions[0 if mine == "pico" else 1], f"{mine}/{key}")
        foreign = {ns: [k for k in ks if not k.startswith(ns + "/")] for ns, ks in heard.items()}
        assert foreign == {"pico": [], OTHER: []}, f"of {attempts} puts"
    finally:
        for s in sessions:
            s.close()


def test_the_cli_joins_a_secure_router_with_an_identity(
    router: str, deployment: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sim = SimService(identity(deployment, router, "sim"), world=load_world("hospital"))
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    operator = str(identity_file(deployment, "pico", "operator"))
    echo = ["echo", "odom", "--once", "--field", "seq", "--endpoint", router]
    try:
        assert main([*echo, "--identity", operator]) == 0
        assert capsys.readouterr().out.strip().isdigit()
        assert main(echo) == 1  # no identity: refused
        assert f"no Zenoh router answers at {router}" in capsys.readouterr().err
        assert main([*echo, "--identity", str(deployment / "nothing.json")]) == 2
        assert "--identity: " in capsys.readouterr().err
    finally:
        stop_services([sim], [thread])


def run_secure(args: list[str], report: Path, endpoint: str | None = None) -> str:
    """``pico run`` to the end with ``args``; while it runs, a client without a certificate
    is refused at its router. The run's output."""
    endpoint = endpoint or f"tls/127.0.0.1:{free_port()}"
    port = int(endpoint.rsplit(":", 1)[1])
    run = subprocess.Popen(
        [sys.executable, "-m", "pico.cli", "run", *args, "--endpoint", endpoint,
         "--report", str(report)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        wait_until(lambda: port_open("127.0.0.1", port), timeout=30, what="the run's router")
        wait_until(lambda: processes_on(endpoint, "sim"), timeout=30, what="the simulator")
        (sim,) = processes_on(endpoint, "sim")
        sim_args = command_line(sim)
        assert "--listen" not in sim_args  # no peer links: all through the router
        assert sim_args[sim_args.index("--config") + 1].endswith("/pico/sim.json")
        with pytest.raises(zenoh.ZError):
            open_session(SessionOptions(connect=(endpoint,)), wait=False)
        output = run.communicate(timeout=120)[0]
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 0, output
    data = json.loads(report.read_text())
    assert data["success"] and data["collisions"] == 0
    return output


def test_a_hospital_mission_completes_under_a_generated_deployment(
    deployment: Path, tmp_path: Path
) -> None:
    report = tmp_path / "report.json"
    run_secure(["hospital", "--cabinets", "0", "--secure", str(deployment)], report)
    assert json.loads(report.read_text())["cabinets"][0]["reached"]


def test_pico_run_secure_alone_makes_a_throwaway_deployment(tmp_path: Path) -> None:
    output = run_secure(["escape_small_exit", "--secure"], tmp_path / "report.json")
    assert "router tls/127.0.0.1:" in output
