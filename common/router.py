"""``python -m common.router --listen tcp/127.0.0.1:7447``: a Zenoh router (zenoh-python)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

import zenoh

from common.session import DEFAULT_ENDPOINT, zenoh_config


def open_router(listen: Sequence[str], *, multicast_scouting: bool = False) -> zenoh.Session:
    """Open a router session listening on ``listen``; raises ``zenoh.ZError`` if a port is taken."""
    return zenoh.open(
        zenoh_config(mode="router", listen=listen, multicast_scouting=multicast_scouting)
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m common.router", description=__doc__)
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default: {DEFAULT_ENDPOINT})",
    )
    parser.add_argument("--scout", action="store_true", help="turn on multicast scouting")
    args = parser.parse_args(argv)
    listen = args.listen or [DEFAULT_ENDPOINT]
    try:
        router = open_router(listen, multicast_scouting=args.scout)
    except zenoh.ZError as exc:
        print(f"router: cannot listen on {', '.join(listen)}: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"router: listening on {', '.join(listen)}", flush=True)
    stop.wait()
    router.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
