"""Two hosts made of Linux network namespaces and a veth pair: the router and the simulator on
host A (a namespace of its own), every other service on host B (this test's namespace), over
TCP between them. Needs root and ``ip netns``; skips with a message where that is not allowed,
and fails instead under ``CI``."""

from __future__ import annotations

import os
import subprocess
import threading
import uuid

import pytest

from pico.run import MissionOptions, run_mission
from tests.conftest import processes_on, wait_until

HOST_A, HOST_B = "10.199.77.1", "10.199.77.2"


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


@pytest.fixture
def host_a():
    """A network namespace joined to this one by a veth pair: HOST_A there, HOST_B here."""
    name, tag = f"pico-a-{uuid.uuid4().hex[:6]}", uuid.uuid4().hex[:6]
    here, there = f"vb{tag}", f"va{tag}"
    try:
        ip("netns", "add", name)
    except (OSError, subprocess.CalledProcessError) as exc:
        why = f"two hosts need root and 'ip netns' ({exc})"
        if os.environ.get("CI"):  # CI runs as root: there, a missing namespace is a failure
            pytest.fail(why)
        pytest.skip(why)
    try:
        ip("link", "add", here, "type", "veth", "peer", "name", there)
        ip("link", "set", there, "netns", name)
        ip("addr", "add", f"{HOST_B}/24", "dev", here)
        ip("link", "set", here, "up")
        for command in (
            ("addr", "add", f"{HOST_A}/24", "dev", there),
            ("link", "set", there, "up"),
            ("link", "set", "lo", "up"),
        ):
            ip("netns", "exec", name, "ip", *command)
        yield name
    finally:
        subprocess.run(["ip", "netns", "del", name], capture_output=True, timeout=10)
        subprocess.run(["ip", "link", "del", here], capture_output=True, timeout=10)


def test_the_mission_runs_with_router_and_sim_on_another_host(host_a):
    endpoint = f"tcp/{HOST_A}:7447"
    on_a = ["ip", "netns", "exec", host_a]
    result: dict = {}

    def mission() -> None:
        result.update(
            run_mission(
                MissionOptions(
                    world="hospital",
                    cabinets=[0],
                    endpoint=endpoint,
                    prefixes={"router": on_a, "sim": on_a},
                    timeout=60,
                    quiet=True,
                )
            )
        )

    thread = threading.Thread(target=mission)
    thread.start()
    netns = {}
    try:
        wait_until(lambda: processes_on(endpoint, "sim"), timeout=30, what="the simulator")
        (sim,) = processes_on(endpoint, "sim")
        netns["sim"] = os.readlink(f"/proc/{sim}/ns/net")
        wait_until(lambda: processes_on(endpoint, "localizer"), timeout=30, what="the localizer")
        (localizer,) = processes_on(endpoint, "localizer")
        netns["localizer"] = os.readlink(f"/proc/{localizer}/ns/net")
    finally:
        thread.join(120)
    assert netns["sim"] != netns["localizer"] == os.readlink("/proc/self/ns/net")
    assert result["success"] and result["collisions"] == 0, result.get("reason")
    assert result["cabinets"][0]["reached"]
