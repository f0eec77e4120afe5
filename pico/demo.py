"""The simulator demo: router + sim as processes, a scripted square driven from this process.

The square is closed-loop on odometry (as a robot would drive it), so the truth drifts away from
where odometry believes the robot is; the demo prints that drift at every corner.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from common.geometry import XYA, compose, wrap_angle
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


@dataclass
class DemoFeed:
    """The newest scan, odometry and truth from the simulator, and when each scan arrived
    (wall seconds). The callbacks only keep the value; the demo's loop does the work."""

    scan: Scan | None = None
    odom: Odometry | None = None
    truth: Pose | None = None
    arrivals: list[float] = field(default_factory=list)
    new_scan: threading.Event = field(default_factory=threading.Event)

    def subscribe(self, session: Any, keys: Keys) -> list[Any]:
        """The three subscribers (undeclare them when done)."""

        def on_scan(sample: Any) -> None:
            self.scan = decode(sample.payload.to_bytes(), Scan)
            self.arrivals.append(time.monotonic())
            self.new_scan.set()

        def on_odom(sample: Any) -> None:
            self.odom = decode(sample.payload.to_bytes(), Odometry)

        def on_truth(sample: Any) -> None:
            self.truth = decode(sample.payload.to_bytes(), Pose)

        handlers = ((keys.scan, on_scan), (keys.odom, on_odom), (keys.truth, on_truth))
        return [session.declare_subscriber(key, handler) for key, handler in handlers]

    def scan_rate(self, since: float) -> float:
        """Scans per wall second since ``since`` (monotonic s)."""
        window = [t for t in self.arrivals if t >= since]
        return (len(window) - 1) / (window[-1] - window[0]) if len(window) > 1 else 0.0


def drift_of(start: XYA, odom: Odometry, truth: Pose) -> tuple[float, float]:
    """How far (m) and how much turned (rad) the truth is from where odometry, started at the
    true ``start``, believes the robot is."""
    believed = compose(start, (odom.x, odom.y, odom.a))
    return math.dist(believed[:2], (truth.x, truth.y)), abs(wrap_angle(believed[2] - truth.a))


def drive_square(
    feed: DemoFeed, publish: Any, driver: SquareDriver, timeout: float
) -> tuple[float, float] | str:
    """Answer every scan with the driver's command until the squares are done: the final
    odometry drift (m, rad), or why the demo gave up."""
    start: XYA | None = None
    drift = (0.0, 0.0)
    while not driver.done:
        if not feed.new_scan.wait(5.0):
            return "no scans for 5 s; is the simulator running?"
        feed.new_scan.clear()
        scan, odom, truth = feed.scan, feed.odom, feed.truth
        if scan is None or odom is None or truth is None:
            continue
        start = start or (truth.x, truth.y, truth.a)
        if scan.stamp > timeout:
            return f"square not finished after {timeout} s of sim time (stuck?)"
        (vx, vy, va), cornered = driver.command((odom.x, odom.y, odom.a))
        publish.put(encode(Twist(stamp=scan.stamp, seq=scan.seq, vx=vx, vy=vy, va=va)))
        drift = drift_of(start, odom, truth)
        if cornered:
            print(
                f"  lap {(driver.corner - 1) // 4 + 1} corner {(driver.corner - 1) % 4 + 1}: "
                f"t={scan.stamp:6.2f} s  odometry drift {drift[0] * 100:5.1f} cm, "
                f"{math.degrees(drift[1]):4.1f} deg",
                flush=True,
            )
    return drift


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
        feed = DemoFeed()
        subs = feed.subscribe(session, keys)
        publish = session.declare_publisher(keys.cmd_vel)
        wall_start = time.monotonic()
        drift = drive_square(feed, publish, SquareDriver(side, laps), timeout)
        if isinstance(drift, str):
            print(f"demo: {drift}")
            return 1
        wall = time.monotonic() - wall_start
        state = {}
        for reply in session.get(keys.state("sim"), timeout=2.0):
            if reply.ok is not None:
                state = unpack_map(reply.ok.payload.to_bytes())
        rate = feed.scan_rate(wall_start)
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
