"""Strict pydantic models for files a user writes: unknown keys are refused with a suggestion."""

from __future__ import annotations

import difflib
import json
import os
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator


def did_you_mean(word: str, choices: list[str]) -> str:
    """Return " (did you mean 'x'?)" for the closest choice, or "" when none is close."""
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


class StrictModel(BaseModel):
    """A model that refuses unknown keys, naming the closest known one."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _refuse_unknown_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            known = [field.alias or name for name, field in cls.model_fields.items()]
            for key in data:
                if isinstance(key, str) and key not in known and not key.startswith("_"):
                    raise ValueError(f"unknown key '{key}'{did_you_mean(key, known)}")
            return {k: v for k, v in data.items() if not (isinstance(k, str) and k.startswith("_"))}
        return data


def read_text(path: Path, what: str, error: type[ValueError]) -> str:
    """The text of ``path``, or ``error`` naming the file: "f.json: cannot read world file: ..."."""
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read {what} file: {exc.strerror}") from None


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON so that a reader, or a crash, sees the old file or the new one,
    never half of one."""
    partial = path.with_suffix(".partial")
    partial.write_text(json.dumps(data))
    os.replace(partial, path)


def parse_json_object(text: str, source: str, what: str, error: type[ValueError]) -> dict[str, Any]:
    """A JSON object from ``text``, or ``error`` naming ``source`` and the line and column."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(
            f"{source}: not valid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    if not isinstance(data, dict):
        raise error(f"{source}: a {what} must be a JSON object")
    return data


def parse_config_object(
    text: str, source: str, what: str, error: type[ValueError]
) -> dict[str, Any]:
    """A mapping from a JSON file, or from YAML when ``source`` ends in ``.yaml`` or ``.yml``;
    ``error`` names the file and where it stops making sense."""
    if not source.endswith((".yaml", ".yml")):
        return parse_json_object(text, source, what, error)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise error(f"{source}: not valid YAML{where}: {problem}") from None
    if not isinstance(data, dict):
        raise error(f"{source}: a {what} must be a mapping")
    return data


def format_location(loc: tuple[int | str, ...]) -> str:
    """Turn a pydantic error location into 'sim.movers[0].velocity'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def first_error(exc: ValidationError) -> tuple[str, str]:
    """The location and message of the first validation error, for a one-line report."""
    err = exc.errors()[0]
    loc = tuple(p for p in err["loc"] if p not in ("function-after", "function-before"))
    message = err["msg"].removeprefix("Value error, ")
    return format_location(loc), message
