"""``pico run WORLD --mission escape|hospital``: one mission end to end, every service its own
process.

The run is judged from the simulator's truth (never seen by the robot stack). The escape
succeeds when the whole footprint is past the finish line; the hospital when the supervisor
reports FINISHED, every cabinet judged by the contract's test on the truth at the moment the
robot announced it. Afterwards everything is stopped and the report (contract section 6) and the
per-tick trace are written where the user said.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, get_args

import zenoh
from pydantic import BaseModel

from common.config import did_you_mean
from common.keys import DATA_KEYS, Keys
from common.messages import (
    Event,
    MessageError,
    Odometry,
    Pose,
    PoseEstimate,
    Tock,
    Twist,
    decode,
    encode,
    pack,
    unpack_map,
)
from common.roster import mission_services
from common.tick import RATE_HZ
from common.world import World
from pico.evaluation import (
    BEST_SPEED,
    ONE_AXIS_SPEED,
    StandStill,
    escape_path_length,
    hospital_path_length,
    past_finish,
    recovery_s,
)
from pico.profiles import profile_label, profile_path, stack_config
from pico.progress import sayer
from pico.recording import LiveView, Recorder, host_port, writable
from pico.secure import run_deployment, run_endpoint
from pico.stack import MAX_RESTARTS, Stack, StackError, free_port, query
from pico.verdict import first_tick_of, judge_cabinets, localization, tick_of, verdict_failure
from services.supervisor.escape import State as EscapeState
from services.supervisor.hospital import State as HospitalState
from worlds import DEFAULT_WORLD, load_world

M = TypeVar("M", bound=BaseModel)
TRACE_HEADER = [
    "stamp", "truth_x", "truth_y", "truth_a", "est_x", "est_y", "est_a",
    "odom_x", "odom_y", "odom_a", "vx", "vy", "va", "state",
]  # fmt: skip
DEFAULT_CABINETS = [0, 3, 1]
# wall seconds without a tick before a run is called stalled: longer than a consumer's wait for
# counted messages (lockstep wait_timeout_s, 10 s) and the simulator's own wait for an answer
# (lockstep_timeout_s, 20 s) in a row, which a restart can cost; those recover, a stall does not
STALL_S = 45.0
READ_EVERY_S = 0.01  # wall time between two reads of what the run's client heard
FEED_FIFO = 8192  # messages of one key held between two reads
PROGRESS_EVERY_S = 5.0


@dataclass
class Recording:
    """What the run's client heard, by tick."""

    odom: dict[int, Odometry] = field(default_factory=dict)
    twist: dict[int, Twist] = field(default_factory=dict)
    pose: dict[int, PoseEstimate] = field(default_factory=dict)
    state: dict[int, str] = field(default_factory=dict)
    reached: list[Event] = field(default_factory=list)
    last_state: str = ""
    truths: list[Pose] = field(default_factory=list)
    new_truths: list[Pose] = field(default_factory=list)  # not looked at yet
    quiet_since: float = field(default_factory=time.monotonic)  # wall time of the last truth
    # Zenoh FIFO subscribers, each with what to do with a sample: read in the loop, so that no
    # Python thread wakes for each message (this process hears every tick too)
    feeds: list[tuple[Any, Callable[[Any], None]]] = field(default_factory=list)

    def read(self) -> list[Pose]:
        """Hand everything heard since the last read to its handler; the new truths."""
        for subscriber, handle in self.feeds:
            while (sample := subscriber.try_recv()) is not None:
                handle(sample)
        new = list(self.new_truths)
        self.new_truths.clear()  # (the truth's handler appends to this very list)
        if new:
            self.quiet_since = time.monotonic()
        return new


# the states a --kill may wait for: the hospital's and the escape room's
FSM_STATES = frozenset(get_args(HospitalState)) | frozenset(get_args(EscapeState))


@dataclass(frozen=True)
class Kill:
    """A ``kill -9`` of ``service`` once the simulated clock reaches ``at_s`` (seconds), or
    once the supervisor first is in the state ``when`` (``POSITIONING``), or right after the
    first announcement (``when="reached"``)."""

    service: str
    at_s: float = math.inf
    when: str | None = None

    def due(self, stamp: float, state: str, reached: int) -> bool:
        if self.when == "reached":
            return reached > 0
        return state == self.when if self.when is not None else stamp >= self.at_s


def parse_kill(text: str, run: Sequence[str]) -> Kill:
    """``SERVICE@SECONDS``, ``SERVICE@STATE`` or ``SERVICE@reached`` as a Kill of one of
    ``run``; ValueError naming the text otherwise."""
    name, _, at = text.partition("@")
    if name not in run:
        hint = did_you_mean(name, list(run))
        raise ValueError(f"--kill: '{name}' is not a service of this run{hint}")
    if at == "reached" or at in FSM_STATES:
        return Kill(name, when=at)
    if at.isupper():
        hint = did_you_mean(at, sorted(FSM_STATES))
        raise ValueError(f"--kill: {text!r}: no supervisor state '{at}'{hint}")
    try:
        seconds = float(at)
    except ValueError:
        raise ValueError(f"--kill: {text!r} is not SERVICE@SECONDS, @STATE or @reached") from None
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"--kill: {text!r}: the time must be 0 s or later")
    return Kill(name, seconds)


SOAK_WARM_S = 600.0  # memory is compared from here on (simulated seconds): after warming up


def rss_mb(pid: int) -> float | None:
    """The resident memory of process ``pid`` in MB (Linux ``/proc``), None if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


@dataclass
class Soak:
    """A soak's bookkeeping: the cabinets given again each time the mission finishes, the
    memory of every process at ``warm_s``, after each round and at the end, and their counters
    at the end. Every sample follows a query of every service's state, as a user's
    ``pico state`` would make, so that what a query costs once is in the first sample too."""

    cabinets: list[int]
    warm_s: float
    laps: int = 0
    requeued: bool = False
    rss: dict[str, list[float | None]] = field(default_factory=dict)
    counters: dict[str, dict[str, Any]] = field(default_factory=dict)
    series: list[tuple[float, dict[str, float | None]]] = field(default_factory=list)
    say: Callable[[str], None] | None = None

    def step(self, stamp: float, state: str, session: Any, keys: Keys, stack: Stack) -> None:
        if state == "FINISHED" and not self.requeued:
            session.put(keys.supervisor_tasks, pack(list(self.cabinets)))
            self.laps += 1
            self.series.append((stamp, self._sample(session, keys, stack)))
            if self.say is not None:
                rss = " ".join(f"{n} {mb:.0f}" for n, mb in self.series[-1][1].items() if mb)
                self.say(f"  round {self.laps} done at t={stamp:7.1f} s; RSS MB: {rss}")
        self.requeued = state == "FINISHED"
        if stamp >= self.warm_s and not self.rss:
            self.rss = {name: [mb] for name, mb in self._sample(session, keys, stack).items()}

    @staticmethod
    def _sample(session: Any, keys: Keys, stack: Stack) -> dict[str, float | None]:
        for _ in session.get(keys.all_states, timeout=2.0):
            pass
        return {name: rss_mb(p.pid) for name, p in stack.processes.items()}

    def finish(self, stack: Stack, states: dict[str, dict[str, Any]]) -> None:
        for name, process in stack.processes.items():
            self.rss.setdefault(name, [None]).append(rss_mb(process.pid))
        for name, state in states.items():
            found = state.get("lockstep")
            lockstep: dict[str, Any] = found if isinstance(found, dict) else {}
            self.counters[name] = {
                "rejected": state.get("rejected_total", 0),
                "lockstep_timeouts": state.get("lockstep_timeouts", lockstep.get("timeouts", 0)),
            }

    def summary(self) -> dict[str, Any]:
        """Per process: RSS (MB) at ``warm_s`` and at the end, rejected messages, lockstep
        timeouts (the router has only its memory)."""
        processes = {
            name: {"rss_mb": rss, **self.counters.get(name, {})} for name, rss in self.rss.items()
        }
        series = [{"t": round(t, 2), "rss_mb": rss} for t, rss in self.series]
        return {"rounds": self.laps, "warm_s": self.warm_s, "processes": processes,
                "series": series}  # fmt: skip


@dataclass
class Fault:
    """A service that went down during the run (killed by the schedule, or exited), at the
    simulated time ``at_s``; ``tick`` is the tick it was noticed at."""

    service: str
    at_s: float
    tick: int
    scheduled: bool


def _decoded(model: type[M], handle: Callable[[M], object]) -> Callable[[Any], None]:
    """A subscriber callback that hands on valid messages and drops the rest."""

    def callback(sample: Any) -> None:
        try:
            message = decode(sample.payload.to_bytes(), model)
        except MessageError:
            return
        handle(message)

    return callback


def _loopback(endpoint: str) -> bool:
    """Whether the router's ``endpoint`` is on this host's loopback (so is every service)."""
    host = endpoint.split("/", 1)[-1].rsplit(":", 1)[0]
    return host in ("127.0.0.1", "localhost", "[::1]")


def _listen(session: Any, keys: Keys, rec: Recording, *, trace: bool, lockstep: bool) -> None:
    """The feeds of ``rec`` for the report (truth, poses, arrivals, states) and, for ``trace``,
    the odometry and commands of each tick too (every subscription costs the stack CPU per
    tick). In lockstep the supervisor's state of every tick comes with its tocks."""

    def on_state(sample: Any) -> None:
        try:
            data = unpack_map(sample.payload.to_bytes())
            rec.state[int(data["seq"])] = rec.last_state = str(data["state"])
        except (MessageError, KeyError, TypeError, ValueError):
            return

    def on_tock(tock: Tock) -> None:
        if tock.state is not None:
            rec.state[tock.seq] = rec.last_state = tock.state

    feeds: list[tuple[str, Callable[[Any], None]]] = [
        (keys.truth, _decoded(Pose, rec.new_truths.append)),
        (keys.pose, _decoded(PoseEstimate, lambda p: rec.pose.__setitem__(tick_of(p.stamp), p))),
        (keys.event("reached"), _decoded(Event, rec.reached.append)),
        (keys.lockstep("supervisor"), _decoded(Tock, on_tock))
        if lockstep
        else (keys.debug("supervisor", "fsm"), on_state),
    ]
    if trace:
        feeds += [
            (keys.odom, _decoded(Odometry, lambda o: rec.odom.__setitem__(o.seq, o))),
            (keys.cmd_vel, _decoded(Twist, lambda t: rec.twist.__setitem__(t.seq, t))),
        ]
    for key, handle in feeds:
        subscriber = session.declare_subscriber(key, zenoh.handlers.FifoChannel(FEED_FIFO))
        rec.feeds.append((subscriber, handle))


def _live_view(
    session: Any, keys: Keys, world: World, at: tuple[str, int], say: Callable[[str], None]
) -> LiveView:
    """The run served to Foxglove at ``at``; StackError if the port cannot be had."""
    try:
        live = LiveView(session, keys.namespace, *at, world=world)
    except RuntimeError as exc:
        raise StackError(f"--foxglove: {at[0]}:{at[1]}: {exc}") from None
    say(f"pico run: Foxglove can connect to ws://{at[0]}:{live.port}")
    return live


def _write_trace(path: Path, rec: Recording) -> None:
    with path.open("w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(TRACE_HEADER)
        state = ""
        for truth in rec.truths:
            seq = tick_of(truth.stamp)
            odom, twist, pose = rec.odom.get(seq), rec.twist.get(seq), rec.pose.get(seq)
            state = rec.state.get(seq, state)  # the supervisor may skip a scan: its state holds
            writer.writerow(
                [
                    f"{truth.stamp:.6f}", truth.x, truth.y, truth.a,
                    *((pose.x, pose.y, pose.a) if pose else ("", "", "")),
                    *((odom.x, odom.y, odom.a) if odom else ("", "", "")),
                    *((twist.vx, twist.vy, twist.va) if twist else ("", "", "")),
                    state,
                ]
            )  # fmt: skip


def _wait_for_snapshots(session: Any, keys: Keys, count: int, timeout: float = 5.0) -> None:
    """Let the viewer save the views of the last cabinet before the stack stops."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if int(query(session, keys.state("viewer")).get("snapshots", 0)) >= count:
            return
        time.sleep(0.1)


def _drain(rec: Recording, until: float, quiet_s: float = 0.2) -> None:
    """Keep the truths up to ``until`` still on their way after the end (the supervisor's
    last state can arrive before the truth of its tick), and none after it."""
    rec.truths = [t for t in rec.truths if t.stamp <= until + 1e-9]
    last = time.monotonic()
    while time.monotonic() - last < quiet_s:
        truths = rec.read()
        rec.truths += [t for t in truths if t.stamp <= until + 1e-9]
        last = time.monotonic() if truths else last
        time.sleep(READ_EVERY_S)


@dataclass
class Faults:
    """A run's faults as they happen: the kills still to come, carried out as their time
    comes, and every service that goes down (``faults``); a service or the router that exits
    is started again, up to ``MAX_RESTARTS`` times (the simulator, which is the world, is not)."""

    pending: list[Kill]
    faults: list[Fault]
    killed: set[str] = field(default_factory=set)  # by the schedule, not yet started again

    def step(
        self, stamp: float, stack: Stack, rec: Recording, session: Any, say: Callable[[str], None]
    ) -> str | None:
        """The kills due at ``stamp``, then every restart; why the run cannot go on, or None."""
        for kill in [k for k in self.pending if k.due(stamp, rec.last_state, len(rec.reached))]:
            self.pending.remove(kill)
            stack.kill(kill.service)
            self.killed.add(kill.service)
            self.faults.append(Fault(kill.service, stamp, tick_of(stamp), scheduled=True))
            say(f"  t={stamp:6.1f} s  kill -9 {kill.service}")
        restarted, failure = stack.revive(fixed=("sim",))
        for name in restarted:
            if name in self.killed:
                self.killed.discard(name)
            else:  # it went down on its own, or was killed from outside
                self.faults.append(Fault(name, stamp, tick_of(stamp), scheduled=False))
        for name in restarted:
            text = f"{name} exited and was started again ({stack.restarts[name]} of {MAX_RESTARTS})"
            say(f"  t={stamp:6.1f} s  {text}")
            event = Event(stamp=stamp, kind="restart", text=text, data={"service": name})
            session.put(Keys(stack.namespace).event("restart"), encode(event))
        return failure


def _follow(
    done: Callable[[Pose], bool],
    stack: Stack,
    rec: Recording,
    timeout: float,
    say: Callable[[str], None],
    session: Any,
    kills: Sequence[Kill] = (),
    faults: list[Fault] | None = None,
    still: StandStill | None = None,
) -> tuple[bool, str, float | None]:
    """Watch the truth until ``done``, the timeout, a stall or a service dying for good
    (``Faults``); every service that goes down is a fault in ``faults``. Whether the mission
    was done, why it ended, and when (s, simulated) if done."""
    next_progress = PROGRESS_EVERY_S
    rec.quiet_since = time.monotonic()
    keeper = Faults(list(kills), [] if faults is None else faults)
    while True:
        stamp = rec.truths[-1].stamp if rec.truths else 0.0
        failure = keeper.step(stamp, stack, rec, session, say)
        if failure is not None:
            return False, failure, None
        truths = rec.read()
        if not truths:
            if time.monotonic() - rec.quiet_since >= STALL_S:
                return False, f"no simulator tick for {STALL_S} s of wall time", None
            time.sleep(READ_EVERY_S)
            continue
        for i, truth in enumerate(truths):
            rec.truths.append(truth)
            ended = done(truth)
            stuck = still is not None and still.update(truth.stamp, (truth.x, truth.y, truth.a))
            if ended or truth.stamp >= timeout or stuck:
                rec.new_truths[:0] = truths[i + 1 :]  # read on by ``_drain``
                if ended:
                    return True, "finished", truth.stamp
                why = f"stood still for {still.seconds:g} s" if still and stuck else "timeout"
                return False, why, None
            if truth.stamp >= next_progress:
                state = rec.state[max(rec.state)] if rec.state else "?"
                say(f"  t={truth.stamp:6.1f} s  {state:<12} x={truth.x:6.2f} y={truth.y:6.2f}")
                next_progress += PROGRESS_EVERY_S


def checked_start_order(names: Sequence[str], run: list[str]) -> list[str]:
    """``names`` if it names each of ``run`` exactly once; else ValueError with one line."""
    for name in names:
        if name not in run:
            raise ValueError(f"--start-order: '{name}' is not in this run{did_you_mean(name, run)}")
    if sorted(names) != sorted(run):
        raise ValueError(f"--start-order: name each of {', '.join(run)} once")
    return list(names)


@dataclass(frozen=True, kw_only=True)
class MissionOptions:
    """One mission as ``pico run`` and the benches ask for it; the defaults are ``pico run``'s.

    ``world`` is a shipped world's name or a world file; ``mission`` None takes the escape for
    a world with a finish line, else the hospital; ``cabinets`` None or empty: those of
    ``DEFAULT_CABINETS`` the world has.
    Times are simulated seconds. ``prefixes`` run processes by name under a command (``Stack``'s);
    ``start_order`` names the simulator and the mission's services in the order to start them;
    ``kills`` are ``--kill`` texts or Kills; a soak gives the cabinets again each time they are
    done and says a line per round to ``soak_progress``, also when ``quiet``;
    ``give_up_still_s``: a robot that has stood still this long (``StandStill``) fails the run
    then, not at the timeout."""

    world: str = DEFAULT_WORLD
    mission: str | None = None
    cabinets: Sequence[int] | None = None
    lockstep: bool = True
    speed: float = 1.0  # real time's multiple, without lockstep
    timeout: float = 120.0
    seed: int | None = None
    endpoint: str | None = None
    report: Path | None = None
    trace: Path | None = None
    snapshots: Path | None = None
    video: Path | None = None
    http: str | None = None
    record: Path | None = None
    foxglove: str | None = None
    config: Path | None = None
    profile: str | None = None
    give_up_still_s: float | None = None
    prefixes: Mapping[str, Sequence[str]] | None = None
    secure: Path | None = None
    start_order: Sequence[str] | None = None
    kills: Sequence[Kill | str] = ()
    soak: bool = False
    quiet: bool = False
    soak_progress: Callable[[str], None] | None = None
    # told "running" just before the simulator is resumed and "ended" once it is paused, for
    # a bench that measures the processes' start-up and steady state apart (pico bench stack)
    on_phase: Callable[[str], None] | None = None


@dataclass(frozen=True)
class MissionPlan:
    """A run's options checked and resolved, before anything starts."""

    world: World
    mission: str  # "escape" or "hospital"
    cabinets: list[int]  # none for the escape
    services: list[str]  # the mission's, besides the simulator
    kills: list[Kill]
    order: list[str] | None  # the start order, None: the roster's
    live_at: tuple[str, int] | None  # Foxglove's host and port


def _mission_cabinets(world: World, mission: str, asked: Sequence[int] | None) -> list[int]:
    """The cabinets to visit (none for the escape); ValueError naming the option."""
    if mission == "escape":
        if asked:
            raise ValueError("--cabinets: the escape mission has no cabinets")
        if world.sim.finish is None:
            raise ValueError(f"{world.source}: sim.finish: an escape world needs a finish line")
        return []
    known = [c.id for c in world.cabinets]
    cabinets = world.check_cabinets(
        list(asked) if asked else [c for c in DEFAULT_CABINETS if c in known]
    )
    if not cabinets:
        raise ValueError(f"{world.source}: cabinets: the hospital mission needs cabinets")
    return cabinets


def _kill_schedule(kills: Sequence[Kill | str], killable: list[str]) -> list[Kill]:
    """``--kill`` texts and Kills as Kills of ``killable``; ValueError naming the text."""
    schedule = [parse_kill(k, killable) if isinstance(k, str) else k for k in kills]
    for kill in schedule:
        parse_kill(f"{kill.service}@0", killable)  # (a Kill given as such names one too)
        if sum(k.service == kill.service for k in schedule) > MAX_RESTARTS:
            raise ValueError(
                f"--kill: {kill.service} is started again at most {MAX_RESTARTS} times a run"
            )
    return schedule


def plan_mission(options: MissionOptions) -> MissionPlan:
    """The mission ``options`` ask for, every option checked before anything starts;
    ValueError with one line naming the option and the value."""
    world: World = load_world(options.world)
    try:
        live_at = None if options.foxglove is None else host_port(options.foxglove)
    except ValueError as exc:
        raise ValueError(f"--foxglove: {exc}") from None
    mission = options.mission or ("escape" if world.sim.finish is not None else "hospital")
    cabinets = _mission_cabinets(world, mission, options.cabinets)
    services = mission_services(mission)
    kills = _kill_schedule(options.kills, [*services, "router"])
    if options.record is not None:
        writable(options.record, "--record")
    order = options.start_order
    checked = None if order is None else checked_start_order(order, ["sim", *services])
    if options.soak and mission != "hospital":
        raise ValueError("a soak gives the hospital mission its cabinets again and again")
    if options.config is not None and not options.config.is_file():  # (a service: its section)
        raise ValueError(f"--config: {options.config}: no such file")
    if options.profile is not None:
        profile_path(options.profile)  # a profile that is not there stops the run here
    return MissionPlan(world, mission, cabinets, services, kills, checked, live_at)


def service_flags(
    plan: MissionPlan, options: MissionOptions, log_dir: Path
) -> dict[str, list[str]]:
    """Each process's command-line flags, in the roster's start order (the simulator first);
    the localizer's pose and the supervisor's progress are kept in ``log_dir``."""
    source = str(plan.world.source)
    clock = ["--clock", "lockstep"] if options.lockstep else ["--clock", "realtime"]
    clock += [] if options.lockstep else ["--speed", str(options.speed)]
    # every tick in order, the latency model; the simulator waits for the run's services from
    # tick 0
    exact = ["--lockstep", ",".join(sorted(plan.services))] if options.lockstep else []
    seed = [] if options.seed is None else ["--seed", str(options.seed)]
    flags: dict[str, list[str]] = {"sim": ["--world", source, *clock, "--paused", *exact, *seed]}
    if plan.mission == "hospital":
        flags["localizer"] = ["--world", source, *exact]
        flags["localizer"] += ["--pose-file", str(log_dir / "localizer-pose.json")]
        flags["mapper"] = ["--world", source, *exact]
        flags["planner"] = list(exact)
    flags["controller"] = ["--mission", plan.mission, *exact]
    flags["supervisor"] = ["--mission", plan.mission, *exact]
    if plan.mission == "hospital":
        flags["supervisor"] += ["--world", source, "--cabinets", *map(str, plan.cabinets)]
        flags["supervisor"] += ["--progress", str(log_dir / "supervisor-progress.json")]
    return flags


def _start_viewer(
    stack: Stack, world: World, options: MissionOptions, say: Callable[[str], None]
) -> bool:
    """The viewer, if the run keeps snapshots, a video or serves the live page."""
    if options.snapshots is None and options.video is None and options.http is None:
        return False
    address = options.http or f"127.0.0.1:{free_port()}"
    flags = ["--world", str(world.source), "--http", address]
    flags += ["--snapshots", str(options.snapshots)] if options.snapshots is not None else []
    flags += ["--video", str(options.video)] if options.video is not None else []
    stack.start_service("viewer", *flags)
    if options.http is not None:
        say(f"pico run: the live view is at http://{address}/")
    return True


@dataclass(frozen=True)
class Outcome:
    """How a run ended, and what the services said of it once the simulator was paused."""

    success: bool
    reason: str
    finish_t: float | None  # s simulated: past the finish line, or FINISHED
    wall_s: float
    restarts: dict[str, int]
    sim_state: dict[str, Any]
    handle_ms: dict[str, Any]
    supervisor_state: dict[str, Any]


_METRICS = ("collisions", "min_clearance_m", "distance_m")


def _ask_states(session: Any, keys: Keys, rec: Recording, services: list[str]) -> tuple[
    dict[str, Any], dict[str, Any], dict[str, Any]
]:  # fmt: skip
    """The simulator's state with its metrics as at the run's last tick (not at the pause),
    each service's time per scan, and the supervisor's state."""
    sim_state = query(session, keys.state("sim"))
    handle_ms = {name: query(session, keys.state(name)).get("handle_ms") for name in services}
    end = tick_of(rec.truths[-1].stamp) if rec.truths else 0
    metrics = query(session, keys.sim_control, pack({"cmd": "metrics", "at": end}))
    if metrics.get("ok"):
        sim_state.update({k: metrics[k] for k in _METRICS})
    return sim_state, handle_ms, query(session, keys.state("supervisor"))


@dataclass
class Watch:
    """What a run's loop keeps an eye on besides the truth: the stack, its faults, a soak."""

    stack: Stack
    session: Any
    rec: Recording
    faults: list[Fault]
    soaking: Soak
    say: Callable[[str], None]

    def done(self, plan: MissionPlan, options: MissionOptions) -> Callable[[Pose], bool]:
        """Whether the mission is over at a truth: past the finish line, or FINISHED (a soak
        gives the cabinets again instead)."""
        keys = Keys()

        def done(truth: Pose) -> bool:
            if plan.mission == "escape":
                return past_finish(plan.world, (truth.x, truth.y, truth.a))
            if options.soak:
                self.soaking.step(truth.stamp, self.rec.last_state, self.session, keys, self.stack)
                return False
            return self.rec.last_state == "FINISHED"

        return done


def _observe(watch: Watch, plan: MissionPlan, options: MissionOptions, viewer: bool) -> Outcome:
    """Resume the simulator, follow the run to its end, pause, and ask the services."""
    keys, session, rec = Keys(), watch.session, watch.rec
    # a service that answers has taken this session's subscriptions (the feeds, the
    # recorder), which went out before the query on the same link: none of its messages of
    # the first tick on is missed
    for name in ["sim", *plan.services]:
        query(session, keys.state(name))
    if options.on_phase is not None:
        options.on_phase("running")
    wall_start = time.monotonic()
    query(session, keys.sim_control, pack({"cmd": "resume"}))
    still = None if options.give_up_still_s is None else StandStill(options.give_up_still_s)
    success, reason, finish_t = _follow(
        watch.done(plan, options), watch.stack, rec, options.timeout, watch.say, session,
        plan.kills, watch.faults, still,
    )  # fmt: skip
    query(session, keys.sim_control, pack({"cmd": "pause"}))
    if options.on_phase is not None:
        options.on_phase("ended")
    if success and plan.mission == "hospital":
        finish_t = first_tick_of(rec.state, "FINISHED") / RATE_HZ
    if rec.truths:  # what is still on its way up to the last tick, and no later
        _drain(rec, finish_t if success and finish_t is not None else rec.truths[-1].stamp)
    wall = time.monotonic() - wall_start
    restarts = dict(watch.stack.restarts)
    sim_state, handle_ms, supervisor_state = _ask_states(session, keys, rec, plan.services)
    if options.soak:
        names = ["sim", *plan.services]
        watch.soaking.finish(watch.stack, {n: query(session, keys.state(n)) for n in names})
    if viewer and options.snapshots is not None:
        _wait_for_snapshots(session, keys, len(rec.reached))
    if not sim_state:
        success, reason = False, "the simulator did not report its state"
    return Outcome(
        success, reason, finish_t, wall, restarts, sim_state, handle_ms, supervisor_state
    )


def _run_stack(
    stack: Stack,
    plan: MissionPlan,
    options: MissionOptions,
    rec: Recording,
    faults: list[Fault],
    soaking: Soak,
) -> Outcome:
    """Start the processes, then watch the run through a client session of its own."""
    say = sayer(options.quiet)
    pace = "lockstep" if options.lockstep else f"realtime x{options.speed}"
    shown = "" if options.profile is None else f", profile {options.profile}"
    named = f"{plan.world.name}, mission {plan.mission}"
    say(f"pico run: {named}, {pace}{shown}, router {stack.endpoint}")
    stack.start_router()
    flags = service_flags(plan, options, stack.log_dir)
    if plan.order is None:
        stack.start_services(flags)
    else:  # one by one, each up before the next starts: the order is the point
        for name in plan.order:
            stack.start_service(name, *flags[name])
    viewer = _start_viewer(stack, plan.world, options, say)
    keys = Keys()
    with contextlib.closing(stack.session(peer=True)) as session:
        stack.wait_linked(session)
        watch = Watch(stack, session, rec, faults, soaking, say)
        _listen(session, keys, rec, trace=options.trace is not None, lockstep=options.lockstep)
        live = (
            None
            if plan.live_at is None
            else _live_view(session, keys, plan.world, plan.live_at, say)
        )
        # with the viewer, the services compute their debug data anyway: keep it, so that a
        # replay draws the same views
        wanted = (*DATA_KEYS, "debug/**") if viewer else DATA_KEYS
        recorder = None
        if options.record is not None:
            recorder = Recorder(
                session, keys.namespace, options.record, world=plan.world, keys=wanted
            )
        try:
            return _observe(watch, plan, options, viewer)
        finally:
            for subscriber, _ in rec.feeds:
                subscriber.undeclare()
            if recorder is not None:
                say(f"pico run: {recorder.stop()} messages recorded in {options.record}")
            if live is not None:
                live.stop()


def _faults_report(faults: list[Fault], rec: Recording) -> list[dict[str, Any]]:
    """Each service that went down, when, and how long until under way again."""
    positions = {tick_of(t.stamp): (t.x, t.y, t.a) for t in rec.truths}
    return [
        {
            "service": f.service,
            "at_s": round(f.at_s, 3),
            "scheduled": f.scheduled,
            "recovery_s": recovery_s(f.tick, rec.state, positions, RATE_HZ),
        }
        for f in faults
    ]


def mission_report(
    plan: MissionPlan, options: MissionOptions, rec: Recording, out: Outcome, faults: list[Fault]
) -> dict[str, Any]:
    """The run's report (contract section 6, with its extensions), before the verdict."""
    sim_time = rec.truths[-1].stamp if rec.truths else 0.0
    escape = plan.mission == "escape"
    skipped = {int(c): str(r) for c, r in out.supervisor_state.get("skipped", [])}
    length = (
        escape_path_length(plan.world)
        if escape
        else hospital_path_length(plan.world, plan.cabinets)
    )  # m
    state = out.sim_state
    return {
        "world": plan.world.name,
        "mission": plan.mission,
        "success": out.success,
        "reason": out.reason,
        "sim_time_s": sim_time,
        "wall_time_s": round(out.wall_s, 3),
        "collisions": state.get("collisions"),
        "min_clearance_m": state.get("min_clearance_m"),
        "path_length_m": state.get("distance_m"),
        "lower_bound_s": round(length / BEST_SPEED, 3),
        "lower_bound_05_s": round(length / ONE_AXIS_SPEED, 3),  # extension: the older figure
        "cabinets": []
        if escape
        else judge_cabinets(plan.world, plan.cabinets, rec.truths, rec.reached, skipped),
        "localization": None if escape else localization(rec.truths, rec.pose),
        "escape": {"finish_t": out.finish_t} if escape else None,
        # extension: the profile the services ran with (a --config file alone: its name)
        "profile": profile_label(options.profile, options.config),
        "realtime_factor": round(sim_time / out.wall_s, 3) if out.wall_s > 0 else None,
        "latency_ms": {k: v for k, v in state.get("latency_ms", {}).items() if k != "count"},
        "restarts": out.restarts,
        # extension: each service that went down, when, and how long until under way again
        "faults": _faults_report(faults, rec),
        "handle_ms": out.handle_ms,  # extension: wall time per scan, per service (p50, p99, max)
        "link": {
            "dropped_scans": state.get("dropped_scans", 0),
            "odom_delay_s": state.get("odom_delay_s", 0.0),
        },
    }


def judge(result: dict[str, Any], plan: MissionPlan, soaking: Soak | None) -> None:
    """The verdict, in ``result``: a soak's own figures (``soaking``), else the strict
    verdict (``verdict_failure``) on a run that finished."""
    if soaking is not None:  # the same cabinets again and again: not the mission's verdict
        result["soak"] = soaking.summary()
        result["success"] = result["reason"] == "timeout" and soaking.laps > 0
        result["reason"] = f"soaked {result['sim_time_s']:.0f} s, {soaking.laps} rounds"
        result["cabinets"] = []
        return
    failure = verdict_failure(result, plan.world, plan.cabinets) if result["success"] else None
    if failure is not None:
        result["success"], result["reason"] = False, failure


def say_summary(result: dict[str, Any], say: Callable[[str], None]) -> None:
    """Each cabinet, each fault, and the verdict's line."""
    for c in result["cabinets"]:
        if c["reached"]:
            say(
                f"  cabinet {c['id']}: reached at t={c['t']:.1f} s, {c['pos_err_m'] * 100:.1f} cm,"
                f" {math.degrees(c['yaw_err_rad']):.1f} deg from its target"
            )
        else:
            say(f"  cabinet {c['id']}: not reached ({c.get('skipped', 'never announced')})")
    for f in result["faults"]:
        how = "killed" if f["scheduled"] else "went down"
        back = "never" if f["recovery_s"] is None else f"after {f['recovery_s']:.2f} s"
        say(f"  fault: {f['service']} {how} at t={f['at_s']:.1f} s, under way again {back}")
    success, sim_time, bound = result["success"], result["sim_time_s"], result["lower_bound_s"]
    ratio = sim_time / bound if success and bound else math.nan
    say(
        f"pico run: {'SUCCESS' if success else 'FAILED'} ({result['reason']}) in {sim_time:.2f} s"
        f" sim / {result['wall_time_s']:.1f} s wall; lower bound {bound:.2f} s (ratio"
        f" {ratio:.2f}); collisions {result['collisions']}; min clearance"
        f" {result['min_clearance_m'] or 0:.3f} m"
        + "".join(f"; {name} restarted {n}x" for name, n in result["restarts"].items())
    )


def run_mission(options: MissionOptions) -> dict[str, Any]:
    """Run one mission and return its report (also written to ``options.report`` if given):
    plan it, start the stack, follow the run, judge it and say how it went. ValueError names
    a bad option before anything starts; StackError, a stack that could not run."""
    plan = plan_mission(options)
    say = sayer(options.quiet)
    endpoint = options.endpoint or run_endpoint(options.secure, free_port())
    rec, faults = Recording(), list[Fault]()
    soaking = Soak(plan.cabinets, min(SOAK_WARM_S, options.timeout / 3), say=options.soak_progress)
    log_dir = Path(tempfile.mkdtemp(prefix="pico-run-"))
    config = stack_config(options.profile, options.config, log_dir)
    secure = run_deployment(options.secure, endpoint, log_dir)  # --secure alone: made for the run
    prefixes = options.prefixes
    peers = secure is None and not prefixes and _loopback(endpoint)
    stack = Stack(
        endpoint, log_dir=log_dir, config=config, prefixes=prefixes, secure=secure, peers=peers
    )
    with stack:
        outcome = _run_stack(stack, plan, options, rec, faults, soaking)
    result = mission_report(plan, options, rec, outcome, faults)
    judge(result, plan, soaking if options.soak else None)
    if options.report is not None:
        options.report.write_text(json.dumps(result, indent=2) + "\n")
    if options.trace is not None:
        _write_trace(options.trace, rec)
    if result["success"] and not outcome.supervisor_state.get("skipped"):
        shutil.rmtree(stack.log_dir, ignore_errors=True)
    else:  # every failed run, and one with a skip, keeps its logs
        say(f"pico run: the services' logs are in {stack.log_dir}")
    say_summary(result, say)
    if options.report is not None:
        say(f"report written to {options.report}")
    if options.trace is not None:
        say(f"trace written to {options.trace}")
    return result


def main_run(args: Any) -> int:
    """``pico run``: exit 0 on SUCCESS, 1 on a failed run, 2 on a bad option or stack."""
    if getattr(args, "robots", None) is not None:
        from pico.fleet_run import main_fleet

        return main_fleet(args)
    if getattr(args, "kill_robot", None):
        print("pico: --kill-robot is for a fleet run (--robots)", file=sys.stderr)
        return 2
    options = MissionOptions(
        world=args.world,
        mission=args.mission,
        cabinets=args.cabinets,
        lockstep=args.speed is None,
        speed=args.speed or 1.0,
        timeout=args.timeout,
        seed=args.seed,
        endpoint=args.endpoint,
        report=args.report,
        trace=args.trace,
        snapshots=args.snapshots,
        video=args.video,
        http=args.http,
        record=args.record,
        foxglove=args.foxglove,
        config=args.config,
        profile=args.profile,
        secure=args.secure,
        start_order=None if args.start_order is None else args.start_order.split(","),
        kills=args.kill or (),
    )
    return exit_code(run_mission, options)


def exit_code(run: Callable[[Any], dict[str, Any]], options: Any) -> int:
    """``run(options)``'s exit code: 0 on SUCCESS, 1 on a failed run, 2 on a bad option or a
    stack that could not run (said in one line)."""
    try:
        result = run(options)
    except (ValueError, StackError) as exc:
        print(f"pico: {exc}", file=sys.stderr)
        return 2
    return 0 if result["success"] else 1
