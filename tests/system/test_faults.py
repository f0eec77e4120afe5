"""Faults during a lockstep hospital mission, every service its own process: ``kill -9`` the
localizer, then the planner, then the supervisor; ``pico run`` starts each again and the
mission completes."""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading

from common.keys import Keys
from common.messages import Event, Pose, decode
from common.session import SessionOptions, open_session
from pico.stack import free_port, port_open
from tests.conftest import processes_on, wait_until

KEYS = Keys()


def test_the_mission_survives_kill_9_of_localizer_planner_and_supervisor(tmp_path):
    port = free_port()
    endpoint, report = f"tcp/127.0.0.1:{port}", tmp_path / "report.json"
    run = subprocess.Popen(
        [sys.executable, "-m", "pico.cli", "run", "hospital", "--cabinets", "0", "3", "1",
         "--endpoint", endpoint, "--report", str(report)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    output: list[str] = []
    reader = threading.Thread(target=lambda: output.extend(run.stdout), daemon=True)
    reader.start()
    try:
        wait_until(lambda: port_open("127.0.0.1", port), timeout=30, what="the run's router")
        session = open_session(SessionOptions(connect=(endpoint,)), wait=False)
        stamps: queue.Queue[float] = queue.Queue()
        restarted: list[str] = []
        session.declare_subscriber(
            KEYS.truth, lambda s: stamps.put(decode(s.payload.to_bytes(), Pose).stamp)
        )
        session.declare_subscriber(
            KEYS.event("restart"),
            lambda s: restarted.append(decode(s.payload.to_bytes(), Event).data["service"]),
        )
        for victim, at in (("localizer", 5.0), ("planner", 15.0), ("supervisor", 25.0)):
            while stamps.get(timeout=60) < at:
                pass
            (pid,) = processes_on(endpoint, victim)
            os.kill(pid, signal.SIGKILL)
            wait_until(lambda v=victim: v in restarted, timeout=30, what=f"{victim} restarted")
        assert run.wait(180) == 0, "".join(output)
        session.close()
    finally:
        if run.poll() is None:
            run.send_signal(signal.SIGINT)
            run.wait(30)
    data = json.loads(report.read_text())
    assert data["success"] and data["collisions"] == 0
    assert data["restarts"] == {"localizer": 1, "planner": 1, "supervisor": 1}
    assert [c["id"] for c in data["cabinets"] if c["reached"]] == [0, 3, 1]
