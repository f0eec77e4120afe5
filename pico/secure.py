"""``pico secure init DIR`` and ``pico secure check DIR``: a secure deployment made fresh, and
what is wrong with one; and the throwaway deployment of ``pico run --secure``.

A deployment is a CA, a certificate and key per identity and namespace, random passwords (a
second factor, or the only one with ``--auth password``), the router's config (TLS, mutual
authentication, access control from the topic table) and one config file per identity. Its
layout is in ``common.deployment``. Nothing of it is in the repository: each deployment makes
its own secrets.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import secrets
import shutil
import stat
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from pydantic import Field, ValidationError

from common.acl import AUTHS, Auth, access_control, acl_problems
from common.config import StrictModel, first_error
from common.deployment import (
    FILE_KEYS,
    MANIFEST,
    ROUTER_CONFIG,
    TLS,
    load_identity,
    namespace_folder,
    normal_key,
)
from common.keys import check_namespace
from common.topics import IDENTITIES, common_name
from pico import certificates as certs
from pico.argtypes import number_up_to
from pico.certificates import Certificate, IPAddress

DEFAULT_DAYS = 365.0
LOOPBACK = ("localhost", "127.0.0.1")  # always in the router's certificate: pico run uses them
USERS = "users.txt"
CA_NAME = "PICO deployment CA"
# ``pico run --secure`` without a folder: a deployment made in the run's own folder
THROWAWAY: Final = Path("\0throwaway")
_LABEL = r"[A-Za-z0-9]([A-Za-z0-9\-]{0,61}[A-Za-z0-9])?"
_HOST = re.compile(rf"^(?=.{{1,253}}$){_LABEL}(\.{_LABEL})*$")


class Manifest(StrictModel):
    """``DIR/deployment.json``: what ``pico secure init`` made, for ``check`` to hold it to."""

    version: int = Field(1, ge=1, le=1)
    namespaces: list[str] = Field(min_length=1)
    hosts: list[str]
    auth: Auth = "both"
    created: str
    days: float = Field(gt=0)


# --- init -----------------------------------------------------------------------------------


def check_host(host: str) -> str:
    """``host`` if it is an IP address or a DNS name, else ValueError with one line."""
    if isinstance(certs.alternative_name(host), IPAddress) or _HOST.match(host):
        return host
    raise ValueError(f"--hosts: {host!r} is neither an IP address nor a host name")


def router_hosts(hosts: Sequence[str]) -> list[str]:
    """The names the router's certificate is for: loopback, then ``hosts`` (each once)."""
    return list(dict.fromkeys([*LOOPBACK, *(check_host(h) for h in hosts)]))


def router_config(namespaces: Sequence[str], auth: Auth) -> dict[str, Any]:
    """The router's Zenoh keys: TLS only, client certificates checked against the CA (unless
    ``auth`` is ``password``), user names and passwords (unless ``cert``), access control."""
    keys: dict[str, Any] = {
        "transport/link/protocols": ["tls"],
        TLS + "root_ca_certificate": "ca.pem",
        TLS + "listen_private_key": "router.key",
        TLS + "listen_certificate": "router.pem",
        TLS + "enable_mtls": auth != "password",
        TLS + "close_link_on_expiration": True,
    }
    if auth != "cert":
        keys["transport/auth/usrpwd/dictionary_file"] = USERS
    keys["access_control"] = access_control(namespaces, auth)
    return keys


def identity_config(namespace: str, identity: str, auth: Auth, password: str) -> dict[str, Any]:
    """An identity's config file (``--config``): the CA to trust the router by, its
    certificate and key, its user and password; paths from the file's own folder."""
    keys: dict[str, Any] = {TLS + "root_ca_certificate": "ca.pem"}
    if auth != "password":
        keys[TLS + "enable_mtls"] = True
        keys[TLS + "connect_private_key"] = f"{identity}.key"
        keys[TLS + "connect_certificate"] = f"{identity}.pem"
    if auth != "cert":
        keys["transport/auth/usrpwd/user"] = common_name(namespace, identity)
        keys["transport/auth/usrpwd/password"] = password
    return {"zenoh": keys}


def _write(path: Path, data: bytes | str, *, secret: bool) -> None:
    """A new file, mode 0600 if ``secret`` else 0644, whatever the umask; never over another."""
    raw = data.encode() if isinstance(data, str) else data
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.fchmod(fd, 0o600 if secret else 0o644)
        os.write(fd, raw)
    finally:
        os.close(fd)


def _json(data: Any) -> str:
    return json.dumps(data, indent=1) + "\n"


def _replaceable(folder: Path, force: bool) -> None:
    """Refuse to write over ``folder`` unless ``force`` and it is a deployment or empty."""
    if not folder.exists() and not folder.is_symlink():
        return
    if not force:
        raise ValueError(f"{folder}: already exists; give --force to replace it (its secrets go)")
    if not folder.is_dir() or folder.is_symlink():
        raise ValueError(f"{folder}: not a folder; refusing to replace it even with --force")
    if any(folder.iterdir()) and not (folder / MANIFEST).is_file():
        raise ValueError(
            f"{folder}: not a deployment (no {MANIFEST}); refusing to replace it even with --force"
        )


def init_deployment(
    folder: Path,
    namespaces: Sequence[str] = ("pico",),
    hosts: Sequence[str] = (),
    *,
    auth: Auth = "both",
    days: float = DEFAULT_DAYS,
    force: bool = False,
    now: datetime.datetime | None = None,
) -> Manifest:
    """Make a fresh deployment in ``folder`` (see the module); ValueError with one line on a
    bad argument or a folder that is there already. It is written beside ``folder`` first and
    moved into place at the end, so a failure leaves no half of one."""
    for namespace in namespaces:
        check_namespace(namespace)
    if len(set(namespaces)) != len(namespaces) or not namespaces:
        raise ValueError(f"--namespace: name each once, got {' '.join(namespaces) or 'none'}")
    if not days > 0:
        raise ValueError(f"--days: must be more than 0, got {days}")
    names = router_hosts(hosts)
    _replaceable(folder, force)
    now = now or datetime.datetime.now(datetime.UTC)
    manifest = Manifest(
        namespaces=list(namespaces), hosts=names, auth=auth, created=now.isoformat(), days=days
    )
    folder.parent.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        _fill(partial, manifest, now)
        if folder.exists():
            shutil.rmtree(folder)
        partial.rename(folder)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return manifest


def _fill(folder: Path, manifest: Manifest, now: datetime.datetime) -> None:
    """Write every file of a deployment into the empty ``folder``."""
    days, auth = manifest.days, manifest.auth
    ca_key, ca = certs.make_ca(CA_NAME, now, days)
    ca_pem = certs.cert_pem(ca)
    _write(folder / "ca.pem", ca_pem, secret=False)
    _write(folder / "ca.key", certs.key_pem(ca_key), secret=True)
    key, cert = certs.issue(ca_key, ca, "router", now, days, hosts=manifest.hosts)
    _write(folder / "router.pem", certs.cert_pem(cert), secret=False)
    _write(folder / "router.key", certs.key_pem(key), secret=True)
    users: list[str] = []
    for namespace in manifest.namespaces:
        home = namespace_folder(folder, namespace)
        _write(home / "ca.pem", ca_pem, secret=False)
        for identity in IDENTITIES:
            name = common_name(namespace, identity)
            password = secrets.token_urlsafe(24)
            users.append(f"{name}:{password}\n")
            if auth != "password":
                key, cert = certs.issue(ca_key, ca, name, now, days)
                _write(home / f"{identity}.pem", certs.cert_pem(cert), secret=False)
                _write(home / f"{identity}.key", certs.key_pem(key), secret=True)
            config = identity_config(namespace, identity, auth, password)
            _write(home / f"{identity}.json", _json(config), secret=True)
    if auth != "cert":
        _write(folder / USERS, "".join(users), secret=True)
    _write(folder / ROUTER_CONFIG, _json(router_config(manifest.namespaces, auth)), secret=False)
    _write(folder / MANIFEST, _json(manifest.model_dump()), secret=False)


# --- check ----------------------------------------------------------------------------------


def secret_files(folder: Path, manifest: Manifest) -> list[Path]:
    """The files of a deployment that must be readable by their owner only."""
    out = [folder / "ca.key", folder / "router.key"]
    out += [folder / USERS] if manifest.auth != "cert" else []
    for namespace in manifest.namespaces:
        home = namespace_folder(folder, namespace)
        for identity in IDENTITIES:
            out.append(home / f"{identity}.json")
            out += [home / f"{identity}.key"] if manifest.auth != "password" else []
    return out


def mode_problem(path: Path) -> str | None:
    """A line if ``path`` (a secret) is readable by its group or others."""
    try:
        mode = stat.S_IMODE(path.stat().st_mode)
    except OSError:
        return None  # (a missing file is told where it is used)
    if mode & 0o077:
        return f"{path}: readable by others (mode {mode:04o}); chmod 600 {path}"
    return None


def load_manifest(folder: Path) -> Manifest:
    path = folder / MANIFEST
    try:
        return Manifest.model_validate_json(path.read_text(encoding="utf-8"))
    except OSError:
        raise ValueError(
            f"{path}: missing: {folder} is not a deployment of pico secure init"
        ) from None
    except ValidationError as exc:
        where, problem = first_error(exc)
        raise ValueError(f"{path}: {where}: {problem}") from None


def read_users(path: Path) -> dict[str, str]:
    """``user:password`` lines as a map (the router's dictionary file)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    return dict(line.split(":", 1) for line in lines if ":" in line)


def _try(problems: list[str], func: Any, *args: Any) -> Any:
    """``func(*args)``, or None with its ValueError's line added to ``problems``."""
    try:
        return func(*args)
    except ValueError as exc:
        problems.append(str(exc))
        return None


def _cert_problems(
    folder: Path,
    stem: str,
    ca: Certificate,
    common: str,
    now: datetime.datetime,
    hosts: Sequence[str] = (),
) -> list[str]:
    """What is wrong with ``folder/stem.pem`` and its key ``stem.key`` (a server's
    certificate must also be for ``hosts``)."""
    problems: list[str] = []
    cert = _try(problems, certs.load_cert, folder / f"{stem}.pem")
    key = _try(problems, certs.load_key, folder / f"{stem}.key")
    if cert is not None:
        where = str(folder / f"{stem}.pem")
        problems += certs.certificate_problems(
            cert, ca=ca, key=key, common=common, now=now, where=where
        )
        missing = [h for h in hosts if h not in certs.hosts_of(cert)]
        if missing:
            problems.append(f"{where}: not for {', '.join(missing)}")
    return problems


def _identity_problems(
    folder: Path, manifest: Manifest, namespace: str, identity: str, users: dict[str, str]
) -> list[str]:
    """What is wrong with one identity's config file: a file it names is not there, another
    user, or a password that the router does not have."""
    path = namespace_folder(folder, namespace) / f"{identity}.json"
    problems: list[str] = []
    keys = _try(problems, load_identity, path)
    if keys is None:
        return problems
    name = common_name(namespace, identity)
    for key, value in keys.items():
        if normal_key(key) in FILE_KEYS and not Path(str(value)).is_file():
            problems.append(f"{path}: {key}: no such file {value}")
    if manifest.auth != "cert":
        user = keys.get("transport/auth/usrpwd/user")
        if user != name:
            problems.append(
                f"{path}: transport/auth/usrpwd/user: {user!r}, the identity is {name!r}"
            )
        elif users.get(name) != keys.get("transport/auth/usrpwd/password"):
            problems.append(f"{path}: transport/auth/usrpwd/password: not the one in {USERS}")
    return problems


def _router_problems(folder: Path, manifest: Manifest) -> list[str]:
    """The router's config: TLS only, client certificates checked, the access control."""
    path = folder / ROUTER_CONFIG
    problems: list[str] = []
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        return [f"{path}: cannot read the router's config: {exc}"]
    keys = {normal_key(k): v for k, v in data.items()} if isinstance(data, dict) else {}
    if manifest.auth != "password" and keys.get(TLS + "enable_mtls") is not True:
        problems.append(f"{path}: {TLS}enable_mtls: not true, so client certificates go unchecked")
    if keys.get("transport/link/protocols") != ["tls"]:
        problems.append(f'{path}: transport/link/protocols: not ["tls"], so plain links are taken')
    acl = keys.get("access_control")
    if not isinstance(acl, dict):
        return [*problems, f"{path}: access_control: missing"]
    users = manifest.auth != "cert"
    return problems + acl_problems(acl, manifest.namespaces, users=users, source=str(path))


def check_deployment(folder: Path, now: datetime.datetime | None = None) -> list[str]:
    """One line per problem of the deployment in ``folder``: an expired or mismatched
    certificate, a secret readable by others, an identity file that does not fit, an access
    control that lets an identity do what the table does not grant it (or withholds a grant)."""
    now = now or datetime.datetime.now(datetime.UTC)
    problems: list[str] = []
    manifest = _try(problems, load_manifest, folder)
    if manifest is None:
        return problems
    ca = _try(problems, certs.load_cert, folder / "ca.pem")
    if ca is None:
        return problems
    problems += _cert_problems(folder, "ca", ca, CA_NAME, now)
    problems += _cert_problems(folder, "router", ca, "router", now, manifest.hosts)
    users_file = folder / USERS
    users = read_users(users_file) if manifest.auth != "cert" and users_file.is_file() else {}
    if manifest.auth != "cert" and not users_file.is_file():
        problems.append(f"{users_file}: missing: the router knows no password")
    for namespace in manifest.namespaces:
        home = namespace_folder(folder, namespace)
        for identity in IDENTITIES:
            if manifest.auth != "password":
                name = common_name(namespace, identity)
                problems += _cert_problems(home, identity, ca, name, now)
            problems += _identity_problems(folder, manifest, namespace, identity, users)
    problems += [p for p in map(mode_problem, secret_files(folder, manifest)) if p is not None]
    return problems + _router_problems(folder, manifest)


# --- pico run --secure ----------------------------------------------------------------------


def uses_tls(folder: Path) -> bool:
    """Whether the router of the deployment in ``folder`` listens with a certificate."""
    try:
        data = json.loads((folder / ROUTER_CONFIG).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return False  # (the router says what is wrong with its config)
    return isinstance(data, dict) and any(normal_key(k) == TLS + "listen_certificate" for k in data)


def run_endpoint(secure: Path | None, port: int) -> str:
    """Where a run's router listens when ``--endpoint`` is not given: TLS on loopback for a
    deployment with certificates (the throwaway one too), else TCP."""
    tls = secure is not None and (secure == THROWAWAY or uses_tls(secure))
    return f"{'tls' if tls else 'tcp'}/127.0.0.1:{port}"


def run_deployment(secure: Path | None, endpoint: str, run_dir: Path) -> Path | None:
    """The deployment a run uses: a throwaway one made in ``run_dir`` for ``--secure`` alone
    (for the endpoint's host too), else ``secure``; ValueError when the endpoint is not TLS and
    the deployment is."""
    if secure == THROWAWAY:
        host = endpoint.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
        secure = run_dir / "secure"
        init_deployment(secure, ["pico"], [host], days=2)
    if secure is not None and uses_tls(secure) and not endpoint.startswith("tls/"):
        raise ValueError(
            f"--endpoint: {endpoint}: the deployment {secure} takes tls/HOST:PORT only"
        )
    return secure


# --- the command line -----------------------------------------------------------------------


_days = number_up_to(36500)  # an argparse type: a certificate's validity


def add_arguments(sub: Any) -> None:
    """``pico secure init`` and ``pico secure check``."""
    secure = sub.add_parser(
        "secure",
        help="make a secure deployment (CA, certificates, passwords, access control), check one",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    actions = secure.add_subparsers(dest="secure_command", required=True, metavar="ACTION")
    init = actions.add_parser(
        "init",
        help="a fresh deployment in DIR: its own CA and secrets, one config file per identity",
        description="Make a fresh deployment in DIR: a CA; the router's certificate (for "
        "localhost, 127.0.0.1 and --hosts) and config (TLS only, client certificates checked, "
        "passwords, access control for every namespace from the topic table); per namespace "
        "and identity (" + ", ".join(IDENTITIES) + ") a certificate with the common name "
        "NS/IDENTITY, a key, a random password and a config file DIR/NS/IDENTITY.json. Files "
        "with secrets are mode 0600. Start the router with `python -m common.router --listen "
        "tls/HOST:PORT --config DIR/router.json` and each service with --config "
        "DIR/NS/SERVICE.json, or run a mission with `pico run --secure DIR`.",
    )
    init.add_argument("dir", type=Path, metavar="DIR", help="the folder to make (must not exist)")
    init.add_argument(
        "--namespace", nargs="+", default=["pico"], metavar="NS",
        help="the robots' namespaces, each with its own identities (default: pico)",
    )  # fmt: skip
    init.add_argument(
        "--hosts", nargs="+", default=[], metavar="H",
        help="names or addresses the router is reached at, besides localhost and 127.0.0.1",
    )  # fmt: skip
    init.add_argument(
        "--auth", choices=AUTHS, default="both",
        help="how identities prove who they are: certificate and password (default), "
        "certificate only, or password only (TLS without client certificates)",
    )  # fmt: skip
    init.add_argument(
        "--days", type=_days, default=DEFAULT_DAYS,
        help=f"how long the certificates are valid (default {DEFAULT_DAYS:g} days)",
    )  # fmt: skip
    init.add_argument(
        "--force", action="store_true",
        help="replace DIR if it is a deployment already (its secrets are lost)",
    )  # fmt: skip
    init.set_defaults(func=secure_init)
    check = actions.add_parser(
        "check",
        help="one line per problem: certificates, file modes, identity files, access control",
        description="Check the deployment in DIR: each certificate is valid now, issued by the "
        "deployment's CA, matches its key and names its identity; every secret is readable by "
        "its owner only; each identity file names files that are there and the router's "
        "password; the router takes TLS only and checks client certificates; and its access "
        "control lets each identity put, serve, command and announce exactly what the topic "
        "table grants it. Exit code 1 when anything is wrong.",
    )
    check.add_argument("dir", type=Path, metavar="DIR", help="the deployment's folder")
    check.set_defaults(func=secure_check)


def secure_init(args: argparse.Namespace) -> int:
    try:
        manifest = init_deployment(
            args.dir, args.namespace, args.hosts, auth=args.auth, days=args.days, force=args.force
        )
    except ValueError as exc:
        print(f"pico secure init: {exc}", file=sys.stderr)
        return 2
    count = len(manifest.namespaces) * len(IDENTITIES)
    print(
        f"{args.dir}: {count} identities in {', '.join(manifest.namespaces)}, router for "
        f"{', '.join(manifest.hosts)}, auth {manifest.auth}, valid {manifest.days:g} days"
    )
    at, d = "tls/HOST:PORT", args.dir
    print(f"  the router: python -m common.router --listen {at} --config {d}/router.json")
    print(f"  a service:  python -m services.NAME --connect {at} --config {d}/NS/NAME.json")
    print(f"  a mission:  pico run --secure {d}")
    return 0


def secure_check(args: argparse.Namespace) -> int:
    problems = check_deployment(args.dir)
    for problem in problems:
        print(problem)
    if problems:
        count = f"{len(problems)} problem{'s' if len(problems) > 1 else ''}"
        print(f"pico secure check: {count} in {args.dir}", file=sys.stderr)
        return 1
    print(f"{args.dir}: ok")
    return 0
