"""``pico run WORLD --robots 3``: a generated fleet hospital, every service of every robot its
own process, in lockstep; every cabinet shared out once, each judged reached on the truth,
no contact of any kind, and the makespan no shorter than its lower bound."""

import json
import subprocess
import sys

from tests.conftest import refused


def test_three_robots_share_the_cabinets_of_a_generated_hospital(tmp_path):
    world, report = tmp_path / "fleet.json", tmp_path / "report.json"
    made = subprocess.run(
        [sys.executable, "-m", "pico.cli", "world", "fleet", "--seed", "2", "--robots", "3",
         "--cabinets", "6", "--out", str(world)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", str(world), "--robots", "3",
         "--timeout", "120", "--report", str(report)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    data = json.loads(report.read_text())
    assert data["success"] and data["collisions"] == 0 and data["robot_contacts"] == 0
    assert [r["name"] for r in data["robots"]] == ["r1", "r2", "r3"]
    shared = sorted(c["id"] for r in data["robots"] for c in r["cabinets"])
    assert shared == list(range(6))  # every cabinet, once
    assert all(c["reached"] for r in data["robots"] for c in r["cabinets"])
    assert data["makespan_s"] == max(r["time_s"] for r in data["robots"])
    assert data["makespan_s"] >= data["makespan_lower_bound_s"] > 0
    assert "SUCCESS" in result.stdout


def test_a_fleet_run_on_a_world_without_enough_robots_is_refused():
    line = refused(["-m", "pico.cli", "run", "hospital", "--robots", "2"])
    assert "has 0 robots in sim.robots" in line
