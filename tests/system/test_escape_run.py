"""``pico run`` on a seed room: router, sim, controller and supervisor as separate processes."""

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from common.geometry import box_polygon
from pico.run import TRACE_HEADER
from tests.conftest import refused
from worlds import load_world


def test_pico_run_escapes_in_lockstep_and_writes_report_and_trace(tmp_path):
    report, trace = tmp_path / "report.json", tmp_path / "trace.csv"
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", "escape_small_exit", "--mission", "escape",
         "--lockstep", "--timeout", "60", "--report", str(report), "--trace", str(trace)],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    data = json.loads(report.read_text())
    assert data["success"] and data["reason"] == "finished" and data["collisions"] == 0
    for key in ("sim_time_s", "wall_time_s", "min_clearance_m", "path_length_m", "lower_bound_s",
                "escape", "realtime_factor", "latency_ms"):  # fmt: skip
        assert key in data
    assert data["escape"]["finish_t"] == data["sim_time_s"]
    # the same shortest path over 0.5 m/s and over the caps' best, 0.5 * sqrt(2) m/s
    bound_05 = data["lower_bound_05_s"]
    assert bound_05 == pytest.approx(data["lower_bound_s"] * math.sqrt(2), abs=2e-3)
    assert data["sim_time_s"] > data["lower_bound_s"]
    with trace.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == TRACE_HEADER
    assert len(rows) - 1 == round(data["sim_time_s"] * 30) + 1
    # check the finish with our own geometry: the last truth's footprint is past the line y = 7
    world = load_world("escape_small_exit")
    last = [float(v) for v in rows[-1][1:4]]
    assert np.all(box_polygon(*last, 0.2, 0.4)[:, 1] > world.sim.finish[0][1])
    assert rows[-2][13] in ("EXECUTING", "REACHED")


def test_pico_run_refuses_a_bad_world_with_one_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"points": [], "walls": [], "sim": {"finsh": [[0, 0], [1, 0]]}}')
    line = refused(["-m", "pico.cli", "run", str(bad)])
    assert str(bad) in line and "did you mean 'finish'" in line


def test_the_seed_profile_reaches_every_service_and_its_field_holds_the_robot_off(tmp_path):
    # the seed's repulsive field, scaled to length 1 whenever any point is in reach, cancels the
    # attraction in front of the exit's wall: the robot stops a metre or more from every wall
    # (the default profile passes within 5 cm of the jambs, the test above)
    report = tmp_path / "report.json"
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "run", "escape_small_exit", "--profile", "seed",
         "--timeout", "20", "--report", str(report)],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert result.returncode == 1, result.stdout + result.stderr  # it does not get out
    assert "profile seed" in result.stdout
    data = json.loads(report.read_text())
    assert data["profile"] == "seed" and data["reason"] == "timeout"
    assert data["collisions"] == 0 and data["min_clearance_m"] > 0.5
    assert data["path_length_m"] > 0.5  # it did set off towards the exit
