"""``pico bench latency``: how long each service takes per scan at real time (``--speed 1``),
and the latency in ticks that exact lockstep's model should declare for it.

A service's output of tick k is used from tick k + d on, with d the smallest number of ticks
(1/30 s each) that its p99 handling time fits in: so the defaults of the ``lockstep`` config
section follow what the services take on this machine, and a slower robot computer is modelled
by raising them.
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path
from typing import Any

from common.lockstep import LockstepConfig
from common.tick import DT
from pico.run import MissionOptions, run_mission


def latency_ticks(p99_ms: float) -> int:
    """The ticks an output of p99 handling time ``p99_ms`` needs: at least 1."""
    return max(1, math.ceil(p99_ms / (DT * 1000)))


def run_latency_bench(
    world: str, cabinets: list[int], runs: int, report: Path | None, profile: str | None = None
) -> int:
    print(f"pico bench latency: {world}, cabinets {cabinets}, {runs} runs at --speed 1")
    per_service: dict[str, list[dict[str, float]]] = {}
    results = []
    for k in range(runs):
        result = run_mission(
            MissionOptions(
                world=world,
                cabinets=cabinets,
                lockstep=False,
                speed=1.0,
                quiet=True,
                profile=profile,
            )
        )
        results.append(result)
        print(f"  run {k + 1}: {result['reason']} in {result['sim_time_s']:.2f} s", flush=True)
        for name, timing in (result.get("handle_ms") or {}).items():
            if timing:
                per_service.setdefault(name, []).append(timing)
    model = LockstepConfig()
    print(f"{'service':<11} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'ticks':>5} {'default':>7}")
    rows: dict[str, Any] = {}
    for name in sorted(per_service):
        timings = per_service[name]
        p50 = statistics.median(t["p50"] for t in timings)
        p99 = max(t["p99"] for t in timings)
        worst = max(t["max"] for t in timings)
        ticks, default = latency_ticks(p99), model.latency(name)
        rows[name] = {"p50_ms": p50, "p99_ms": p99, "max_ms": worst, "ticks": ticks}
        print(f"{name:<11} {p50:7.2f} {p99:7.2f} {worst:7.1f} {ticks:5d} {default:7d}")
    agree = all(row["ticks"] <= model.latency(name) for name, row in rows.items())
    print(
        "summary: every service's p99 fits in its declared latency"
        if agree
        else "summary: a service's p99 exceeds its declared latency: raise it in 'lockstep'"
    )
    if report is not None:
        report.write_text(json.dumps({"services": rows, "runs": results}, indent=2) + "\n")
        print(f"report written to {report}")
    return 0 if agree and all(r["success"] for r in results) else 1
