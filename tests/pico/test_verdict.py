"""pico run's strict verdict: a run that finished still fails for a collision, a cabinet
announced where the truth says it was not reached, one never reached, or one skipped although
the true world lets the robot reach it."""

from __future__ import annotations

import json
import math

import pytest

from common.world import World, world_from_dict
from pico.evaluation import cabinet_legs
from pico.verdict import verdict_failure
from worlds import load_world, resolve


def result(*cabinets: dict, collisions: int = 0, mission: str = "hospital") -> dict:
    return {"mission": mission, "collisions": collisions, "cabinets": list(cabinets)}


def reached(cabinet: int, t: float) -> dict:
    return {"id": cabinet, "reached": True, "t": t}


def skipped(cabinet: int) -> dict:
    return {"id": cabinet, "reached": False, "t": None, "skipped": "no path"}


@pytest.fixture(scope="module")
def closed_hospital() -> tuple[World, int, int]:
    """The shipped hospital with one door closed that shuts one cabinet in, found by trying
    every door; (world, shut-in cabinet, a cabinet still reachable)."""
    data = json.loads(resolve("hospital").read_text())
    ids = [c.id for c in load_world("hospital").cabinets]
    for door in range(len(data.get("doors", []))):
        data["sim"]["doors_closed"] = [door]
        world = world_from_dict(data, "closed")
        legs = dict(zip(ids, cabinet_legs(world, ids), strict=True))
        shut = [c for c in ids if not math.isfinite(legs[c])]
        open_ = [c for c in ids if math.isfinite(legs[c])]
        if shut and open_:
            return world, shut[0], open_[0]
    pytest.skip("no door of the shipped hospital shuts a cabinet in")


def test_every_cabinet_reached_in_order_without_collision_passes():
    world = load_world("hospital")
    assert verdict_failure(result(reached(0, 10.0), reached(3, 30.0)), world, [0, 3]) is None


def test_a_collision_fails_the_run():
    world = load_world("hospital")
    why = verdict_failure(result(reached(0, 10.0), collisions=1), world, [0])
    assert why == "1 collision(s)"
    escape = result(collisions=2, mission="escape")
    assert verdict_failure(escape, world, []) == "2 collision(s)"


def test_a_skipped_reachable_cabinet_fails_the_run():
    world = load_world("hospital")
    why = verdict_failure(result(reached(0, 10.0), skipped(3)), world, [0, 3])
    assert why is not None and "cabinet 3 was skipped" in why and "reachable" in why


def test_a_cabinet_behind_a_closed_door_may_be_skipped(closed_hospital):
    world, shut, open_ = closed_hospital
    ok = result(reached(open_, 12.0), skipped(shut))
    assert verdict_failure(ok, world, [open_, shut]) is None
    missing = result(reached(open_, 12.0), {"id": shut, "reached": False, "t": None})
    assert verdict_failure(missing, world, [open_, shut]) == f"cabinet {shut} was never reached"


def test_an_announcement_the_truth_does_not_confirm_fails_the_run():
    world = load_world("hospital")
    wrong = {"id": 3, "reached": False, "t": 20.0}
    why = verdict_failure(result(reached(0, 10.0), wrong), world, [0, 3])
    assert why == "cabinets [3] announced but not reached by the truth"


def test_cabinets_out_of_order_fail_the_run():
    world = load_world("hospital")
    why = verdict_failure(result(reached(0, 30.0), reached(3, 10.0)), world, [0, 3])
    assert why == "cabinets visited out of order"


def test_a_cabinet_announced_on_two_visits_fails_but_a_repeated_announcement_does_not():
    from common.messages import Event
    from pico.verdict import announcements

    def said(stamp: float, cabinet: int, visit: int) -> Event:
        return Event(
            stamp=stamp, kind="reached", text="", data={"cabinet": cabinet, "visit": visit}
        )

    # a supervisor restarted while announcing says it again, with the same visit
    first, visits = announcements([said(10.0, 0, 0), said(11.5, 0, 0), said(30.0, 3, 1)])
    assert first == {0: 10.0, 3: 30.0} and visits == {0: {0}, 3: {1}}
    world = load_world("hospital")
    once = dict(reached(0, 10.0), announced=1)
    assert verdict_failure(result(once), world, [0]) is None
    _, visits = announcements([said(10.0, 0, 0), said(40.0, 0, 2)])  # visited again later
    twice = dict(reached(0, 10.0), announced=len(visits[0]))
    assert (
        verdict_failure(result(twice), world, [0])
        == "cabinets [0] announced more often than asked for"
    )
    assert verdict_failure(result(twice), world, [0, 0]) is None  # asked for twice: fine
