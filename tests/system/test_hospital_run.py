"""``pico run`` on the shipped hospital: every service its own process, lockstep, two cabinets."""

import csv
import json
import math
import subprocess
import sys

import cv2

from common.geometry import wrap_angle
from tests.conftest import refused
from worlds import load_world


def test_pico_run_visits_two_cabinets_in_lockstep(tmp_path):
    report, trace, snapshots = tmp_path / "report.json", tmp_path / "trace.csv", tmp_path / "snaps"
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", "hospital", "--cabinets", "0", "3",
         "--timeout", "120", "--report", str(report), "--trace", str(trace),
         "--snapshots", str(snapshots), "--video", str(tmp_path / "run.mp4")],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    data = json.loads(report.read_text())
    assert data["success"] and data["collisions"] == 0 and data["mission"] == "hospital"
    assert [c["id"] for c in data["cabinets"]] == [0, 3]
    assert all(c["reached"] for c in data["cabinets"])
    assert data["localization"]["rms_xy_m"] < 0.03
    # judge the cabinets again from the trace, with the contract's test written out here
    with trace.open() as f:
        rows = {round(float(r["stamp"]) * 30): r for r in csv.DictReader(f)}
    world = load_world("hospital")
    for entry in data["cabinets"]:
        row = rows[round(entry["t"] * 30)]
        cabinet = world.cabinets[entry["id"]]
        tx, ty, ta = cabinet.target
        x, y, a = float(row["truth_x"]), float(row["truth_y"]), float(row["truth_a"])
        n = cabinet.front_normal
        half = cabinet.front_length / 2
        assert abs((x - tx) * n[0] + (y - ty) * n[1]) <= half
        assert abs(-(x - tx) * n[1] + (y - ty) * n[0]) <= half
        assert abs(wrap_angle(a - ta)) <= 0.2
        assert abs(math.hypot(x - tx, y - ty) - entry["pos_err_m"]) < 1e-3
    # one pair of views per reached cabinet, and a video of the whole run
    names = sorted(p.name for p in snapshots.glob("*.png"))
    assert [n.split("_")[0] + "_" + n.rsplit("_", 1)[1] for n in names] == [
        "cabinet0_map.png", "cabinet0_pov.png", "cabinet3_map.png", "cabinet3_pov.png",
    ]  # fmt: skip
    video = cv2.VideoCapture(str(tmp_path / "run.mp4"))
    frames = int(video.get(cv2.CAP_PROP_FRAME_COUNT))
    assert frames >= 10 and video.read()[0]
    assert "cabinet 0: reached" in result.stdout and "SUCCESS" in result.stdout


def test_unknown_cabinet_ids_are_refused_before_anything_starts():
    line = refused(["-m", "pico.cli", "run", "hospital", "--cabinets", "0", "9"])
    assert "no cabinet 9" in line
