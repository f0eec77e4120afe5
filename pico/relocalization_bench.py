"""``pico bench localizer --hospitals N``: the localizer in hospitals that differ from its map.

Each hospital is a bench variant of the shipped one (``worlds.hospital_variants``: its own start,
unmapped objects, one random closed door, the walking people), and more: the door nearest the
start area closed (every other hospital) and a trolley parked 0.1 m beside the start area
(every third), and a person walking back and forth past the start area, where there is
room for one. The robot starts there, then is carried off (``SimCore.teleport``) to random free
poses, ``kidnaps`` times, ``every_s`` apart. In between it does what the stack does: while the
localizer does not track it turns on the spot as the controller does when the supervisor asks
(``turn_on_spot``: first a step away from anything too near), and while it tracks it wanders on
the truth's laser, so the estimate is judged while it moves. The simulator core and
the ``Localizer`` run tick by tick in this process, without middleware.

Per start or kidnapping (an episode) it measures the simulated time to the first correct track
(within 0.1 m and 0.1 rad), and the longest stretch of tracking more than 0.3 m off: a stretch
over ``WRONG_LIMIT_S`` is a wrong-confident track, the bug the bench counts. The rms is taken
over every tracking estimate after an episode's first correct one.
"""

from __future__ import annotations

import itertools
import json
import math
import statistics
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from common.features import scan_points
from common.geometry import (
    FloatArray,
    box_polygon,
    footprint_clearance,
    point_in_polygon,
    point_segment_distance,
    wrap_angle,
)
from common.world import World, world_from_dict
from pico.localizer_bench import localize_tick
from pico.progress import Progress
from services.controller.rope import RopeParams, turn_on_spot
from services.localizer.localizer import Localizer
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, RANGE_MAX, RANGE_MIN, SimCore, Tick
from worlds.hospital_variants import hospital_variant

CORRECT_M, CORRECT_RAD = 0.1, 0.1  # a track this close to the truth is correct
WRONG_M = 0.3  # tracking farther off than this is wrong
WRONG_LIMIT_S = 2.0  # wrong this long while tracking: a wrong-confident track
FOUND_WITHIN_S = 10.0  # the targets: initialized and found again within this
FREE_CLEARANCE_M = 0.3  # a kidnapping's pose is this far from anything
TURN_RAD_S, WANDER_M_S = 0.6, 0.25
TURN = RopeParams(turn_speed=TURN_RAD_S)  # the controller's turn while the localizer searches
EPISODE_S = 15.0  # simulated time from a start or a kidnapping to the next kidnapping


@dataclass
class Episode:
    """A start or a kidnapping: when, how long to a correct track (None: not within the
    episode), and the longest stretch tracking a wrong pose (s of simulated time)."""

    kind: str
    at_s: float
    found_s: float | None = None
    wrong_s: float = 0.0


@dataclass
class HospitalRun:
    name: str
    closed_doors: list[int]
    trolley: bool
    episodes: list[Episode] = field(default_factory=list)
    errors_m: list[float] = field(default_factory=list)  # tracking, after a correct track
    collisions: int = 0


def robust_world(seed: int) -> tuple[World, list[int], bool]:
    """Variant ``seed`` with the door nearest the start area closed (even seeds) and a trolley
    beside the start area (seeds divisible by 3): the world, its closed doors, the trolley."""
    raw, _ = hospital_variant(seed)
    base = world_from_dict(raw, raw["name"])
    assert base.start_area is not None
    centre = base.start_area.mean(axis=0)
    closed = list(raw["sim"]["doors_closed"])
    if seed % 2 == 0:
        nearest = min(
            range(len(base.doors)),
            key=lambda i: float(point_segment_distance(centre[None], base.doors[i]).min()),
        )
        closed = sorted({*closed, nearest})
    trolley = seed % 3 == 0 and _park_trolley(raw, base)
    _add_walker(raw, world_from_dict(raw, raw["name"]), seed)  # clear of the trolley too
    raw["sim"]["doors_closed"] = closed
    raw["name"] = f"{raw['name']}_robust"
    return world_from_dict(raw, raw["name"]), closed, trolley


def _park_trolley(raw: dict[str, Any], base: World) -> bool:
    """A 0.5 x 0.3 m trolley 0.1 m outside an edge of the start area, where it fits."""
    area = base.start_area
    assert area is not None
    centre = area.mean(axis=0)
    solid = base.static_segments()
    for a, b in zip(area, np.roll(area, -1, axis=0), strict=True):
        mid = (a + b) / 2
        out = mid - centre
        out /= float(np.hypot(*out))
        spot = mid + out * (0.1 + 0.15)  # its near side 0.1 m from the edge
        box = box_polygon(float(spot[0]), float(spot[1]), math.atan2(out[1], out[0]), 0.3, 0.5)
        if point_segment_distance(box, solid).min() > 0.05 and not any(
            point_in_polygon((float(x), float(y)), area) for x, y in box
        ):
            raw["sim"]["objects"].append({"polygon": box.round(3).tolist()})
            return True
    return False


def _add_walker(raw: dict[str, Any], base: World, seed: int) -> bool:
    """A person walking back and forth past the start area, 3 m each way, passing 0.8 to 2 m
    from its centre, where the walk is indoors and clear of walls, cabinets and objects by
    0.05 m (the first such walk in an order drawn from ``seed``)."""
    area = base.start_area
    assert area is not None
    walks = list(itertools.product(np.arange(16) * math.pi / 8, (0.8, 1.2, 1.6, 2.0), (0, -1, 1)))
    for i in np.random.default_rng([seed, 3]).permutation(len(walks)):
        heading, offset, shift = walks[int(i)]
        side = np.array([math.cos(heading), math.sin(heading)])
        along = np.array([-side[1], side[0]])
        mid = area.mean(axis=0) + side * offset + along * shift
        a, b = mid - along * 1.5, mid + along * 1.5
        walk = float(heading + math.pi / 2)
        if _clear_walk(base, a, b, walk):
            raw["sim"]["movers"].append(
                {
                    "length": 0.3,
                    "width": 0.5,
                    "velocity": 0.5,
                    "trigger_radius": 4.0,
                    "repeat": True,
                    "init_pose": [float(a[0]), float(a[1]), walk],
                    "final_pose": [float(b[0]), float(b[1]), walk],
                }
            )
            return True
    return False


def _clear_walk(base: World, a: FloatArray, b: FloatArray, heading: float) -> bool:
    """Whether a 0.3 x 0.5 m walker from ``a`` to ``b`` stays indoors, out of the start area
    and 0.05 m from everything solid."""
    area = base.start_area
    assert area is not None
    low, high = base.walls.reshape(-1, 2).min(axis=0), base.walls.reshape(-1, 2).max(axis=0)
    corners = np.vstack(
        [box_polygon(float(x), float(y), heading, 0.3, 0.5) for x, y in np.linspace(a, b, 41)]
    )
    return (
        bool(np.all((corners > low) & (corners < high)))
        and float(point_segment_distance(corners, base.static_segments()).min()) > 0.05
        and not any(point_in_polygon((float(x), float(y)), area) for x, y in corners)
    )


def free_pose(core: SimCore, rng: np.random.Generator) -> tuple[float, float, float]:
    """A random pose inside the building, ``FREE_CLEARANCE_M`` from anything, any heading."""
    world = core.world
    low, high = world.walls.reshape(-1, 2).min(axis=0), world.walls.reshape(-1, 2).max(axis=0)
    inside = [c.polygon for c in world.cabinets] + [
        np.asarray(o.polygon) for o in world.sim.objects
    ]
    while True:
        x, y = (float(v) for v in rng.uniform(low, high))
        pose = (x, y, float(rng.uniform(-math.pi, math.pi)))
        if footprint_clearance(pose, core.obstacles) < FREE_CLEARANCE_M:
            continue
        if not any(point_in_polygon((x, y), p) for p in inside):
            return pose


def wander(tick: Tick) -> tuple[float, float, float]:
    """Ahead while the laser sees 1 m free within 20 degrees of ahead, else turn."""
    angles = ANGLE_MIN + ANGLE_INCREMENT * np.arange(len(tick.ranges))
    ahead = tick.ranges[np.abs(angles) < math.radians(20)]
    hits = ahead[ahead > 0]
    clear = len(hits) == 0 or float(hits.min()) > 1.0
    return (WANDER_M_S, 0.0, 0.0) if clear else (0.0, 0.0, TURN_RAD_S)


def _points(tick: Tick) -> FloatArray:
    return scan_points(tick.ranges, ANGLE_MIN, ANGLE_INCREMENT, RANGE_MIN, RANGE_MAX)[0]


def run_hospital(seed: int, kidnaps: int, every_s: float) -> HospitalRun:
    """One hospital: a start and ``kidnaps`` kidnappings, ``every_s`` apart."""
    world, closed, trolley = robust_world(seed)
    core, localizer = SimCore(world), Localizer(world)
    rng = np.random.default_rng([seed, 7])
    out = HospitalRun(world.name, closed, trolley)
    episode, wrong_since = Episode("start", 0.0), None
    tick = core.observe()
    while True:
        estimate, _ = localize_tick(localizer, tick)
        error = math.hypot(estimate.mu[0] - tick.truth[0], estimate.mu[1] - tick.truth[1])
        yaw = abs(wrap_angle(float(estimate.mu[2]) - tick.truth[2]))
        tracking = estimate.status == "tracking"
        if tracking and episode.found_s is None and error < CORRECT_M and yaw < CORRECT_RAD:
            episode.found_s = tick.stamp - episode.at_s
        if tracking and episode.found_s is not None:
            out.errors_m.append(error)
        wrong_since = (wrong_since or tick.stamp) if tracking and error > WRONG_M else None
        if wrong_since is not None:
            episode.wrong_s = max(episode.wrong_s, tick.stamp - wrong_since)
        if tick.stamp >= episode.at_s + every_s:
            out.episodes.append(episode)
            if len(out.episodes) > kidnaps:
                break
            core.teleport(free_pose(core, rng))
            episode, wrong_since = Episode("kidnap", tick.stamp), None
        core.set_command(*(wander(tick) if tracking else turn_on_spot(_points(tick), TURN)))
        tick = core.step()
    out.collisions = core.collisions
    return out


def summary(runs: list[HospitalRun]) -> dict[str, Any]:
    """The bench's figures over all hospitals, against the issue's targets."""
    episodes = [e for r in runs for e in r.episodes]
    starts = [e for e in episodes if e.kind == "start"]
    kidnaps = [e for e in episodes if e.kind == "kidnap"]

    def found(group: list[Episode]) -> int:
        return sum(e.found_s is not None and e.found_s <= FOUND_WITHIN_S for e in group)

    errors = np.array([x for r in runs for x in r.errors_m])
    recover = [e.found_s for e in kidnaps if e.found_s is not None]
    return {
        "hospitals": len(runs),
        "starts_found": found(starts),
        "starts": len(starts),
        "kidnaps_found": found(kidnaps),
        "kidnaps": len(kidnaps),
        "recovery_s_median": statistics.median(recover) if recover else None,
        "recovery_s_max": max(recover) if recover else None,
        "wrong_confident": sum(e.wrong_s > WRONG_LIMIT_S for e in episodes),
        "wrong_s_max": max((e.wrong_s for e in episodes), default=0.0),
        "rms_cm": float(np.sqrt(np.mean(errors**2))) * 100 if len(errors) else None,
        "collisions": sum(r.collisions for r in runs),
    }


def _seconds(value: float | None) -> str:
    return "  -  " if value is None else f"{value:5.1f}"


def run_relocalization_bench(
    hospitals: int, kidnaps: int, seed: int, report: Path | None, every_s: float = EPISODE_S
) -> int:
    print(
        f"pico bench localizer: {hospitals} hospitals that differ from their map, a start and"
        f" {kidnaps} kidnapping(s) each, {every_s:.0f} s apart"
    )
    progress = Progress(hospitals)
    print(
        progress.blank
        + "hospital | closed doors | trolley | start s | kidnaps: s to a correct track | wrong s"
    )
    runs = []
    for k in range(hospitals):
        run = run_hospital(seed + k, kidnaps, every_s)
        runs.append(run)
        start, *rest = run.episodes
        wrong = max(e.wrong_s for e in run.episodes)
        print(
            f"{progress.prefix(len(runs))}{run.name:28s} | {run.closed_doors!s:12s} |"
            f" {'yes' if run.trolley else 'no':7s} |"
            f" {_seconds(start.found_s)} | {' '.join(_seconds(e.found_s) for e in rest):29s} |"
            f" {wrong:4.1f}",
            flush=True,
        )
    s = summary(runs)
    print(
        f"summary: initialized {s['starts_found']}/{s['starts']} within {FOUND_WITHIN_S:.0f} s,"
        f" found again {s['kidnaps_found']}/{s['kidnaps']} within {FOUND_WITHIN_S:.0f} s"
        f" (median {_seconds(s['recovery_s_median']).strip()} s,"
        f" max {_seconds(s['recovery_s_max']).strip()} s), wrong-confident tracks"
        f" {s['wrong_confident']} (longest wrong stretch {s['wrong_s_max']:.1f} s), rms while"
        f" tracking {s['rms_cm']:.2f} cm, collisions {s['collisions']}"
        " (targets: 95 %, 90 %, 0, 2 cm)"
    )
    if report is not None:
        report.write_text(json.dumps({"summary": s, "runs": [asdict(r) for r in runs]}, indent=1))
        print(f"report: {report}")
    met = (
        s["starts_found"] >= 0.95 * s["starts"]
        and s["kidnaps_found"] >= 0.9 * s["kidnaps"]
        and s["wrong_confident"] == 0
        and s["rms_cm"] is not None
        and s["rms_cm"] < 2.0
    )
    return 0 if met else 1
