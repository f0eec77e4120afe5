"""``pico bench chaos``: seeded hospital variants, each run twice in lockstep with every service
its own process: once undisturbed, once with ``kill -9`` of each navigation service at a random
moment. Per run: the cabinets visited in order, collisions, the time against the undisturbed run,
and each fault with its recovery (kill to the robot under way again, simulated seconds).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from common.roster import mission_services
from pico.bench import finish_suite
from pico.progress import Progress
from pico.run import Kill, MissionOptions, run_mission
from pico.stack import StackError
from worlds.hospital_variants import hospital_variant

FIRST_KILL_S = 2.0  # no kill before the robot has started
LAST_KILL_SHARE = 0.85  # nor after this share of the undisturbed run's time
TARGET_MEDIAN_RATIO, TARGET_MAX_RATIO, TARGET_RECOVERY_S = 1.2, 1.5, 1.0
BUSY = "while True: pass"


def chaos_plan(
    seed: int, undisturbed_s: float, kills: int, router_share: float = 0.5
) -> list[Kill]:
    """``kills`` kill -9s (each service of the hospital mission once, then again in a new
    order), at seeded random moments between ``FIRST_KILL_S`` and ``LAST_KILL_SHARE`` of the
    undisturbed time, in time order; in about ``router_share`` of the seeds one more, of the
    router."""
    rng = np.random.default_rng(seed)
    services = mission_services("hospital")
    order = [
        str(s) for _ in range(math.ceil(kills / len(services))) for s in rng.permutation(services)
    ]
    last = max(FIRST_KILL_S + 1.0, LAST_KILL_SHARE * undisturbed_s)
    moments = np.sort(rng.uniform(FIRST_KILL_S, last, kills))
    plan = [Kill(name, round(float(t), 2)) for name, t in zip(order[:kills], moments, strict=True)]
    if rng.random() < router_share:
        plan.append(Kill("router", round(float(rng.uniform(FIRST_KILL_S, last)), 2)))
    return sorted(plan, key=lambda kill: kill.at_s)


@contextlib.contextmanager
def saturated(cores: int) -> Iterator[None]:
    """``cores`` other processes, each keeping a core busy while the block runs."""
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(cores)]
    try:
        yield
    finally:
        for process in busy:
            process.kill()
            process.wait()


def _mission(
    world: str,
    cabinets: list[int],
    kills: list[Kill],
    timeout: float,
    *,
    lockstep: bool = True,
    profile: str | None = None,
) -> dict[str, Any]:
    try:
        return run_mission(
            MissionOptions(
                world=world,
                mission="hospital",
                cabinets=cabinets,
                timeout=timeout,
                quiet=True,
                kills=kills,
                lockstep=lockstep,
                speed=1.0,
                profile=profile,
            )
        )
    except StackError as exc:
        return {"success": False, "reason": str(exc), "sim_time_s": 0.0, "cabinets": [],
                "collisions": None, "faults": []}  # fmt: skip


CHAOS_HEADER = (
    f"{'scenario':<22} {'ok':>3} {'visited':<14} {'calm_s':>7} {'chaos_s':>7}"
    f" {'ratio':>5} {'coll':>4} {'rec_med':>7} {'rec_max':>7} faults"
)


def chaos_result(
    name: str, calm: dict[str, Any], chaos: dict[str, Any], plan: list[Kill]
) -> dict[str, Any]:
    """A world's calm run against its run with the kills of ``plan``: whether the chaos run
    visited the calm run's cabinets, its time over the calm run's, and the recoveries (s)."""
    visited = [c["id"] for c in chaos["cabinets"] if c["reached"]]
    expected = [c["id"] for c in calm["cabinets"] if c["reached"]]
    recoveries = [f["recovery_s"] for f in chaos["faults"] if f["scheduled"]]
    ok = bool(chaos["success"] and calm["success"] and visited == expected)
    ratio = chaos["sim_time_s"] / calm["sim_time_s"] if ok and calm["sim_time_s"] else math.inf
    known = [r for r in recoveries if r is not None]
    return {
        "world": name, "ok": ok, "reason": chaos["reason"], "visited": visited,
        "expected": expected, "calm_s": calm["sim_time_s"], "chaos_s": chaos["sim_time_s"],
        "ratio": ratio, "collisions": chaos["collisions"], "kills": [vars(k) for k in plan],
        "faults": chaos["faults"], "recovery_median_s": statistics.median(known) if known
        else None, "recovery_max_s": None if None in recoveries or not known else max(known),
    }  # fmt: skip


def chaos_lines(result: dict[str, Any], prefix: str, blank: str) -> list[str]:
    """A world's row of the table, and one more for its loaded run if it had one."""
    shown = " ".join(
        f"{f['service'][:4]}@{f['at_s']:.0f}+{_s(f['recovery_s'])}" for f in result["faults"]
    )
    lines = [
        f"{prefix}{result['world']:<22} {'yes' if result['ok'] else 'NO':>3}"
        f" {','.join(map(str, result['visited'])):<14} {result['calm_s']:7.1f}"
        f" {result['chaos_s']:7.1f} {result['ratio']:5.2f} {result['collisions'] or 0:>4}"
        f" {_s(result['recovery_median_s']):>7} {_s(result['recovery_max_s']):>7} {shown}"
    ]
    if "overload" in result:
        o = result["overload"]
        lines.append(
            f"{blank}{'  at --speed 1, loaded':<22} {'yes' if o['ok'] else 'NO':>3}"
            f" {','.join(map(str, o['visited'])):<14} {result['calm_s']:7.1f}"
            f" {o['time_s']:7.1f} {o['ratio']:5.2f} {o['collisions']:>4}  {o['reason']}"
        )
    return lines


def run_chaos_bench(
    runs: int,
    kills: int,
    seed: int,
    report: Path,
    overload: int = 3,
    timeout: float = 400.0,
    profile: str | None = None,
) -> int:
    """``runs`` generated hospitals from ``seed`` on, each calm, then with ``kills`` kill -9s
    at random moments, the first ``overload`` also at ``--speed 1`` on saturated cores."""
    workdir = Path(tempfile.mkdtemp(prefix="pico-bench-chaos-"))
    cores = os.cpu_count() or 1
    print(
        f"pico bench chaos: {runs} hospitals, {kills} kill -9s each (and the router in some),"
        f" lockstep; the first {min(overload, runs)} also at --speed 1 with {cores} busy"
        f" processes saturating the {cores} cores"
    )
    progress = Progress(runs)
    print(progress.blank + CHAOS_HEADER)
    results: list[dict[str, Any]] = []
    for k in range(seed, seed + runs):
        raw, cabinets = hospital_variant(k)
        path = workdir / f"{raw['name']}.json"
        path.write_text(json.dumps(raw))
        calm = _mission(str(path), cabinets, [], timeout, profile=profile)
        plan = chaos_plan(k, calm["sim_time_s"] or 30.0, kills)
        chaos = _mission(str(path), cabinets, plan, timeout, profile=profile)
        result = chaos_result(raw["name"], calm, chaos, plan)
        if len(results) < overload:
            with saturated(cores):
                loaded = _mission(str(path), cabinets, [], timeout, lockstep=False, profile=profile)
            result["overload"] = _overload(loaded, result["expected"], calm["sim_time_s"])
        results.append(result)
        for line in chaos_lines(result, progress.prefix(len(results)), progress.blank):
            print(line, flush=True)
    return _summary(results, report)


def _overload(run: dict[str, Any], expected: list[int], calm_s: float) -> dict[str, Any]:
    """A loaded run at ``--speed 1`` against the calm lockstep run of the same world."""
    visited = [c["id"] for c in run["cabinets"] if c["reached"]]
    ok = bool(run["success"] and visited == expected and run["collisions"] == 0)
    return {
        "ok": ok, "reason": run["reason"], "visited": visited, "time_s": run["sim_time_s"],
        "ratio": run["sim_time_s"] / calm_s if calm_s else math.inf,
        "collisions": run["collisions"] or 0,
    }  # fmt: skip


def _s(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _summary(results: list[dict[str, Any]], report: Path) -> int:
    ratios = sorted(r["ratio"] for r in results)
    recoveries = [f["recovery_s"] for r in results for f in r["faults"] if f["scheduled"]]
    known = [x for x in recoveries if x is not None]
    loaded = [r["overload"] for r in results if "overload" in r]
    summary = {
        "runs": len(results),
        "succeeded": sum(r["ok"] for r in results),
        "collisions": sum(r["collisions"] or 0 for r in results),
        "median_ratio": statistics.median(ratios),
        "max_ratio": ratios[-1],
        "faults": len(recoveries),
        "never_recovered": len(recoveries) - len(known),
        "median_recovery_s": statistics.median(known) if known else None,
        "max_recovery_s": max(known) if known else None,
        "overload_runs": len(loaded),
        "overload_ok": sum(o["ok"] for o in loaded),
        "overload_collisions": sum(o["collisions"] for o in loaded),
    }
    met = (
        summary["succeeded"] == summary["runs"]
        and summary["collisions"] == 0
        and summary["median_ratio"] <= TARGET_MEDIAN_RATIO
        and summary["max_ratio"] <= TARGET_MAX_RATIO
        and summary["never_recovered"] == 0
        and (summary["median_recovery_s"] or 0.0) <= TARGET_RECOVERY_S
        and summary["overload_ok"] == summary["overload_runs"]
    )
    print(
        f"summary: {summary['succeeded']}/{summary['runs']} visited every cabinet of the calm run"
        f" in order, {summary['collisions']} collisions, time against the calm run median"
        f" {summary['median_ratio']:.2f}, max {summary['max_ratio']:.2f}; {summary['faults']}"
        f" faults, recovery median {_s(summary['median_recovery_s'])} s, max"
        f" {_s(summary['max_recovery_s'])} s, {summary['never_recovered']} never;"
        f" loaded at --speed 1: {summary['overload_ok']}/{summary['overload_runs']} ok,"
        f" {summary['overload_collisions']} collisions:"
        f" {'targets met' if met else 'TARGETS MISSED'}"
    )
    code = finish_suite(report, summary, results, summary["runs"])
    return code if met else 1
