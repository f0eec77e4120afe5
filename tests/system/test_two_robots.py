"""Two robots on one router, under ``ward/pico1`` and ``ward/pico2``: each its own simulator,
controller and supervisor (every service its own Zenoh session), each escaping its own room in
lockstep at the same time; neither hears the other's messages."""

from __future__ import annotations

import threading

import msgpack

from common.keys import Keys
from common.messages import Pose, decode, pack, unpack_map
from common.session import SessionOptions
from pico.evaluation import past_finish
from services.controller.service import ControllerService
from services.sim.service import SimService
from services.supervisor.service import EscapeSupervisor
from tests.conftest import stop_services, wait_until
from worlds import load_world

ROBOTS = {"ward/pico1": "escape_small_exit", "ward/pico2": "escape_large_parallel_exit"}


def test_two_robots_in_two_namespaces_escape_without_hearing_each_other(router, client):
    worlds = {ns: load_world(name) for ns, name in ROBOTS.items()}
    services = []
    for namespace, world in worlds.items():
        options = SessionOptions(namespace=namespace, connect=(router,))
        services += [
            SimService(options, world=world, clock="lockstep", paused=True),
            ControllerService(options, mission="escape"),
            EscapeSupervisor(options),
        ]
    heard: set[str] = set()
    truths: dict[str, list[Pose]] = {ns: [] for ns in ROBOTS}

    def on_sample(sample):
        key = str(sample.key_expr)
        heard.add(key)
        namespace = key.rsplit("/", 1)[0]
        if key == f"{namespace}/truth" and namespace in truths:
            truths[namespace].append(decode(sample.payload.to_bytes(), Pose))

    subscribers = [client.declare_subscriber("**", on_sample)]  # everything on the router
    threads = [threading.Thread(target=s.serve, daemon=True) for s in services]
    for thread in threads:
        thread.start()
    try:
        for namespace in ROBOTS:
            keys = Keys(namespace)
            wait_until(
                lambda k=keys: len(list(client.liveliness().get(k.all_alive, timeout=1.0))) >= 3,
                what=f"{namespace}'s three services",
            )
        for namespace in ROBOTS:
            (reply,) = client.get(Keys(namespace).sim_control, payload=pack({"cmd": "resume"}))
            assert unpack_map(reply.ok.payload.to_bytes())["ok"]

        def escaped(namespace):
            last = truths[namespace][-1] if truths[namespace] else None
            return last is not None and past_finish(worlds[namespace], (last.x, last.y, last.a))

        wait_until(lambda: all(escaped(ns) for ns in ROBOTS), timeout=120, what="both escapes")
        states = {}
        for namespace in ROBOTS:
            for name in ("controller", "sim"):  # the sim goes on: its count read last
                (reply,) = client.get(Keys(namespace).state(name), timeout=5.0)
                states[namespace, name] = msgpack.unpackb(reply.ok.payload.to_bytes())
    finally:
        for subscriber in subscribers:
            subscriber.undeclare()
        stop_services(services, threads)
    # every message on the router was under one robot's namespace
    mine = {
        ns: {k.removeprefix(f"{ns}/") for k in heard if k.startswith(f"{ns}/")} for ns in ROBOTS
    }
    assert set().union(*({f"{ns}/{k}" for k in keys} for ns, keys in mine.items())) == heard
    for keys in mine.values():
        assert {"scan", "odom", "truth", "cmd_vel", "goal"} <= keys
    for namespace in ROBOTS:
        sim, controller = states[namespace, "sim"], states[namespace, "controller"]
        assert sim["collisions"] == 0 and sim["lockstep_timeouts"] == 0, namespace
        assert sim["rejected"] == {} and controller["rejected"] == {}, namespace
        # the controller answered its own simulator's scans, not the other's as well
        assert controller["answered"] <= sim["seq"] + 1, namespace
