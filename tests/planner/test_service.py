"""Mapper and planner services over real Zenoh in this process, with the sim and the localizer."""

from __future__ import annotations

import math
import queue
import threading

import msgpack
import numpy as np

from common.geometry import polygon_segments, segment_distances
from common.keys import Keys
from common.messages import Goal, Grid, Path, Scan, Twist, decode, encode, pack, unpack_map
from common.session import SessionOptions
from pico.stack import alive_services
from services.localizer.service import LocalizerService
from services.mapper.service import MapperConfig, MapperService
from services.planner.service import PlannerService
from services.sim.service import SimService
from tests.conftest import record_truth_and_poses, stop_services, wait_until
from worlds import load_world

KEYS = Keys()


def ask(client, key, request=None):
    kwargs = {} if request is None else {"payload": pack(request)}
    (reply,) = client.get(key, timeout=5.0, **kwargs)
    return unpack_map(reply.ok.payload.to_bytes())


def test_grid_and_path_over_zenoh_with_replies_to_control_requests(router, client):
    world = load_world("hospital")
    options = SessionOptions(connect=(router,))
    services = [
        SimService(options, world=world, clock="lockstep", paused=True),
        LocalizerService(options, world=world),
        MapperService(options, world=world),
        PlannerService(options),
    ]
    threads = [threading.Thread(target=s.serve, daemon=True) for s in services]
    for thread in threads:
        thread.start()
    try:
        names = {"sim", "localizer", "mapper", "planner"}
        wait_until(lambda: names <= alive_services(client, KEYS), what="the four tokens")
        scans: queue.Queue[Scan] = queue.Queue()
        grids: list[Grid] = []
        paths: list[Path] = []
        _, poses = record_truth_and_poses(client)
        client.declare_subscriber(
            KEYS.scan, lambda s: scans.put(decode(s.payload.to_bytes(), Scan))
        )
        client.declare_subscriber(
            KEYS.grid, lambda s: grids.append(decode(s.payload.to_bytes(), Grid))
        )
        client.declare_subscriber(
            KEYS.path, lambda s: paths.append(decode(s.payload.to_bytes(), Path))
        )
        cmd = client.declare_publisher(KEYS.cmd_vel)
        goal = Goal(stamp=0.0, id=7, x=6.4, y=2.2, a=0.0, kind="cabinet", cabinet=1)
        assert ask(client, KEYS.sim_control, {"cmd": "resume"})["ok"]

        def answered(stamp):
            return lambda: bool(poses) and poses[-1].stamp == stamp

        for k in range(90):  # 3 s standing still
            scan = scans.get(timeout=10.0)
            wait_until(answered(scan.stamp), what=f"the pose of scan {k}")
            if k == 10:
                client.put(KEYS.goal, encode(goal))
            cmd.put(encode(Twist(stamp=scan.stamp, seq=scan.seq, vx=0.0, vy=0.0, va=0.0)))
        wait_until(lambda: len(paths) > 0, what="a path")
        # 2 to 5 grids per second of simulated time
        stamps = [g.stamp for g in grids]
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        assert 2.0 <= rate <= 5.0
        path = paths[-1]
        assert path.goal_id == 7 and len(path.points) >= 2
        np.testing.assert_allclose(path.points[-1], [6.4, 2.2])
        assert math.hypot(*(path.points[0] - [1.0, 4.45])) < 0.05
        solids = np.vstack([world.walls, *(polygon_segments(c.polygon) for c in world.cabinets)])
        segments = np.hstack([path.points[:-2], path.points[1:-1]])
        assert segment_distances(segments, solids).min() >= 0.2 - 1e-9
        planner = ask(client, KEYS.state("planner"))
        assert planner["plans"] >= 1 and planner["failures"] == 0 and planner["last_plan_ms"] > 0
        # control requests: a replan on the fine grid, a mapper reset, a bad request counted
        assert ask(client, KEYS.control("planner"), {"cmd": "replan", "fine": True})["ok"]
        wait_until(lambda: paths[-1].fine and paths[-1].compression == 1, what="a fine path")
        assert ask(client, KEYS.control("mapper"), {"cmd": "reset"}) == {"ok": True, "resets": 1}
        refused = ask(client, KEYS.control("mapper"), {"cmd": "rest"})
        assert refused["ok"] is False and "cmd" in refused["error"]
        client.put(KEYS.grid, msgpack.packb({"stamp": 1.0}))
        wait_until(
            lambda: ask(client, KEYS.state("planner"))["rejected"] == {KEYS.grid: 1},
            what="the rejected grid",
        )
        mapper = ask(client, KEYS.state("mapper"))
        folded = 3.0 * MapperConfig().integrate_hz  # 3 s of scans, folded in at integrate_hz
        assert mapper["rejected"] == {KEYS.control("mapper"): 1}
        # at real time, with every service in this one process, a busy moment can cost an update
        assert folded - 3 <= mapper["updates"] <= folded + 1
    finally:
        stop_services(services, threads)
