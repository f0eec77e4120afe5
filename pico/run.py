"""``pico run WORLD --mission escape``: one mission end to end, every service its own process.

The run is judged from the simulator's truth (never seen by the robot stack): it succeeds when
the whole footprint is past the finish line. Afterwards everything is stopped and the report
(contract section 6) and the per-tick trace are written where the user said.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import queue
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel

from common.keys import Keys
from common.messages import MessageError, Odometry, Pose, Twist, decode, pack, unpack_map
from common.world import World, load_world
from pico.evaluation import escape_lower_bound, past_finish
from pico.stack import Stack, StackError, free_port
from services.sim.core import RATE_HZ

M = TypeVar("M", bound=BaseModel)
TRACE_HEADER = [
    "stamp", "truth_x", "truth_y", "truth_a", "est_x", "est_y", "est_a",
    "odom_x", "odom_y", "odom_a", "vx", "vy", "va", "state",
]  # fmt: skip
STALL_S = 15.0
CHECK_S = 0.5
PROGRESS_EVERY_S = 5.0


@dataclass
class Recording:
    """What the run's client heard, by tick."""

    truth: queue.Queue[Pose] = field(default_factory=queue.Queue)
    odom: dict[int, Odometry] = field(default_factory=dict)
    twist: dict[int, Twist] = field(default_factory=dict)
    state: dict[int, str] = field(default_factory=dict)
    truths: list[Pose] = field(default_factory=list)
    quiet_s: float = 0.0


def _query(session: Any, key: str, payload: bytes | None = None) -> dict[str, Any]:
    for reply in session.get(key, payload=payload, timeout=5.0):
        if reply.ok is not None:
            try:
                return unpack_map(reply.ok.payload.to_bytes())
            except MessageError:
                return {}
    return {}


def _decoded(model: type[M], handle: Callable[[M], object]) -> Callable[[Any], None]:
    """A subscriber callback that hands on valid messages and drops the rest."""

    def callback(sample: Any) -> None:
        try:
            message = decode(sample.payload.to_bytes(), model)
        except MessageError:
            return
        handle(message)

    return callback


def _listen(session: Any, keys: Keys, rec: Recording) -> list[Any]:
    def on_state(sample: Any) -> None:
        try:
            data = unpack_map(sample.payload.to_bytes())
            rec.state[int(data["seq"])] = str(data["state"])
        except (MessageError, KeyError, TypeError, ValueError):
            return

    return [
        session.declare_subscriber(keys.truth, _decoded(Pose, rec.truth.put)),
        session.declare_subscriber(
            keys.odom, _decoded(Odometry, lambda o: rec.odom.__setitem__(o.seq, o))
        ),
        session.declare_subscriber(
            keys.cmd_vel, _decoded(Twist, lambda t: rec.twist.__setitem__(t.seq, t))
        ),
        session.declare_subscriber(keys.debug("supervisor", "fsm"), on_state),
    ]


def _write_trace(path: Path, rec: Recording) -> None:
    with path.open("w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(TRACE_HEADER)
        state = ""
        for truth in rec.truths:
            seq = round(truth.stamp * RATE_HZ)
            odom, twist = rec.odom.get(seq), rec.twist.get(seq)
            state = rec.state.get(seq, state)  # the supervisor may skip a scan: its state holds
            writer.writerow(
                [
                    f"{truth.stamp:.6f}", truth.x, truth.y, truth.a, "", "", "",
                    *((odom.x, odom.y, odom.a) if odom else ("", "", "")),
                    *((twist.vx, twist.vy, twist.va) if twist else ("", "", "")),
                    state,
                ]
            )  # fmt: skip


def _follow(
    world: World, stack: Stack, rec: Recording, timeout: float, say: Callable[[str], None]
) -> tuple[bool, str, float | None]:
    """Watch the truth until the finish, the timeout, a stall or a service dying."""
    next_progress = PROGRESS_EVERY_S
    while True:
        dead = [name for name, process in stack.processes.items() if process.poll() is not None]
        if dead:
            return False, f"{', '.join(dead)} exited (log: {stack.log_path(dead[0])})", None
        try:
            truth = rec.truth.get(timeout=CHECK_S)
        except queue.Empty:
            rec.quiet_s += CHECK_S
            if rec.quiet_s >= STALL_S:
                return False, f"no simulator tick for {STALL_S} s of wall time", None
            continue
        rec.quiet_s = 0.0
        rec.truths.append(truth)
        if past_finish(world, (truth.x, truth.y, truth.a)):
            return True, "finished", truth.stamp
        if truth.stamp >= timeout:
            return False, "timeout", None
        if truth.stamp >= next_progress:
            state = rec.state[max(rec.state)] if rec.state else "?"
            say(f"  t={truth.stamp:6.1f} s  {state:<12} x={truth.x:6.2f} y={truth.y:6.2f}")
            next_progress += PROGRESS_EVERY_S


def run_mission(
    world_name: str,
    *,
    mission: str | None = None,
    cabinets: list[int] | None = None,
    lockstep: bool = True,
    speed: float = 1.0,
    timeout: float = 120.0,
    seed: int | None = None,
    endpoint: str | None = None,
    report: Path | None = None,
    trace: Path | None = None,
    quiet: bool = False,
) -> dict[str, Any]:
    """Run one mission and return its report (also written to ``report`` if given)."""
    world: World = load_world(world_name)
    mission = mission or ("escape" if world.sim.finish is not None else "hospital")
    if mission == "escape" and cabinets:
        raise ValueError("--cabinets: the escape mission has no cabinets")
    if mission != "escape":
        raise ValueError(f"--mission {mission}: only 'escape' is implemented so far")
    if world.sim.finish is None:
        raise ValueError(f"{world.source}: sim.finish: an escape world needs a finish line")
    endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
    keys = Keys()
    say = (lambda *_: None) if quiet else (lambda text: print(text, flush=True))
    rec = Recording()
    clock = ["--clock", "lockstep"] if lockstep else ["--clock", "realtime", "--speed", str(speed)]
    with Stack(endpoint, log_dir=Path(tempfile.mkdtemp(prefix="pico-run-"))) as stack:
        pace = "lockstep" if lockstep else f"realtime x{speed}"
        say(f"pico run: {world.name}, mission {mission}, {pace}, router {endpoint}")
        stack.start_router()
        sim_flags = ["--world", str(world.source), *clock, "--paused"]
        if seed is not None:
            sim_flags += ["--seed", str(seed)]
        stack.start_service("sim", *sim_flags)
        stack.start_service("controller")
        stack.start_service("supervisor", "--mission", mission)
        with contextlib.closing(stack.session()) as session:
            subscriptions = _listen(session, keys, rec)
            try:
                wall_start = time.monotonic()
                _query(session, keys.sim_control, pack({"cmd": "resume"}))
                success, reason, finish_t = _follow(world, stack, rec, timeout, say)
                _query(session, keys.sim_control, pack({"cmd": "pause"}))
                wall = time.monotonic() - wall_start
                sim_state = _query(session, keys.state("sim"))
            finally:
                for subscription in subscriptions:
                    subscription.undeclare()
        if success:
            shutil.rmtree(stack.log_dir, ignore_errors=True)
        else:
            say(f"pico run: the services' logs are in {stack.log_dir}")
    if not sim_state:
        success, reason = False, "the simulator did not report its state"
    sim_time = rec.truths[-1].stamp if rec.truths else 0.0
    result = {
        "world": world.name,
        "mission": mission,
        "success": success,
        "reason": reason,
        "sim_time_s": sim_time,
        "wall_time_s": round(wall, 3),
        "collisions": sim_state.get("collisions"),
        "min_clearance_m": sim_state.get("min_clearance_m"),
        "path_length_m": sim_state.get("distance_m"),
        "lower_bound_s": round(escape_lower_bound(world), 3),
        "cabinets": [],
        "localization": None,
        "escape": {"finish_t": finish_t},
        "realtime_factor": round(sim_time / wall, 3) if wall > 0 else None,
        "latency_ms": {k: v for k, v in sim_state.get("latency_ms", {}).items() if k != "count"},
        "restarts": {},
    }
    if report is not None:
        report.write_text(json.dumps(result, indent=2) + "\n")
    if trace is not None:
        _write_trace(trace, rec)
    verdict = "SUCCESS" if success else "FAILED"
    ratio = sim_time / result["lower_bound_s"] if success and result["lower_bound_s"] else math.nan
    say(
        f"pico run: {verdict} ({reason}) in {sim_time:.2f} s sim / {wall:.1f} s wall; lower bound "
        f"{result['lower_bound_s']:.2f} s (ratio {ratio:.2f}); collisions {result['collisions']}; "
        f"min clearance {result['min_clearance_m'] or 0:.3f} m"
    )
    if report is not None:
        say(f"report written to {report}")
    if trace is not None:
        say(f"trace written to {trace}")
    return result


def main_run(args: Any) -> int:
    if args.snapshots or args.video:
        print(
            "pico: --snapshots and --video need the viewer, which is not built yet", file=sys.stderr
        )
        return 2
    try:
        result = run_mission(
            args.world,
            mission=args.mission,
            cabinets=args.cabinets,
            lockstep=args.speed is None,
            speed=args.speed or 1.0,
            timeout=args.timeout,
            seed=args.seed,
            endpoint=args.endpoint,
            report=args.report,
            trace=args.trace,
        )
    except (ValueError, StackError) as exc:
        print(f"pico: {exc}", file=sys.stderr)
        return 2
    return 0 if result["success"] else 1
