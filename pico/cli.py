"""``pico``: the project's command line (see ``pico --help``)."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from common.config import did_you_mean
from common.world import WorldError, world_from_dict
from pico import config_file, operator, profiles, recording, secure
from pico.argtypes import number_up_to
from pico.operator import IdentityError, NoRouter
from worlds import DEFAULT_WORLD, load_world, shipped
from worlds.escape import random_escape_room


def _demo(args: argparse.Namespace) -> int:
    from pico.demo import run_demo

    load_world(args.world)  # refuse a bad world before starting anything
    return run_demo(args.world, args.speed, args.side, args.laps, args.endpoint, args.timeout)


def _run(args: argparse.Namespace) -> int:
    from pico.run import main_run

    return main_run(args)


def count(text: str) -> int:
    """An argparse type: a whole number, 0 or more."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


hours = number_up_to(1000)  # an argparse type: simulated hours


def tcp_port(text: str) -> int:
    """An argparse type: a TCP port, 0 (a free one) to 65535."""
    value = count(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"a port is 0 to 65535, got {value}")
    return value


def positive(text: str) -> int:
    """An argparse type: a whole number, 1 or more."""
    value = count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be 1 or more, got {value}")
    return value


def _bench_sim(args: argparse.Namespace) -> int:
    from pico.bench import run_sim_bench

    return run_sim_bench(args.world, args.repeats, args.report)


def _bench_escape(args: argparse.Namespace) -> int:
    from pico.bench import run_escape_bench

    report = args.report or Path("bench-escape.json")
    return run_escape_bench(args.rooms, args.seed, report, profile=args.profile)


def _bench_hospital(args: argparse.Namespace) -> int:
    from pico.hospital_bench import run_hospital_bench

    report = args.report or Path("bench-hospital.json")
    return run_hospital_bench(args.scenarios, args.seed, report, profile=args.profile)


def _bench_fleet(args: argparse.Namespace) -> int:
    from pico.fleet_bench import run_fleet_bench

    report = args.report or Path("bench-fleet.json")
    return run_fleet_bench(
        args.hospitals, args.robots, args.seed, args.cabinets, report, kills=args.kills
    )


def _bench_ablation(args: argparse.Namespace) -> int:
    from pico.ablation import (
        ABLATION_HOSPITAL_TIMEOUT_S,
        ABLATION_STILL_S,
        IMPROVEMENTS,
        run_ablation,
    )
    from pico.bench import run_escape_bench
    from pico.hospital_bench import run_hospital_bench

    known = [i.name for i in IMPROVEMENTS]
    only = tuple(args.only.split(",")) if args.only else ()
    for name in only:
        if name not in known:
            hint = did_you_mean(name, known)
            print(f"pico: --only: no improvement '{name}'{hint}; they: {', '.join(known)}",
                  file=sys.stderr)  # fmt: skip
            return 2

    def suite(mission: str, config: Path, report: Path) -> dict[str, Any]:
        if mission == "escape":
            run_escape_bench(
                args.rooms, args.seed, report, config=config, quiet=True,
                give_up_still_s=ABLATION_STILL_S["escape"],
            )  # fmt: skip
        else:
            run_hospital_bench(
                args.scenarios, args.seed, report, ABLATION_HOSPITAL_TIMEOUT_S, config=config,
                quiet=True, give_up_still_s=ABLATION_STILL_S["hospital"],
            )  # fmt: skip
        summary: dict[str, Any] = json.loads(report.read_text())["summary"]
        return summary

    missions = tuple(args.missions.split(","))
    sides = ("seed", "default") if args.side == "both" else (args.side,)
    report = args.report or Path("bench-ablation.json")
    run_ablation(suite, only, missions, report, sides, bases=not args.no_base)
    return 0


def _bench_chaos(args: argparse.Namespace) -> int:
    from pico.chaos_bench import run_chaos_bench

    return run_chaos_bench(
        args.runs,
        args.kills,
        args.seed,
        args.report or Path("bench-chaos.json"),
        args.overload,
        profile=args.profile,
    )


def _bench_soak(args: argparse.Namespace) -> int:
    from pico.soak_bench import run_soak_bench

    return run_soak_bench(args.hours, args.report or Path("bench-soak.json"), args.profile)


def _bench_planner(args: argparse.Namespace) -> int:
    from pico.nav_bench import run_planner_bench

    return run_planner_bench(args.world, args.repeats, args.report, args.profile)


def _bench_mapper(args: argparse.Namespace) -> int:
    from pico.nav_bench import run_mapper_bench

    return run_mapper_bench(args.world, args.report)


def _bench_stack(args: argparse.Namespace) -> int:
    from pico.stack_bench import run_stack_bench

    report = args.report or Path("bench-stack.json")
    return run_stack_bench(
        args.world, args.cabinets, args.seed, args.rounds, report, args.profile, args.py_spy
    )


def _bench_latency(args: argparse.Namespace) -> int:
    from pico.latency_bench import run_latency_bench

    return run_latency_bench(args.world, args.cabinets, args.runs, args.report, args.profile)


def _bench_localizer(args: argparse.Namespace) -> int:
    from pico.localizer_bench import run_localizer_bench
    from pico.relocalization_bench import run_relocalization_bench

    code = 0
    if args.runs and args.starts:
        code = run_localizer_bench(args.world, args.runs, args.starts, args.report)
    if args.hospitals:
        report = args.report and args.report.with_name(f"{args.report.stem}-hospitals.json")
        code |= run_relocalization_bench(args.hospitals, args.kidnaps, args.seed, report)
    return code


def _bench_mutation(args: argparse.Namespace) -> int:
    from pico.mutation_bench import run_mutation_bench

    report = args.report or Path("bench-mutation.json")
    return run_mutation_bench(args.modules, args.tests, report, args.jobs, args.keep)


def _suite(
    suites: Any, name: str, text: str, func: Any, report: str = ""
) -> argparse.ArgumentParser:
    """A ``pico bench`` suite with its ``--report`` flag (``report``: the default said)."""
    parser: argparse.ArgumentParser = suites.add_parser(name, help=text, description=text)
    parser.add_argument("--report", type=Path, help=f"write the figures as JSON{report}")
    parser.set_defaults(func=func)
    return parser


def _world_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default=DEFAULT_WORLD, help="the world (default: hospital)")


def _repeats_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--repeats", type=positive, default=7, help="runs per figure; medians are quoted"
    )


def _worlds_flags(parser: argparse.ArgumentParser, rooms: bool, scenarios: bool) -> None:
    if rooms:
        parser.add_argument(
            "--rooms", type=positive, default=50, help="generated escape rooms (default 50)"
        )
    if scenarios:
        parser.add_argument(
            "--scenarios", type=positive, default=20, help="generated hospitals (default 20)"
        )


def _seed_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the first generated world (default 0)"
    )


def _add_bench_missions(suites: Any) -> None:
    """The mission suites: escape, hospital and the ablation between the seed and today."""
    escape = _suite(
        suites, "escape", "the seed's rooms and generated ones, real processes in lockstep",
        _bench_escape, " (default: bench-escape.json)",
    )  # fmt: skip
    _worlds_flags(escape, rooms=True, scenarios=False)
    _seed_flag(escape)
    profiles.add_argument(escape)
    hospital = _suite(
        suites, "hospital",
        "the shipped hospital and generated variants, real processes in lockstep",
        _bench_hospital, " (default: bench-hospital.json)",
    )  # fmt: skip
    _worlds_flags(hospital, rooms=False, scenarios=True)
    _seed_flag(hospital)
    profiles.add_argument(hospital)
    ablation = _suite(
        suites, "ablation", "the seed profile with each improvement on, the default with each off",
        _bench_ablation, " (default: bench-ablation.json)",
    )  # fmt: skip
    _worlds_flags(ablation, rooms=True, scenarios=True)
    ablation.add_argument(
        "--side", choices=["seed", "default", "both"], default="both",
        help="the seed's rows (the seed + each improvement), the default's (the default - each)"
        " or both (the default); split a long run in two",
    )  # fmt: skip
    ablation.add_argument(
        "--only", metavar="NAMES", help="these improvements only, comma-separated (default all)"
    )
    ablation.add_argument(
        "--no-base", action="store_true",
        help="leave out the seed's and the default's own rows (when they ran already)",
    )  # fmt: skip
    ablation.add_argument(
        "--missions", choices=["escape", "hospital", "escape,hospital"], metavar="M",
        default="escape,hospital", help="escape, hospital or escape,hospital (the default)",
    )  # fmt: skip
    _seed_flag(ablation)


def _add_bench_fleet(suites: Any) -> None:
    """The fleet suite: 1 to 4 robots on generated hospitals."""
    fleet = _suite(
        suites, "fleet", "1, 2, 3 and 4 robots on generated hospitals, real processes in lockstep",
        _bench_fleet, " (default: bench-fleet.json)",
    )  # fmt: skip
    fleet.add_argument(
        "--hospitals", type=positive, default=10, help="generated hospitals (default 10)"
    )
    fleet.add_argument(
        "--robots", type=positive, nargs="+", default=[1, 2, 3, 4],
        help="fleet sizes (default 1 2 3 4; 1 is the reference of the others)",
    )  # fmt: skip
    fleet.add_argument(
        "--cabinets", type=positive, default=9, help="cabinets per hospital (default 9)"
    )
    fleet.add_argument(
        "--kills", action="store_true",
        help="each hospital's largest fleet once more, one robot's stack killed at a seeded moment",
    )  # fmt: skip
    _seed_flag(fleet)


def _add_bench_faults(suites: Any) -> None:
    """The suites of faults and long runs: chaos and soak."""
    chaos = _suite(
        suites, "chaos", "hospitals run calm and with kill -9 of each service at random moments",
        _bench_chaos, " (default: bench-chaos.json)",
    )  # fmt: skip
    chaos.add_argument("--runs", type=positive, default=20, help="generated hospitals (default 20)")
    chaos.add_argument(
        "--kills", type=positive, default=5, help="kill -9s per run (default 5: each service once)"
    )
    chaos.add_argument(
        "--overload", type=int, default=3, metavar="N",
        help="the first N hospitals also at --speed 1 with every core kept busy (default 3)",
    )  # fmt: skip
    _seed_flag(chaos)
    profiles.add_argument(chaos)
    soak = _suite(
        suites, "soak",
        "one mission given its cabinets again and again: memory, timeouts, restarts",
        _bench_soak, " (default: bench-soak.json)",
    )  # fmt: skip
    soak.add_argument("--hours", type=hours, default=2.0, help="simulated hours (default 2)")
    profiles.add_argument(soak)


def _add_bench_localizer(suites: Any) -> None:
    localizer = _suite(
        suites, "localizer", "scripted drives, random starts, hospitals that differ from their map",
        _bench_localizer,
    )  # fmt: skip
    _world_flag(localizer)
    localizer.add_argument(
        "--runs", type=count, default=3, help="scripted drives (default 3; 0 leaves them out)"
    )
    localizer.add_argument(
        "--starts", type=count, default=20, help="random start poses (default 20)"
    )
    localizer.add_argument(
        "--hospitals",
        type=count,
        default=20,
        help="generated hospitals that differ from their map (closed doors, clutter, people),"
        " each with a start and kidnappings (default 20; 0 to leave out)",
    )
    localizer.add_argument(
        "--kidnaps", type=count, default=1, help="kidnappings per hospital (default 1)"
    )
    _seed_flag(localizer)


def _add_bench_services(suites: Any) -> None:
    """The suites of one service each: mapper, planner, latency (the localizer's apart)."""
    mapper = _suite(
        suites, "mapper", "the mapper's update time and what it folds in", _bench_mapper
    )
    _world_flag(mapper)
    planner = _suite(
        suites, "planner", "the planner's plan times, engine by engine", _bench_planner
    )
    _world_flag(planner)
    _repeats_flag(planner)
    profiles.add_argument(planner)
    latency = _suite(
        suites, "latency", "per-service time per scan at real time (the lockstep defaults)",
        _bench_latency,
    )  # fmt: skip
    _world_flag(latency)
    latency.add_argument(
        "--cabinets", type=int, nargs="+", default=[0, 3], help="cabinets (default 0 3)"
    )
    latency.add_argument("--runs", type=positive, default=3, help="missions (default 3)")
    profiles.add_argument(latency)


def _add_bench_stack(suites: Any) -> None:
    """``pico bench stack``: the whole stack against the bare chain, in the same run."""
    stack = _suite(
        suites, "stack",
        "the whole stack against the bare chain: speed, latency, CPU per service, start-up",
        _bench_stack, " (default: bench-stack.json)",
    )  # fmt: skip
    _world_flag(stack)
    stack.add_argument(
        "--cabinets", type=int, nargs="+", default=[0, 3], help="cabinets (default 0 3)"
    )
    stack.add_argument(
        "--seed", type=int, default=3, help="the run's seed (default 3, as in the README)"
    )
    stack.add_argument(
        "--rounds", type=positive, default=3,
        help="bare chain and lockstep stack, alternated this many times (default 3)",
    )  # fmt: skip
    stack.add_argument(
        "--py-spy", type=Path, metavar="DIR",
        help="then profile one lockstep run and one at --speed 1 with py-spy (speedscope files"
        " per service in DIR; not in the figures)",
    )  # fmt: skip
    profiles.add_argument(stack)


def _add_bench_mutation(suites: Any) -> None:
    """``pico bench mutation``: mutmut on one module at a time (hours for all: not for CI)."""
    mutation = _suite(
        suites, "mutation", "mutmut, one module at a time with the tests that mirror it",
        _bench_mutation, " (default: bench-mutation.json)",
    )  # fmt: skip
    mutation.description = (
        "Mutation testing (mutmut) of one module at a time with only the tests that mirror it"
        " (common/geometry.py: tests/common/test_geometry.py; services/planner/costmap.py:"
        " tests/planner/ but its shell's test), in a copy of the tree in a temp folder: per"
        " module the mutants, killed, survived, no tests, timeout and the score, then each"
        " surviving mutant's line and diff. Slow, not for CI: run it on a module when it changes."
    )
    mutation.add_argument(
        "--modules", nargs="+", metavar="PATH",
        help="the modules to mutate, e.g. common/geometry.py (default: every pure algorithm"
        " module: common's features, geometry, raycast, world, messages, each service's but"
        " its shell, pico/evaluation.py; hours)",
    )  # fmt: skip
    mutation.add_argument(
        "--tests", nargs="+", metavar="PATH",
        help="run these tests (files, folders or FILE::NAME) instead of the mirrored ones,"
        " for every module given",
    )  # fmt: skip
    mutation.add_argument(
        "--jobs", type=positive, default=1, help="mutants tested at once (default 1)"
    )
    mutation.add_argument(
        "--keep", action="store_true",
        help="keep each module's work folder (a temp one) for mutmut browse / mutmut show",
    )  # fmt: skip


def _add_bench(sub: Any) -> None:
    """``pico bench <suite>``: one subcommand per suite, each with only its own flags."""
    bench = sub.add_parser(
        "bench",
        help="benchmarks: sim, localizer, mapper, planner (micro-benchmarks), stack (the stack "
        "against its bare chain), escape, hospital "
        "(the missions), latency (per-service time per scan at real time), mutation (mutmut,"
        " module by module)",
    )
    suites = bench.add_subparsers(dest="suite", required=True, metavar="SUITE")
    sim = _suite(
        suites, "sim", "ray casting and tick rate, and the bare chain over Zenoh", _bench_sim
    )
    _world_flag(sim)
    _repeats_flag(sim)
    _add_bench_stack(suites)
    _add_bench_missions(suites)
    _add_bench_faults(suites)
    _add_bench_fleet(suites)
    _add_bench_localizer(suites)
    _add_bench_services(suites)
    _add_bench_mutation(suites)


def _world_check(args: argparse.Namespace) -> int:
    for name in args.worlds:
        world = load_world(name)
        print(
            f"{world.source}: ok ({len(world.walls)} walls, {len(world.cabinets)} cabinets, "
            f"{len(world.doors)} doors, {len(world.sim.movers)} movers)"
        )
    return 0


def _world_generate(args: argparse.Namespace) -> int:
    data = random_escape_room(args.seed, pockets=not args.no_pockets)
    world_from_dict(data, f"generated room (seed {args.seed})")
    return _write_world(data, args.out)


def _world_fleet(args: argparse.Namespace) -> int:
    from worlds.fleet import fleet_hospital

    try:
        data = fleet_hospital(args.seed, robots=args.robots, cabinets=args.cabinets)
    except ValueError as exc:
        print(f"pico: {exc}", file=sys.stderr)
        return 2
    world_from_dict(data, f"generated fleet hospital (seed {args.seed})")
    return _write_world(data, args.out)


def _write_world(data: dict[str, Any], out: Path | None) -> int:
    text = json.dumps(data, indent=1) + "\n"
    if out is None:
        sys.stdout.write(text)
    else:
        out.write_text(text)
        print(f"wrote {out}", file=sys.stderr)
    return 0


def _version() -> str:
    try:
        return importlib.metadata.version("pico-stack")
    except importlib.metadata.PackageNotFoundError:  # run from a tree that is not installed
        return "(not installed)"


def _add_demo(sub: Any) -> None:
    """``pico demo``: the router and the simulator, a square driven."""
    demo = sub.add_parser(
        "demo", help="router + simulator, drive a square, print scan rate and drift"
    )
    demo.add_argument("--world", default=DEFAULT_WORLD, help="world file or shipped name")
    demo.add_argument(
        "--speed", type=float, default=1.0, help="realtime speed factor (default 1.0)"
    )
    demo.add_argument("--side", type=float, default=0.7, help="side of the square in metres")
    demo.add_argument("--laps", type=int, default=2, help="number of squares (default 2)")
    demo.add_argument(
        "--endpoint",
        default=os.environ.get("PICO_ENDPOINT"),
        help="where the router listens (default: $PICO_ENDPOINT, else a free loopback port)",
    )
    demo.add_argument("--timeout", type=float, default=120.0, help="give up after S sim seconds")
    demo.set_defaults(func=_demo)


def _add_run_mission(run: argparse.ArgumentParser) -> None:
    """``pico run``'s world, mission, pace and identity flags."""
    run.add_argument("world", nargs="?", default=DEFAULT_WORLD, help="world file or shipped name")
    run.add_argument(
        "--mission",
        choices=["escape", "hospital"],
        help="default: escape if the world has a finish line",
    )
    run.add_argument(
        "--cabinets", type=int, nargs="+", help="hospital: cabinet ids in order (default 0 3 1)"
    )
    pace = run.add_mutually_exclusive_group()
    pace.add_argument(
        "--lockstep", action="store_true", help="sim waits for every answer (default)"
    )
    pace.add_argument(
        "--speed", type=float, help="realtime at this speed factor instead of lockstep"
    )
    run.add_argument(
        "--robots",
        type=int,
        help="a fleet: the world's first N robots (its sim.robots), the cabinets (default: all"
        " of the world's) shared out among them (see pico world fleet)",
    )
    run.add_argument(
        "--kill-robot",
        metavar="ROBOT@T",
        help="a fleet: kill -9 every service of ROBOT at T simulated seconds (not started"
        " again: the fleet manager gives its cabinets to the others)",
    )
    run.add_argument("--timeout", type=float, default=300.0, help="give up after S sim seconds")
    run.add_argument("--report", type=Path, help="write the run report (JSON) here")
    run.add_argument("--trace", type=Path, help="write one CSV row per tick here")
    run.add_argument("--seed", type=int, help="simulator noise seed")
    run.add_argument(
        "--endpoint",
        default=os.environ.get("PICO_ENDPOINT"),
        help="where the run's router listens (default: $PICO_ENDPOINT, else a free port)",
    )


def _add_run_outputs(run: argparse.ArgumentParser) -> None:
    """``pico run``'s outputs, config, security, start order and faults."""
    run.add_argument(
        "--snapshots", type=Path, help="both views at each cabinet as PNGs, in this folder"
    )
    run.add_argument("--video", type=Path, help="record the world-map view to this MP4 file")
    run.add_argument(
        "--http", metavar="HOST:PORT", help="serve the viewer's live page here during the run"
    )
    run.add_argument(
        "--record", type=Path, help="record the run's messages to this MCAP file (for Foxglove)"
    )
    run.add_argument(
        "--foxglove", metavar="[HOST:]PORT", help="serve the run to Foxglove (ws://HOST:PORT)"
    )
    run.add_argument(
        "--config", type=Path, help="the stack's config file (a section per service), for all"
    )
    profiles.add_argument(run)
    run.add_argument(
        "--secure",
        type=Path,
        nargs="?",
        const=secure.THROWAWAY,
        metavar="DIR",
        help="run under the secure deployment DIR (pico secure init): TLS, a certificate and "
        "password per service, access control; without DIR, a throwaway one made for the run",
    )
    run.add_argument(
        "--start-order",
        metavar="NAMES",
        help="start the simulator and the mission's services in this order, comma-separated "
        "(default sim,localizer,mapper,planner,controller,supervisor); a lockstep run is the same "
        "in any order",
    )
    run.add_argument(
        "--kill",
        action="append",
        metavar="SERVICE@SECONDS",
        help="kill -9 a service of the run, or the router, when the simulated clock reaches"
        " SECONDS, when the supervisor is first in STATE (SERVICE@POSITIONING), or right after"
        " the first announcement (SERVICE@reached); repeatable; it is started again, and the"
        " report lists it under 'faults'",
    )


def _add_world(sub: Any) -> None:
    """``pico world check|generate``."""
    world = sub.add_parser("world", help="check or generate world files")
    world_sub = world.add_subparsers(dest="world_command", required=True, metavar="ACTION")
    check = world_sub.add_parser(
        "check", help="validate world files (shipped: " + ", ".join(shipped()) + ")"
    )
    check.add_argument("worlds", nargs="+", help="world files or shipped names")
    check.set_defaults(func=_world_check)
    generate = world_sub.add_parser(
        "generate", help="a random escape room, seeded, with 0 to 2 dead-end pockets"
    )
    generate.add_argument("--seed", type=int, default=0)
    generate.add_argument("--out", type=Path, help="file to write (default: standard output)")
    generate.add_argument(
        "--no-pockets",
        action="store_true",
        help="leave out the room's dead-end pockets (the same room, without its traps)",
    )
    generate.set_defaults(func=_world_generate)
    fleet = world_sub.add_parser(
        "fleet", help="a random hospital for a fleet: two rows of rooms, a cabinet each, N robots"
    )
    fleet.add_argument("--seed", type=int, default=0)
    fleet.add_argument("--robots", type=positive, default=3, help="robots, each its start area")
    fleet.add_argument("--cabinets", type=positive, default=9, help="rooms, one cabinet each")
    fleet.add_argument("--out", type=Path, help="file to write (default: standard output)")
    fleet.set_defaults(func=_world_fleet)


def _add_introspection(sub: Any) -> None:
    """``pico state``, ``echo``, ``list``, ``hz`` and ``tasks``: a running stack."""
    state = sub.add_parser("state", help="a table of every service's state and liveliness")
    state.add_argument("service", nargs="?", help="one service's whole state instead")
    operator.add_connection_arguments(state)
    state.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for answers")
    state.set_defaults(func=operator.state)

    echo = sub.add_parser("echo", help="print the decoded messages on a key, arrays summarised")
    echo.add_argument("key", help="under the namespace: pose, scan, debug/controller/fields, ...")
    echo.add_argument("--count", type=int, default=0, help="stop after N messages (0: Ctrl-C)")
    echo.add_argument("--once", action="store_true", help="print one message and stop")
    echo.add_argument(
        "--field", help="print only this field, a dotted path: x, clock.tocks, points.0"
    )
    echo.add_argument("--timeout", type=float, default=10.0, help="give up after S s of silence")
    operator.add_connection_arguments(echo)
    echo.set_defaults(func=operator.echo)

    listing = sub.add_parser("list", help="the keys heard under the namespace: type and rate")
    listing.add_argument("--duration", type=float, default=2.0, help="listen for S s")
    operator.add_connection_arguments(listing)
    listing.set_defaults(func=operator.list_keys)

    rate = sub.add_parser("hz", help="the rate of a key: mean, min, max and std of the period")
    rate.add_argument("key", help="under the namespace: scan, pose, grid, ...")
    rate.add_argument(
        "--window", type=int, default=0, help="the running figure over the last N (0: all)"
    )
    rate.add_argument("--duration", type=float, default=0.0, help="stop after S s (0: Ctrl-C)")
    rate.add_argument("--count", type=int, default=0, help="stop after N messages (0: no limit)")
    rate.add_argument("--timeout", type=float, default=10.0, help="give up after S s of silence")
    operator.add_connection_arguments(rate)
    rate.set_defaults(func=operator.hz)

    tasks = sub.add_parser("tasks", help="replace the running mission's cabinet queue")
    tasks.add_argument("cabinets", type=int, nargs="+", help="cabinet ids in order")
    tasks.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the queue")
    operator.add_connection_arguments(tasks)
    tasks.set_defaults(func=operator.tasks)


def _add_recording(sub: Any) -> None:
    """``pico record``, ``info``, ``foxglove`` and ``replay``."""
    record = sub.add_parser(
        "record", help="PICO's messages to an MCAP file, with Foxglove's channels beside them"
    )
    record.add_argument("file", type=Path, help="the .mcap file to write")
    record.add_argument(
        "keys",
        nargs="*",
        help="key expressions under the namespace (default: the contract's data keys, no "
        "debug data: add 'debug/**' for it)",
    )
    record.add_argument(
        "--exclude", action="append", default=[], metavar="PATTERN",
        help="leave out the keys this key expression matches (repeatable), e.g. 'truth'",
    )  # fmt: skip
    record.add_argument("--duration", type=float, default=0.0, help="stop after S s (0: Ctrl-C)")
    record.add_argument("--count", type=int, default=0, help="stop after N messages (0: no limit)")
    record.add_argument(
        "--world", help="the map to draw in /world (default: the running simulator's)"
    )
    operator.add_connection_arguments(record)
    record.set_defaults(func=recording.record)

    info = sub.add_parser("info", help="a recording's channels, message counts and duration")
    info.add_argument("file", type=Path, help="the .mcap file to read")
    info.add_argument(
        "--picture", type=Path, help="draw the scene from the Foxglove channels into this PNG"
    )
    info.add_argument("--at", type=float, help="the simulated time to draw (default: the end)")
    info.set_defaults(func=recording.info)

    live = sub.add_parser(
        "foxglove", help="serve the running stack to Foxglove over its WebSocket protocol"
    )
    live.add_argument("--host", default="127.0.0.1", help="the address to listen on")
    live.add_argument("--port", type=tcp_port, default=8765, help="the port (0: a free one)")
    live.add_argument(
        "--world", help="the map to draw in /world (default: the running simulator's)"
    )
    operator.add_connection_arguments(live)
    live.set_defaults(func=recording.serve)

    replay = sub.add_parser("replay", help="publish a recording again, with its timing")
    replay.add_argument("file", type=Path, help="the .mcap file to read")
    replay.add_argument("--speed", type=float, default=1.0, help="faster (2) or slower (0.5)")
    operator.add_connection_arguments(replay)
    replay.set_defaults(func=recording.replay)


def _add_config(sub: Any) -> None:
    """``pico config dump|schema``."""
    config = sub.add_parser("config", help="the stack's config file: every default, its schema")
    config_sub = config.add_subparsers(dest="config_command", required=True, metavar="ACTION")
    dump = config_sub.add_parser(
        "dump", help="every default from the models, as a config file the stack accepts"
    )
    dump.add_argument("service", nargs="?", help="one section only: lockstep, sim, planner, ...")
    dump.add_argument("--yaml", action="store_true", help="YAML instead of JSON")
    dump.set_defaults(func=config_file.dump)
    config_schema = config_sub.add_parser(
        "schema", help="a JSON Schema of the config file, for editors"
    )
    config_schema.set_defaults(func=config_file.print_schema)


def _add_up(sub: Any) -> None:
    """``pico up``: the whole stack in the foreground."""
    up = sub.add_parser("up", help="the router and every service in the foreground; Ctrl-C stops")
    up.add_argument("--world", default=DEFAULT_WORLD, help="world file or shipped name")
    up.add_argument("--http", default="127.0.0.1:8080", help="where the viewer serves")
    up.add_argument("--logs", type=Path, help="folder for the services' logs (default: a temp one)")
    profiles.add_argument(up)
    operator.add_connection_arguments(up, identity=False)
    up.set_defaults(func=operator.up)


def build_parser() -> argparse.ArgumentParser:
    """Every ``pico`` command, in the order ``pico --help`` lists them."""
    parser = argparse.ArgumentParser(prog="pico", description="PICO navigation stack over Zenoh.")
    parser.add_argument("--version", action="version", version=f"pico {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_demo(sub)
    run = sub.add_parser("run", help="run one mission end to end, every service its own process")
    _add_run_mission(run)
    _add_run_outputs(run)
    run.set_defaults(func=_run)
    _add_bench(sub)
    _add_world(sub)
    _add_introspection(sub)
    _add_recording(sub)
    _add_config(sub)
    secure.add_arguments(sub)
    _add_up(sub)
    return parser


def _exit_on(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)  # unwinds like Ctrl-C does: every started process is stopped


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(signum, _exit_on)
    speed = getattr(args, "speed", 1.0)
    if speed is not None and speed <= 0:
        print("pico: --speed must be positive", file=sys.stderr)
        return 2
    try:
        code: int = args.func(args)
    except (WorldError, IdentityError, profiles.ProfileError) as exc:
        print(f"pico: {exc}", file=sys.stderr)
        return 2
    except NoRouter as exc:
        print(f"pico: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("pico: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
