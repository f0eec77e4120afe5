"""``pico run`` with a kidnapping: every service its own process, lockstep."""

import copy
import csv
import json
import math
import subprocess
import sys

from worlds import load_world


def test_a_robot_carried_off_mid_mission_relocalizes_and_finishes_the_mission(tmp_path):
    raw = copy.deepcopy(load_world("hospital").raw)
    # after cabinet 0 (reached at about 10 s), from the start room into the hallway's far end
    raw["sim"]["teleports"] = [{"at_s": 12.0, "x": 6.0, "y": 4.5, "a": 1.0}]
    world, report, trace = tmp_path / "kidnap.json", tmp_path / "report.json", tmp_path / "t.csv"
    world.write_text(json.dumps(raw))
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", str(world), "--cabinets", "0", "3",
         "--timeout", "120", "--report", str(report), "--trace", str(trace)],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    data = json.loads(report.read_text())
    assert [c["id"] for c in data["cabinets"] if c["reached"]] == [0, 3]
    assert data["collisions"] == 0
    with trace.open() as f:
        rows = [r for r in csv.DictReader(f) if r["est_x"]]
    stamps = [float(r["stamp"]) for r in rows]
    errors = [
        math.hypot(float(r["truth_x"]) - float(r["est_x"]), float(r["truth_y"]) - float(r["est_y"]))
        for r in rows
    ]
    jump = next(i for i, r in enumerate(rows) if float(r["stamp"]) > 12.0)
    assert errors[jump] > 3.0  # carried off: the estimate is far from the truth at once
    assert data["cabinets"][0]["t"] < 12.0 < data["cabinets"][1]["t"]
    # found again within 10 s of simulated time, and right to the end from then on
    found = next(i for i in range(jump, len(rows)) if errors[i] < 0.05)
    assert stamps[found] - 12.0 <= 10.0
    assert max(errors[found:]) < 0.1
