"""The localizer service over real Zenoh, in this process: router, sim, localizer, a client."""

from __future__ import annotations

import math
import queue
import threading

import msgpack

from common.keys import Keys
from common.messages import Scan, Twist, decode, encode, pack, unpack_map
from common.session import SessionOptions
from pico.stack import alive_services
from services.localizer.service import LocalizerService
from services.sim.service import SimService
from tests.conftest import record_truth_and_poses, wait_until
from worlds import load_world

KEYS = Keys()


def test_poses_track_the_truth_over_zenoh_and_malformed_scans_are_counted(router, client):
    world = load_world("hospital")
    options = SessionOptions(connect=(router,))
    sim = SimService(options, world=world, clock="lockstep", paused=True)
    localizer = LocalizerService(options, world=world)
    threads = [threading.Thread(target=s.serve, daemon=True) for s in (sim, localizer)]
    for thread in threads:
        thread.start()
    try:
        wait_until(lambda: {"sim", "localizer"} <= alive_services(client, KEYS), what="both tokens")
        scans: queue.Queue[Scan] = queue.Queue()
        truths, poses = record_truth_and_poses(client)
        client.declare_subscriber(
            KEYS.scan, lambda s: scans.put(decode(s.payload.to_bytes(), Scan))
        )
        cmd = client.declare_publisher(KEYS.cmd_vel)

        def answered(stamp):
            return lambda: bool(poses) and poses[-1].stamp == stamp

        raw_scan = client.declare_publisher(KEYS.scan)
        (reply,) = client.get(KEYS.sim_control, payload=pack({"cmd": "resume"}), timeout=5.0)
        assert unpack_map(reply.ok.payload.to_bytes())["ok"]
        for k in range(150):
            scan = scans.get(timeout=10.0)
            if k == 40:
                for payload in (b"\x01garbage", msgpack.packb({"stamp": 1.0, "seq": 3})):
                    raw_scan.put(payload)
            # like a controller, answer once the pose of this scan is out: none is skipped
            wait_until(answered(scan.stamp), what=f"the pose of scan {k}")
            # along the hallway, turning: 1.5 m and 0.9 rad in 5 s
            twist = Twist(stamp=scan.stamp, seq=scan.seq, vx=0.3, vy=0.05, va=0.18)
            cmd.put(encode(twist))
        tracked = [p for p in poses if p.status == "tracking" and p.stamp in truths]
        assert len(poses) == 150 and len(tracked) == 150  # tracking from the first scan
        errors = [math.hypot(p.x - truths[p.stamp].x, p.y - truths[p.stamp].y) for p in tracked]
        assert max(errors) < 0.05
        assert truths[tracked[-1].stamp].x > 2.0  # it did move
        (reply,) = client.get(KEYS.state("localizer"), timeout=5.0)
        state = unpack_map(reply.ok.payload.to_bytes())
        assert state["rejected"] == {KEYS.scan: 2}
        assert state["status"] == "tracking" and state["errors"] == 0
    finally:
        for service in (sim, localizer):
            service.stop()
        for thread in threads:
            thread.join(5)
        for service in (sim, localizer):
            service.close()
