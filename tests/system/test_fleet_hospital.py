"""Two robots in one hospital (a fleet world, ``sim.robots``): one simulator serves both, and
each robot runs its own whole stack (localizer, mapper, planner, controller, supervisor) under
``pico/<robot>``, every service its own Zenoh session, in lockstep. Each robot finds its pose in
its own start area, sees the other only in its laser, and visits its own cabinet."""

from __future__ import annotations

import copy
import threading

from common.keys import Keys
from common.lockstep import LOCKSTEP_SERVICES, LockstepConfig
from common.messages import Event, decode, pack, unpack_map
from common.session import SessionOptions
from common.world import world_from_dict
from services.controller.service import ControllerService
from services.localizer.service import LocalizerService
from services.mapper.service import MapperService
from services.planner.service import PlannerService
from services.sim.service import SimService
from services.supervisor.service import HospitalSupervisor
from tests.conftest import stop_services, wait_until
from worlds import load_world

# a at the west end of the hallway (the map's start area), b at its east end
EAST_AREA = [[12.5, 4.25], [13.5, 4.25], [13.5, 5.25], [12.5, 5.25]]
CABINETS = {"a": [0], "b": [2]}  # the south-west room's and the south-east room's


def two_robot_hospital(robots):
    raw = copy.deepcopy(load_world("hospital").raw)
    raw["name"] = "hospital_two_robots"
    raw["sim"].pop("start")
    raw["sim"]["robots"] = robots
    return world_from_dict(raw, "hospital_two_robots")


def robot_stack(router, namespace, world, cabinets, robot):
    options = SessionOptions(namespace=namespace, connect=(router,))
    return [
        LocalizerService(options, world=world),
        MapperService(options, world=world),
        PlannerService(options),
        ControllerService(options, mission="hospital"),
        HospitalSupervisor(options, world=world, cabinets=cabinets, robot=robot),
    ]


def start_fleet(router, client, world, cabinets):
    """The simulator and each robot's stack, in lockstep; ``events`` collects each robot's
    ``reached`` and ``traffic`` events."""
    sim = SimService(SessionOptions(connect=(router,)), world=world, clock="lockstep", paused=True)
    services = [sim]
    for name, queue in cabinets.items():
        services += robot_stack(router, f"pico/{name}", world.for_robot(name), queue, name)
    run = frozenset(LOCKSTEP_SERVICES)
    for service in services:
        service.enable_lockstep(LockstepConfig(), run)
    events: dict[str, list[Event]] = {name: [] for name in cabinets}
    subscribers = [
        client.declare_subscriber(
            Keys(f"pico/{name}").of("event/*"),
            lambda s, n=name: events[n].append(decode(s.payload.to_bytes(), Event)),
        )
        for name in cabinets
    ]
    threads = [threading.Thread(target=s.serve, daemon=True) for s in services]
    for thread in threads:
        thread.start()
    return sim, services, threads, subscribers, events


def reached(events, name):
    return [e.data["cabinet"] for e in events[name] if e.kind == "reached"]


def run_fleet(router, client, world, cabinets, timeout=240):
    """Run the fleet until every robot has reached its cabinets; the simulator's state, the
    bodies by name and each robot's events."""
    sim, services, threads, subscribers, events = start_fleet(router, client, world, cabinets)
    try:
        for name in cabinets:
            keys = Keys(f"pico/{name}")
            wait_until(
                lambda k=keys: len(list(client.liveliness().get(k.all_alive, timeout=1.0))) >= 6,
                what=f"robot {name}'s services and the simulator's token",
            )
        (reply,) = client.get(Keys().sim_control, payload=pack({"cmd": "resume"}))
        assert unpack_map(reply.ok.payload.to_bytes())["ok"]
        wait_until(
            lambda: all(reached(events, n) == queue for n, queue in cabinets.items()),
            timeout=timeout,
            what="every robot's cabinets",
        )
        return sim.state(), {b.name: b for b in sim.core.bodies}, events
    finally:
        for subscriber in subscribers:
            subscriber.undeclare()
        stop_services(services, threads)


def test_two_robots_each_visit_their_cabinet_in_one_hospital(router, client):
    world = two_robot_hospital([
        {"name": "a", "start": {"x": 1.0, "y": 4.6, "a": 0.3}},
        {"name": "b", "start": {"x": 13.0, "y": 4.8, "a": 2.8}, "start_area": EAST_AREA},
    ])  # fmt: skip
    state, bodies, _ = run_fleet(router, client, world, CABINETS)
    for robot in state["robots"]:
        assert robot["collisions"] == 0 and robot["robot_contacts"] == 0, robot
    assert state["lockstep_timeouts"] == 0
    for name, cabinets in CABINETS.items():
        assert world.cabinets[cabinets[0]].reached(bodies[name].truth), name
        assert bodies[name].min_robot_clearance > 1.0  # they never met


HALL_AREA = [[3.0, 4.25], [4.0, 4.25], [4.0, 5.25], [3.0, 5.25]]
ROOM_AREA = [[1.4, 2.2], [2.4, 2.2], [2.4, 3.2], [1.4, 3.2]]


def test_two_robots_pass_one_doorway_in_opposite_directions(router, client):
    """a goes from the hallway into the south-west room (cabinet 0), b out of it through the
    same door (x 1.6 to 2.4 on y = 4) to the north-west room (cabinet 3), both at once: one
    waits outside the doorway's zone until the other is through."""
    world = two_robot_hospital([
        {"name": "a", "start": {"x": 3.5, "y": 4.7, "a": 3.1}, "start_area": HALL_AREA},
        {"name": "b", "start": {"x": 1.9, "y": 2.7, "a": 1.6}, "start_area": ROOM_AREA},
    ])  # fmt: skip
    cabinets = {"a": [0], "b": [3]}
    state, bodies, events = run_fleet(router, client, world, cabinets)
    for robot in state["robots"]:
        assert robot["collisions"] == 0 and robot["robot_contacts"] == 0, robot
    assert state["lockstep_timeouts"] == 0
    waits = [n for n in cabinets for e in events[n] if e.kind == "traffic"]
    assert len(waits) >= 1  # the doorway was asked for by both: one of them waited
    for name, queue in cabinets.items():
        assert world.cabinets[queue[0]].reached(bodies[name].truth), name
