"""Where a secure deployment (``pico secure init DIR``) keeps its files, and how a config file
that names other files is read: a path in it is taken from the file's own folder, so that a
deployment can be moved or copied to another machine as it is.

Layout::

    DIR/deployment.json            what was made (namespaces, hosts, auth, validity)
    DIR/ca.pem, DIR/ca.key         the deployment's certificate authority (key: mode 0600)
    DIR/router.json                the router's Zenoh keys: TLS, mutual auth, access control
    DIR/router.pem, router.key     the router's certificate, for the names in --hosts
    DIR/users.txt                  user:password of every identity (mode 0600)
    DIR/<ns>/ca.pem                the CA again, so that a namespace's folder is enough
    DIR/<ns>/<identity>.json       an identity's config file (``--config``; mode 0600)
    DIR/<ns>/<identity>.pem, .key  its certificate (common name ``<ns>/<identity>``) and key
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from common.keys import check_namespace

TLS = "transport/link/tls/"
# Zenoh config keys whose value is a file
FILE_KEYS = (
    TLS + "root_ca_certificate",
    TLS + "listen_private_key",
    TLS + "listen_certificate",
    TLS + "connect_private_key",
    TLS + "connect_certificate",
    "transport/auth/usrpwd/dictionary_file",
)
ROUTER_CONFIG = "router.json"
MANIFEST = "deployment.json"


def normal_key(key: str) -> str:
    """A Zenoh config key as a slashed path (``a.b/c`` -> ``a/b/c``), as ``zenoh_config``
    takes it."""
    return key.replace(".", "/")


def resolve_paths(zenoh_keys: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``zenoh_keys`` with every relative file (``FILE_KEYS``) taken from ``folder``."""
    out = dict(zenoh_keys)
    for key, value in zenoh_keys.items():
        if (
            normal_key(key) in FILE_KEYS
            and isinstance(value, str)
            and not Path(value).is_absolute()
        ):
            out[key] = str((folder / value).resolve())
    return out


def namespace_folder(folder: Path, namespace: str) -> Path:
    """``DIR/<ns>``: the folder of a namespace's identities (``ward/pico2`` -> DIR/ward/pico2)."""
    return folder.joinpath(*check_namespace(namespace).split("/"))


def identity_file(folder: Path, namespace: str, identity: str) -> Path:
    """The config file of ``identity`` in ``namespace``: ``DIR/<ns>/<identity>.json``, or the
    flat ``DIR/<identity>.json`` of a profile written by hand when only that one is there."""
    made = namespace_folder(folder, namespace) / f"{identity}.json"
    flat = folder / f"{identity}.json"
    return flat if not made.exists() and flat.exists() else made


def load_identity(path: Path) -> dict[str, Any]:
    """The ``zenoh`` section of an identity's config file, with its files resolved; ValueError
    with one line naming the file when it cannot be used."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read identity file: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON at line {exc.lineno}: {exc.msg}") from None
    section = data.get("zenoh") if isinstance(data, dict) else None
    if not isinstance(section, dict):
        raise ValueError(f"{path}: zenoh: an identity file needs an object of Zenoh config keys")
    return resolve_paths(section, path.parent)
