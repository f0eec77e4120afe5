"""``pico bench soak [--hours 2]``: one lockstep hospital mission given its cabinets again and
again for that much simulated time, every service its own process. Per process: the resident
memory after the first 10 minutes and at the end, rejected messages, lockstep timeouts, restarts.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pico.run import DEFAULT_CABINETS, MissionOptions, run_mission
from pico.stack import StackError

TARGET_GROWTH = 0.10  # RSS growth per process after the first 10 minutes


def growth(rss: list[float | None]) -> float | None:
    """The relative growth of a process's memory from the first sample to the last."""
    first, last = rss[0], rss[-1]
    return None if first is None or last is None or first <= 0 else last / first - 1


def peak_after(soak: dict[str, Any], name: str) -> float | None:
    """The most memory (MB) process ``name`` had from the warm-up on: at the first sample after
    it, after each later round, at the end."""
    warm = soak["processes"][name]["rss_mb"]
    later = [s["rss_mb"].get(name) for s in soak.get("series", []) if s["t"] >= soak["warm_s"]]
    known = [v for v in [*warm, *later] if v is not None]
    return max(known) if known else None


def run_soak_bench(hours: float, report: Path, profile: str | None = None) -> int:
    seconds = hours * 3600
    print(f"pico bench soak: hospital, cabinets {DEFAULT_CABINETS} again and again for"
          f" {seconds:.0f} s of simulated time, lockstep")  # fmt: skip
    try:
        result = run_mission(
            MissionOptions(
                world="hospital",
                cabinets=DEFAULT_CABINETS,
                timeout=seconds,
                soak=True,
                quiet=True,
                soak_progress=lambda line: print(line, flush=True),
                profile=profile,
            )
        )
    except StackError as exc:
        print(f"pico: {exc}", flush=True)
        return 1
    soak = result.get("soak") or {"rounds": 0, "warm_s": 0.0, "processes": {}}
    print(f"{'process':<11} {'rss0 MB':>8} {'rss1 MB':>8} {'max MB':>8} {'growth':>7}"
          f" {'rejected':>8} {'timeouts':>8} {'restarts':>8}")  # fmt: skip
    worst, timeouts = 0.0, 0
    for name, p in soak["processes"].items():
        rise = growth(p["rss_mb"])
        worst = max(worst, rise or 0.0)
        timeouts += p.get("lockstep_timeouts") or 0
        first, last = (
            f"{v:.1f}" if v is not None else "-" for v in (p["rss_mb"][0], p["rss_mb"][-1])
        )
        peak = _mb(peak_after(soak, name))
        print(
            f"{name:<11} {first:>8} {last:>8} {peak:>8} {_percent(rise):>7}"
            f" {p.get('rejected', '-'):>8}"
            f" {p.get('lockstep_timeouts', '-'):>8} {result['restarts'].get(name, 0):>8}"
        )
    restarts = sum(result["restarts"].values())
    met = result["success"] and worst < TARGET_GROWTH and timeouts == 0 and restarts == 0
    print(
        f"summary: {result['reason']}, {result['collisions']} collisions; memory growth after"
        f" {soak['warm_s']:.0f} s at most {_percent(worst)}, {timeouts} lockstep timeouts,"
        f" {restarts} restarts: {'targets met' if met else 'TARGETS MISSED'}"
    )
    report.write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(f"report written to {report}")
    return 0 if met else 1


def _mb(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:+.1f}%"
