"""Start the router and services as separate processes, wait until they are up, stop them all."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import zenoh

from common.deployment import identity_file, load_identity
from common.keys import Keys
from common.messages import MessageError, unpack_map
from common.roster import OPERATOR
from common.session import SessionOptions, open_session

READY_TIMEOUT_S = 20.0
PR_SET_PDEATHSIG = 1  # prctl(2)
RESTART_BACKOFF_S = 0.5
MAX_RESTARTS = 3  # per service
PEER_LISTEN = "tcp/127.0.0.1:0"  # a free loopback port, chosen by Zenoh


_HANDED_OUT: set[int] = set()  # the ports free_port has given in this process


def free_port() -> int:
    """A TCP port on loopback that nothing listens on right now, and that this process has not
    been given before: a Zenoh session whose router has gone keeps trying its endpoint, and
    joins whatever router listens there next, with its messages (a run's or a test's left-over
    service would join the next one's)."""
    while True:
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            port = int(sock.getsockname()[1])
        if port not in _HANDED_OUT:
            _HANDED_OUT.add(port)
            return port


def port_open(host: str, port: int) -> bool:
    with contextlib.closing(socket.socket()) as sock:
        sock.settimeout(0.2)
        return sock.connect_ex((host, port)) == 0


def alive_services(session: zenoh.Session, keys: Keys) -> set[str]:
    """Names of the services whose liveliness tokens are up right now."""
    return {
        str(reply.ok.key_expr).rsplit("/", 1)[-1]
        for reply in session.liveliness().get(keys.all_alive, timeout=1.0)
        if reply.ok is not None
    }


def _die_with(parent: int) -> Callable[[], None]:
    """For the child, before it runs: a SIGTERM when ``parent`` dies, even by SIGKILL (Linux;
    elsewhere only a clean exit of the parent stops its processes)."""

    def arrange() -> None:
        if sys.platform.startswith("linux"):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
            if os.getppid() != parent:  # it died before the line above: no signal will come
                os._exit(1)

    return arrange


class StackError(RuntimeError):
    """A process of the stack did not start."""


class Stack:
    """A router on ``endpoint`` plus services, each its own process; a context manager.

    Everything started is terminated on exit, also when starting fails half-way.
    """

    def __init__(
        self,
        endpoint: str,
        namespace: str = "pico",
        log_dir: Path | None = None,
        config: Path | None = None,
        prefixes: Mapping[str, Sequence[str]] | None = None,
        secure: Path | None = None,
        peers: bool = False,
    ) -> None:
        if secure is not None and config is not None:
            raise StackError("--secure: each service takes its identity as its --config file")
        self.endpoint = endpoint
        self.config = config  # the stack's config file, given to every service
        self.secure = secure  # a deployment (pico secure init): the router's and every identity's
        # a command line to run a process under, by name: ["ip", "netns", "exec", "hostA"] puts
        # it on another (network namespace) host, ["taskset", "-c", "1"] on one core
        self.prefixes = {name: list(prefix) for name, prefix in (prefixes or {}).items()}
        # every service also listens on a loopback port of its own, so that services talk to
        # each other directly (one hop instead of two through the router); only for a stack on
        # one host without access control (that lives in the router)
        self.peers = peers
        self.namespace = namespace
        self.log_dir = log_dir or Path(tempfile.mkdtemp(prefix="pico-logs-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.processes: dict[str, subprocess.Popen[bytes]] = {}
        self.flags: dict[str, tuple[str, ...]] = {}
        self.restarts: dict[str, int] = {}

    def __enter__(self) -> Stack:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def log_path(self, name: str) -> Path:
        return self.log_dir / f"{name.replace('/', '.')}.log"

    def namespace_of(self, name: str) -> str:
        """The namespace of process ``name``: a fleet's robot's service is ``<robot>/<service>``
        and runs under ``<ns>/<robot>``; any other under the stack's namespace."""
        robot, _, _ = name.rpartition("/")
        return f"{self.namespace}/{robot}" if robot else self.namespace

    def _spawn(self, name: str, args: Sequence[str]) -> subprocess.Popen[bytes]:
        with self.log_path(name).open("wb") as log:
            process = subprocess.Popen(
                [*self.prefixes.get(name, []), sys.executable, *args],
                stdout=log,
                stderr=subprocess.STDOUT,
                preexec_fn=_die_with(os.getpid()),
            )
        self.processes[name] = process
        return process

    def _failed(self, name: str) -> StackError:
        lines = self.log_path(name).read_text(errors="replace").strip().splitlines()
        last = lines[-1] if lines else f"exit code {self.processes[name].returncode}"
        return StackError(f"{name} did not start: {last} (log: {self.log_path(name)})")

    def start_router(self) -> None:
        host, port = self.endpoint.split("/", 1)[-1].rsplit(":", 1)  # tcp/ or tls/
        if port_open(host, int(port)):
            raise StackError(f"cannot start the router: {self.endpoint} is already in use")
        secure = [] if self.secure is None else ["--config", str(self.secure / "router.json")]
        self._spawn("router", ["-m", "common.router", "--listen", self.endpoint, *secure])
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not port_open(host, int(port)):
            if self.processes["router"].poll() is not None:
                raise self._failed("router")
            if time.monotonic() > deadline:
                raise StackError(f"router did not listen on {self.endpoint} in {READY_TIMEOUT_S} s")
            time.sleep(0.05)

    def start_service(self, name: str, *flags: str) -> None:
        """Start ``python -m services.<name>`` and wait for its liveliness token."""
        self.start_services({name: flags})

    def start_services(self, flags: Mapping[str, Sequence[str]]) -> None:
        """Start ``python -m services.<name>`` for each name of ``flags`` (with its flags), all
        at once, and wait for every liveliness token: their start-ups (imports, sessions) run
        side by side instead of one after the other."""
        for name, own in flags.items():
            module = name.rpartition("/")[2]
            self._spawn(name, ["-m", f"services.{module}", *self._service_flags(name, own)])
        self.wait_alive(list(flags))

    def _service_flags(self, name: str, flags: Sequence[str]) -> tuple[str, ...]:
        """The command line of a service after its module: the stack's endpoint and namespace,
        ``flags``, and the config and listening endpoint the stack adds (kept for a restart)."""
        config = self.config if self.secure is None else self._identity(name)
        if config is not None and "--config" not in flags:
            flags = (*flags, "--config", str(config))
        if self.peers and "--listen" not in flags:
            flags = (*flags, "--listen", PEER_LISTEN)
        self.flags[name] = tuple(flags)
        return ("--connect", self.endpoint, "--namespace", self.namespace_of(name), *flags)

    def dead(self) -> list[str]:
        """The services (and router) that have exited."""
        return [name for name, process in self.processes.items() if process.poll() is not None]

    def restart(self, name: str) -> None:
        """Start an exited service again with the flags it had, after a back-off that doubles
        with each restart of it (0.5 s, 1 s, 2 s, ...); its old log is kept beside the new."""
        count = self.restarts.get(name, 0)
        time.sleep(RESTART_BACKOFF_S * 2**count)
        self.restarts[name] = count + 1
        old = self.log_path(name)
        if old.exists():
            old.rename(self.log_dir / f"{name}.{count + 1}.log")
        if name == "router":  # on the same endpoint: every session reconnects by itself
            self.start_router()
        else:
            self.start_service(name, *self.flags[name])

    def revive(self, fixed: Sequence[str] = ("sim",)) -> tuple[list[str], str | None]:
        """Restart every exited service: the names restarted, and why the stack cannot go on
        (a process in ``fixed`` exited, one failed to start again, or one ran out of its
        ``MAX_RESTARTS``), else None."""
        restarted: list[str] = []
        for name in self.dead():
            if name in fixed or self.restarts.get(name, 0) >= MAX_RESTARTS:
                return restarted, f"{name} exited (log: {self.log_path(name)})"
            try:
                self.restart(name)
            except StackError as exc:
                return restarted, str(exc)
            restarted.append(name)
        return restarted, None

    def _identity(self, name: str) -> Path:
        """The config file of ``name`` (a service, the operator) in the secure deployment."""
        assert self.secure is not None
        return identity_file(self.secure, self.namespace, name)

    def session(self, *, peer: bool = False) -> zenoh.Session:
        """A client session on this stack's router; with ``peer`` (in a stack of peers) a peer
        linked to every service directly, which hears them while the router is gone."""
        identity: dict[str, Any] = {}
        if self.secure is not None:
            identity = load_identity(self._identity(OPERATOR))
        options = SessionOptions(
            namespace=self.namespace,
            connect=(self.endpoint,),
            listen=(PEER_LISTEN,) if peer and self.peers else (),
            zenoh_config=identity,
        )
        return open_session(options, wait=False)

    def wait_linked(self, session: zenoh.Session) -> None:
        """In a stack of peers, wait until the peer ``session`` (``session(peer=True)``) has a
        direct link to every service, so that it hears each from its first message on."""
        services = len([name for name in self.processes if name != "router"])
        deadline = time.monotonic() + READY_TIMEOUT_S
        while self.peers and len(list(session.info.peers_zid())) < services:
            if time.monotonic() > deadline:
                raise StackError(f"not linked to the {services} services in {READY_TIMEOUT_S} s")
            time.sleep(0.01)

    def wait_alive(self, names: Sequence[str]) -> None:
        """Wait until the liveliness token of each process of ``names`` is up (a fleet's
        robot's services' in the robot's namespace); StackError names one that exited."""
        deadline = time.monotonic() + READY_TIMEOUT_S
        with contextlib.closing(self.session()) as session:
            while True:
                spaces = {self.namespace_of(name) for name in names}
                alive = {ns: alive_services(session, Keys(ns)) for ns in spaces}
                if all(n.rpartition("/")[2] in alive[self.namespace_of(n)] for n in names):
                    return
                for name in names:
                    if self.processes[name].poll() is not None:
                        raise self._failed(name)
                if time.monotonic() > deadline:
                    raise StackError(f"{', '.join(names)} not alive after {READY_TIMEOUT_S} s")
                time.sleep(0.05)

    def kill(self, name: str) -> None:
        """``kill -9`` the process ``name`` (a fault, for the chaos bench); ``revive`` starts it
        again."""
        process = self.processes[name]
        if process.poll() is None:
            process.kill()
            process.wait()

    def stop(self, grace_s: float = 5.0) -> None:
        """SIGTERM every service at once, then the router once they are gone (their sessions
        close on it); SIGKILL what has not exited ``grace_s`` after its SIGTERM."""
        services = [n for n in self.processes if n != "router"]
        for group in (services, ["router"] if "router" in self.processes else []):
            running = [self.processes[n] for n in group if self.processes[n].poll() is None]
            for process in running:
                process.terminate()
            deadline = time.monotonic() + grace_s
            for process in running:
                try:
                    process.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
        self.processes.clear()


def query(session: Any, key: str, payload: bytes | None = None) -> dict[str, Any]:
    """The first valid reply's map to a query on ``key`` (with ``payload``); {} if none."""
    for reply in session.get(key, payload=payload, timeout=5.0):
        if reply.ok is not None:
            try:
                return unpack_map(reply.ok.payload.to_bytes())
            except MessageError:
                return {}
    return {}
