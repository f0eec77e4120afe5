"""Benchmarks: ``pico bench sim`` (ray cast, tick rate) and ``pico bench escape`` (the mission)."""

from __future__ import annotations

import csv
import hashlib
import importlib
import json
import math
import os
import platform
import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from common.geometry import FloatArray, footprint_clearance
from common.messages import Scan, Twist, decode, encode
from common.raycast import cast, cast_all_pairs
from common.router import open_router
from common.session import SessionOptions, open_session
from common.tick import RATE_HZ
from common.world import World
from pico.evaluation import pocket_depth_reached
from pico.profiles import profile_label
from pico.progress import Progress, sayer
from pico.stack import StackError, free_port
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, BEAMS, RANGE_MAX, SimCore
from services.sim.service import SimService
from worlds import load_world
from worlds.escape import pocket_openings

if TYPE_CHECKING:  # (pico.run is imported when a mission suite runs)
    from pico.run import MissionOptions


def free_poses(world: World, count: int, seed: int) -> list[tuple[float, float, float]]:
    """Random poses where the footprint touches nothing, spread over the world's extent."""
    rng = np.random.default_rng(seed)
    lo, hi = world.points.min(axis=0), world.points.max(axis=0)
    solid = world.static_segments()
    poses: list[tuple[float, float, float]] = []
    while len(poses) < count:
        x, y = rng.uniform(lo, hi)
        pose = (float(x), float(y), float(rng.uniform(-np.pi, np.pi)))
        if footprint_clearance(pose, solid) > 0.05:
            poses.append(pose)
    return poses


def _time_per_pose(
    fn: Callable[[tuple[float, float, float]], object], poses: list[tuple[float, float, float]]
) -> float:
    start = time.perf_counter()
    for pose in poses:
        fn(pose)
    return (time.perf_counter() - start) / len(poses)


SPLIT_PIECES = 100  # the scaling case: every segment cut into this many collinear pieces


def split_segments(segments: FloatArray, pieces: int) -> FloatArray:
    """Each segment ``(x1, y1, x2, y2)`` cut into ``pieces`` equal collinear parts, in order: the
    same walls from ``pieces`` times the segments (a scan of them is the same scan)."""
    t = np.linspace(0.0, 1.0, pieces + 1)
    a, b = segments[:, None, :2], segments[:, None, 2:]
    points = a + t[None, :, None] * (b - a)  # (S, pieces + 1, 2)
    return np.concatenate([points[:, :-1], points[:, 1:]], axis=2).reshape(-1, 4)


Pose = tuple[float, float, float]


def peer_raycast() -> Callable[[FloatArray], Callable[[Pose], FloatArray]] | None:
    """irsim-x's C++ ``lidar_raycast`` (its module is ``cpp``) for this laser: given segments,
    a cast from a pose against them, each a two-point linestring built once (as a user of it
    would, and outside what is timed); None if irsim-x is not installed."""
    try:
        version("irsim-x")
        lidar = importlib.import_module("cpp").lidar_raycast
    except (PackageNotFoundError, ImportError, AttributeError):
        return None
    angles = (ANGLE_MIN + np.arange(BEAMS) * ANGLE_INCREMENT).astype(np.float32)

    def against(segments: FloatArray) -> Callable[[Pose], FloatArray]:
        obstacles = [
            {"type": "linestring", "x": 0.0, "y": 0.0, "vertices": [[x1, y1], [x2, y2]]}
            for x1, y1, x2, y2 in segments.tolist()
        ]

        def peer(pose: Pose) -> FloatArray:
            return np.asarray(lidar(*pose, angles, RANGE_MAX, obstacles), dtype=float)

        return peer

    return against


def _cast_ms(fn: Callable[[Pose], object], sample: list[Pose], repeats: int) -> float:
    """Median time (ms) of ``fn`` per pose over ``sample``, ``repeats`` times."""
    return 1e3 * statistics.median(_time_per_pose(fn, sample) for _ in range(repeats))


def bench_raycast(world: World, repeats: int, poses: int) -> dict[str, Any]:
    """Median time (ms) per 1000-beam scan: the fast cast, the all-pairs cast, and irsim-x's
    C++ cast if installed, alternated in the same process; and the same with every segment cut
    in ``SPLIT_PIECES`` (how the time grows with the segments)."""
    segments = SimCore(world).obstacles
    sample = free_poses(world, poses, seed=1)
    many = split_segments(segments, SPLIT_PIECES)

    def fast_cast(pose: tuple[float, float, float], segs: FloatArray = segments) -> FloatArray:
        return cast(pose, segs, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)

    def naive_cast(pose: tuple[float, float, float]) -> FloatArray:
        return cast_all_pairs(pose, segments, ANGLE_MIN, ANGLE_INCREMENT, BEAMS)

    fast = [_time_per_pose(fast_cast, sample) for _ in range(repeats)]
    naive = [_time_per_pose(naive_cast, sample) for _ in range(repeats)]
    both_hit = [(fast_cast(p), naive_cast(p)) for p in sample]
    worst = max(float(np.max(np.abs(np.where(np.isfinite(a), a - b, 0.0)))) for a, b in both_hit)
    figures: dict[str, Any] = {
        "segments": len(segments),
        "cast_ms": statistics.median(fast) * 1e3,
        "all_pairs_ms": statistics.median(naive) * 1e3,
        "speedup": statistics.median(naive) / statistics.median(fast),
        "max_difference_m": worst,
        "split_segments": len(many),
        "split_cast_ms": _cast_ms(lambda pose: fast_cast(pose, many), sample, repeats),
    }
    peer = peer_raycast()
    if peer is not None:
        figures["peer_ms"] = _cast_ms(peer(segments), sample, repeats)
        figures["peer_split_ms"] = _cast_ms(peer(many), sample, repeats)
        figures["cast_ms_again"] = _cast_ms(fast_cast, sample, repeats)  # alternated
    return figures


def _scripted_command(tick: int) -> tuple[float, float, float]:
    """A wandering drive: forward with a turn that changes direction every 2 s."""
    phase = (tick // 60) % 4
    return (0.4, 0.1 * (phase - 1.5), 0.6 if phase % 2 else -0.6)


def bench_ticks(world: World, repeats: int, ticks: int) -> float:
    """Median lockstep ticks per second of ``SimCore`` alone (no middleware)."""
    rates = []
    for _ in range(repeats):
        core = SimCore(world)
        start = time.perf_counter()
        for k in range(ticks):
            core.set_command(*_scripted_command(k))
            core.step()
        rates.append(ticks / (time.perf_counter() - start))
    return statistics.median(rates)


def bench_zenoh_lockstep(world: World, ticks: int) -> float:
    """Lockstep ticks per second through real Zenoh: router, sim and a responder in one process."""
    return bare_chain_run(world, ticks)[0]


def bare_chain_run(world: World, ticks: int) -> tuple[float, dict[str, float]]:
    """The bare chain (router, sim and a zero-work responder in one process, real Zenoh):
    lockstep ticks per second, and in ms over the same ticks the simulator's scan-to-command
    latency (``p50``, ``p99``) and the time between two scans at the responder (``tick_p50``,
    ``tick_p99``). Ticks per second are 0.0 if the chain stalled."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_router([endpoint])
    options = SessionOptions(connect=(endpoint,))
    sim = SimService(options, world=world, clock="lockstep")
    client = open_session(options, wait=False)
    publish = client.declare_publisher(sim.keys.cmd_vel)
    done = threading.Event()
    count = {"n": 0, "t0": 0.0, "t1": 0.0}
    arrivals: list[float] = []

    def answer(sample: Any) -> None:
        scan = decode(sample.payload.to_bytes(), Scan)
        arrivals.append(time.perf_counter())
        if count["n"] == 0:
            count["t0"] = arrivals[-1]
        count["n"] += 1
        if count["n"] > ticks:
            count["t1"] = time.perf_counter()
            done.set()
            return
        vx, vy, va = _scripted_command(scan.seq)
        publish.put(encode(Twist(stamp=scan.stamp, seq=scan.seq, vx=vx, vy=vy, va=va)))

    subscriber = client.declare_subscriber(sim.keys.scan, answer)
    runner = threading.Thread(target=sim.serve)
    time.sleep(0.3)
    runner.start()
    done.wait(120)
    sim.stop()
    runner.join()
    measured = sim.state().get("latency_ms", {}).items()
    latency = {k: float(v) for k, v in measured if k != "count" and v is not None}
    if len(arrivals) > 2:
        ticks_ms = np.percentile(np.diff(arrivals) * 1000, [50, 99])
        latency |= {"tick_p50": float(ticks_ms[0]), "tick_p99": float(ticks_ms[1])}
    subscriber.undeclare()
    client.close()
    sim.close()
    router.close()
    return (ticks / (count["t1"] - count["t0"]) if done.is_set() else 0.0), latency


def peer_rows(ray: dict[str, Any]) -> list[tuple[str, str, str]]:
    """The rows of irsim-x's C++ cast beside this one, or a line saying it is not installed."""
    if "peer_ms" not in ray:
        return [("irsim-x C++ lidar_raycast", "skipped", "not installed (pip install irsim-x)")]
    ours = (ray["cast_ms"] + ray["cast_ms_again"]) / 2
    return [
        (
            "irsim-x C++ lidar_raycast, same poses",
            f"{ray['peer_ms']:.3f} ms",
            f"this cast takes x{ours / ray['peer_ms']:.2f} its time (<= x1.0)",
        ),
        (
            f"irsim-x, each segment in {SPLIT_PIECES} pieces",
            f"{ray['peer_split_ms']:.3f} ms",
            f"this cast takes x{ray['split_cast_ms'] / ray['peer_split_ms']:.2f} its time",
        ),
    ]


def run_sim_bench(world_name: str, repeats: int, report: Path | None) -> int:
    world = load_world(world_name)
    print(
        f"pico bench sim: world '{world.name}', {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, numpy {np.__version__}; medians of {repeats} runs",
        flush=True,
    )
    ray = bench_raycast(world, repeats, poses=200)
    ticks = bench_ticks(world, repeats, ticks=3000)
    zenoh_ticks = bench_zenoh_lockstep(world, ticks=1500)
    rows = [
        ("ray cast per 1000-beam scan", f"{ray['cast_ms']:.3f} ms", "<= 0.5 ms"),
        (
            "all-pairs cast (baseline)",
            f"{ray['all_pairs_ms']:.3f} ms",
            f"{ray['segments']} segments",
        ),
        (
            "speed-up over baseline",
            f"{ray['speedup']:.1f} x",
            f"max diff {ray['max_difference_m']:.1e} m",
        ),
        (
            f"ray cast, each segment in {SPLIT_PIECES} pieces",
            f"{ray['split_cast_ms']:.3f} ms",
            f"{ray['split_segments']} segments: x{ray['split_cast_ms'] / ray['cast_ms']:.1f}"
            " the time (<= x10)",
        ),
        *peer_rows(ray),
        ("lockstep ticks/s, sim core", f"{ticks:.0f}", ">= 1000 on one core"),
        ("lockstep ticks/s over Zenoh", f"{zenoh_ticks:.0f}", "router+sim+responder, 1 process"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'value':>12}  note")
    for name, value, note in rows:
        print(f"{name:<{width}}  {value:>12}  {note}")
    if report is not None:
        data = {
            "world": world.name,
            "cores": os.cpu_count(),
            "raycast": ray,
            "ticks_per_s": ticks,
            "zenoh_lockstep_ticks_per_s": zenoh_ticks,
        }
        report.write_text(json.dumps(data, indent=2) + "\n")
        print(f"report written to {report}")
    ok = ray["cast_ms"] <= 0.5 and ticks >= 1000
    verdict = "targets met" if ok else "TARGETS MISSED"
    print(
        f"summary: cast {ray['cast_ms']:.3f} ms/scan ({ray['speedup']:.1f}x the all-pairs cast), "
        f"{ticks:.0f} ticks/s: {verdict}"
    )
    return 0 if ok else 1


SEED_ROOMS = ["escape_large_parallel_exit", "escape_small_exit", "escape_block_walls"]


BARE_CHAIN_TICKS = 600


def trace_digest(path: Path) -> str:
    """The first 12 hex digits of the SHA-256 of a run's trace (equal traces, equal digests)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:12] if path.is_file() else "-"


def suite_digest(digests: list[str]) -> str:
    """One digest of every run's trace digest in order: two machines compare this line."""
    return hashlib.sha256(" ".join(digests).encode()).hexdigest()[:16]


def bare_chain_factor(world: World) -> float:
    """The bare chain's realtime factor (router, sim and a responder in one process), the
    reference a suite's realtime factor is divided by."""
    return bench_zenoh_lockstep(world, BARE_CHAIN_TICKS) / RATE_HZ


def generated_room(world: str) -> dict[str, Any]:
    """The ``_room`` record of a generated room's file (corners, exit, pockets); a shipped
    room has none: ``{}``."""
    path = Path(world)
    room: dict[str, Any] = json.loads(path.read_text()).get("_room", {}) if path.is_file() else {}
    return room


def pocket_entry(room: dict[str, Any], trace: Path) -> float:
    """How far (m) past a pocket's mouth the robot got in a run of a generated room (its trace's
    true positions); 0.0 for a room without pockets, a run without a trace, or one that
    stayed out."""
    openings = pocket_openings(room) if room.get("pockets") else []
    if not openings or not trace.is_file():
        return 0.0
    with trace.open(newline="") as f:
        rows = [(float(r["truth_x"]), float(r["truth_y"])) for r in csv.DictReader(f)]
    return pocket_depth_reached(openings, np.array(rows).reshape(-1, 2))


def speed_line(factors: list[float], bare: list[float]) -> str:
    """The stack's median realtime factor against the bare chain measured in the same run."""
    stack, chain = statistics.median(factors), statistics.median(bare)
    return f"stack x{stack:.1f} / bare chain x{chain:.1f} = {stack / chain:.2f}" if chain else ""


def ratio_of(result: dict[str, Any], bound_key: str = "lower_bound_s") -> float:
    """A run's simulated time over its lower bound (``lower_bound_05_s``: the older one, at
    0.5 m/s); infinite for a failed run."""
    bound = result.get(bound_key)
    return float(result["sim_time_s"] / bound) if result["success"] and bound else math.inf


def add_ratios(result: dict[str, Any]) -> None:
    """The run's ``ratio`` against the true lower bound and ``ratio_05`` against the older."""
    result["ratio"] = ratio_of(result)
    result["ratio_05"] = ratio_of(result, "lower_bound_05_s")


def ratio_figures(results: list[dict[str, Any]]) -> dict[str, float]:
    """The suite's median and max ratio, against the true bound and the older (``_05``)."""
    ratios, old = sorted(r["ratio"] for r in results), sorted(r["ratio_05"] for r in results)
    return {
        "median_ratio": statistics.median(ratios),
        "max_ratio": ratios[-1],
        "median_ratio_05": statistics.median(old),
        "max_ratio_05": old[-1],
    }


def ratio_text(summary: dict[str, Any]) -> str:
    """The summary line's ratios: against the true bound, then the older."""
    return (
        f"median {summary['median_ratio']:.2f}, max {summary['max_ratio']:.2f}"
        f" ({summary['worst'][0]['world']}; against 0.5 m/s: median"
        f" {summary['median_ratio_05']:.2f}, max {summary['max_ratio_05']:.2f})"
    )


def mission_result(options: MissionOptions, name: str) -> dict[str, Any]:
    """``run_mission``'s report, or a failed one for a stack that could not start: one world
    that cannot start does not end a suite."""
    from pico.run import run_mission

    try:
        return run_mission(options)
    except StackError as exc:
        return {
            "world": name, "success": False, "reason": str(exc), "cabinets": [],
            "sim_time_s": 0.0, "lower_bound_s": 0.0, "lower_bound_05_s": 0.0, "collisions": None,
            "min_clearance_m": None, "realtime_factor": None, "latency_ms": {},
        }  # fmt: skip


def worst_runs(results: list[dict[str, Any]], count: int = 3) -> list[dict[str, Any]]:
    """The ``count`` runs furthest from their lower bound (failures first)."""
    worst = sorted(results, key=lambda r: -r["ratio"])[:count]
    return [{"world": r["world"], "ratio": r["ratio"], "reason": r["reason"]} for r in worst]


def escape_worlds(rooms: int, seed: int, workdir: Path) -> list[str]:
    """The seed's three rooms, then ``rooms`` generated ones from ``seed`` on, written to
    ``workdir``."""
    from worlds.escape import random_escape_room

    worlds = list(SEED_ROOMS)
    for k in range(seed, seed + rooms):
        path = workdir / f"escape_random_{k}.json"
        path.write_text(json.dumps(random_escape_room(k)))
        worlds.append(str(path))
    return worlds


ESCAPE_COLUMNS = ("room", "pockets", "ok", "time_s", "bound_s", "ratio", "coll", "clear_m", "in_m")
ESCAPE_WIDTHS = (-28, 7, 3, 7, 7, 6, 4, 7, 5)  # negative: left-aligned


def escape_room(options: MissionOptions) -> dict[str, Any]:
    """One room's run (``options.world``, its trace at ``options.trace``) with the bench's
    figures: ratio, trace digest, pockets and how far into one the robot got."""
    assert options.trace is not None
    result = mission_result(options, Path(options.world).stem)
    add_ratios(result)
    result["trace_digest"] = trace_digest(options.trace)
    room = generated_room(options.world)
    result["pockets"] = len(room.get("pockets", []))
    result["pocket_entry_m"] = pocket_entry(room, options.trace)
    return result


def escape_line(result: dict[str, Any]) -> str:
    """A room's row of the bench's table."""
    return (
        f"{result['world']:<28} {result['pockets']:>7} {'yes' if result['success'] else 'NO':>3} "
        f"{result['sim_time_s']:7.2f} {result['lower_bound_s']:7.2f} {result['ratio']:6.2f} "
        f"{result['collisions'] or 0:>4} {result['min_clearance_m'] or 0.0:7.3f} "
        f"{result['pocket_entry_m']:5.2f} {result['trace_digest']}"
    )


def escape_summary(results: list[dict[str, Any]], named: str, bare: list[float]) -> dict[str, Any]:
    """The suite's figures: escapes, collisions, ratios, clearance, pockets, digest, speed."""
    return {
        "profile": named,
        "rooms": len(results),
        "succeeded": sum(r["success"] for r in results),
        "collisions": sum(r["collisions"] or 0 for r in results),
        **ratio_figures(results),
        "worst": worst_runs(results),
        "min_clearance_m": min(r["min_clearance_m"] or 0.0 for r in results),
        "pockets_entered": sum(r["pocket_entry_m"] > 0 for r in results),
        "deepest_pocket_entry_m": max(r["pocket_entry_m"] for r in results),
        "digest": suite_digest([r["trace_digest"] for r in results]),
        "speed": speed_line([r.get("realtime_factor") or 0.0 for r in results], bare),
    }


def say_suite_end(summary: dict[str, Any], line: str, say: Callable[[str], None]) -> None:
    """A mission suite's summary ``line``, then its digest and speed."""
    say(f"summary: {line}")
    say(f"digest: {summary['digest']} (of every trace; the same seeds give the same digest)")
    say(f"speed: {summary['speed']} (medians; the bare chain before and after the suite)")


def run_escape_bench(
    rooms: int,
    seed: int,
    report: Path,
    timeout: float = 120.0,
    profile: str | None = None,
    config: Path | None = None,
    quiet: bool = False,
    give_up_still_s: float | None = None,
) -> int:
    """The seed's three rooms plus ``rooms`` generated ones, each a real lockstep ``pico run``
    with ``profile`` and ``config``; ``quiet``: nothing printed (the report has it all);
    ``give_up_still_s``: a run whose robot stands still this long fails then."""
    from pico.run import MissionOptions

    workdir = Path(tempfile.mkdtemp(prefix="pico-bench-escape-"))
    worlds = escape_worlds(rooms, seed, workdir)
    say, named = sayer(quiet), profile_label(profile, config)
    say(
        f"pico bench escape: {len(worlds)} rooms in lockstep, profile {named},"
        f" {os.cpu_count()} cores"
    )
    header = " ".join(
        f"{name:{'<' if w < 0 else '>'}{abs(w)}}"
        for name, w in zip(ESCAPE_COLUMNS, ESCAPE_WIDTHS, strict=True)
    )
    progress = Progress(len(worlds))
    say(progress.blank + header + " trace")
    template = MissionOptions(
        mission="escape", lockstep=True, timeout=timeout, quiet=True, profile=profile,
        config=config, give_up_still_s=give_up_still_s,
    )  # fmt: skip
    results = []
    bare = [bare_chain_factor(load_world(SEED_ROOMS[0]))]
    for world in worlds:
        trace = workdir / f"{Path(world).stem}.csv"
        results.append(escape_room(replace(template, world=world, trace=trace)))
        say(progress.prefix(len(results)) + escape_line(results[-1]))
    bare.append(bare_chain_factor(load_world(SEED_ROOMS[0])))
    summary = escape_summary(results, named, bare)
    line = (
        f"{summary['succeeded']}/{summary['rooms']} escaped, "
        f"{summary['collisions']} collisions, time/lower bound {ratio_text(summary)}, "
        f"min clearance {summary['min_clearance_m']:.3f} m, "
        f"pockets entered in {summary['pockets_entered']} rooms "
        f"(deepest {summary['deepest_pocket_entry_m']:.2f} m past the mouth)"
    )
    say_suite_end(summary, line, say)
    return finish_suite(report, summary, results, summary["rooms"], quiet)


def finish_suite(
    report: Path,
    summary: dict[str, Any],
    results: list[dict[str, Any]],
    total: int,
    quiet: bool = False,
) -> int:
    """Write a mission suite's report; exit code 0 only if every run succeeded untouched."""
    report.write_text(
        json.dumps({"summary": summary, "runs": results}, indent=2, default=str) + "\n"
    )
    if not quiet:
        print(f"report written to {report}")
    return 0 if summary["succeeded"] == total and summary["collisions"] == 0 else 1
