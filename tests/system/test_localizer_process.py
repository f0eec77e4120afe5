"""The localizer as its own process next to the simulator process, over a router."""

from __future__ import annotations

import math

from common.keys import Keys
from common.messages import Twist, encode
from pico.stack import Stack
from tests.conftest import record_truth_and_poses, wait_until

KEYS = Keys()


def test_localizer_process_tracks_the_sim_process(endpoint, tmp_path):
    with Stack(endpoint, log_dir=tmp_path) as stack:
        stack.start_router()
        stack.start_service("sim", "--world", "hospital", "--clock", "realtime")
        stack.start_service("localizer", "--world", "hospital")
        session = stack.session()
        truths, poses = record_truth_and_poses(session)
        cmd = session.declare_publisher(KEYS.cmd_vel)
        wait_until(lambda: any(p.status == "tracking" for p in poses), timeout=20, what="tracking")
        start = len(poses)

        def driven_on() -> bool:  # drive east along the hallway, turning, as far as 1.3 m
            moved = any(t.x > 1.3 for t in list(truths.values()))
            vx, va = (0.0, 0.0) if moved else (0.3, 0.2)  # then stand while the poses come
            cmd.put(encode(Twist(stamp=0.0, seq=-1, vx=vx, vy=0.0, va=va)))
            return moved and sum(p.status == "tracking" for p in poses[start:]) >= 40

        # by the simulated clock, however loaded the machine (about 2 s at real time)
        wait_until(driven_on, timeout=60, what="40 poses tracked on the way past x = 1.3 m")
        tracked = [p for p in poses if p.status == "tracking" and p.stamp in truths]
        assert len(tracked) >= 40
        errors = [math.hypot(p.x - truths[p.stamp].x, p.y - truths[p.stamp].y) for p in tracked]
        assert max(errors) < 0.05
