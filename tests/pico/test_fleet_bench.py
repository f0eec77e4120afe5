"""The fleet bench's summary on hand-made rows: medians per fleet size against the one robot
of the same hospital and against the bound, contacts and deadlocks added up, the target."""

import pytest

from pico.fleet_bench import summary, summary_lines


def row(robots, makespan, one, ratio, *, ok=True, reason="finished", contacts=(0, 0)):
    return {
        "robots_count": robots, "makespan_s": makespan, "one_robot_s": one, "ratio": ratio,
        "success": ok, "reason": reason, "collisions": contacts[0],
        "robot_contacts": contacts[1], "cpu_per_robot": 0.4,
    }  # fmt: skip


def test_medians_per_fleet_size_and_the_three_robot_target():
    rows = [
        row(1, 100.0, 100.0, 1.2), row(3, 40.0, 100.0, 1.5),
        row(1, 80.0, 80.0, 1.1), row(3, 40.0, 80.0, 1.7),
        row(1, 90.0, 90.0, 1.3), row(3, 36.0, 90.0, 1.6),
    ]  # fmt: skip
    got = summary(rows, [1, 3])
    assert got["sizes"]["1"]["vs_one_median"] == 1.0
    assert got["sizes"]["3"]["vs_one_median"] == pytest.approx(0.4)  # 0.4, 0.5, 0.4
    assert got["sizes"]["3"]["vs_bound_median"] == pytest.approx(1.6)
    assert got["three_vs_one_met"] and got["deadlocks"] == 0
    assert "target 0.45, met" in summary_lines({"summary": got})[-1]


def test_a_deadlock_and_contacts_are_counted_and_a_failed_run_has_no_ratio():
    rows = [
        row(1, 100.0, 100.0, 1.2),
        row(3, None, 100.0, None, ok=False, reason="deadlock: no robot at work moved for 10 s"),
        row(2, 70.0, 100.0, 1.4, ok=False, reason="1 contact(s)", contacts=(0, 1)),
    ]
    got = summary(rows, [1, 2, 3])
    assert got["deadlocks"] == 1 and got["robot_contacts"] == 1
    assert got["sizes"]["3"] == {
        "ok": "0/1", "vs_one_median": None, "vs_bound_median": None, "cpu_per_robot_median": 0.4,
    }  # fmt: skip
    assert not got["three_vs_one_met"]


def test_a_run_with_a_robot_killed_counts_apart_from_its_fleet_size():
    rows = [
        row(3, 40.0, 100.0, 1.5),
        {**row(3, 60.0, 100.0, 2.4), "killed": "r2@12.5"},
        {**row(3, None, 100.0, None, ok=False, reason="timeout"), "killed": "r1@4.0"},
    ]
    got = summary(rows, [3])
    assert got["sizes"]["3"]["ok"] == "1/1" and got["sizes"]["3"]["vs_one_median"] == 0.4
    assert got["kills"] == "1/2"
    assert "one robot killed: 1/2" in summary_lines({"summary": got})[-2]
