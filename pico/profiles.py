"""Profiles: named config files under ``deploy/profiles/`` (``--profile seed``).

A profile is a stack config file like any other (a section per service, see ``pico config
dump``), shipped with the project: ``default.json`` writes out today's choice for every option
that departs from the seed's design, ``seed.json`` the seed's own (the wiki's algorithms). With
both ``--profile`` and ``--config``, the config file's keys win over the profile's, section by
section and key by key, and the two are merged into one file for the services.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, TypeVar

from common.config import StrictModel, did_you_mean, parse_config_object, read_text
from common.service import ConfigError, load_config

PROFILES_DIR = Path(__file__).resolve().parent.parent / "deploy" / "profiles"
DEFAULT_PROFILE = "default"


class ProfileError(ValueError):
    """A profile that cannot be used: one line naming it."""


def profile_label(profile: str | None, config: Path | None) -> str:
    """What a run or a bench names its configuration by: the profile, ``default`` without
    one, or ``config NAME`` for a config file alone."""
    if profile is not None:
        return profile
    return DEFAULT_PROFILE if config is None else f"config {config.name}"


def profile_names() -> list[str]:
    """The shipped profiles, by name (the file names without ``.json``)."""
    return sorted(p.stem for p in PROFILES_DIR.glob("*.json"))


def profile_path(name: str) -> Path:
    """The file of the shipped profile ``name``, or ``name`` itself when it is a file."""
    shipped = PROFILES_DIR / f"{name}.json"
    if shipped.is_file():
        return shipped
    if Path(name).is_file():
        return Path(name)
    known = profile_names()
    raise ProfileError(
        f"--profile: no profile '{name}'{did_you_mean(name, known)}; the profiles: "
        f"{', '.join(known)} (or a config file's path)"
    )


def read_profile(name: str) -> dict[str, Any]:
    """The sections of profile ``name`` (a shipped name or a file)."""
    path = profile_path(name)
    return parse_config_object(
        read_text(path, "profile", ProfileError), str(path), "profile", ProfileError
    )


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` with every key of ``over`` put in, mappings merged key by key (``over`` wins)."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def get_key(data: dict[str, Any], dotted: str) -> Any:
    """The value at ``section.key.subkey`` in a config mapping; KeyError naming the key."""
    node: Any = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(dotted)
        node = node[part]
    return node


def with_key(data: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    """A copy of ``data`` with ``section.key.subkey`` set to ``value``."""
    head, _, rest = dotted.partition(".")
    if not rest:
        return {**data, head: value}
    inner = data.get(head, {})
    return {**data, head: with_key(inner if isinstance(inner, dict) else {}, rest, value)}


def stack_config(profile: str | None, config: Path | None, into: Path) -> Path | None:
    """The config file to give the services: ``config`` alone, the profile's file alone, or
    both merged into ``into/config.json`` (``config`` wins)."""
    if profile is None:
        return config
    if config is None:
        return profile_path(profile)
    if not config.is_file():
        raise ProfileError(f"--config: {config}: no such file")
    own = parse_config_object(
        read_text(config, "config", ProfileError), str(config), "config file", ProfileError
    )
    merged = into / "config.json"
    merged.write_text(json.dumps(merge(read_profile(profile), own), indent=1) + "\n")
    return merged


M = TypeVar("M", bound=StrictModel)


def profile_section(profile: str | None, section: str, model: type[M]) -> M:
    """One section of profile ``profile`` as its model (the defaults without a profile), for a
    bench that runs a service's pure code in its own process."""
    if profile is None:
        return model()
    try:
        return load_config(profile_path(profile), section, model)[1]
    except ConfigError as exc:
        raise ProfileError(str(exc)) from None


def add_argument(parser: argparse.ArgumentParser) -> None:
    """``--profile NAME`` on a command that starts the stack's services."""
    parser.add_argument(
        "--profile",
        metavar="NAME",
        help=f"a profile from deploy/profiles ({', '.join(profile_names())}) or a config file; "
        "default: the services' defaults (the same as 'default'); --config overrides its keys",
    )
