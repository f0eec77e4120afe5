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


def two_robot_hospital():
    raw = copy.deepcopy(load_world("hospital").raw)
    raw["name"] = "hospital_two_robots"
    raw["sim"].pop("start")
    raw["sim"]["robots"] = [
        {"name": "a", "start": {"x": 1.0, "y": 4.6, "a": 0.3}},
        {"name": "b", "start": {"x": 13.0, "y": 4.8, "a": 2.8}, "start_area": EAST_AREA},
    ]
    return world_from_dict(raw, "hospital_two_robots")


def robot_stack(router, namespace, world, cabinets):
    options = SessionOptions(namespace=namespace, connect=(router,))
    return [
        LocalizerService(options, world=world),
        MapperService(options, world=world),
        PlannerService(options),
        ControllerService(options, mission="hospital"),
        HospitalSupervisor(options, world=world, cabinets=cabinets),
    ]


def test_two_robots_each_visit_their_cabinet_in_one_hospital(router, client):
    world = two_robot_hospital()
    sim = SimService(SessionOptions(connect=(router,)), world=world, clock="lockstep", paused=True)
    services = [sim]
    for name, cabinets in CABINETS.items():
        services += robot_stack(router, f"pico/{name}", world.for_robot(name), cabinets)
    run = frozenset(LOCKSTEP_SERVICES)
    for service in services:
        service.enable_lockstep(LockstepConfig(), run)
    reached: dict[str, list[Event]] = {name: [] for name in CABINETS}
    subscribers = [
        client.declare_subscriber(
            Keys(f"pico/{name}").event("reached"),
            lambda s, n=name: reached[n].append(decode(s.payload.to_bytes(), Event)),
        )
        for name in CABINETS
    ]
    threads = [threading.Thread(target=s.serve, daemon=True) for s in services]
    for thread in threads:
        thread.start()
    try:
        for name in CABINETS:
            keys = Keys(f"pico/{name}")
            wait_until(
                lambda k=keys: len(list(client.liveliness().get(k.all_alive, timeout=1.0))) >= 6,
                what=f"robot {name}'s services and the simulator's token",
            )
        (reply,) = client.get(Keys().sim_control, payload=pack({"cmd": "resume"}))
        assert unpack_map(reply.ok.payload.to_bytes())["ok"]
        wait_until(
            lambda: all(reached[name] for name in CABINETS), timeout=240, what="both cabinets"
        )
        state = sim.state()
        for robot in state["robots"]:
            assert robot["collisions"] == 0 and robot["robot_contacts"] == 0, robot
        assert state["lockstep_timeouts"] == 0
        for name, cabinets in CABINETS.items():
            assert [e.data["cabinet"] for e in reached[name]] == cabinets
            (body,) = [b for b in sim.core.bodies if b.name == name]
            assert world.cabinets[cabinets[0]].reached(body.truth), (name, body.truth)
            assert body.min_robot_clearance > 1.0  # they never met
    finally:
        for subscriber in subscribers:
            subscriber.undeclare()
        stop_services(services, threads)
