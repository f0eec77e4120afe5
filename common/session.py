"""Open a Zenoh session from the common flags (contract section 6)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh

from common.keys import check_namespace

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class SessionOptions:
    """Where a session connects and listens, and extra Zenoh configuration."""

    namespace: str = "pico"
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    listen: tuple[str, ...] = ()
    multicast_scouting: bool = False
    zenoh_config: dict[str, Any] = field(default_factory=dict)


def add_session_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags every service and tool shares: --namespace, --connect, --listen, --scout."""
    parser.add_argument("--namespace", default="pico", help="key prefix (default: pico)")
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to connect to, repeatable (default: {DEFAULT_ENDPOINT})",
    )
    parser.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT", help="endpoint to listen on"
    )
    parser.add_argument(
        "--scout", action="store_true", help="turn on multicast scouting (off by default)"
    )


def session_options(args: argparse.Namespace, zenoh_config: dict[str, Any]) -> SessionOptions:
    """Build ``SessionOptions`` from parsed common flags; raises ValueError on a bad namespace."""
    connect: Sequence[str] = args.connect if args.connect is not None else (DEFAULT_ENDPOINT,)
    return SessionOptions(
        namespace=check_namespace(args.namespace),
        connect=tuple(connect),
        listen=tuple(args.listen),
        multicast_scouting=args.scout,
        zenoh_config=zenoh_config,
    )


def zenoh_config(
    *,
    mode: str = "peer",
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    multicast_scouting: bool = False,
    extra: dict[str, Any] | None = None,
) -> zenoh.Config:
    """A Zenoh config: mode, endpoints, scouting, then any extra keys (dotted paths or nested)."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    for key, value in (extra or {}).items():
        config.insert_json5(key.replace(".", "/"), json.dumps(value))
    return config


def open_session(options: SessionOptions, *, wait: bool = True) -> zenoh.Session:
    """Open the session ``options`` describe.

    Without ``--listen`` the session is a client of the router at ``--connect``: all traffic goes
    through the router, which is where access control lives. With ``--listen`` it is a peer that
    others may connect to directly. ``wait=True`` blocks until an endpoint answers (services
    started before their router); ``wait=False`` raises ``zenoh.ZError`` at once (CLI tools).
    """
    extra: dict[str, Any] = {}
    if wait:
        extra = {"connect/timeout_ms": -1, "connect/exit_on_failure": False}
    extra.update(options.zenoh_config)
    return zenoh.open(
        zenoh_config(
            mode="peer" if options.listen else "client",
            connect=options.connect,
            listen=options.listen,
            multicast_scouting=options.multicast_scouting,
            extra=extra,
        )
    )
