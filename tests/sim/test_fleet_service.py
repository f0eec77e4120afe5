"""The simulator serving a fleet (``sim.robots``) over real Zenoh, in this process: each robot
on its own keys ``<ns>/<robot>/...``, in lockstep each tick waiting for every robot's command
and every robot's stack's tocks, and a robot's contact with another told on its own keys."""

from __future__ import annotations

import queue
import threading
import time

import pytest

from common.keys import Keys
from common.lockstep import LockstepConfig
from common.messages import Event, Scan, Tock, Twist, decode, encode, pack, unpack_map
from common.session import SessionOptions
from pico.stack import alive_services
from services.sim.service import SimService
from tests.conftest import wait_until
from tests.sim.test_fleet_core import at, fleet_room

KEYS = Keys()
ROBOT_KEYS = {"a": Keys("pico/a"), "b": Keys("pico/b")}


@pytest.fixture
def fleet_sim(router, client):
    world = fleet_room([at("a", 0.0, 0.0), at("b", 1.0, 0.0)])
    sim = SimService(SessionOptions(connect=(router,)), world=world, clock="lockstep", paused=True)
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    wait_until(lambda: "sim" in alive_services(client, KEYS), what="the simulator's token")
    yield sim
    sim.stop()
    thread.join(5)
    sim.close()


def control(client, **request):
    (reply,) = list(client.get(KEYS.sim_control, payload=pack(request), timeout=5.0))
    return unpack_map(reply.ok.payload.to_bytes())


def sim_state(client):
    (reply,) = list(client.get(KEYS.state("sim"), timeout=5.0))
    return unpack_map(reply.ok.payload.to_bytes())


def listen(client, key, model):
    got: queue.Queue = queue.Queue()
    sub = client.declare_subscriber(key, lambda s: got.put(decode(s.payload.to_bytes(), model)))
    return got, sub


def test_each_robot_is_on_its_own_keys_and_a_tick_waits_for_every_robots_command(client, fleet_sim):
    scans = {name: listen(client, keys.scan, Scan) for name, keys in ROBOT_KEYS.items()}
    contacts, _sub = listen(client, ROBOT_KEYS["a"].event("robot_contact"), Event)
    cmd = {name: client.declare_publisher(keys.cmd_vel) for name, keys in ROBOT_KEYS.items()}
    # each robot's stack finds a simulator in its own namespace
    for keys in ROBOT_KEYS.values():
        assert "sim" in alive_services(client, keys)
    assert control(client, cmd="resume")["ok"]
    for k in range(60):  # a drives at b at 0.5 m/s: its front meets b's back at x = 0.8
        scan_a, scan_b = (scans[name][0].get(timeout=5.0) for name in ("a", "b"))
        assert scan_a.seq == scan_b.seq == k
        cmd["a"].put(encode(Twist(stamp=scan_a.stamp, seq=k, vx=0.5, vy=0.0, va=0.0)))
        if k == 5:  # b's answer alone is late: no tick goes out without it
            time.sleep(0.3)
            assert scans["a"][0].empty()
        cmd["b"].put(encode(Twist(stamp=scan_b.stamp, seq=k, vx=0.0, vy=0.0, va=0.0)))
    wait_until(lambda: fleet_sim.core.seq == 60, what="tick 60")
    (contact,) = [contacts.get(timeout=5.0)]
    assert contact.kind == "robot_contact" and contact.data["count"] == 1
    state = sim_state(client)
    a, b = state["robots"]
    assert (a["name"], a["robot_contacts"], a["collisions"]) == ("a", 1, 0)
    assert a["truth"][0] == pytest.approx(0.8, abs=1e-3) and b["truth"] == [1.0, 0.0, 0.0]
    assert a["commands_applied"] == b["commands_applied"] == 60
    assert state["lockstep_timeouts"] == 0
    reply = control(client, cmd="metrics", robot="a", at=60)
    assert reply["ok"] and reply["distance_m"] == pytest.approx(a["distance_m"])
    assert "no robot 'c'" in control(client, cmd="metrics", robot="c")["error"]


def test_a_fleet_tick_waits_for_each_robots_own_tocks(client, fleet_sim):
    fleet_sim.enable_lockstep(LockstepConfig(), frozenset({"supervisor"}))
    scans = {name: listen(client, keys.scan, Scan) for name, keys in ROBOT_KEYS.items()}
    tock = {n: client.declare_publisher(k.lockstep("supervisor")) for n, k in ROBOT_KEYS.items()}
    cmd = {name: client.declare_publisher(keys.cmd_vel) for name, keys in ROBOT_KEYS.items()}
    assert control(client, cmd="resume")["ok"]
    tock["a"].put(encode(Tock(service="supervisor", seq=-1, sent={})))
    time.sleep(0.3)
    assert scans["a"][0].empty()  # b's supervisor has not said it is ready
    state = sim_state(client)
    assert state["waiting_for"] == ["b/supervisor"]
    tock["b"].put(encode(Tock(service="supervisor", seq=-1, sent={})))
    for name in ("a", "b"):
        assert scans[name][0].get(timeout=5.0).seq == 0
        cmd[name].put(encode(Twist(stamp=0.0, seq=0, vx=0.0, vy=0.0, va=0.0)))
    tock["a"].put(encode(Tock(service="supervisor", seq=0, sent={})))
    time.sleep(0.3)
    assert scans["a"][0].empty()  # tick 1 waits for b's tock of tick 0 too
    tock["b"].put(encode(Tock(service="supervisor", seq=0, sent={})))
    assert scans["a"][0].get(timeout=5.0).seq == 1 and scans["b"][0].get(timeout=5.0).seq == 1


def test_a_retired_robot_is_not_waited_for(client, fleet_sim):
    scans = {name: listen(client, keys.scan, Scan) for name, keys in ROBOT_KEYS.items()}
    cmd = client.declare_publisher(ROBOT_KEYS["a"].cmd_vel)
    assert control(client, cmd="resume")["ok"]
    assert scans["a"][0].get(timeout=5.0).seq == 0
    cmd.put(encode(Twist(stamp=0.0, seq=0, vx=0.0, vy=0.0, va=0.0)))
    time.sleep(0.3)
    assert scans["a"][0].empty()  # b has not answered scan 0
    assert control(client, cmd="retire", robot="b")["ok"]
    for k in range(1, 5):  # b is no longer waited for: a's answers alone make the ticks
        scan = scans["a"][0].get(timeout=5.0)
        assert scan.seq == k
        if k == 1:
            assert {"robot": "b", "seq": 0, "passage": -1, "op": "leave"} in scan.clock.claims
        cmd.put(encode(Twist(stamp=scan.stamp, seq=k, vx=0.0, vy=0.0, va=0.0)))
    assert "no robot 'c'" in control(client, cmd="retire", robot="c")["error"]
