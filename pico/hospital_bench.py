"""``pico bench hospital``: the shipped hospital and N seeded variants, each a real lockstep
``pico run`` with every service its own process."""

from __future__ import annotations

import json
import math
import os
import statistics
import tempfile
from pathlib import Path
from typing import Any

from pico.bench import bare_chain_factor, finish_suite, speed_line, suite_digest, trace_digest
from pico.evaluation import cabinet_legs
from pico.profiles import profile_label
from pico.progress import Progress, sayer
from pico.run import DEFAULT_CABINETS, MissionOptions, run_mission
from pico.stack import StackError
from worlds import load_world
from worlds.hospital_variants import hospital_variant


def run_hospital_bench(
    scenarios: int,
    seed: int,
    report: Path,
    timeout: float = 400.0,
    profile: str | None = None,
    config: Path | None = None,
    quiet: bool = False,
    give_up_still_s: float | None = None,
) -> int:
    """The shipped hospital and ``scenarios`` variants from ``seed`` on, with ``profile`` and
    ``config``; ``quiet``: nothing printed (the report has it all)."""
    say = sayer(quiet)
    named = profile_label(profile, config)
    workdir = Path(tempfile.mkdtemp(prefix="pico-bench-hospital-"))
    runs: list[tuple[str, list[int]]] = [("hospital", DEFAULT_CABINETS)]
    for k in range(seed, seed + scenarios):
        raw, cabinets = hospital_variant(k)
        path = workdir / f"{raw['name']}.json"
        path.write_text(json.dumps(raw))
        runs.append((str(path), cabinets))
    say(
        f"pico bench hospital: {len(runs)} scenarios in lockstep, profile {named},"
        f" {os.cpu_count()} cores"
    )
    progress = Progress(len(runs))
    say(
        f"{progress.blank}{'scenario':<22} {'ok':>3} {'cabinets':<16} {'time_s':>7}"
        f" {'bound_s':>7} {'ratio':>6}"
        f" {'coll':>4} {'clear_m':>7} {'pos_cm':>6} {'x_rt':>5} {'p50ms':>5} {'p99ms':>5} trace"
    )
    results: list[dict[str, Any]] = []
    bare = [bare_chain_factor(load_world("hospital"))]
    for world_path, cabinets in runs:
        trace = workdir / f"{Path(world_path).stem}.csv"
        world = load_world(world_path)
        legs = cabinet_legs(world, cabinets)
        reachable = [c for c, leg in zip(cabinets, legs, strict=True) if math.isfinite(leg)]
        try:
            result = run_mission(
                MissionOptions(
                    world=world_path,
                    mission="hospital",
                    cabinets=cabinets,
                    timeout=timeout,
                    quiet=True,
                    trace=trace,
                    profile=profile,
                    config=config,
                    give_up_still_s=give_up_still_s,
                )
            )
        except StackError as exc:
            result = {
                "world": world.name, "success": False, "reason": str(exc), "cabinets": [],
                "sim_time_s": 0.0, "lower_bound_s": 0.0, "collisions": None,
                "min_clearance_m": None, "realtime_factor": None, "latency_ms": {},
            }  # fmt: skip
        visited = [c["id"] for c in result["cabinets"] if c["reached"]]
        result["reachable"] = reachable
        result["all_reachable_visited"] = visited == reachable
        bound = result["lower_bound_s"]
        ratio = result["sim_time_s"] / bound if result["success"] and bound else math.inf
        result["ratio"] = ratio
        result["trace_digest"] = trace_digest(trace)
        errors = [c["pos_err_m"] for c in result["cabinets"] if c["reached"]]
        results.append(result)
        marks = "".join(("+" if c["reached"] else "-") + str(c["id"]) for c in result["cabinets"])
        latency = result.get("latency_ms") or {}
        ok = result["success"] and result["all_reachable_visited"]
        say(
            f"{progress.prefix(len(results))}{result['world']:<22} {'yes' if ok else 'NO':>3}"
            f" {marks:<16} {result['sim_time_s']:7.1f} {bound:7.1f} {ratio:6.2f}"
            f" {result['collisions'] or 0:>4} {result['min_clearance_m'] or 0.0:7.3f}"
            f" {100 * max(errors, default=0.0):6.1f} {result['realtime_factor'] or 0:5.1f}"
            f" {latency.get('p50', 0):5.1f} {latency.get('p99', 0):5.1f} {result['trace_digest']}"
        )
    bare.append(bare_chain_factor(load_world("hospital")))
    good = [r for r in results if r["success"] and r["all_reachable_visited"]]
    ratios = sorted(r["ratio"] for r in results)
    worst = sorted(results, key=lambda r: -r["ratio"])[:3]
    summary = {
        "profile": named,
        "scenarios": len(results),
        "succeeded": len(good),
        "collisions": sum(r["collisions"] or 0 for r in results),
        "median_ratio": statistics.median(ratios),
        "max_ratio": ratios[-1],
        "min_clearance_m": min(r["min_clearance_m"] or 0.0 for r in results),
        "median_realtime_factor": statistics.median(r["realtime_factor"] or 0 for r in results),
        "median_latency_p50_ms": statistics.median(
            (r.get("latency_ms") or {}).get("p50", 0) for r in results
        ),
        "max_latency_p99_ms": max((r.get("latency_ms") or {}).get("p99", 0) for r in results),
        "worst": [{"world": r["world"], "ratio": r["ratio"], "reason": r["reason"]} for r in worst],
        "digest": suite_digest([r["trace_digest"] for r in results]),
        "speed": speed_line([r["realtime_factor"] or 0.0 for r in results], bare),
    }
    say(
        f"summary: {summary['succeeded']}/{summary['scenarios']} visited every reachable"
        f" cabinet, {summary['collisions']} collisions, time/lower bound median"
        f" {summary['median_ratio']:.2f}, max {summary['max_ratio']:.2f} ({worst[0]['world']}),"
        f" min clearance {summary['min_clearance_m']:.3f} m;"
        f" realtime x{summary['median_realtime_factor']:.1f} (median), latency p50"
        f" {summary['median_latency_p50_ms']:.1f} ms (median),"
        f" p99 {summary['max_latency_p99_ms']:.1f} ms (max)"
    )
    say(f"digest: {summary['digest']} (of every trace; the same seeds give the same digest)")
    say(f"speed: {summary['speed']} (medians; the bare chain before and after the suite)")
    return finish_suite(report, summary, results, summary["scenarios"], quiet)
