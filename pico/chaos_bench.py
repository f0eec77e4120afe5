"""``pico bench chaos``: seeded hospital variants, each run twice in lockstep with every service
its own process: once undisturbed, once with ``kill -9`` of each navigation service at a random
moment. Per run: the cabinets visited in order, collisions, the time against the undisturbed run,
and each fault with its recovery (kill to the robot under way again, simulated seconds).
"""

from __future__ import annotations

import json
import math
import os
import statistics
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from pico.bench import finish_suite
from pico.progress import Progress
from pico.run import Kill, mission_services, run_mission
from pico.stack import StackError
from worlds.hospital_variants import hospital_variant

FIRST_KILL_S = 2.0  # no kill before the robot has started
LAST_KILL_SHARE = 0.85  # nor after this share of the undisturbed run's time
TARGET_MEDIAN_RATIO, TARGET_MAX_RATIO, TARGET_RECOVERY_S = 1.2, 1.5, 1.0


def chaos_plan(seed: int, undisturbed_s: float, kills: int) -> list[Kill]:
    """``kills`` kill -9s (each service of the hospital mission once, then again in a new
    order), at seeded random moments between ``FIRST_KILL_S`` and ``LAST_KILL_SHARE`` of the
    undisturbed time, in time order."""
    rng = np.random.default_rng(seed)
    services = mission_services("hospital")
    order = [
        str(s) for _ in range(math.ceil(kills / len(services))) for s in rng.permutation(services)
    ]
    last = max(FIRST_KILL_S + 1.0, LAST_KILL_SHARE * undisturbed_s)
    moments = np.sort(rng.uniform(FIRST_KILL_S, last, kills))
    return [Kill(name, round(float(t), 2)) for name, t in zip(order[:kills], moments, strict=True)]


def _mission(world: str, cabinets: list[int], kills: list[Kill], timeout: float) -> dict[str, Any]:
    try:
        return run_mission(
            world, mission="hospital", cabinets=cabinets, timeout=timeout, quiet=True, kills=kills
        )
    except StackError as exc:
        return {"success": False, "reason": str(exc), "sim_time_s": 0.0, "cabinets": [],
                "collisions": None, "faults": []}  # fmt: skip


def run_chaos_bench(runs: int, kills: int, seed: int, report: Path, timeout: float = 400.0) -> int:
    workdir = Path(tempfile.mkdtemp(prefix="pico-bench-chaos-"))
    cores = os.cpu_count()
    print(f"pico bench chaos: {runs} hospitals, {kills} kill -9s each, lockstep, {cores} cores")
    progress = Progress(runs)
    print(
        f"{progress.blank}{'scenario':<22} {'ok':>3} {'visited':<14} {'calm_s':>7} {'chaos_s':>7}"
        f" {'ratio':>5} {'coll':>4} {'rec_med':>7} {'rec_max':>7} faults"
    )
    results: list[dict[str, Any]] = []
    for k in range(seed, seed + runs):
        raw, cabinets = hospital_variant(k)
        path = workdir / f"{raw['name']}.json"
        path.write_text(json.dumps(raw))
        calm = _mission(str(path), cabinets, [], timeout)
        plan = chaos_plan(k, calm["sim_time_s"] or 30.0, kills)
        chaos = _mission(str(path), cabinets, plan, timeout)
        visited = [c["id"] for c in chaos["cabinets"] if c["reached"]]
        expected = [c["id"] for c in calm["cabinets"] if c["reached"]]
        recoveries = [f["recovery_s"] for f in chaos["faults"] if f["scheduled"]]
        ok = bool(chaos["success"] and calm["success"] and visited == expected)
        ratio = chaos["sim_time_s"] / calm["sim_time_s"] if ok and calm["sim_time_s"] else math.inf
        known = [r for r in recoveries if r is not None]
        result = {
            "world": raw["name"], "ok": ok, "reason": chaos["reason"], "visited": visited,
            "expected": expected, "calm_s": calm["sim_time_s"], "chaos_s": chaos["sim_time_s"],
            "ratio": ratio, "collisions": chaos["collisions"], "kills": [vars(k) for k in plan],
            "faults": chaos["faults"], "recovery_median_s": statistics.median(known) if known
            else None, "recovery_max_s": None if None in recoveries or not known else max(known),
        }  # fmt: skip
        results.append(result)
        shown = " ".join(
            f"{f['service'][:4]}@{f['at_s']:.0f}+{_s(f['recovery_s'])}" for f in chaos["faults"]
        )
        print(
            f"{progress.prefix(len(results))}{raw['name']:<22} {'yes' if ok else 'NO':>3}"
            f" {','.join(map(str, visited)):<14} {calm['sim_time_s']:7.1f}"
            f" {chaos['sim_time_s']:7.1f}"
            f" {ratio:5.2f} {chaos['collisions'] or 0:>4}"
            f" {_s(result['recovery_median_s']):>7} {_s(result['recovery_max_s']):>7} {shown}",
            flush=True,
        )
    return _summary(results, report)


def _s(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _summary(results: list[dict[str, Any]], report: Path) -> int:
    ratios = sorted(r["ratio"] for r in results)
    recoveries = [f["recovery_s"] for r in results for f in r["faults"] if f["scheduled"]]
    known = [x for x in recoveries if x is not None]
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
    }
    met = (
        summary["succeeded"] == summary["runs"]
        and summary["collisions"] == 0
        and summary["median_ratio"] <= TARGET_MEDIAN_RATIO
        and summary["max_ratio"] <= TARGET_MAX_RATIO
        and summary["never_recovered"] == 0
        and (summary["median_recovery_s"] or 0.0) <= TARGET_RECOVERY_S
    )
    print(
        f"summary: {summary['succeeded']}/{summary['runs']} visited every cabinet of the calm run"
        f" in order, {summary['collisions']} collisions, time against the calm run median"
        f" {summary['median_ratio']:.2f}, max {summary['max_ratio']:.2f}; {summary['faults']}"
        f" faults, recovery median {_s(summary['median_recovery_s'])} s, max"
        f" {_s(summary['max_recovery_s'])} s, {summary['never_recovered']} never:"
        f" {'targets met' if met else 'TARGETS MISSED'}"
    )
    code = finish_suite(report, summary, results, summary["runs"])
    return code if met else 1
