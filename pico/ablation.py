"""``pico bench ablation``: what each departure from the seed's design buys.

Every improvement of this stack over the seed is a named group of config keys whose seed values
are in ``deploy/profiles/seed.json`` and whose values today are in ``default.json``. The bench
runs the seed profile, the seed with each improvement turned on alone, the default profile, and
the default with each improvement turned off alone, each on the escape bench's rooms and the
hospital bench's scenarios (only the missions the improvement touches), and prints one row per
run: success, collisions, median and max time against the lower bound, min clearance.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pico.profiles import get_key, read_profile, with_key

Mission = str  # "escape" or "hospital"
# a run whose robot stands still this long (s, simulated) has failed: the seed's field holds
# it in an equilibrium for good, and the suites need not wait for their timeouts (a hospital
# robot may wait for a plan a while)
ABLATION_STILL_S = {"escape": 10.0, "hospital": 30.0}
ABLATION_HOSPITAL_TIMEOUT_S = 300.0  # s simulated (the hospital bench's: 400; its slowest 157)


@dataclass(frozen=True)
class Improvement:
    """A departure from the seed: its config keys (``section.key``) and the missions it acts in."""

    name: str
    keys: tuple[str, ...]
    missions: tuple[Mission, ...]
    what: str  # today's way, in a few words


IMPROVEMENTS = (
    Improvement("fit", ("supervisor.features.fit",), ("escape",), "total least squares"),
    Improvement("exits", ("supervisor.exits.detector",), ("escape",), "jamb rules"),
    Improvement("scan_turn", ("supervisor.escape.scan_turn",), ("escape",), "turn 2.4 rad"),
    Improvement("explore", ("supervisor.escape.explore",), ("escape",), "the far 30 %"),
    Improvement("targeting", ("supervisor.escape.targeting",), ("escape",), "the chosen mouth"),
    Improvement("reached", ("supervisor.escape.reached",), ("escape",), "by depth"),
    Improvement("look_around", ("supervisor.escape.look_around",), ("escape",), "look around"),
    Improvement(
        "sideways", ("supervisor.escape.sideways_below",), ("escape",), "narrow mouths sideways"
    ),
    Improvement(
        "repulsion", ("controller.field.repulsion",), ("escape", "hospital"), "weighted mean"
    ),
    Improvement(
        "reach",
        ("controller.field.influence", "controller.field.escape_influence"),
        ("escape", "hospital"),
        "0.5 m",
    ),
    Improvement(
        "envelope",
        (
            "controller.field.envelope",
            "controller.field.heading",
            "controller.field.blind_scale",
            "controller.field.heading_gain",
            "controller.field.near_heading_gain",
            "controller.field.turn_margin",
            "controller.field.memory_s",
            "controller.field.diagonal_to",
            "controller.rope.rope_clearance",
        ),
        ("escape", "hospital"),
        "the caps' box, diagonal",
    ),
    Improvement("face", ("controller.rope.face_radius",), ("hospital",), "turn while driving"),
    Improvement("recovery", ("controller.rope.recovery",), ("hospital",), "nearest point"),
    Improvement("astar", ("planner.engine",), ("hospital",), "pyastar2d"),
    Improvement("recovery_plan", ("supervisor.hospital.recovery_plan",), ("hospital",), "fine"),
)


@dataclass(frozen=True)
class Row:
    """One configuration of the ablation: its label and its whole config file."""

    label: str
    config: dict[str, Any]
    missions: tuple[Mission, ...]


def rows(
    seed: dict[str, Any],
    default: dict[str, Any],
    improvements: tuple[Improvement, ...] = IMPROVEMENTS,
    missions: tuple[Mission, ...] = ("escape", "hospital"),
    sides: tuple[str, ...] = ("seed", "default"),
    bases: bool = True,
) -> list[Row]:
    """The seed, the seed plus each improvement, the default, the default minus each (of
    ``sides``: either half alone if asked; ``bases`` False leaves out the seed's and the
    default's own rows); a row runs the missions its improvement acts in (of ``missions``).
    KeyError names a key that a profile does not set."""

    def switched(base: dict[str, Any], other: dict[str, Any], imp: Improvement) -> dict[str, Any]:
        for key in imp.keys:
            base = with_key(base, key, get_key(other, key))
        return base

    acting = [(imp, tuple(m for m in missions if m in imp.missions)) for imp in improvements]
    acting = [(imp, acts) for imp, acts in acting if acts]
    out: list[Row] = []
    if "seed" in sides:
        out += [Row("seed", seed, missions)] if bases else []
        out += [
            Row(f"seed + {imp.name} ({imp.what})", switched(seed, default, imp), acts)
            for imp, acts in acting
        ]
    if "default" in sides:
        out += [Row("default", default, missions)] if bases else []
        out += [
            Row(f"default - {imp.name}", switched(default, seed, imp), acts) for imp, acts in acting
        ]
    return out


def row_figures(summary: dict[str, Any], total_key: str) -> dict[str, Any]:
    """A suite's summary as the ablation's columns."""
    return {
        "ok": f"{summary['succeeded']}/{summary[total_key]}",
        "collisions": summary["collisions"],
        "median_ratio": summary["median_ratio"],
        "max_ratio": summary["max_ratio"],
        "min_clearance_m": summary["min_clearance_m"],
    }


def format_ratio(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.2f}"


def table_line(label: str, mission: str, figures: dict[str, Any]) -> str:
    return (
        f"| {label} | {mission} | {figures['ok']} | {figures['collisions']} "
        f"| {format_ratio(figures['median_ratio'])} | {format_ratio(figures['max_ratio'])} "
        f"| {figures['min_clearance_m']:.3f} |"
    )


Suite = Callable[[Mission, Path, Path], dict[str, Any]]  # (mission, config, report) -> summary


def run_ablation(
    suite: Suite,
    only: tuple[str, ...] = (),
    missions: tuple[Mission, ...] = ("escape", "hospital"),
    report: Path | None = None,
    sides: tuple[str, ...] = ("seed", "default"),
    bases: bool = True,
) -> list[dict[str, Any]]:
    """Every row (``only``: those improvements), each mission through ``suite``; prints the
    table as it goes (markdown, for the README) and returns its rows."""
    chosen = tuple(i for i in IMPROVEMENTS if not only or i.name in only)
    table = rows(read_profile("seed"), read_profile("default"), chosen, missions, sides, bases)
    workdir = Path(tempfile.mkdtemp(prefix="pico-bench-ablation-"))
    runs = sum(len(r.missions) for r in table)
    print(f"pico bench ablation: {len(table)} configurations, {runs} suites", flush=True)
    print("| configuration | mission | ok | coll | median | max | clear_m |")
    print("|---|---|---|---|---|---|---|", flush=True)
    out: list[dict[str, Any]] = []
    for k, row in enumerate(table):
        config = workdir / f"row-{k}.json"
        config.write_text(json.dumps(row.config, indent=1) + "\n")
        for mission in row.missions:
            summary = suite(mission, config, workdir / f"row-{k}-{mission}.json")
            total = "rooms" if mission == "escape" else "scenarios"
            figures = row_figures(summary, total)
            out.append({"configuration": row.label, "mission": mission, **figures})
            print(table_line(row.label, mission, figures), flush=True)
            if report is not None:
                report.write_text(json.dumps(out, indent=2, default=str) + "\n")
    return out
