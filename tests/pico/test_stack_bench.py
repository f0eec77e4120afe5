"""``pico bench stack``'s pure parts: naming the stack's processes, reading their CPU from /proc,
the figures of a run from its phase snapshots, the medians and ratios, and the tables."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from typing import Any

import pytest

from pico.stack_bench import (
    OWN,
    TARGETS,
    PhaseMarks,
    Snapshot,
    cpu_seconds,
    cpu_table,
    descendants,
    figures_table,
    process_name,
    run_figures,
    snapshot,
    stat_fields,
    summarize,
)


@pytest.mark.parametrize(
    ("cmdline", "name"),
    [
        (["/v/bin/python", "-m", "services.sim", "--world", "w.json", ""], "sim"),
        (["python3", "-m", "services.localizer", "--connect", "tcp/127.0.0.1:1"], "localizer"),
        (["python", "-m", "common.router", "--listen", "tcp/127.0.0.1:1"], "router"),
        (["python", "-m", "services.sim.core"], None),  # a module of a service, not one
        (["python", "-m", "pico.cli", "run"], None),
        (["python", "-m"], None),  # -m with nothing after it
        (["py-spy", "record", "--pid", "12"], None),
        ([""], None),
    ],
)
def test_a_process_is_named_by_the_module_it_runs(cmdline: list[str], name: str | None) -> None:
    assert process_name(cmdline) == name


def test_cpu_is_read_past_a_command_name_with_spaces_and_brackets() -> None:
    # man proc: pid (comm) state ppid ... utime (14th) stime (15th); fields 4.. after ") "
    rest = ["S", "77", *[str(k) for k in range(5, 14)], "250", "50", "0", "0"]
    line = f"1234 (we (ird) ) name) {' '.join(rest)}"
    assert stat_fields(line)[:2] == ["S", "77"]
    assert cpu_seconds(line, 100) == pytest.approx(3.0)  # (250 + 50) / 100


def test_descendants_are_children_and_their_children_only() -> None:
    parents = {10: 1, 11: 10, 12: 11, 13: 10, 20: 1, 21: 20, 30: 13}
    assert descendants(10, parents) == {11, 12, 13, 30}
    assert descendants(12, parents) == set()
    assert descendants(99, parents) == set()


def test_a_snapshot_counts_a_childs_cpu_as_the_child_measures_it() -> None:
    burn = (
        "import sys, time\n"
        "t = time.process_time()\n"
        "while time.process_time() - t < 0.3: pass\n"
        "print(time.process_time(), flush=True)\n"
        "sys.stdin.read()\n"
    )
    child = subprocess.Popen(
        [sys.executable, "-c", burn, "-m", "services.burner"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert child.stdout is not None
        used = float(child.stdout.readline())  # the child has burnt its CPU and waits
        mark = snapshot()
        assert mark.pids["burner"] == child.pid
        assert mark.cpu["burner"] == pytest.approx(used, abs=0.03)  # clock ticks of 10 ms
        assert mark.cpu[OWN] == pytest.approx(time.process_time(), abs=0.05)
    finally:
        child.communicate("")
    assert "burner" not in snapshot().pids  # gone once it exits


def _snap(wall: float, **cpu: float) -> Snapshot:
    return Snapshot(dict(cpu), {name: k for k, name in enumerate(cpu)}, wall)


def test_a_runs_figures_split_the_start_up_from_the_steady_state() -> None:
    marks = PhaseMarks(_snap(100.0, **{OWN: 1.0}))
    marks.marks["running"] = _snap(103.5, sim=0.4, localizer=0.9, **{OWN: 1.25})
    marks.marks["ended"] = _snap(110.0, sim=1.4, localizer=2.9, **{OWN: 1.75})
    result = {"success": True, "sim_time_s": 20.0, "realtime_factor": 3.1, "latency_ms": {}}
    figures = run_figures(result, marks)
    assert figures["startup_wall_s"] == pytest.approx(3.5)
    # the services started with the run: all their CPU by then; this process: since the start
    assert figures["startup_cpu_s"] == pytest.approx({"sim": 0.4, "localizer": 0.9, OWN: 0.25})
    assert figures["cpu_per_sim_s"] == pytest.approx({"sim": 0.05, "localizer": 0.1, OWN: 0.025})
    assert figures["cpu_per_sim_s_total"] == pytest.approx(0.175)


def _round(bare_hz: float, factor: float, p50: float, p99: float, tick: float) -> dict[str, Any]:
    latency = {"tick_p50": tick, "tick_p99": 3 * tick}
    bare = {"ticks_per_s": bare_hz, "rate_hz": 30, "latency_ms": latency}
    stack = {
        "realtime_factor": factor,
        "latency_ms": {"p50": p50, "p99": p99},
        "startup_wall_s": 2.0,
        "startup_cpu_s": {"sim": 0.5, "mapper": 0.25},
        "cpu_per_sim_s": {"sim": 0.05, "mapper": 0.02},
        "cpu_per_sim_s_total": 0.07,
    }
    return {"bare": bare, "stack": stack}


def test_the_summary_takes_medians_and_holds_them_against_the_targets() -> None:
    rounds = [
        _round(300, 4.0, 2.0, 6.0, 1.0),
        _round(600, 6.0, 3.0, 9.0, 2.0),
        _round(450, 5.0, 1.0, 4.5, 1.5),
    ]
    realtime = {"cpu_per_sim_s_total": 0.2, "cpu_per_sim_s": {"sim": 0.06}}
    summary = summarize(rounds, realtime)
    assert summary["bare_factor"] == pytest.approx(15.0)  # median of 10, 20, 15
    assert summary["stack_factor"] == pytest.approx(5.0)
    assert summary["ratios"]["factor"] == pytest.approx(5.0 / 15.0)
    assert summary["ratios"]["latency_p50"] == pytest.approx(2.0 / 1.5)
    assert summary["ratios"]["latency_p99"] == pytest.approx(6.0 / 4.5)
    met = {"factor": False, "latency_p50": False, "latency_p99": True, "cores": True}
    assert summary["met"] == met
    assert summary["startup_cpu_s"] == pytest.approx(0.75)
    table = "\n".join(figures_table(summary))
    assert f"| 0.33 | >= {TARGETS['factor']} (missed) |" in table
    assert "| CPU cores per robot, --speed 1 | 0.200 |" in table
    rows = cpu_table(rounds, realtime)
    assert rows[2:] == [
        "| sim | 0.050 | 0.060 | 0.500 |",
        "| mapper | 0.020 | 0.000 | 0.250 |",
        "| total | 0.070 | 0.200 | 0.750 |",
    ]


def test_a_summary_without_latency_figures_misses_those_targets() -> None:
    rounds = [_round(300, 4.0, math.nan, math.nan, math.nan)]
    summary = summarize(rounds, None)
    assert not summary["met"]["latency_p50"] and not summary["met"]["cores"]
