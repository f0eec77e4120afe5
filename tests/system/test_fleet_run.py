"""``pico run WORLD --robots 3``: a generated fleet hospital, every service of every robot its
own process and the fleet manager too, in lockstep. One robot's whole stack is killed 5 s in:
the fleet manager gives its cabinets to the other two, and every cabinet is still visited,
each judged reached on the truth, with no contact of any kind."""

import json
import subprocess
import sys

from tests.conftest import refused


def test_three_robots_share_the_cabinets_and_two_finish_when_one_is_killed(tmp_path):
    world, report = tmp_path / "fleet.json", tmp_path / "report.json"
    made = subprocess.run(
        [sys.executable, "-m", "pico.cli", "world", "fleet", "--seed", "2", "--robots", "3",
         "--cabinets", "6", "--out", str(world)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", str(world), "--robots", "3",
         "--kill-robot", "r2@5", "--timeout", "120", "--report", str(report)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    data = json.loads(report.read_text())
    assert data["success"] and data["collisions"] == 0 and data["robot_contacts"] == 0
    robots = {r["name"]: r for r in data["robots"]}
    assert list(robots) == ["r1", "r2", "r3"] and data["retired"] == ["r2"]
    assert robots["r2"]["cabinets"] == [] and robots["r2"]["time_s"] is None  # killed at once
    visits = sorted(c["id"] for r in data["robots"] for c in r["cabinets"])
    assert visits == list(range(6))  # every cabinet, once, by r1 or r3
    assert all(c["reached"] for r in data["robots"] for c in r["cabinets"])
    for name in ("r1", "r3"):  # each visited what the fleet gave it in the end, in order
        assert [c["id"] for c in robots[name]["cabinets"]] == robots[name]["route"]
    assert data["makespan_s"] == max(robots[n]["time_s"] for n in ("r1", "r3"))
    assert data["makespan_s"] >= data["makespan_lower_bound_s"] > 0
    assert "SUCCESS" in result.stdout


def test_a_fleet_run_on_a_world_without_enough_robots_is_refused():
    line = refused(["-m", "pico.cli", "run", "hospital", "--robots", "2"])
    assert "has 0 robots in sim.robots" in line
