"""Operator commands: ``pico state``, ``pico echo``, ``pico tasks``, ``pico up``.

Each connects like a service does (client of the router at ``--endpoint``, keys under
``--namespace``) and prints one clear line when nothing answers.
"""

from __future__ import annotations

import argparse
import contextlib
import json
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

from common.keys import Keys
from common.messages import MessageError, unpack_map
from common.session import SessionOptions, open_session
from pico.stack import Stack, StackError, alive_services

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def add_connection_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--endpoint", default=DEFAULT_ENDPOINT, help="the router to join")
    parser.add_argument("--namespace", default="pico", help="the robot's key prefix")


class NoRouter(RuntimeError):
    """Nothing answers at the endpoint; ``str()`` is the line to print."""


@contextlib.contextmanager
def connected(args: argparse.Namespace) -> Iterator[zenoh.Session]:
    """A client session on the router at ``--endpoint``; NoRouter if none answers."""
    try:
        session = open_session(
            SessionOptions(namespace=args.namespace, connect=(args.endpoint,)), wait=False
        )
    except zenoh.ZError:
        raise NoRouter(f"no Zenoh router answers at {args.endpoint}") from None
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
    print(f"{'service':<11} {'alive':<5} state")
    for name in sorted(set(states) | alive):
        data = {k: v for k, v in states.get(name, {}).items() if k != "service"}
        shown = json.dumps(summarise(data), default=str)
        print(f"{name:<11} {'yes' if name in alive else 'no':<5} {shown[:160]}")
    return 0


def echo(args: argparse.Namespace) -> int:
    """Print the messages on ``<ns>/KEY`` as they come, ``--count`` of them (0: until Ctrl-C)."""
    key = f"{args.namespace}/{args.key.strip('/')}"
    samples: queue.Queue[tuple[str, bytes]] = queue.Queue()
    with connected(args) as session:
        subscriber = session.declare_subscriber(
            key, lambda s: samples.put((str(s.key_expr), s.payload.to_bytes()))
        )
        seen = 0
        try:
            while args.count == 0 or seen < args.count:
                try:
                    where, payload = samples.get(timeout=args.timeout)
                except queue.Empty:
                    print(f"pico: nothing on {key} for {args.timeout} s", file=sys.stderr)
                    return 1
                try:
                    shown: Any = summarise(unpack_map(payload))
                except MessageError:
                    try:
                        shown = summarise(msgpack.unpackb(payload))
                    except (ValueError, msgpack.UnpackException):
                        shown = f"<{len(payload)} bytes, not msgpack>"
                print(f"{where}: {json.dumps(shown, default=str)}", flush=True)
                seen += 1
        finally:
            subscriber.undeclare()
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


def up(args: argparse.Namespace) -> int:
    """The router and every service, like the procfile, in the foreground; Ctrl-C stops all."""
    log_dir = Path(args.logs or tempfile.mkdtemp(prefix="pico-up-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    world = ["--world", args.world]
    services: list[tuple[str, list[str]]] = [
        ("sim", [*world, "--clock", "realtime"]),
        ("localizer", world),
        ("mapper", world),
        ("planner", []),
        ("controller", ["--mission", "hospital"]),
        ("supervisor", ["--mission", "hospital", *world]),
        ("viewer", [*world, "--http", args.http]),
    ]
    with Stack(args.endpoint, args.namespace, log_dir=log_dir) as stack:
        try:
            stack.start_router()
            for name, flags in services:
                stack.start_service(name, *flags)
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
