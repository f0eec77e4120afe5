"""``pico bench fleet``: 1, 2, 3 and 4 robots on generated fleet hospitals (9 cabinets each by
default), each a real lockstep ``pico run --robots N`` with every service its own process.

Each hospital is made once with the most robots asked for, and each fleet size runs its first
N robots on it, so that every fleet is held against the one robot of the same world. Per run:
the makespan, against the one robot's time and against the makespan's lower bound, wall and
robot-robot contacts, whether it deadlocked (no robot at work moved for ``deadlock_s``), and
CPU-s per simulated second per robot.
"""

from __future__ import annotations

import json
import statistics
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pico.fleet_run import FleetOptions, run_fleet
from pico.progress import Progress, sayer
from worlds.fleet import fleet_hospital

HEADER = (
    f"{'hospital':<20} {'robots':>6} {'ok':>3} {'makespan_s':>10} {'/one':>6} {'/bound':>6}"
    f" {'wall':>4} {'robot':>5} {'dead':>4} {'cpu/robot':>9}"
)
DEADLOCK_S = 10.0  # s simulated without progress by any robot at work: the measure
TARGET_THREE = 0.45  # 3 robots' makespan against one robot's time, median over the hospitals


def _row(name: str, result: dict[str, Any], one: float | None) -> str:
    span = result["makespan_s"]
    vs_one = "-" if span is None or one is None else f"{span / one:.2f}"
    ratio = "-" if result["ratio"] is None else f"{result['ratio']:.2f}"
    shown = "-" if span is None else f"{span:.1f}"
    dead = "yes" if result["reason"].startswith("deadlock") else "no"
    return (
        f"{name:<20} {result['robots_count']:>6} {'yes' if result['success'] else 'no':>3}"
        f" {shown:>10} {vs_one:>6} {ratio:>6} {result['collisions']:>4}"
        f" {result['robot_contacts']:>5} {dead:>4} {result['cpu_per_robot']:>9.3f}"
    )


def fleet_suite(
    hospitals: int,
    robots: Sequence[int],
    seed: int,
    cabinets: int,
    quiet: bool = False,
    kills: bool = False,
) -> dict[str, Any]:
    """Run the suite; its rows, the summary line and the figures per fleet size. With
    ``kills``, each hospital's largest fleet runs once more with one robot's whole stack
    killed: a seeded robot, at a seeded moment between 3 s and 70 % of that fleet's makespan."""
    say = sayer(quiet)
    most = max(robots)
    rows: list[dict[str, Any]] = []
    progress = Progress(hospitals * (len(robots) + (kills and most > 1)))
    say(progress.blank + HEADER)
    with tempfile.TemporaryDirectory(prefix="pico-bench-fleet-") as tmp:
        for k in range(seed, seed + hospitals):
            world = fleet_hospital(k, robots=most, cabinets=cabinets)
            path = Path(tmp) / f"{world['name']}.json"
            path.write_text(json.dumps(world))
            one: float | None = None
            for n in sorted(robots):
                options = FleetOptions(
                    world=str(path), robots=n, deadlock_s=DEADLOCK_S, timeout=400.0, quiet=True
                )
                result = run_fleet(options)
                if n == 1:
                    one = result["makespan_s"]
                rows.append({"hospital": world["name"], "one_robot_s": one, **result})
                say(progress.prefix(len(rows)) + _row(world["name"], result, one))
            span = rows[-1]["makespan_s"]
            if kills and most > 1 and span is not None:
                rng = np.random.default_rng(k)
                victim = f"r{int(rng.integers(1, most + 1))}"
                at = round(float(rng.uniform(3.0, max(3.0, 0.7 * span))), 1)
                options = FleetOptions(
                    world=str(path), robots=most, deadlock_s=DEADLOCK_S, timeout=400.0,
                    quiet=True, kill_robot=(victim, at),
                )  # fmt: skip
                result = run_fleet(options)
                rows.append({"hospital": world["name"], "one_robot_s": one, **result,
                             "killed": f"{victim}@{at}"})  # fmt: skip
                say(progress.prefix(len(rows)) + _row(world["name"], result, one)
                    + f" killed {victim}@{at}")  # fmt: skip
    return {"rows": rows, "summary": summary(rows, robots)}


def summary(rows: list[dict[str, Any]], robots: Sequence[int]) -> dict[str, Any]:
    """Per fleet size: runs that succeeded, the medians of makespan against one robot and
    against its bound; in all: contacts, deadlocks, and the 3-robot target."""
    sizes: dict[str, Any] = {}
    killed = [r for r in rows if r.get("killed")]
    for n in robots:
        mine = [r for r in rows if r["robots_count"] == n and not r.get("killed")]
        vs_one = [
            r["makespan_s"] / r["one_robot_s"]
            for r in mine
            if r["makespan_s"] is not None and r["one_robot_s"]
        ]
        ratios = [r["ratio"] for r in mine if r["ratio"] is not None]
        sizes[str(n)] = {
            "ok": f"{sum(r['success'] for r in mine)}/{len(mine)}",
            "vs_one_median": statistics.median(vs_one) if vs_one else None,
            "vs_bound_median": statistics.median(ratios) if ratios else None,
            "cpu_per_robot_median": statistics.median(r["cpu_per_robot"] for r in mine),
        }
    three = sizes.get("3", {}).get("vs_one_median")
    return {
        "sizes": sizes,
        "collisions": sum(r["collisions"] for r in rows),
        "robot_contacts": sum(r["robot_contacts"] for r in rows),
        "deadlocks": sum(r["reason"].startswith("deadlock") for r in rows),
        "three_vs_one_target": TARGET_THREE,
        "three_vs_one_met": three is not None and three <= TARGET_THREE,
        "kills": f"{sum(r['success'] for r in killed)}/{len(killed)}",
    }


def summary_lines(result: dict[str, Any]) -> list[str]:
    s = result["summary"]
    lines = []
    for n, size in s["sizes"].items():
        one = "-" if size["vs_one_median"] is None else f"{size['vs_one_median']:.2f}"
        bound = "-" if size["vs_bound_median"] is None else f"{size['vs_bound_median']:.2f}"
        lines.append(
            f"  {n} robots: {size['ok']} ok, makespan / one robot {one} (median),"
            f" / lower bound {bound}, {size['cpu_per_robot_median']:.3f} CPU-s per sim s a robot"
        )
    met = "met" if s["three_vs_one_met"] else "missed"
    if s.get("kills", "0/0") != "0/0":
        lines.append(f"  one robot killed: {s['kills']} runs visited every cabinet")
    lines.append(
        f"summary: {s['collisions']} wall and {s['robot_contacts']} robot contacts,"
        f" {s['deadlocks']} deadlocks; 3 robots / one robot:"
        f" target {s['three_vs_one_target']}, {met}"
    )
    return lines


def run_fleet_bench(
    hospitals: int,
    robots: Sequence[int],
    seed: int,
    cabinets: int,
    report: Path,
    kills: bool = False,
) -> int:
    """``pico bench fleet``: the table, the summary, the figures in ``report``; exit 1 when a
    run failed (a contact, a deadlock, a cabinet not reached), else 0."""
    say = sayer(False)
    say(f"pico bench fleet: {hospitals} hospitals of {cabinets} cabinets, robots {list(robots)}")
    result = fleet_suite(hospitals, robots, seed, cabinets, kills=kills)
    for line in summary_lines(result):
        say(line)
    report.write_text(json.dumps(result, indent=2) + "\n")
    say(f"report written to {report}")
    return 0 if all(r["success"] for r in result["rows"]) else 1
