"""A short soak: the mission given its cabinet again and again, every service its own process;
the report has each process's memory and counters, and the growth is computed from them."""

from __future__ import annotations

import pytest

from pico.run import MissionOptions, run_mission
from pico.soak_bench import growth


def test_growth_by_hand():
    assert growth([100.0, 105.0]) == pytest.approx(0.05)
    assert growth([None, 105.0]) is None and growth([100.0, None]) is None


def test_a_short_soak_gives_the_cabinet_again_and_reports_every_process():
    result = run_mission(
        MissionOptions(world="hospital", cabinets=[0], timeout=35.0, soak=True, quiet=True)
    )
    soak = result["soak"]
    assert result["success"], result["reason"]
    assert soak["rounds"] >= 2  # cabinet 0 takes about 10 s: given again after each round
    assert set(soak["processes"]) == {
        "router", "sim", "localizer", "mapper", "planner", "controller", "supervisor",
    }  # fmt: skip
    for name, process in soak["processes"].items():
        first, last = process["rss_mb"]
        assert first is not None and last is not None and 10 < first < 2000, name
        if name != "router":
            assert process["rejected"] == 0 and process["lockstep_timeouts"] == 0, name
    assert result["collisions"] == 0 and result["restarts"] == {}
    with pytest.raises(ValueError, match="hospital"):
        run_mission(MissionOptions(world="escape_small_exit", timeout=5.0, soak=True, quiet=True))
