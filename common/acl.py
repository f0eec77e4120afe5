"""The router's access control, made from the topic table (``common.topics``), and read back.

``access_control`` writes Zenoh's ``access_control`` section for every namespace of a
deployment: each identity may listen to its namespace, and may put, serve, command and
announce only what the table grants it there. ``permits`` evaluates such a section (also one
edited by hand) for one identity, message, direction and key, so that ``pico secure check``
can hold a router's config against the table.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any, Literal

from common.roster import SERVICES
from common.topics import (
    COMMANDERS,
    IDENTITIES,
    PUBLISHERS,
    READ_QUERIES,
    SERVERS,
    commands_of,
    common_name,
    puts_of,
    serves_of,
    token_of,
)

Auth = Literal["both", "cert", "password"]
AUTHS: tuple[Auth, ...] = ("both", "cert", "password")

LISTEN = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
# what the router may pass on to any identity of the namespace: the checks are on the way in
DELIVER = ["put", "delete", "query", "reply", "declare_queryable", "liveliness_token"]


def _rule(
    rule_id: str, flows: Sequence[str], messages: Sequence[str], keys: Sequence[str]
) -> dict[str, Any]:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": list(flows),
        "messages": list(messages),
        "key_exprs": list(keys),
    }


def namespace_rules(namespace: str) -> list[dict[str, Any]]:
    """The rules every identity of ``namespace`` has: listen, ask for states, be delivered to."""
    everything, reads = [f"{namespace}/**"], [f"{namespace}/{k}" for k in READ_QUERIES]
    return [
        _rule(f"{namespace}:listen", ["ingress", "egress"], LISTEN, everything),
        _rule(f"{namespace}:read", ["ingress"], ["query"], reads),
        _rule(f"{namespace}:deliver", ["egress"], DELIVER, everything),
    ]


def identity_rules(namespace: str, identity: str) -> list[dict[str, Any]]:
    """The rules of one identity in one namespace, from the table; none for an empty grant."""
    rid = common_name(namespace, identity)
    token = token_of(identity)
    grants = [
        ("puts", ["put", "delete"], puts_of(identity)),
        ("serves", ["declare_queryable", "reply"], serves_of(identity)),
        ("commands", ["query"], commands_of(identity)),
        ("token", ["liveliness_token"], () if token is None else (token,)),
    ]
    return [
        _rule(f"{rid}:{what}", ["ingress"], messages, [f"{namespace}/{k}" for k in keys])
        for what, messages, keys in grants
        if keys
    ]


def subject(namespace: str, identity: str, auth: Auth) -> dict[str, Any]:
    """The subject of an identity: its certificate's common name, its user name, or both (a
    subject with both matches only a client that has both)."""
    name = common_name(namespace, identity)
    out: dict[str, Any] = {"id": name}
    if auth in ("both", "cert"):
        out["cert_common_names"] = [name]
    if auth in ("both", "password"):
        out["usernames"] = [name]
    return out


def access_control(namespaces: Sequence[str], auth: Auth = "both") -> dict[str, Any]:
    """Zenoh's ``access_control`` section for ``namespaces``: deny by default, then each
    identity's rules from the table (ValueError on an empty or repeated namespace list)."""
    if not namespaces:
        raise ValueError("namespaces: name at least one")
    if len(set(namespaces)) != len(namespaces):
        raise ValueError(f"namespaces: each once, got {', '.join(namespaces)}")
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for namespace in namespaces:
        shared = namespace_rules(namespace)
        rules += shared
        for identity in IDENTITIES:
            own = identity_rules(namespace, identity)
            rules += own
            subjects.append(subject(namespace, identity, auth))
            policies.append(
                {
                    "id": common_name(namespace, identity),
                    "rules": [r["id"] for r in (*shared, *own)],
                    "subjects": [common_name(namespace, identity)],
                }
            )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


# --- reading an access_control section back -------------------------------------------------


def _chunk_pattern(chunk: str) -> re.Pattern[str]:
    """One chunk of a key expression (``*``, ``$*`` inside a chunk) as a regular expression."""
    if chunk == "*":
        return re.compile(r"[^/]+")
    return re.compile(
        "".join(".*" if p == "$*" else re.escape(p) for p in re.split(r"(\$\*)", chunk))
    )


def includes(pattern: str, key: str) -> bool:
    """Whether the key expression ``pattern`` matches the concrete ``key`` (``*`` is one
    chunk, ``**`` any number of chunks, ``$*`` any part of a chunk)."""
    return _includes(pattern.split("/"), key.split("/"))


def _includes(pattern: list[str], key: list[str]) -> bool:
    if not pattern:
        return not key
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_includes(rest, key[i:]) for i in range(len(key) + 1))
    return (
        bool(key)
        and _chunk_pattern(head).fullmatch(key[0]) is not None
        and _includes(rest, key[1:])
    )


def _matches_subject(entry: dict[str, Any], common: str, user: str | None) -> bool:
    """Whether a subject entry may match a client with certificate ``common`` and user ``user``
    (other attributes, such as interfaces, are taken to match: the check errs towards access)."""
    names = entry.get("cert_common_names")
    users = entry.get("usernames")
    if names is not None and common not in names:
        return False
    return users is None or (user is not None and user in users)


def rules_for(acl: dict[str, Any], common: str, user: str | None) -> list[dict[str, Any]]:
    """The rules of ``acl`` that apply to the client with certificate ``common`` and user
    ``user``: those of every policy naming a subject it matches."""
    rules = {r.get("id"): r for r in acl.get("rules") or []}
    subject_ids = {
        s.get("id") for s in acl.get("subjects") or [] if _matches_subject(s, common, user)
    }
    return [
        rules.get(rule_id) or {}
        for policy in acl.get("policies") or []
        if subject_ids & set(policy.get("subjects") or [])
        for rule_id in policy.get("rules") or []
    ]


def decide(
    acl: dict[str, Any], rules: Sequence[dict[str, Any]], message: str, flow: str, key: str
) -> bool:
    """Whether ``rules`` (``rules_for``) let ``message`` on ``key`` pass in ``flow``: a matching
    deny rule wins, then a matching allow rule, then the default permission."""
    if not acl.get("enabled", False):
        return True
    verdicts = {
        str(rule.get("permission"))
        for rule in rules
        if message in (rule.get("messages") or [])
        and flow in (rule.get("flows") or ["ingress", "egress"])
        and any(includes(p, key) for p in rule.get("key_exprs") or [])
    }
    if "deny" in verdicts:
        return False
    return "allow" in verdicts or acl.get("default_permission") == "allow"


def permits(
    acl: dict[str, Any], common: str, user: str | None, message: str, flow: str, key: str
) -> bool:
    """Whether ``acl`` lets the client (certificate ``common``, user ``user``) send ``message``
    on ``key`` in ``flow``."""
    return decide(acl, rules_for(acl, common, user), message, flow, key)


# what an identity does to change something, by the table it is granted in
_ACTS: tuple[tuple[str, str], ...] = (
    ("put", "put"),
    ("declare_queryable", "serve"),
    ("query", "command"),
    ("liveliness_token", "announce"),
)


def _grants(identity: str, message: str) -> tuple[str, ...]:
    if message == "put":
        return puts_of(identity)
    if message == "declare_queryable":
        return serves_of(identity)
    if message == "query":
        return (*commands_of(identity), *READ_QUERIES)
    token = token_of(identity)
    return () if token is None else (token,)


def probe_keys(namespaces: Sequence[str]) -> list[str]:
    """Concrete keys to try an access-control section on: every key of the table (a ``**``
    filled in) in every namespace, and one that no table has."""
    relative = {*PUBLISHERS, *SERVERS, *COMMANDERS, *(f"alive/{s}" for s in SERVICES), "other"}
    concrete = sorted(k.replace("**", "x") for k in relative)
    return [f"{ns}/{k}" for ns in namespaces for k in concrete]


def expected(namespace: str, identity: str, message: str, key: str) -> bool:
    """Whether the table lets ``identity`` of ``namespace`` send ``message`` on ``key``."""
    if not key.startswith(namespace + "/"):
        return False
    rest = key[len(namespace) + 1 :]
    return any(includes(pattern, rest) for pattern in _grants(identity, message))


def acl_problems(
    acl: dict[str, Any], namespaces: Sequence[str], users: bool = True, source: str = "router"
) -> list[str]:
    """One line for each thing ``acl`` lets an identity of ``namespaces`` do that the table
    does not grant it (and each grant it withholds), over ``probe_keys``; ``users``: the
    clients also present their user names."""
    problems: list[str] = []
    keys = probe_keys(namespaces)
    for namespace in namespaces:
        for identity in IDENTITIES:
            name = common_name(namespace, identity)
            rules = rules_for(acl, name, name if users else None)
            for message, verb in _ACTS:
                for key in keys:
                    allowed = decide(acl, rules, message, "ingress", key)
                    wanted = expected(namespace, identity, message, key)
                    if allowed and not wanted:
                        problems.append(f"{source}: access control lets {name} {verb} {key}")
                    elif wanted and not allowed:
                        problems.append(
                            f"{source}: access control does not let {name} {verb} {key}"
                        )
    return problems
