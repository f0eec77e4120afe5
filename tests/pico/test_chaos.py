"""The chaos bench's plan, the ``--kill`` schedule and the recovery time, by hand."""

from __future__ import annotations

import pytest

from common.roster import mission_services
from pico.chaos_bench import FIRST_KILL_S, LAST_KILL_SHARE, chaos_plan
from pico.evaluation import recovery_s
from pico.run import Kill, parse_kill


def test_a_plan_kills_each_service_once_at_seeded_moments_in_order():
    plan = chaos_plan(7, 40.0, 5, router_share=0.0)
    assert sorted(k.service for k in plan) == sorted(mission_services("hospital"))
    times = [k.at_s for k in plan]
    assert times == sorted(times)
    assert times[0] >= FIRST_KILL_S and times[-1] <= LAST_KILL_SHARE * 40.0
    assert chaos_plan(7, 40.0, 5, 0.0) == plan and chaos_plan(8, 40.0, 5, 0.0) != plan
    twice = chaos_plan(7, 40.0, 10)
    assert all(sum(k.service == s for k in twice) == 2 for s in mission_services("hospital"))


def test_some_plans_kill_the_router_once_besides_every_service():
    plans = [chaos_plan(seed, 40.0, 5) for seed in range(40)]
    routers = [sum(k.service == "router" for k in plan) for plan in plans]
    assert set(routers) == {0, 1} and 10 <= sum(routers) <= 30  # about half of the seeds
    for plan, router in zip(plans, routers, strict=True):
        assert len(plan) == 5 + router
        assert [k.at_s for k in plan] == sorted(k.at_s for k in plan)
        assert all(FIRST_KILL_S <= k.at_s <= LAST_KILL_SHARE * 40.0 for k in plan)
    # the services' kills are the same with or without the router's
    assert [k for k in chaos_plan(3, 40.0, 5) if k.service != "router"] == chaos_plan(
        3, 40.0, 5, 0.0
    )


def test_a_kill_is_parsed_and_checked():
    run = mission_services("hospital")
    assert parse_kill("planner@12.5", run) == Kill("planner", 12.5)
    with pytest.raises(ValueError, match=r"'planer' is not a service of this run .*'planner'"):
        parse_kill("planer@3", run)
    assert parse_kill("supervisor@POSITIONING", run) == Kill("supervisor", when="POSITIONING")
    assert parse_kill("supervisor@reached", run).due(0.0, "IDLE", 1)
    with pytest.raises(ValueError, match="not SERVICE@SECONDS"):
        parse_kill("planner@soon", run)
    with pytest.raises(ValueError, match="0 s or later"):
        parse_kill("planner@-1", run)
    with pytest.raises(ValueError, match=r"no supervisor state 'POSITONING' .*'POSITIONING'"):
        parse_kill("controller@POSITONING", run)  # a typo would never kill
    with pytest.raises(ValueError, match="'sim' is not a service"):  # the world is not killed
        parse_kill("sim@3", run)
    assert parse_kill("router@4", [*run, "router"]) == Kill("router", 4.0)


def test_recovery_is_to_the_first_tick_under_way_and_moving():
    # a fault at tick 30: the supervisor recovers at 33, drives from 36, and the robot has
    # moved 2 cm by tick 39 (1 cm a tick from 37 on)
    states = {t: "EXECUTING" for t in range(0, 31)}
    states.update({31: "RECOVERING", 32: "RECOVERING", 33: "PLANNING"})
    states.update({t: "EXECUTING" for t in range(34, 50)})
    positions = {t: (1.0, 2.0, 0.5) for t in range(0, 37)}
    positions.update({t: (1.0 + 0.01 * (t - 36), 2.0, 0.5) for t in range(37, 50)})
    assert recovery_s(30, states, positions, 30.0) == pytest.approx((38 - 30) / 30, abs=1e-3)
    assert recovery_s(30, {31: "RECOVERING"}, positions, 30.0) is None
    assert recovery_s(30, {31: "RECOVERING", 32: "FINISHED"}, positions, 30.0) == 0.067
    # a turn on the spot (positioning at a cabinet) counts too: 0.05 rad by tick 35
    turning = {t: (1.0, 2.0, 0.5 + 0.01 * max(0, t - 30)) for t in range(0, 50)}
    assert recovery_s(30, states, turning, 30.0) == pytest.approx((35 - 30) / 30, abs=1e-3)
