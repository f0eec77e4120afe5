"""Worlds shipped with the project, usable by name (``hospital``, ``escape_small_exit``, ...)."""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_WORLD = "hospital"


def shipped() -> list[str]:
    """Names of the shipped worlds."""
    return sorted(p.stem for p in HERE.glob("*.json"))


def resolve(name_or_path: str | Path) -> Path:
    """A path as given, or the shipped world of that name when no such file exists."""
    path = Path(name_or_path)
    if path.exists() or path.suffix == ".json" or len(path.parts) > 1:
        return path
    candidate = HERE / f"{path.name}.json"
    return candidate if candidate.exists() else path
