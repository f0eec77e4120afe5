"""``python -m common.router --listen tcp/127.0.0.1:7447``: a Zenoh router (zenoh-python)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh

from common.config import parse_json_object, read_text
from common.deployment import resolve_paths
from common.session import DEFAULT_ENDPOINT, zenoh_config


def open_router(
    listen: Sequence[str], *, multicast_scouting: bool = False, extra: dict[str, Any] | None = None
) -> zenoh.Session:
    """Open a router session listening on ``listen``, with ``extra`` Zenoh config keys (the
    secure profile's authentication and access control, say); raises ``zenoh.ZError`` if a port
    is taken."""
    return zenoh.open(
        zenoh_config(
            mode="router", listen=listen, multicast_scouting=multicast_scouting, extra=extra
        )
    )


def load_router_config(path: Path) -> dict[str, Any]:
    """Zenoh config keys from a JSON file; a relative file in it (the user/password list, the
    TLS certificates and key) is taken from the file's own folder."""
    data = parse_json_object(
        read_text(path, "router config", ValueError), str(path), "router config", ValueError
    )
    return resolve_paths(data, path.parent)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m common.router", description=__doc__)
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default: {DEFAULT_ENDPOINT})",
    )
    parser.add_argument("--scout", action="store_true", help="turn on multicast scouting")
    parser.add_argument(
        "--config",
        type=Path,
        help="JSON of Zenoh config keys (DIR/router.json of pico secure init)",
    )
    args = parser.parse_args(argv)
    listen = args.listen or [DEFAULT_ENDPOINT]
    try:
        extra = None if args.config is None else load_router_config(args.config)
    except ValueError as exc:
        print(f"router: {exc}", file=sys.stderr)
        return 2
    try:
        router = open_router(listen, multicast_scouting=args.scout, extra=extra)
    except zenoh.ZError as exc:
        print(f"router: cannot listen on {', '.join(listen)}: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"router: listening on {', '.join(listen)}", flush=True)
    # a timed wait: a signal that lands on one of Zenoh's threads only flags the main thread,
    # which would sleep through it in an endless wait
    while not stop.wait(0.2):
        pass
    router.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
