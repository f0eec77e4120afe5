"""How a finished run is judged: each cabinet against the simulator's truth, and the verdict.

Pure functions of what the run's client heard (the truth of every tick, the ``reached``
events, the poses) and the world; ``pico run`` calls them after the stack has stopped.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from common.geometry import wrap_angle
from common.messages import Event, Pose, PoseEstimate
from common.tick import RATE_HZ
from common.world import World
from pico.evaluation import cabinet_legs


def tick_of(stamp: float) -> int:
    """The tick of a simulated ``stamp`` (s)."""
    return round(stamp * RATE_HZ)


def first_tick_of(states: Mapping[int, str], state: str) -> int:
    """The first tick at which the supervisor was in ``state`` (its later ticks repeat it)."""
    return min((seq for seq, s in states.items() if s == state), default=max(states, default=0))


def verdict_failure(result: dict[str, Any], world: World, cabinets: list[int]) -> str | None:
    """Why a run that finished still failed, or None: a collision, a cabinet announced where
    the truth says it was not reached, one never reached, or one skipped that the robot could
    have reached in the true world (closed doors and objects included)."""
    if result.get("collisions"):
        return f"{result['collisions']} collision(s)"
    if result["mission"] != "hospital":
        return None
    entries = result["cabinets"]
    missed = [c["id"] for c in entries if c["t"] is not None and not c["reached"]]
    if missed:
        return f"cabinets {missed} announced but not reached by the truth"
    doubled = [c["id"] for c in entries if c.get("announced", 0) > cabinets.count(c["id"])]
    if doubled:
        return f"cabinets {doubled} announced more often than asked for"
    times = [c["t"] for c in entries if c["reached"]]
    if times != sorted(times):
        return "cabinets visited out of order"
    unreached = [c for c in entries if not c["reached"]]
    legs = dict(zip(cabinets, cabinet_legs(world, cabinets), strict=True)) if unreached else {}
    for c in unreached:
        if "skipped" not in c:
            return f"cabinet {c['id']} was never reached"
        if math.isfinite(legs[c["id"]]):
            return f"cabinet {c['id']} was skipped ({c['skipped']}) but is reachable"
    return None


def announcements(reached: list[Event]) -> tuple[dict[int, float], dict[int, set[int]]]:
    """Per cabinet, the stamp of its first announcement, and the visits announced (the
    ``visit`` of each ``reached`` event). A supervisor that restarts while announcing says it
    again with the same visit, so that nothing is lost: that repeat is the same announcement,
    a second visit is not."""
    first: dict[int, float] = {}
    visits: dict[int, set[int]] = {}
    for event in reached:
        cabinet = int(event.data.get("cabinet", -1))
        first.setdefault(cabinet, event.stamp)
        seen = visits.setdefault(cabinet, set())
        seen.add(int(event.data.get("visit", len(seen))))  # without one, each is a new visit
    return first, visits


def judge_cabinets(
    world: World,
    cabinets: list[int],
    truths: Sequence[Pose],
    reached: list[Event],
    skipped: Mapping[int, str],
) -> list[dict[str, Any]]:
    """Each requested cabinet: reached by the contract's test on the truth of the tick at which
    the robot announced it, with the position (m) and heading (rad) errors from its target;
    ``skipped`` are the supervisor's skips with their reasons."""
    by_id = {c.id: c for c in world.cabinets}
    by_tick = {tick_of(t.stamp): t for t in truths}
    announced, visits = announcements(reached)
    out = []
    for cabinet in cabinets:
        entry: dict[str, Any] = {"id": cabinet, "reached": False, "t": None}
        entry["announced"] = len(visits.get(cabinet, ()))
        stamp = announced.get(cabinet)
        truth = None if stamp is None else by_tick.get(tick_of(stamp))
        if truth is not None:
            tx, ty, ta = by_id[cabinet].target
            entry.update(
                reached=by_id[cabinet].reached((truth.x, truth.y, truth.a)),
                t=round(truth.stamp, 3),
                pos_err_m=round(math.hypot(truth.x - tx, truth.y - ty), 4),
                yaw_err_rad=round(abs(wrap_angle(truth.a - ta)), 4),
            )
        if cabinet in skipped:
            entry["skipped"] = skipped[cabinet]
        out.append(entry)
    return out


def localization(
    truths: Sequence[Pose], poses: Mapping[int, PoseEstimate]
) -> dict[str, float] | None:
    """RMS and max of the tracking poses' errors (m, rad) against the truth of the same tick;
    ``poses`` by tick. None without a tracking pose."""
    by_tick = {tick_of(t.stamp): t for t in truths}
    pairs = [
        (p, by_tick[seq]) for seq, p in poses.items() if p.status == "tracking" and seq in by_tick
    ]
    if not pairs:
        return None
    xy = [math.hypot(p.x - t.x, p.y - t.y) for p, t in pairs]
    yaw = [wrap_angle(p.a - t.a) for p, t in pairs]
    return {
        "rms_xy_m": round(math.sqrt(sum(e * e for e in xy) / len(xy)), 4),
        "max_xy_m": round(max(xy), 4),
        "rms_yaw_rad": round(math.sqrt(sum(e * e for e in yaw) / len(yaw)), 5),
    }
