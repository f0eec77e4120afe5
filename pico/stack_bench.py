"""``pico bench stack``: the whole stack against its bare chain, measured in the same run.

The bare chain is the router, the simulator and a responder that answers each scan with a
command and does nothing else, in one process (``bare_chain_run``). The stack is a real lockstep
``pico run``, every service its own process. Rounds alternate the two, so that a slow minute of
the machine falls on both; the figures are medians of the rounds and their ratios, as a time on
its own means nothing on a machine whose speed changes 3x from day to day.

CPU is read from ``/proc`` (user + system time of each process under this one), at the moment
the simulator is resumed (the start-up: imports, sessions, waiting for each other) and once it
is paused again (the steady state, divided by the simulated seconds in between).
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from common.tick import RATE_HZ
from pico.bench import BARE_CHAIN_TICKS, bare_chain_run, trace_digest
from pico.run import MissionOptions, run_mission
from worlds import load_world

PROC = Path("/proc")
ROUNDS = 3
OWN = "pico run"  # the bench's own process: the run's watcher (and the bare chain, apart)
TARGETS = {"factor": 0.6, "latency_p50": 1.3, "latency_p99": 3.0, "cores": 0.25}


def process_name(cmdline: list[str]) -> str | None:
    """The part of the stack a process runs, from its command line: ``python -m services.sim
    ...`` is ``sim``, ``python -m common.router ...`` is ``router``; None for any other."""
    if "-m" not in cmdline[:-1]:
        return None
    module = cmdline[cmdline.index("-m") + 1]
    if module == "common.router":
        return "router"
    parts = module.split(".")
    return parts[1] if len(parts) == 2 and parts[0] == "services" else None


def stat_fields(text: str) -> list[str]:
    """The fields of a ``/proc/PID/stat`` line after the command name, which is in brackets
    and may hold spaces and brackets itself: field 4 of the man page (the parent) comes first."""
    return text[text.rindex(")") + 2 :].split()


def cpu_seconds(text: str, ticks_per_s: int) -> float:
    """User plus system CPU time (s) of a ``/proc/PID/stat`` line (man page fields 14 and 15)."""
    fields = stat_fields(text)
    return (int(fields[11]) + int(fields[12])) / ticks_per_s


def descendants(root: int, parents: Mapping[int, int]) -> set[int]:
    """Every process under ``root`` (children, their children, ...), from a child-to-parent map."""
    children: dict[int, list[int]] = {}
    for pid, parent in parents.items():
        children.setdefault(parent, []).append(pid)
    found: set[int] = set()
    todo = list(children.get(root, []))
    while todo:
        pid = todo.pop()
        if pid not in found:
            found.add(pid)
            todo.extend(children.get(pid, []))
    return found


@dataclass(frozen=True)
class Snapshot:
    """CPU seconds so far per part of the stack (processes of one name added up), their pids,
    and the wall clock (s, monotonic) when read."""

    cpu: dict[str, float]
    pids: dict[str, int]
    wall: float


def _read(path: Path) -> str | None:
    try:
        return path.read_text()
    except OSError:  # the process is gone between listing and reading
        return None


def _stats() -> Iterator[tuple[int, str]]:
    for entry in PROC.iterdir():
        if entry.name.isdigit() and (text := _read(entry / "stat")) is not None:
            yield int(entry.name), text


def snapshot() -> Snapshot:
    """What the processes under this one (and this one, as ``OWN``) have used so far."""
    ticks = os.sysconf("SC_CLK_TCK")
    stats = dict(_stats())
    parents = {pid: int(stat_fields(text)[1]) for pid, text in stats.items()}
    cpu: dict[str, float] = {}
    pids: dict[str, int] = {}
    for pid in sorted(descendants(os.getpid(), parents)):
        raw = _read(PROC / str(pid) / "cmdline")
        name = None if raw is None else process_name(raw.split("\0"))
        if name is not None and pid in stats:
            cpu[name] = cpu.get(name, 0.0) + cpu_seconds(stats[pid], ticks)
            pids[name] = pid
    own = stats.get(os.getpid())
    cpu[OWN] = 0.0 if own is None else cpu_seconds(own, ticks)
    return Snapshot(cpu, pids, time.monotonic())


@dataclass
class PhaseMarks:
    """The snapshots a run takes at its phases (``MissionOptions.on_phase``), from its start."""

    start: Snapshot
    marks: dict[str, Snapshot] = field(default_factory=dict)
    on_running: Callable[[Snapshot], None] | None = None

    def __call__(self, phase: str) -> None:
        mark = self.marks[phase] = snapshot()
        if phase == "running" and self.on_running is not None:
            self.on_running(mark)


def run_figures(result: Mapping[str, Any], marks: PhaseMarks) -> dict[str, Any]:
    """A run's figures: realtime factor, latency (ms), start-up (wall s to the first tick and
    CPU-s by then), and steady CPU-s per simulated second, per part and in total."""
    running, ended = marks.marks["running"], marks.marks["ended"]
    sim_s = float(result["sim_time_s"]) or float("nan")
    startup = {
        name: cpu - (marks.start.cpu.get(name, 0.0) if name == OWN else 0.0)
        for name, cpu in running.cpu.items()
    }
    steady = {name: (cpu - running.cpu.get(name, 0.0)) / sim_s for name, cpu in ended.cpu.items()}
    return {
        "success": bool(result["success"]),
        "sim_time_s": float(result["sim_time_s"]),
        "realtime_factor": result.get("realtime_factor"),
        "latency_ms": dict(result.get("latency_ms") or {}),
        "startup_wall_s": running.wall - marks.start.wall,
        "startup_cpu_s": startup,
        "cpu_per_sim_s": steady,
        "cpu_per_sim_s_total": sum(steady.values()),
    }


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def summarize(rounds: list[dict[str, Any]], realtime: dict[str, Any] | None) -> dict[str, Any]:
    """The medians over the rounds (each ``{"bare": {...}, "stack": {...}}``) and their ratios
    to the bare chain, with the targets of the issue and whether each is met. The stack's
    scan-to-command latency is held against the bare chain's tick (scan to next scan: its
    whole round trip), as the issue does."""
    stacks = [r["stack"] for r in rounds]
    factor = _median([s["realtime_factor"] or 0.0 for s in stacks])
    bare = _median([r["bare"]["ticks_per_s"] / r["bare"]["rate_hz"] for r in rounds])
    p50 = _median([s["latency_ms"].get("p50", float("nan")) for s in stacks])
    p99 = _median([s["latency_ms"].get("p99", float("nan")) for s in stacks])
    bare_p50 = _median([r["bare"]["latency_ms"].get("tick_p50", float("nan")) for r in rounds])
    bare_p99 = _median([r["bare"]["latency_ms"].get("tick_p99", float("nan")) for r in rounds])
    cores = realtime["cpu_per_sim_s_total"] if realtime else float("nan")
    ratios = {
        "factor": factor / bare if bare else 0.0,
        "latency_p50": p50 / bare_p50 if bare_p50 else float("nan"),
        "latency_p99": p99 / bare_p99 if bare_p99 else float("nan"),
        "cores": cores,
    }
    met = {
        "factor": ratios["factor"] >= TARGETS["factor"],
        "latency_p50": ratios["latency_p50"] <= TARGETS["latency_p50"],
        "latency_p99": ratios["latency_p99"] <= TARGETS["latency_p99"],
        "cores": cores <= TARGETS["cores"],
    }
    return {
        "stack_factor": factor, "bare_factor": bare, "latency_p50_ms": p50,
        "latency_p99_ms": p99, "bare_latency_p50_ms": bare_p50, "bare_latency_p99_ms": bare_p99,
        "ratios": ratios, "met": met, "targets": TARGETS,
        "startup_wall_s": _median([s["startup_wall_s"] for s in stacks]),
        "startup_cpu_s": _median([sum(s["startup_cpu_s"].values()) for s in stacks]),
    }  # fmt: skip


def cpu_table(rounds: list[dict[str, Any]], realtime: dict[str, Any] | None) -> list[str]:
    """Markdown rows: CPU-s per simulated second per part, in lockstep (median of the rounds)
    and at ``--speed 1``, and the start-up CPU-s (median), parts in the roster's order."""
    stacks = [r["stack"] for r in rounds]
    names = list(dict.fromkeys(n for s in stacks for n in s["cpu_per_sim_s"]))
    rows = [
        "| process | CPU-s / sim s, lockstep | CPU-s / sim s, --speed 1 | start-up CPU-s |",
        "|---|---:|---:|---:|",
    ]

    def cell(values: list[float]) -> str:
        return f"{_median(values):.3f}" if values else "-"

    for name in [*names, "total"]:
        if name == "total":
            lock = [s["cpu_per_sim_s_total"] for s in stacks]
            real = [realtime["cpu_per_sim_s_total"]] if realtime else []
            start = [sum(s["startup_cpu_s"].values()) for s in stacks]
        else:
            lock = [s["cpu_per_sim_s"].get(name, 0.0) for s in stacks]
            real = [realtime["cpu_per_sim_s"].get(name, 0.0)] if realtime else []
            start = [s["startup_cpu_s"].get(name, 0.0) for s in stacks]
        rows.append(f"| {name} | {cell(lock)} | {cell(real)} | {cell(start)} |")
    return rows


def figures_table(summary: Mapping[str, Any]) -> list[str]:
    """Markdown rows: the stack's figures against the bare chain's, the ratios and targets."""
    r, t, ok = summary["ratios"], summary["targets"], summary["met"]

    def mark(key: str) -> str:
        return "met" if ok[key] else "missed"

    return [
        "| figure | stack | bare chain | ratio | target |",
        "|---|---:|---:|---:|---|",
        f"| realtime factor, lockstep | x{summary['stack_factor']:.2f} | "
        f"x{summary['bare_factor']:.2f} | {r['factor']:.2f} | "
        f">= {t['factor']} ({mark('factor')}) |",
        f"| scan -> command latency p50, lockstep (bare: its tick) | "
        f"{summary['latency_p50_ms']:.2f} ms | "
        f"{summary['bare_latency_p50_ms']:.2f} ms | {r['latency_p50']:.2f} | "
        f"<= {t['latency_p50']} ({mark('latency_p50')}) |",
        f"| scan -> command latency p99, lockstep (bare: its tick) | "
        f"{summary['latency_p99_ms']:.2f} ms | "
        f"{summary['bare_latency_p99_ms']:.2f} ms | {r['latency_p99']:.2f} | "
        f"<= {t['latency_p99']} ({mark('latency_p99')}) |",
        f"| CPU cores per robot, --speed 1 | {r['cores']:.3f} | - | - | "
        f"<= {t['cores']} ({mark('cores')}) |",
    ]


def py_spy_path() -> str | None:
    """py-spy's command, next to this Python's or on the PATH; None if it is not installed."""
    beside = Path(sys.executable).parent / "py-spy"
    return str(beside) if beside.is_file() else shutil.which("py-spy")


def _profiler(py_spy: str, folder: Path, label: str) -> Callable[[Snapshot], None]:
    """At the run's start, py-spy on each service of the stack until it exits."""

    def attach(mark: Snapshot) -> None:
        for name, pid in mark.pids.items():
            if name == "router":
                continue
            out = folder / f"{label}-{name}.speedscope.json"
            with (folder / f"{label}-{name}.log").open("wb") as log:
                subprocess.Popen(
                    [py_spy, "record", "--pid", str(pid), "--nonblocking", "--rate", "250",
                     "--format", "speedscope", "--output", str(out)],
                    stdout=log, stderr=subprocess.STDOUT,
                )  # fmt: skip

    return attach


def _mission(
    base: MissionOptions, attach: Callable[[Snapshot], None] | None = None
) -> dict[str, Any]:
    marks = PhaseMarks(snapshot(), on_running=attach)
    result = run_mission(replace(base, on_phase=marks))
    return run_figures(result, marks)


def _bare(world: str) -> dict[str, Any]:
    ticks_per_s, latency = bare_chain_run(load_world(world), BARE_CHAIN_TICKS)
    return {"ticks_per_s": ticks_per_s, "rate_hz": RATE_HZ, "latency_ms": latency}


def _rounds(base: MissionOptions, world: str, rounds: int, traces: Path) -> list[dict[str, Any]]:
    """The bare chain then the stack in lockstep, ``rounds`` times; each stack run's trace digest
    is kept with its figures (``digest``), its trace file removed."""
    measured: list[dict[str, Any]] = []
    for k in range(rounds):
        bare = _bare(world)
        trace = traces / f".bench-stack-trace-{k}.csv"
        stack = _mission(replace(base, trace=trace)) | {"digest": trace_digest(trace)}
        trace.unlink(missing_ok=True)
        measured.append({"bare": bare, "stack": stack})
        factor = stack["realtime_factor"] or 0.0
        chain = bare["ticks_per_s"] / bare["rate_hz"]
        print(
            f"  round {k + 1}/{rounds}: bare chain x{chain:.1f}, stack x{factor:.2f} "
            f"({'ok' if stack['success'] else 'FAILED'}): {factor / chain if chain else 0:.2f}",
            flush=True,
        )
    return measured


def _say(summary: dict[str, Any], measured: list[dict[str, Any]], realtime: dict[str, Any]) -> bool:
    """Print the tables and the summary line; whether every target is met, every run succeeded
    and the lockstep runs' traces are identical."""
    digests = sorted({r["stack"]["digest"] for r in measured})
    print("\n".join(figures_table(summary)))
    print()
    print("\n".join(cpu_table(measured, realtime)))
    print(
        f"start-up to the first tick: {summary['startup_wall_s']:.2f} s wall, "
        f"{summary['startup_cpu_s']:.2f} CPU-s (medians)"
    )
    same = len(digests) == 1
    print(f"traces of the {len(measured)} lockstep runs: {'identical' if same else 'DIFFER'} "
          f"({', '.join(digests)})")  # fmt: skip
    ok = all(summary["met"].values()) and same
    ok = ok and all(r["stack"]["success"] for r in measured) and realtime["success"]
    r = summary["ratios"]
    print(
        f"summary: stack / bare chain {r['factor']:.2f}, latency p50 x{r['latency_p50']:.2f} "
        f"p99 x{r['latency_p99']:.2f}, {r['cores']:.2f} cores per robot at --speed 1: "
        f"{'targets met' if ok else 'TARGETS MISSED'}"
    )
    return ok


def run_stack_bench(
    world: str,
    cabinets: list[int],
    seed: int,
    rounds: int,
    report: Path,
    profile: str | None = None,
    py_spy_dir: Path | None = None,
) -> int:
    """Alternate the bare chain and the stack in lockstep ``rounds`` times, run the stack once
    at ``--speed 1``, print the tables and write ``report``; exit 0 only if every target is
    met. With ``py_spy_dir``, then one lockstep run and one at ``--speed 1`` under py-spy."""
    spy = py_spy_path() if py_spy_dir is not None else None
    if py_spy_dir is not None and spy is None:
        print("pico: --py-spy: py-spy is not installed (pip install py-spy)", file=sys.stderr)
        return 2
    print(
        f"pico bench stack: {world}, cabinets {cabinets}, seed {seed}; {rounds} rounds of the "
        "bare chain then the stack in lockstep, then the stack once at --speed 1",
        flush=True,
    )
    base = MissionOptions(world=world, cabinets=cabinets, seed=seed, quiet=True, profile=profile)
    measured = _rounds(base, world, rounds, report.resolve().parent)
    realtime = _mission(replace(base, lockstep=False, speed=1.0))
    print(f"  --speed 1: {realtime['sim_time_s']:.1f} s", flush=True)
    if spy is not None and py_spy_dir is not None:
        py_spy_dir.mkdir(parents=True, exist_ok=True)
        _mission(base, _profiler(spy, py_spy_dir, "lockstep"))
        _mission(replace(base, lockstep=False, speed=1.0), _profiler(spy, py_spy_dir, "speed1"))
        print(f"  py-spy profiles (speedscope) in {py_spy_dir}", flush=True)
    summary = summarize(measured, realtime)
    ok = _say(summary, measured, realtime)
    data = {"summary": summary, "rounds": measured, "realtime": realtime}
    report.write_text(json.dumps(data, indent=2) + "\n")
    print(f"report written to {report}")
    return 0 if ok else 1
