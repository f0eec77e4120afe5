"""The simulator demo: router + sim as processes, a scripted square driven from this process.

The square is closed-loop on odometry (as a robot would drive it), so the truth drifts away from
where odometry believes the robot is; the demo prints that drift at every corner.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

from common.geometry import compose, wrap_angle
from common.keys import Keys
from common.messages import Odometry, Pose, Scan, Twist, decode, encode, unpack_map
from pico.stack import Stack, free_port

DRIVE_SPEED = 0.3
TURN_SPEED = 0.8


@dataclass
class SquareDriver:
    """Drive ``laps`` squares of ``side`` metres, turning left on the spot at each corner."""

    side: float
    laps: int
    corner: int = 0
    turning: bool = False
    leg_start: tuple[float, float, float] | None = None

    @property
    def done(self) -> bool:
        return self.corner >= 4 * self.laps

    def command(self, odom: tuple[float, float, float]) -> tuple[tuple[float, float, float], bool]:
        """The velocity for this odometry reading, and whether a corner was just completed."""
        if self.done:
            return (0.0, 0.0, 0.0), False
        if self.leg_start is None:
            self.leg_start = odom
        if not self.turning:
            if math.dist(odom[:2], self.leg_start[:2]) < self.side:
                return (DRIVE_SPEED, 0.0, 0.0), False
            self.turning, self.leg_start = True, odom
        turned = wrap_angle(odom[2] - self.leg_start[2])
        if turned < math.pi / 2 - 0.01:
            remaining = math.pi / 2 - turned
            return (0.0, 0.0, min(TURN_SPEED, max(0.2, 2.0 * remaining))), False
        self.turning, self.leg_start = False, odom
        self.corner += 1
        return (0.0, 0.0, 0.0), True


def run_demo(
    world: str, speed: float, side: float, laps: int, endpoint: str | None, timeout: float
) -> int:
    """Run the demo and print its figures; returns the exit code."""
    endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
    keys = Keys()
    with Stack(endpoint) as stack:
        print(f"demo: router on {endpoint}, simulator on '{world}' at speed {speed}", flush=True)
        stack.start_router()
        stack.start_service("sim", "--world", world, "--clock", "realtime", "--speed", str(speed))
        session = stack.session()
        latest: dict[str, object] = {}
        scan_arrivals: list[float] = []
        new_scan = threading.Event()

        def on_scan(sample: object) -> None:
            latest["scan"] = decode(sample.payload.to_bytes(), Scan)  # type: ignore[attr-defined]
            scan_arrivals.append(time.monotonic())
            new_scan.set()

        subs = [
            session.declare_subscriber(keys.scan, on_scan),
            session.declare_subscriber(
                keys.odom,
                lambda s: latest.__setitem__("odom", decode(s.payload.to_bytes(), Odometry)),
            ),
            session.declare_subscriber(
                keys.truth,
                lambda s: latest.__setitem__("truth", decode(s.payload.to_bytes(), Pose)),
            ),
        ]
        publish = session.declare_publisher(keys.cmd_vel)
        driver = SquareDriver(side, laps)
        start_truth: tuple[float, float, float] | None = None
        drift = (0.0, 0.0)
        wall_start = time.monotonic()
        while not driver.done:
            if not new_scan.wait(5.0):
                print("demo: no scans for 5 s; is the simulator running?")
                return 1
            new_scan.clear()
            scan, odom, truth = latest.get("scan"), latest.get("odom"), latest.get("truth")
            if (
                not isinstance(scan, Scan)
                or not isinstance(odom, Odometry)
                or not isinstance(truth, Pose)
            ):
                continue
            if start_truth is None:
                start_truth = (truth.x, truth.y, truth.a)
            if scan.stamp > timeout:
                print(f"demo: square not finished after {timeout} s of sim time (stuck?)")
                return 1
            (vx, vy, va), cornered = driver.command((odom.x, odom.y, odom.a))
            publish.put(encode(Twist(stamp=scan.stamp, seq=scan.seq, vx=vx, vy=vy, va=va)))
            believed = compose(start_truth, (odom.x, odom.y, odom.a))
            drift = (
                math.dist(believed[:2], (truth.x, truth.y)),
                abs(wrap_angle(believed[2] - truth.a)),
            )
            if cornered:
                print(
                    f"  lap {(driver.corner - 1) // 4 + 1} corner {(driver.corner - 1) % 4 + 1}: "
                    f"t={scan.stamp:6.2f} s  odometry drift {drift[0] * 100:5.1f} cm, "
                    f"{math.degrees(drift[1]):4.1f} deg",
                    flush=True,
                )
        wall = time.monotonic() - wall_start
        state = {}
        for reply in session.get(keys.state("sim"), timeout=2.0):
            if reply.ok is not None:
                state = unpack_map(reply.ok.payload.to_bytes())
        window = [t for t in scan_arrivals if t >= wall_start]
        rate = (len(window) - 1) / (window[-1] - window[0]) if len(window) > 1 else 0.0
        for sub in subs:
            sub.undeclare()
        session.close()
    print(
        f"demo: {laps} square(s) of {side} m in {wall:.1f} s wall; scan rate {rate:.1f} Hz "
        f"({rate / speed:.1f} Hz of sim time); final odometry drift {drift[0] * 100:.1f} cm, "
        f"{math.degrees(drift[1]):.1f} deg over {state.get('distance_m', 0.0):.1f} m driven; "
        f"collisions {state.get('collisions', '?')}"
    )
    return 0
