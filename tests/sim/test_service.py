"""The simulator service over real Zenoh, in this process: router, sim and a test client."""

from __future__ import annotations

import json
import queue
import threading
import time

import msgpack
import numpy as np
import pytest

from common.keys import Keys
from common.lockstep import LockstepConfig
from common.messages import (
    Clock,
    DueTock,
    Event,
    Odometry,
    Scan,
    Tock,
    Twist,
    decode,
    encode,
    pack,
    unpack_map,
)
from common.session import SessionOptions
from common.tick import DT
from pico.stack import alive_services
from services.sim.service import MAX_LAG_S, SimConfig, SimService, pace
from tests.conftest import door_room, square_room, wait_until

KEYS = Keys()


@pytest.fixture
def start_sim(router, client):
    started = []

    def start(world, **kwargs):
        sim = SimService(SessionOptions(connect=(router,)), world=world, paused=True, **kwargs)
        thread = threading.Thread(target=sim.serve, daemon=True)
        thread.start()
        started.append((sim, thread))
        # the token comes last: once it is seen, the control queryable is in place too
        wait_until(lambda: "sim" in alive_services(client, KEYS), what="the simulator's token")
        return sim

    yield start
    for sim, thread in started:
        sim.stop()
        thread.join(5)
        sim.close()


def control(client, **request):
    replies = list(client.get(KEYS.sim_control, payload=pack(request), timeout=5.0))
    assert len(replies) == 1 and replies[0].ok is not None
    return unpack_map(replies[0].ok.payload.to_bytes())


def sim_state(client):
    (reply,) = list(client.get(KEYS.state("sim"), timeout=5.0))
    return unpack_map(reply.ok.payload.to_bytes())


def collect_scans(client):
    scans: queue.Queue[Scan] = queue.Queue()
    sub = client.declare_subscriber(
        KEYS.scan, lambda s: scans.put(decode(s.payload.to_bytes(), Scan))
    )
    return scans, sub


def test_lockstep_waits_for_each_answer_and_survives_malformed_commands(client, start_sim):
    sim = start_sim(square_room(4.0), clock="lockstep")
    scans, _sub = collect_scans(client)
    cmd = client.declare_publisher(KEYS.cmd_vel)
    assert control(client, cmd="resume")["ok"]
    garbage = [b"\x00\xff", msgpack.packb({"seq": 1}), msgpack.packb([1, 2, 3])]
    got = []
    for k in range(60):
        scan = scans.get(timeout=5.0)
        got.append(scan)
        if k % 20 == 10:
            for payload in garbage:
                cmd.put(payload)
        cmd.put(encode(Twist(stamp=scan.stamp, seq=scan.seq, vx=0.3, vy=0.0, va=0.0)))
    assert [s.seq for s in got] == list(range(60))
    np.testing.assert_allclose(np.diff([s.stamp for s in got]), 1 / 30, atol=1e-12)
    wait_until(lambda: sim.core.seq == 60, what="tick 60")
    state = sim_state(client)
    assert state["rejected"] == {KEYS.cmd_vel: 3 * len(garbage)}
    assert state["lockstep_timeouts"] == 0
    assert state["truth"][0] == pytest.approx(0.3 * 60 / 30)


def test_lockstep_sends_a_tick_once_the_tocks_due_at_it_have_come_and_relays_them(
    client, start_sim
):
    sim = start_sim(square_room(4.0), clock="lockstep")
    sim.enable_lockstep(LockstepConfig(), frozenset({"supervisor"}))
    scans, _sub = collect_scans(client)
    cmd = client.declare_publisher(KEYS.cmd_vel)
    tock = client.declare_publisher(KEYS.lockstep("supervisor"))
    assert control(client, cmd="resume")["ok"]
    time.sleep(0.3)
    assert scans.empty() and sim_state(client)["waiting_for"] == ["supervisor"]  # not ready
    tock.put(encode(Tock(service="supervisor", seq=-1, sent={})))
    scan0 = scans.get(timeout=5.0)
    assert scan0.seq == 0 and scan0.clock == Clock(tocks={})  # "ready" is no tick's output
    cmd.put(encode(Twist(stamp=scan0.stamp, seq=0, vx=0.0, vy=0.0, va=0.0)))
    time.sleep(0.3)  # the answer alone does not make tick 1: the supervisor's tock of 0 is due
    assert scans.empty() and sim_state(client)["waiting_for"] == ["supervisor"]
    replan = {"service": "planner", "request": {"cmd": "replan"}}
    tock.put(encode(Tock(service="supervisor", seq=0, sent={"goal": 1}, requests=[replan])))
    scan1 = scans.get(timeout=5.0)
    assert scan1.seq == 1 and scan1.clock is not None
    assert scan1.clock.tocks == {"supervisor": DueTock(seq=0, sent={"goal": 1})}
    assert scan1.clock.requests == [replan]
    assert sim.lockstep_timeouts == 0


def test_a_tock_on_another_services_key_is_refused(client, start_sim):
    """The router lets each service put only its own tocks; one that names another service
    than its key's would speak for that one."""
    sim = start_sim(square_room(4.0), clock="lockstep")
    sim.enable_lockstep(LockstepConfig(), frozenset({"supervisor"}))
    forged = client.declare_publisher(KEYS.lockstep("controller"))
    forged.put(encode(Tock(service="supervisor", seq=-1, sent={})))
    wait_until(lambda: sim.rejected.get(KEYS.all_lockstep) == 1, what="the refused tock")
    assert control(client, cmd="resume")["ok"]
    assert sim_state(client)["waiting_for"] == ["supervisor"]  # still not ready


def test_the_realtime_clock_is_due_every_period_and_goes_on_from_now_after_a_stall():
    period = DT / 4.0  # --speed 4
    due, wait = pace(0.0, 0.001, period)  # tick 1, asked 1 ms after tick 0
    assert due == period and wait == pytest.approx(period - 0.001)
    # behind by less than MAX_LAG_S: no wait, and the due times stay on the grid (no drift)
    due, wait = pace(10 * period, 10 * period + 0.1, period)
    assert due == pytest.approx(11 * period) and wait == 0.0
    # a stall of 1 s: the next tick at once, and the clock counts on from then, not in a burst
    stalled = 10 * period + 1.0
    due, wait = pace(10 * period, stalled, period)
    assert (due, wait) == (stalled, 0.0)
    assert pace(due, stalled, period) == (pytest.approx(stalled + period), pytest.approx(period))


def test_realtime_ticks_are_never_ahead_of_the_wall_clock_times_speed(client, start_sim):
    # how fast a loaded machine keeps up is a benchmark (pico bench sim); ahead it must never be
    start_sim(square_room(4.0), clock="realtime", speed=4.0)
    scans, _sub = collect_scans(client)
    control(client, cmd="resume")
    first = scans.get(timeout=5.0)
    t0 = time.monotonic()
    wait_until(lambda: scans.qsize() >= 24, what="24 more scans")  # 0.2 s at 120 Hz
    elapsed = time.monotonic() - t0
    assert first.seq in (0, 1)
    # at most one tick per DT / 4 of wall time, and the MAX_LAG_S a late clock may catch up
    assert scans.qsize() <= (elapsed + MAX_LAG_S) * 4 / DT + 1
    stamps = [scans.get().stamp for _ in range(scans.qsize())]
    assert np.allclose(np.diff(stamps), DT)  # every tick, one DT of simulated time apart


def test_pause_step_reset_and_bad_requests(client, start_sim, tmp_path):
    sim = start_sim(square_room(4.0), clock="realtime", speed=1.0)
    assert control(client, cmd="resume")["ok"]
    wait_until(lambda: sim.core.seq > 3, what="ticks")
    paused = control(client, cmd="pause")
    time.sleep(0.2)
    assert sim.core.seq == paused["seq"]
    assert control(client, cmd="step", n=5)["seq"] == paused["seq"] + 5
    assert control(client, cmd="reset")["seq"] == 0
    bad = control(client, cmd="jump")
    assert not bad["ok"] and "cmd" in bad["error"]
    missing = tmp_path / "missing.json"
    reply = control(client, cmd="set_world", world=str(missing))
    assert not reply["ok"] and str(missing) in reply["error"]
    assert sim_state(client)["rejected"] == {KEYS.sim_control: 1}
    other = tmp_path / "room.json"
    other.write_text(json.dumps(square_room(6.0).raw))
    assert control(client, cmd="set_world", world=str(other))["world"] == "room"


def test_open_door_over_zenoh_opens_the_door_within_reach(client, start_sim):
    world = door_room(0.8, 0.5, 0.0)
    sim = start_sim(world, clock="realtime", speed=2.0)
    events: queue.Queue[Event] = queue.Queue()
    _sub = client.declare_subscriber(
        KEYS.event("door"), lambda s: events.put(decode(s.payload.to_bytes(), Event))
    )
    control(client, cmd="resume")
    assert sim_state(client)["doors"] == ["closed"]
    client.put(KEYS.open_door, msgpack.packb({}))
    event = events.get(timeout=5.0)
    assert event.data == {"door": 0}
    assert sim_state(client)["doors"] == ["opening"]
    wait_until(lambda: sim.core.doors[0].state == "open", timeout=10.0, what="door open")


def test_a_lossy_link_leaves_out_the_scans_its_seed_says_and_holds_odometry_back(client, start_sim):
    config = SimConfig(drop_scans=0.4, odom_delay_s=0.1, link_seed=3)
    start_sim(square_room(4.0), config=config, clock="realtime", speed=1.0)
    scans, _scan_sub = collect_scans(client)
    odometry: queue.Queue[Odometry] = queue.Queue()
    _odom_sub = client.declare_subscriber(
        KEYS.odom, lambda s: odometry.put(decode(s.payload.to_bytes(), Odometry))
    )
    ticks = 60
    last = control(client, cmd="step", n=ticks)["seq"]
    assert last == ticks  # ticks 1 to 60 are published (tick 0 is the paused start)
    # the link's own generator, drawn once per tick in order: which scans it keeps
    draws = np.random.default_rng(3).random(ticks)
    kept = [seq for seq in range(1, ticks + 1) if draws[seq - 1] >= 0.4]
    delay = 3  # 0.1 s of odometry held back: three ticks of 1/30 s
    wait_until(lambda: odometry.qsize() >= ticks - delay, what="odometry")
    wait_until(lambda: scans.qsize() >= len(kept), what="scans")
    time.sleep(0.2)  # nothing more is on its way: the simulator is paused
    assert sorted(scans.get().seq for _ in range(scans.qsize())) == kept
    assert [odometry.get().seq for _ in range(odometry.qsize())] == list(
        range(1, ticks + 1 - delay)
    )
