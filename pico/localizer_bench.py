"""``pico bench localizer``: the localizer against the simulator's truth, in this process.

The simulator core and the ``Localizer`` run tick by tick without middleware, so that the time
per scan is the localizer's own (features and EKF step), and the drive is the fixed scripted
route on truth (``pico.route``), the same in every run.
"""

from __future__ import annotations

import copy
import json
import math
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from common.geometry import XYA, point_in_polygon, wrap_angle
from common.world import World, world_from_dict
from pico.route import HOSPITAL_ROUTE, RouteFollower
from services.localizer.localizer import Localizer, LocalizerParams
from services.localizer.search import LaserScan
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, RANGE_MAX, RANGE_MIN, SimCore, Tick
from worlds import load_world


@dataclass
class DriveResult:
    """Errors against truth while tracking, and what happened on the way."""

    position_errors: list[float] = field(default_factory=list)
    yaw_errors: list[float] = field(default_factory=list)
    step_ms: list[float] = field(default_factory=list)  # scans used for a correction
    scan_ms: list[float] = field(default_factory=list)  # every tracking scan
    statuses: dict[str, int] = field(default_factory=dict)
    tracking_from: float | None = None  # simulated time of the first tracking estimate
    finished: bool = False
    collisions: int = 0
    seconds: float = 0.0

    def summary(self) -> dict[str, Any]:
        e, y = np.array(self.position_errors), np.array(self.yaw_errors)
        return {
            "rms_xy_m": float(np.sqrt(np.mean(e**2))) if len(e) else None,
            "max_xy_m": float(e.max()) if len(e) else None,
            "rms_yaw_rad": float(np.sqrt(np.mean(y**2))) if len(y) else None,
            "max_yaw_rad": float(y.max()) if len(y) else None,
            "step_ms_p50": statistics.median(self.step_ms) if self.step_ms else None,
            "step_ms_p99": float(np.percentile(self.step_ms, 99)) if self.step_ms else None,
            "scan_ms_mean": statistics.fmean(self.scan_ms) if self.scan_ms else None,
            "corrected_share": len(self.step_ms) / len(self.scan_ms) if self.scan_ms else None,
            "statuses": self.statuses,
            "tracking_from_s": self.tracking_from,
            "finished": self.finished,
            "collisions": self.collisions,
            "sim_seconds": self.seconds,
        }


def localize_tick(localizer: Localizer, tick: Tick) -> tuple[Any, float]:
    """One localizer step on a simulator tick; the estimate and the time it took (ms)."""
    laser = LaserScan(tick.ranges.astype(float), ANGLE_MIN, ANGLE_INCREMENT, RANGE_MIN, RANGE_MAX)
    started = time.perf_counter()
    estimate = localizer.step(tick.stamp, laser, tick.odom)
    return estimate, (time.perf_counter() - started) * 1000


def drive(
    world: World,
    seed: int = 1,
    route: tuple[tuple[float, float], ...] = HOSPITAL_ROUTE,
    timeout: float = 240.0,
    params: LocalizerParams | None = None,
) -> DriveResult:
    """Drive ``route`` on truth once the localizer tracks; errors of every tracking estimate."""
    core, localizer = SimCore(world, seed=seed), Localizer(world, params)
    follower = RouteFollower(route)
    result = DriveResult()
    tick = core.observe()
    while tick.stamp < timeout:
        estimate, ms = localize_tick(localizer, tick)
        result.statuses[estimate.status] = result.statuses.get(estimate.status, 0) + 1
        if estimate.status == "tracking":
            if result.tracking_from is None:
                result.tracking_from = tick.stamp
            else:
                result.scan_ms.append(ms)
                if estimate.corrected:
                    result.step_ms.append(ms)
            result.position_errors.append(
                math.hypot(estimate.mu[0] - tick.truth[0], estimate.mu[1] - tick.truth[1])
            )
            result.yaw_errors.append(abs(wrap_angle(float(estimate.mu[2]) - tick.truth[2])))
            core.set_command(*follower.command(tick.truth))
        if follower.done:
            result.finished = True
            break
        tick = core.step()
    result.collisions = core.collisions
    result.seconds = tick.stamp
    return result


def with_start(world: World, start: XYA) -> World:
    """The same world with the robot starting at ``start``."""
    raw = copy.deepcopy(world.raw)
    raw.setdefault("sim", {})["start"] = {"x": start[0], "y": start[1], "a": start[2]}
    return world_from_dict(raw, f"{world.source} (start {start})")


def random_starts(world: World, count: int, seed: int) -> list[XYA]:
    """Poses spread uniformly over the start area's bounding box (inside it), any heading."""
    assert world.start_area is not None
    rng = np.random.default_rng(seed)
    low, high = world.start_area.min(axis=0), world.start_area.max(axis=0)
    out: list[XYA] = []
    while len(out) < count:
        x, y = rng.uniform(low + 0.05, high - 0.05)
        if point_in_polygon((float(x), float(y)), world.start_area):
            out.append((float(x), float(y), float(rng.uniform(-math.pi, math.pi))))
    return out


def initialize(world: World, start: XYA, seed: int, timeout: float = 3.0) -> tuple[float, XYA]:
    """Stand at ``start`` until the localizer tracks: the simulated time that took (inf if not
    within ``timeout``) and the estimate then."""
    core = SimCore(with_start(world, start), seed=seed)
    localizer = Localizer(world)
    tick = core.observe()
    while True:
        estimate, _ = localize_tick(localizer, tick)
        pose = (float(estimate.mu[0]), float(estimate.mu[1]), float(estimate.mu[2]))
        if estimate.status == "tracking":
            return tick.stamp, pose
        if tick.stamp >= timeout:
            return math.inf, pose
        tick = core.step()


class Initialization(TypedDict):
    """One global initialization: where it started, how long it took (s), its errors (m, rad)."""

    start: XYA
    seconds: float
    error_xy_m: float
    error_yaw_rad: float


def run_localizer_bench(world_name: str, runs: int, starts: int, report: Path | None) -> int:
    world = load_world(world_name)
    print(f"pico bench localizer: {world.name}, scripted drive of {len(HOSPITAL_ROUTE)} waypoints")
    print(
        "run | sim s | rms xy cm | max xy cm | rms yaw deg | correction p50 ms | p99 ms"
        " | corrected | mean ms/scan | collisions"
    )
    drives = []
    for k in range(runs):
        result = drive(world, seed=k + 1)
        s = result.summary()
        drives.append(s)
        print(
            f"{k + 1:3d} | {s['sim_seconds']:5.1f} | {s['rms_xy_m'] * 100:9.2f} |"
            f" {s['max_xy_m'] * 100:9.2f} | {math.degrees(s['rms_yaw_rad']):11.3f} |"
            f" {s['step_ms_p50']:17.2f} | {s['step_ms_p99']:6.2f} |"
            f" {s['corrected_share'] * 100:8.0f}% | {s['scan_ms_mean']:12.2f} | {s['collisions']}",
            flush=True,
        )
    inits: list[Initialization] = []
    for j, start in enumerate(random_starts(world, starts, seed=2026)):
        took, pose = initialize(world, start, seed=j)
        inits.append(
            {
                "start": start,
                "seconds": took,
                "error_xy_m": math.hypot(pose[0] - start[0], pose[1] - start[1]),
                "error_yaw_rad": abs(wrap_angle(pose[2] - start[2])),
            }
        )
    ok = [i for i in inits if i["seconds"] <= 3.0 and i["error_xy_m"] < 0.05]
    median = {
        key: statistics.median(d[key] for d in drives)
        for key in ("rms_xy_m", "max_xy_m", "rms_yaw_rad", "step_ms_p50", "scan_ms_mean")
    }
    print(
        f"initialization: {len(ok)}/{len(inits)} within 3 s, slowest"
        f" {max(i['seconds'] for i in inits):.2f} s, worst error"
        f" {max(i['error_xy_m'] for i in inits) * 100:.2f} cm"
    )
    print(
        f"summary: median of {runs} drives: rms {median['rms_xy_m'] * 100:.2f} cm,"
        f" max {median['max_xy_m'] * 100:.2f} cm, rms yaw"
        f" {math.degrees(median['rms_yaw_rad']):.3f} deg,"
        f" {median['step_ms_p50']:.2f} ms per correction,"
        f" {median['scan_ms_mean']:.2f} ms per scan on average (targets: 3 cm, 10 cm, 1 deg, 3 ms)"
    )
    if report is not None:
        report.write_text(
            json.dumps({"world": world.name, "drives": drives, "initialization": inits}, indent=1)
        )
        print(f"report: {report}")
    targets = (
        median["rms_xy_m"] <= 0.03
        and median["max_xy_m"] <= 0.10
        and median["rms_yaw_rad"] <= math.radians(1.0)
        and median["step_ms_p50"] <= 3.0
        and len(ok) == len(inits)
    )
    return 0 if targets else 1
