"""Faults during a lockstep hospital mission, every service its own process: ``kill -9`` the
planner, then the localizer far from the start area, then the supervisor (``pico run`` starts
each again); ten thousand malformed messages from an outside client. The mission completes."""

from __future__ import annotations

import csv
import json
import math
import os
import queue
import signal
import subprocess
import sys
import threading

import msgpack
import numpy as np
import pytest
from zenoh import CongestionControl

from common.keys import Keys
from common.messages import Event, Pose, PoseEstimate, decode, unpack_map
from common.session import SessionOptions, open_session
from pico.stack import alive_services, free_port, port_open
from services.sim.core import BaseParams
from tests.conftest import processes_on, wait_until

KEYS = Keys()
BLOCK = CongestionControl.BLOCK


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
        poses: list[tuple[float, str]] = []
        session.declare_subscriber(
            KEYS.pose,
            lambda s: poses.append(
                (lambda p: (p.stamp, p.status))(decode(s.payload.to_bytes(), PoseEstimate))
            ),
        )
        session.declare_subscriber(
            KEYS.truth, lambda s: stamps.put(decode(s.payload.to_bytes(), Pose).stamp)
        )
        session.declare_subscriber(
            KEYS.event("restart"),
            lambda s: restarted.append(decode(s.payload.to_bytes(), Event).data["service"]),
        )
        for victim, at in (("planner", 15.0), ("localizer", 22.0), ("supervisor", 30.0)):
            try:
                while stamps.get(timeout=60) < at:
                    pass
            except queue.Empty:
                pytest.fail(f"no tick for 60 s before killing the {victim}:\n" + "".join(output))
            (pid,) = processes_on(endpoint, victim)
            if victim == "localizer":
                before_kill = len(poses)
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
    # the localizer, killed in the hallway after cabinet 0, tracks again within 1 s of
    # simulated time from the pose it kept, not as if the robot stood in the start area
    last = max(stamp for stamp, status in poses[:before_kill] if status == "tracking")
    after = [stamp for stamp, status in poses[before_kill:] if stamp > last]
    back = min(
        stamp for stamp, status in poses[before_kill:] if stamp > last and status == "tracking"
    )
    assert after and back - last <= 1.0, (last, back)


def malformed(rng: np.random.Generator, sample: dict) -> bytes:
    """A payload that no decoder may accept, built one of five ways."""
    fields = dict(sample)
    how = rng.integers(5)
    if how == 0:
        return b"\xc1" + rng.bytes(int(rng.integers(0, 64)))  # 0xc1 is never valid msgpack
    if how == 1:
        return msgpack.packb(["x", 1.5])  # not a map (nor a list of cabinet ids)
    if how == 2:
        fields["stamp"] = float(rng.choice([math.nan, math.inf, -math.inf]))
    elif how == 3:
        fields["unexpected"] = rng.bytes(8)
    else:  # an array that claims far more elements than it carries
        fields["stamp"] = {"dtype": "<f4", "shape": [10**9], "data": b""}
    return msgpack.packb(fields, use_bin_type=True)


def test_ten_thousand_malformed_messages_during_a_mission_are_counted_and_survived(tmp_path):
    port = free_port()
    endpoint, report = f"tcp/127.0.0.1:{port}", tmp_path / "report.json"
    run = subprocess.Popen(
        [sys.executable, "-m", "pico.cli", "run", "hospital", "--cabinets", "0", "3",
         "--endpoint", endpoint, "--report", str(report)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        wait_until(lambda: port_open("127.0.0.1", port), timeout=30, what="the run's router")
        session = open_session(SessionOptions(connect=(endpoint,)), wait=False)
        stamps: queue.Queue[float] = queue.Queue()
        truths = session.declare_subscriber(
            KEYS.truth, lambda s: stamps.put(decode(s.payload.to_bytes(), Pose).stamp)
        )
        while stamps.get(timeout=60) < 3.0:
            pass
        truths.undeclare()  # (it would hear the malformed truths too)
        keys = [KEYS.scan, KEYS.odom, KEYS.truth, KEYS.pose, KEYS.grid, KEYS.goal, KEYS.path,
                KEYS.cmd_vel, KEYS.open_door, KEYS.supervisor_tasks, KEYS.event("emergency_stop"),
                KEYS.event("reached"), KEYS.debug("supervisor", "fsm")]  # fmt: skip
        sample = {"stamp": 1.0, "seq": 1, "x": 0.0, "y": 0.0, "a": 0.0}
        rng, sent = np.random.default_rng(7), dict.fromkeys(keys, 0)
        for k in range(10_000):
            key = keys[k % len(keys)]
            # blocking, not dropping when the link is busy: every one of them arrives
            session.put(key, malformed(rng, sample), congestion_control=BLOCK)
            sent[key] += 1
        expected = {"sim": KEYS.cmd_vel, "localizer": KEYS.scan, "mapper": KEYS.pose,
                    "planner": KEYS.grid, "controller": KEYS.path,
                    "supervisor": KEYS.supervisor_tasks}  # fmt: skip
        states: dict[str, dict] = {}

        def all_counted() -> bool:
            states.clear()
            for reply in session.get(KEYS.all_states, timeout=5.0):
                state = unpack_map(reply.ok.payload.to_bytes())
                states[state["service"]] = state
            return all(
                states.get(name, {}).get("rejected", {}).get(key) == sent[key]
                for name, key in expected.items()
            )

        wait_until(all_counted, timeout=20, what="every malformed message counted")
        alive = alive_services(session, KEYS)
        session.close()
        assert run.wait(180) == 0, run.stdout.read()
    finally:
        if run.poll() is None:
            run.send_signal(signal.SIGINT)
            run.wait(30)
    assert {"sim", "localizer", "mapper", "planner", "controller", "supervisor"} <= alive
    data = json.loads(report.read_text())
    assert data["success"] and data["collisions"] == 0 and data["restarts"] == {}
    # (every malformed message to a key a service listens on was counted there: all_counted)
    assert all(s["errors"] == 0 for s in states.values())
    total = sum(s["rejected_total"] for s in states.values())
    print(f"rejections counted: {total}, by service:",
          {n: s["rejected_total"] for n, s in sorted(states.items())})  # fmt: skip


def test_a_lossy_link_drops_a_tenth_of_the_scans_and_delays_odometry_and_the_mission_completes(
    tmp_path,
):
    lossy, report = tmp_path / "lossy.json", tmp_path / "report.json"
    lossy.write_text(json.dumps({"sim": {"drop_scans": 0.1, "odom_delay_s": 0.05, "link_seed": 3}}))
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", "hospital", "--cabinets", "0", "3",
         "--config", str(lossy), "--report", str(report), "--timeout", "150"],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    data = json.loads(report.read_text())
    assert data["success"] and data["collisions"] == 0
    assert 0.07 < data["link"]["dropped_scans"] / (data["sim_time_s"] * 30) < 0.13
    assert data["link"]["odom_delay_s"] == 0.05
    assert data["localization"]["rms_xy_m"] < 0.01  # 0.6 mm: as on a clean link


def killed_run(tmp_path, *kills: str, extra: tuple[str, ...] = ()) -> dict:
    """``pico run hospital --cabinets 0 3`` with these ``--kill``s: its report."""
    report = tmp_path / f"{'+'.join(kills).replace('@', '-')}.json"
    flags = [arg for kill in kills for arg in ("--kill", kill)] + list(extra)
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", "hospital", "--cabinets", "0", "3",
         "--timeout", "120", *flags, "--report", str(report)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    return json.loads(report.read_text())


@pytest.mark.parametrize(
    "kills",
    [
        ("supervisor@POSITIONING",),  # before cabinet 0 is announced
        ("supervisor@reached",),  # right after the announcement
        # the controller comes back without the goal: lockstep holds the ticks while it is
        # gone, so no tick of the supervisor sees it missing, and the supervisor must send the
        # goal again when its token is back (without, the cabinet is skipped)
        ("controller@POSITIONING",),
    ],
)
def test_kills_around_an_announcement_lose_and_double_nothing(tmp_path, kills):
    """The supervisor killed right before and right after it announces cabinet 0, and the
    controller while it positions there: each cabinet is reached and announced once (the run's
    verdict fails a doubled or a lost announcement), each fault in the report with its
    recovery."""
    data = killed_run(tmp_path, *kills)
    assert data["success"] and data["collisions"] == 0, (kills, data["reason"])
    assert [c["id"] for c in data["cabinets"] if c["reached"]] == [0, 3]
    assert sorted(f["service"] for f in data["faults"]) == sorted(k.split("@")[0] for k in kills)
    for fault in data["faults"]:
        assert fault["scheduled"] and fault["recovery_s"] is not None, fault
        assert fault["recovery_s"] <= 1.0, fault


def test_the_base_watchdog_stops_the_robot_when_the_controller_is_killed_at_real_time(tmp_path):
    """At ``--speed 1`` the simulator does not wait: with the controller killed on the way to
    cabinet 0, the base's watchdog brakes it to a stop within 0.3 s of the kill (the truth of
    the trace), long before the controller is back, and within the distance its parameters
    allow: full speed for ``cmd_timeout_s``, then braking, plus a tick for when the run saw
    the kill."""
    report, trace = tmp_path / "report.json", tmp_path / "trace.csv"
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", "hospital", "--cabinets", "0", "--speed", "1",
         "--timeout", "60", "--kill", "controller@4", "--report", str(report),
         "--trace", str(trace)],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    (fault,) = json.loads(report.read_text())["faults"]
    rows = np.genfromtxt(trace, delimiter=",", skip_header=1, usecols=(0, 1, 2))
    after = rows[rows[:, 0] >= fault["at_s"]]
    moving = np.hypot(*np.diff(after[:, 1:], axis=0).T) > 1e-6  # truth moved this tick
    stopped = int(np.argmin(moving))  # the first tick the base stood still
    assert not moving[stopped], "the base never stood still after the kill"
    assert after[stopped, 0] - after[0, 0] <= 0.3
    travel = np.hypot(*(after[stopped, 1:] - after[0, 1:]))
    base, top = BaseParams(), 0.5 * math.sqrt(2)  # vx and vy each capped at 0.5 m/s
    bound = top * base.cmd_timeout_s + top**2 / (2 * base.brake_linear) + top / 30
    assert travel < min(bound, 0.1), (travel, bound)  # and the target, 0.1 m


def test_a_router_restart_mid_mission_loses_nothing(tmp_path):
    """``kill -9`` of the router at 5 s: ``pico run`` starts it again on the same endpoint,
    the services (linked to each other directly) go on, and the planner, killed after that,
    finds the others through the new router. The run heard every tick meanwhile: its trace
    has every tick, 1/30 s apart, and each cabinet is reached and announced once."""
    trace = tmp_path / "trace.csv"
    data = killed_run(tmp_path, "router@5", "planner@8", extra=("--trace", str(trace)))
    assert data["success"] and data["collisions"] == 0, data["reason"]
    assert [c["id"] for c in data["cabinets"] if c["reached"]] == [0, 3]
    assert data["restarts"] == {"router": 1, "planner": 1}
    assert [f["service"] for f in data["faults"]] == ["router", "planner"]
    assert all(f["recovery_s"] is not None and f["recovery_s"] <= 1.0 for f in data["faults"])
    with trace.open() as rows:
        stamps = np.array([float(row["stamp"]) for row in csv.DictReader(rows)])
    assert stamps[-1] > 8.0 and np.allclose(np.diff(stamps), 1 / 30, atol=1e-5)
