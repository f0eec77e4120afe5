"""Shared fixtures: free loopback ports, an in-process Zenoh router, small hand-made worlds."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh
from hypothesis import settings

from common.keys import Keys
from common.messages import Pose, PoseEstimate, decode
from common.router import open_router
from common.session import SessionOptions, open_session
from common.world import World, world_from_dict
from pico.stack import free_port

# Property tests draw the same examples on every run, so that CI cannot turn red on a draw that
# no one has seen; no time limits per example on a shared 2-core machine.
settings.register_profile("pico", derandomize=True, deadline=None)
settings.load_profile("pico")


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def router(endpoint: str) -> Iterator[str]:
    """A real Zenoh router in this process; yields its endpoint."""
    session = open_router([endpoint])
    yield endpoint
    session.close()


@pytest.fixture
def client(router: str) -> Iterator[zenoh.Session]:
    session = open_session(SessionOptions(connect=(router,)), wait=False)
    yield session
    session.close()


def square_room(side: float = 4.0, **sim: Any) -> World:
    """A closed square room centred on the origin, the robot at its centre facing +x."""
    h = side / 2
    points = [{"x": -h, "y": -h}, {"x": h, "y": -h}, {"x": h, "y": h}, {"x": -h, "y": h}]
    sim.setdefault("start", {"x": 0.0, "y": 0.0, "a": 0.0})
    return world_from_dict(
        {"points": points, "walls": [[0, 1], [1, 2], [2, 3], [3, 0]], "sim": sim}, "square_room"
    )


QUIET = {"laser": 0.0, "odom_trans": 0.0, "odom_rot": 0.0, "odom_bias": 0.0}  # noise off


def fleet_room(robots, side=8.0, **sim):
    """A closed square room of ``side`` m centred on the origin with ``robots`` (sim.robots)."""
    h = side / 2
    points = [{"x": -h, "y": -h}, {"x": h, "y": -h}, {"x": h, "y": h}, {"x": -h, "y": h}]
    block = {"robots": robots, "noise": QUIET, **sim}
    walls = [[0, 1], [1, 2], [2, 3], [3, 0]]
    return world_from_dict({"points": points, "walls": walls, "sim": block}, "fleet_room")


def at(name, x, y, a=0.0):
    return {"name": name, "start": {"x": x, "y": y, "a": a}}


def door_room(door_x: float, half_width: float, start_x: float, **sim: Any) -> World:
    """A closed 6 x 6 m room with one closed door across x = ``door_x``, |y| <= ``half_width``;
    the robot at (``start_x``, 0) facing +x, towards the door."""
    points = [
        {"x": -3.0, "y": -3.0}, {"x": 3.0, "y": -3.0}, {"x": 3.0, "y": 3.0}, {"x": -3.0, "y": 3.0},
        {"x": door_x, "y": -half_width}, {"x": door_x, "y": half_width},
    ]  # fmt: skip
    block = {"start": {"x": start_x, "y": 0.0, "a": 0.0}, "doors_closed": [0], **sim}
    return world_from_dict(
        {
            "points": points,
            "walls": [[0, 1], [1, 2], [2, 3], [3, 0]],
            "doors": [[[4, 5]]],
            "sim": block,
        },
        "door_room",
    )


def inner_wall_room() -> World:
    """A 4 x 4 m room centred on the origin with an inner wall from (0, -2) up to (0, 0)."""
    points = [
        {"x": -2, "y": -2}, {"x": 2, "y": -2}, {"x": 2, "y": 2}, {"x": -2, "y": 2},
        {"x": 0, "y": -2}, {"x": 0, "y": 0},
    ]  # fmt: skip
    walls = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5]]
    return world_from_dict({"points": points, "walls": walls}, "inner_wall_room")


def record_truth_and_poses(
    session: zenoh.Session,
) -> tuple[dict[float, Pose], list[PoseEstimate]]:
    """Subscribe to ``pico/truth`` (by stamp) and ``pico/pose`` (in arrival order)."""
    keys = Keys()
    truths: dict[float, Pose] = {}
    poses: list[PoseEstimate] = []

    def on_truth(sample: zenoh.Sample) -> None:
        pose = decode(sample.payload.to_bytes(), Pose)
        truths[pose.stamp] = pose

    session.declare_subscriber(keys.truth, on_truth)
    session.declare_subscriber(
        keys.pose, lambda s: poses.append(decode(s.payload.to_bytes(), PoseEstimate))
    )
    return truths, poses


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``pico run hospital --cabinets 0`` (lockstep) with a recording, a video and snapshots:
    the folder of the snapshots and video, and the MCAP file."""
    folder = tmp_path_factory.mktemp("recorded")
    live, recording = folder / "live", folder / "run.mcap"
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", "hospital", "--cabinets", "0",
         "--timeout", "60", "--record", str(recording),
         "--snapshots", str(live), "--video", str(live / "run.mp4")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    return live, recording


def refused(command: list[str]) -> str:
    """Run a command that must refuse its input: exit code 2 and one line on stderr, returned."""
    result = subprocess.run([sys.executable, *command], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    (line,) = result.stderr.strip().splitlines()
    return line


def wait_until(
    condition: Callable[[], bool], timeout: float = 10.0, what: str = "condition"
) -> None:
    """Poll ``condition`` until it holds; fail the test after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.01)


def processes_on(endpoint: str, name: str = "") -> list[int]:
    """Pids of the processes whose command line names ``endpoint``: the run's router and
    services (only ``services.<name>`` if a name is given), once they run Python (not while a
    command prefix such as ``ip netns exec`` is still setting up)."""
    pids = []
    for entry in Path("/proc").iterdir():
        try:
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        ours = f"services.{name}" in command or (not name and "common.router" in command)
        python = command.startswith(f"{sys.executable} ")
        if entry.name.isdigit() and endpoint in command and ours and python:
            pids.append(int(entry.name))
    return pids


def command_line(pid: int) -> list[str]:
    """The arguments a process was started with."""
    return Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")[:-1]


def stop_services(services: list[Any], threads: list[Any]) -> None:
    """Stop in-process services, wait for their loops, close their sessions."""
    for service in services:
        service.stop()
    for thread in threads:
        thread.join(5)
    for service in services:
        service.close()
