"""Exact lockstep: ``pico run`` with one seed gives byte-identical traces, whether two busy
processes saturate both cores or the services start in another order; and strict verdicts end
to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

BUSY = "while True: pass"


def run(tmp: Path, name: str, *args: str) -> tuple[subprocess.CompletedProcess[str], Path, dict]:
    trace, report = tmp / f"{name}.csv", tmp / f"{name}.json"
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", *args, "--seed", "7",
         "--trace", str(trace), "--report", str(report)],
        capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    return result, trace, json.loads(report.read_text())


def without_wall_time(report: dict) -> dict:
    return {
        k: v
        for k, v in report.items()
        if k not in ("wall_time_s", "realtime_factor", "latency_ms", "handle_ms")
    }


def test_a_hospital_leg_gives_the_same_trace_idle_under_load_and_started_backwards(tmp_path):
    leg = ("hospital", "--cabinets", "0", "--timeout", "60")
    idle, idle_trace, idle_report = run(tmp_path, "idle", *leg)
    assert idle.returncode == 0, idle.stdout + idle.stderr
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(2)]
    try:
        loaded, loaded_trace, loaded_report = run(tmp_path, "loaded", *leg)
    finally:
        for process in busy:
            process.kill()
            process.wait()
    assert loaded.returncode == 0, loaded.stdout + loaded.stderr
    rows = idle_trace.read_text().splitlines()
    assert len(rows) > 200  # a real leg: several seconds of ticks
    assert idle_trace.read_bytes() == loaded_trace.read_bytes()
    assert without_wall_time(idle_report) == without_wall_time(loaded_report)
    backwards = ["--start-order", "supervisor,controller,planner,mapper,localizer,sim"]
    reordered, reordered_trace, reordered_report = run(tmp_path, "backwards", *leg, *backwards)
    assert reordered.returncode == 0, reordered.stdout + reordered.stderr
    assert idle_trace.read_bytes() == reordered_trace.read_bytes()
    assert without_wall_time(idle_report) == without_wall_time(reordered_report)


def test_an_escape_gives_the_same_trace_twice_the_second_started_backwards(tmp_path):
    room = ("escape_small_exit", "--mission", "escape", "--timeout", "60")
    first, first_trace, first_report = run(tmp_path, "first", *room)
    backwards = ("--start-order", "supervisor,controller,sim")
    second, second_trace, second_report = run(tmp_path, "second", *room, *backwards)
    assert first.returncode == 0 and second.returncode == 0, first.stdout + second.stdout
    assert first_trace.read_bytes() == second_trace.read_bytes()
    assert without_wall_time(first_report) == without_wall_time(second_report)


def test_a_reachable_cabinet_skipped_makes_the_run_fail_and_keeps_the_logs(tmp_path):
    # positioning that can never succeed: the supervisor skips cabinet 0, which is reachable
    config = tmp_path / "strict.json"
    config.write_text(
        json.dumps(
            {"supervisor": {"hospital": {"yaw_tolerance": 1e-6, "positioning_timeout_s": 1.0}}}
        )
    )
    result, _, report = run(
        tmp_path, "skip", "hospital", "--cabinets", "0", "--timeout", "60", "--config", str(config)
    )
    assert result.returncode == 1, result.stdout + result.stderr
    assert not report["success"]
    assert "cabinet 0 was skipped" in report["reason"] and "reachable" in report["reason"]
    logs = [line for line in result.stdout.splitlines() if "logs are in" in line]
    assert logs and Path(logs[0].rsplit(" ", 1)[1], "supervisor.log").is_file()
