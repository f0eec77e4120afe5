"""Operator commands: ``pico state``, ``pico echo``, ``pico tasks``, ``pico up``.

Each connects like a service does (client of the router at ``--endpoint``, keys under
``--namespace``) and prints one clear line when nothing answers.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import queue
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import zenoh

from common.deployment import load_identity
from common.keys import Keys
from common.messages import MessageError, unpack_map
from common.roster import SERVICES
from common.session import SessionOptions, open_session
from pico import introspect
from pico.profiles import ProfileError, profile_path
from pico.stack import Stack, StackError, alive_services

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def default_endpoint() -> str:
    """``$PICO_ENDPOINT``, else the router of ``pico up`` and the procfile."""
    return os.environ.get("PICO_ENDPOINT") or DEFAULT_ENDPOINT


def add_connection_arguments(parser: argparse.ArgumentParser, identity: bool = True) -> None:
    parser.add_argument(
        "--endpoint",
        default=default_endpoint(),
        help="the router to join (default: $PICO_ENDPOINT, else %(default)s)",
    )
    parser.add_argument("--namespace", default="pico", help="the robot's key prefix")
    if identity:
        parser.add_argument(
            "--identity",
            type=Path,
            metavar="FILE",
            default=os.environ.get("PICO_IDENTITY"),
            help="who to join as, on a secure router: an identity's config file, such as "
            "DIR/pico/operator.json of pico secure init (default: $PICO_IDENTITY, else none)",
        )


class NoRouter(RuntimeError):
    """Nothing answers at the endpoint; ``str()`` is the line to print."""


class IdentityError(ValueError):
    """The ``--identity`` file cannot be used; ``str()`` is the line to print."""


@contextlib.contextmanager
def connected(args: argparse.Namespace) -> Iterator[zenoh.Session]:
    """A client session on the router at ``--endpoint`` (as ``--identity``); NoRouter if none
    answers or it refuses the identity."""
    identity: Path | None = getattr(args, "identity", None)
    try:
        keys = {} if identity is None else load_identity(Path(identity))
    except ValueError as exc:
        raise IdentityError(f"--identity: {exc}") from None
    options = SessionOptions(namespace=args.namespace, connect=(args.endpoint,), zenoh_config=keys)
    try:
        session = open_session(options, wait=False)
    except zenoh.ZError:
        who = "" if identity is None else f" to {identity}"
        raise NoRouter(f"no Zenoh router answers{who} at {args.endpoint}") from None
    try:
        yield session
    finally:
        session.close()


def summarise(value: Any) -> Any:
    """A decoded message for printing: wire arrays as dtype, shape and range."""
    if isinstance(value, dict):
        if set(value) == {"dtype", "shape", "data"} and isinstance(value["data"], bytes):
            array = np.frombuffer(value["data"], dtype=value["dtype"]).reshape(value["shape"])
            if array.size == 0:
                return f"<{array.dtype}{list(array.shape)} empty>"
            return (
                f"<{array.dtype}{list(array.shape)} {float(array.min()):.4g}"
                f"..{float(array.max()):.4g}>"
            )
        return {k: summarise(v) for k, v in value.items()}
    if isinstance(value, list):
        return [summarise(v) for v in value]
    return value


def state(args: argparse.Namespace) -> int:
    """A table of every service's state and liveliness (or one service's whole state)."""
    keys = Keys(args.namespace)
    key = keys.all_states if args.service is None else keys.state(args.service)
    with connected(args) as session:
        replies = list(session.get(key, timeout=args.timeout))
        alive = alive_services(session, keys)
    states: dict[str, dict[str, Any]] = {}
    for reply in replies:
        if reply.ok is None:
            continue
        try:
            data = unpack_map(reply.ok.payload.to_bytes())
        except MessageError as exc:
            data = {"error": str(exc)}
        states[str(data.get("service", reply.ok.key_expr))] = data
    if not states:
        print(f"no service answered on {args.endpoint} under '{args.namespace}'", file=sys.stderr)
        return 1
    if args.service is not None:
        print(json.dumps(summarise(states[args.service]), indent=2, default=str))
        return 0
    rows = [
        introspect.state_row(name, name in alive, states.get(name, {}))
        for name in sorted(set(states) | alive)
    ]
    for line in introspect.table([*introspect.STATE_COLUMNS, "more"], rows):
        print(line)
    return 0


def _shown(payload: bytes) -> Any:
    """A payload decoded for printing (a map, else any msgpack value, else its size)."""
    try:
        return unpack_map(payload)
    except MessageError:
        try:
            return msgpack.unpackb(payload)
        except (ValueError, msgpack.UnpackException):
            return f"<{len(payload)} bytes, not msgpack>"


def echo(args: argparse.Namespace) -> int:
    """Print the messages on ``<ns>/KEY`` as they come, ``--count`` of them (0: until Ctrl-C),
    or only ``--field`` of each."""
    key = f"{args.namespace}/{args.key.strip('/')}"
    count = 1 if args.once else args.count
    samples: queue.Queue[tuple[str, bytes]] = queue.Queue()
    with connected(args) as session:
        subscriber = session.declare_subscriber(
            key, lambda s: samples.put((str(s.key_expr), s.payload.to_bytes()))
        )
        seen = 0
        try:
            while count == 0 or seen < count:
                try:
                    where, payload = samples.get(timeout=args.timeout)
                except queue.Empty:
                    print(f"pico: nothing on {key} for {args.timeout} s", file=sys.stderr)
                    return 1
                shown = _shown(payload)
                if args.field:
                    try:
                        shown = introspect.field(shown, args.field)
                    except introspect.FieldError as exc:
                        print(f"pico: {where}: {exc}", file=sys.stderr)
                        return 1
                text = json.dumps(summarise(shown), default=str)
                print(text if args.field else f"{where}: {text}", flush=True)
                seen += 1
        finally:
            subscriber.undeclare()
    return 0


def list_keys(args: argparse.Namespace) -> int:
    """``pico list``: every key heard under the namespace in ``--duration`` s, with its message
    type (from the Zenoh encoding) and rate."""
    heard: dict[str, list[float]] = {}
    types: dict[str, str] = {}

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        heard.setdefault(key, []).append(time.monotonic())
        types[key] = introspect.type_of(str(sample.encoding))

    with connected(args) as session:
        subscriber = session.declare_subscriber(f"{args.namespace}/**", on_sample)
        time.sleep(args.duration)
        subscriber.undeclare()
    if not heard:
        print(f"pico: nothing heard under '{args.namespace}' in {args.duration} s", file=sys.stderr)
        return 1
    width = max(len(key) for key in heard)
    print(f"{'key':<{width}}  {'type':<20} {'count':>6} {'rate Hz':>8}")
    for key in sorted(heard):
        stats = introspect.periods(heard[key])
        rate = f"{stats.rate_hz:.1f}" if stats is not None else "-"
        print(f"{key:<{width}}  {types[key]:<20} {len(heard[key]):>6} {rate:>8}")
    return 0


def _periods_line(label: str, stats: introspect.Periods | None) -> str:
    if stats is None:
        return f"{label}: fewer than two messages"
    return (
        f"{label}: {stats.rate_hz:.2f} Hz, period mean {stats.mean * 1e3:.1f} ms, min"
        f" {stats.min * 1e3:.1f}, max {stats.max * 1e3:.1f}, std {stats.std * 1e3:.1f}"
        f" ({stats.count} periods)"
    )


def hz(args: argparse.Namespace) -> int:
    """``pico hz KEY``: the period of ``<ns>/KEY`` in wall time, and in simulated time from the
    messages' stamps, a line per second over the last ``--window`` messages, a summary at the
    end (after ``--duration`` s, ``--count`` messages or Ctrl-C)."""
    key = f"{args.namespace}/{args.key.strip('/')}"
    arrivals: queue.Queue[tuple[float, bytes]] = queue.Queue()
    wall: list[float] = []
    stamps: list[float] = []
    with connected(args) as session:
        subscriber = session.declare_subscriber(
            key, lambda s: arrivals.put((time.monotonic(), s.payload.to_bytes()))
        )
        end = time.monotonic() + args.duration if args.duration else float("inf")
        shown_at = time.monotonic()
        try:
            while time.monotonic() < end and (args.count == 0 or len(wall) < args.count):
                try:
                    wait = min(args.timeout, max(0.0, end - time.monotonic()))
                    at, payload = arrivals.get(timeout=wait)
                except queue.Empty:
                    if time.monotonic() >= end:
                        break
                    print(f"pico: nothing on {key} for {args.timeout} s", file=sys.stderr)
                    if not wall:
                        return 1
                    break  # it went quiet: the summary of what came
                wall.append(at)
                decoded = _shown(payload)
                if isinstance(decoded, dict) and isinstance(decoded.get("stamp"), int | float):
                    stamps.append(float(decoded["stamp"]))
                if at - shown_at >= 1.0:
                    shown_at = at
                    window = args.window or len(wall)
                    print(_periods_line(key, introspect.periods(wall[-window:])), flush=True)
        except KeyboardInterrupt:
            pass
        finally:
            subscriber.undeclare()
    print(_periods_line(f"{key} (wall time, all)", introspect.periods(wall)))
    if len(stamps) == len(wall):
        print(_periods_line(f"{key} (simulated time)", introspect.periods(stamps)))
    return 0


def tasks(args: argparse.Namespace) -> int:
    """Replace the running mission's task queue, then print the queue the supervisor has."""
    keys = Keys(args.namespace)
    with connected(args) as session:
        session.put(keys.supervisor_tasks, msgpack.packb(list(args.cabinets)))
        deadline = time.monotonic() + args.timeout
        while time.monotonic() < deadline:
            time.sleep(0.1)
            for reply in session.get(keys.supervisor_tasks, timeout=1.0):
                if reply.ok is None:
                    continue
                current = unpack_map(reply.ok.payload.to_bytes()).get("queue")
                # the head of the queue is the cabinet under way, which finishes first
                if isinstance(current, list) and current[-len(args.cabinets) :] == args.cabinets:
                    print(f"queue: {current}")
                    return 0
        print(
            f"pico: the supervisor did not take {args.cabinets} (unknown ids? see pico state"
            " supervisor: 'rejected')",
            file=sys.stderr,
        )
        return 1


def up_flags(world: str, http: str) -> dict[str, list[str]]:
    """The flags of each service that ``pico up`` starts (every one of ``common.roster``, like
    the procfile), beyond the endpoint and namespace that the stack gives all of them."""
    on_map = ["--world", world]
    flags = {
        "sim": [*on_map, "--clock", "realtime"],
        "localizer": on_map,
        "mapper": on_map,
        "controller": ["--mission", "hospital"],
        "supervisor": ["--mission", "hospital", *on_map],
        "viewer": [*on_map, "--http", http],
    }
    return {name: flags.get(name, []) for name in SERVICES}


def up(args: argparse.Namespace) -> int:
    """The router and every service, like the procfile, in the foreground; Ctrl-C stops all."""
    log_dir = Path(args.logs or tempfile.mkdtemp(prefix="pico-up-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    services = up_flags(args.world, args.http)
    try:
        config = None if args.profile is None else profile_path(args.profile)
    except ProfileError as exc:
        print(f"pico: {exc}", file=sys.stderr)
        return 2
    with Stack(args.endpoint, args.namespace, log_dir=log_dir, config=config) as stack:
        try:
            stack.start_router()
            stack.start_services(services)
        except StackError as exc:
            print(f"pico: {exc}", file=sys.stderr)
            return 1
        print(
            f"pico up: router {args.endpoint}, {len(services)} services, viewer http://{args.http}/,"
            f" logs in {log_dir}; Ctrl-C stops everything",
            flush=True,
        )
        try:
            while True:
                restarted, failure = stack.revive()
                for name in restarted:
                    print(f"pico up: {name} exited and was started again", flush=True)
                if failure is not None:
                    print(f"pico: {failure}", file=sys.stderr)
                    return 1
                time.sleep(0.5)
        except KeyboardInterrupt:
            print("pico up: stopping", flush=True)
    return 0
