"""``pico bench hospital``: the shipped hospital and N seeded variants, each a real lockstep
``pico run`` with every service its own process."""

from __future__ import annotations

import json
import math
import os
import statistics
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

from pico.bench import (
    add_ratios,
    bare_chain_factor,
    finish_suite,
    mission_result,
    ratio_figures,
    ratio_text,
    say_suite_end,
    speed_line,
    suite_digest,
    trace_digest,
    worst_runs,
)
from pico.evaluation import cabinet_legs
from pico.profiles import profile_label
from pico.progress import Progress, sayer
from pico.run import DEFAULT_CABINETS, MissionOptions
from worlds import load_world
from worlds.hospital_variants import hospital_variant


def hospital_runs(scenarios: int, seed: int, workdir: Path) -> list[tuple[str, list[int]]]:
    """The shipped hospital with its default cabinets, then ``scenarios`` variants from
    ``seed`` on (written to ``workdir``), each with its cabinets."""
    runs: list[tuple[str, list[int]]] = [("hospital", DEFAULT_CABINETS)]
    for k in range(seed, seed + scenarios):
        raw, cabinets = hospital_variant(k)
        path = workdir / f"{raw['name']}.json"
        path.write_text(json.dumps(raw))
        runs.append((str(path), cabinets))
    return runs


HOSPITAL_HEADER = (
    f"{'scenario':<22} {'ok':>3} {'cabinets':<16} {'time_s':>7} {'bound_s':>7} {'ratio':>6}"
    f" {'coll':>4} {'clear_m':>7} {'pos_cm':>6} {'x_rt':>5} {'p50ms':>5} {'p99ms':>5} trace"
)


def hospital_scenario(options: MissionOptions) -> dict[str, Any]:
    """One scenario's run (``options.world``, its trace at ``options.trace``) with the bench's
    figures: the cabinets the true world lets the robot reach, whether it visited them all,
    the ratio and the trace digest."""
    assert options.trace is not None and options.cabinets is not None
    world, cabinets = load_world(options.world), list(options.cabinets)
    legs = cabinet_legs(world, cabinets)
    reachable = [c for c, leg in zip(cabinets, legs, strict=True) if math.isfinite(leg)]
    result = mission_result(options, world.name)
    visited = [c["id"] for c in result["cabinets"] if c["reached"]]
    result["reachable"] = reachable
    result["all_reachable_visited"] = visited == reachable
    add_ratios(result)
    result["trace_digest"] = trace_digest(options.trace)
    return result


def hospital_line(result: dict[str, Any]) -> str:
    """A scenario's row of the bench's table: + a visited cabinet, - one not."""
    errors = [c["pos_err_m"] for c in result["cabinets"] if c["reached"]]
    marks = "".join(("+" if c["reached"] else "-") + str(c["id"]) for c in result["cabinets"])
    latency = result.get("latency_ms") or {}
    ok = result["success"] and result["all_reachable_visited"]
    return (
        f"{result['world']:<22} {'yes' if ok else 'NO':>3}"
        f" {marks:<16} {result['sim_time_s']:7.1f} {result['lower_bound_s']:7.1f}"
        f" {result['ratio']:6.2f} {result['collisions'] or 0:>4}"
        f" {result['min_clearance_m'] or 0.0:7.3f} {100 * max(errors, default=0.0):6.1f}"
        f" {result['realtime_factor'] or 0:5.1f} {latency.get('p50', 0):5.1f}"
        f" {latency.get('p99', 0):5.1f} {result['trace_digest']}"
    )


def hospital_summary(
    results: list[dict[str, Any]], named: str, bare: list[float]
) -> dict[str, Any]:
    """The suite's figures: scenarios with every reachable cabinet visited, collisions,
    ratios, clearance, speed and latency, digest."""
    good = [r for r in results if r["success"] and r["all_reachable_visited"]]
    latencies = [r.get("latency_ms") or {} for r in results]
    return {
        "profile": named,
        "scenarios": len(results),
        "succeeded": len(good),
        "collisions": sum(r["collisions"] or 0 for r in results),
        **ratio_figures(results),
        "min_clearance_m": min(r["min_clearance_m"] or 0.0 for r in results),
        "median_realtime_factor": statistics.median(r["realtime_factor"] or 0 for r in results),
        "median_latency_p50_ms": statistics.median(lat.get("p50", 0) for lat in latencies),
        "max_latency_p99_ms": max(lat.get("p99", 0) for lat in latencies),
        "worst": worst_runs(results),
        "digest": suite_digest([r["trace_digest"] for r in results]),
        "speed": speed_line([r["realtime_factor"] or 0.0 for r in results], bare),
    }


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
    say, named = sayer(quiet), profile_label(profile, config)
    workdir = Path(tempfile.mkdtemp(prefix="pico-bench-hospital-"))
    runs = hospital_runs(scenarios, seed, workdir)
    say(
        f"pico bench hospital: {len(runs)} scenarios in lockstep, profile {named},"
        f" {os.cpu_count()} cores"
    )
    progress = Progress(len(runs))
    say(progress.blank + HOSPITAL_HEADER)
    template = MissionOptions(
        mission="hospital", timeout=timeout, quiet=True, profile=profile, config=config,
        give_up_still_s=give_up_still_s,
    )  # fmt: skip
    results: list[dict[str, Any]] = []
    bare = [bare_chain_factor(load_world("hospital"))]
    for world_path, cabinets in runs:
        trace = workdir / f"{Path(world_path).stem}.csv"
        options = replace(template, world=world_path, cabinets=cabinets, trace=trace)
        results.append(hospital_scenario(options))
        say(progress.prefix(len(results)) + hospital_line(results[-1]))
    bare.append(bare_chain_factor(load_world("hospital")))
    summary = hospital_summary(results, named, bare)
    line = (
        f"{summary['succeeded']}/{summary['scenarios']} visited every reachable"
        f" cabinet, {summary['collisions']} collisions, time/lower bound {ratio_text(summary)},"
        f" min clearance {summary['min_clearance_m']:.3f} m;"
        f" realtime x{summary['median_realtime_factor']:.1f} (median), latency p50"
        f" {summary['median_latency_p50_ms']:.1f} ms (median),"
        f" p99 {summary['max_latency_p99_ms']:.1f} ms (max)"
    )
    say_suite_end(summary, line, say)
    return finish_suite(report, summary, results, summary["scenarios"], quiet)
