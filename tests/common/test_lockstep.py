"""The latency model of exact lockstep: an output of tick k is visible at exactly k + d."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from common.lockstep import (
    OUTPUTS,
    LockstepConfig,
    ProducerClock,
    Tagged,
    TickGate,
    TockInfo,
    producer_of,
    tock_info,
)
from common.messages import Tock


@pytest.mark.parametrize("latency", [1, 2, 5])
def test_an_output_of_tick_k_is_visible_from_k_plus_d_on_and_not_before(latency):
    tagged: Tagged[str] = Tagged(latency)
    k = 10
    tagged.put(k, "made at k")
    for tick in range(k, k + latency):
        tagged.show(tick)
        assert tagged.newest() is None, f"visible at {tick}, before k + d = {k + latency}"
        assert tagged.count == 0
    tagged.show(k + latency)
    assert tagged.newest() == "made at k"
    assert tagged.count == 1


def test_what_arrived_early_stays_hidden_and_the_newest_visible_wins():
    tagged: Tagged[str] = Tagged(2)
    for seq in (3, 4, 5, 6):  # a fast producer is ahead of the consumer
        tagged.put(seq, f"m{seq}")
    tagged.show(6)  # sees tick 4 and before
    assert tagged.newest() == "m4"
    assert tagged.count == 2
    tagged.show(8)
    assert tagged.newest() == "m6"
    assert tagged.count == 4  # the forgotten ones still count


def test_a_late_arrival_of_an_older_tick_does_not_replace_a_newer_one():
    tagged: Tagged[str] = Tagged(1)
    tagged.put(5, "m5")
    tagged.put(4, "m4")  # came later over another route
    tagged.show(10)
    assert tagged.newest() == "m5"


def test_two_messages_of_one_tick_the_later_arrival_is_the_newest():
    tagged: Tagged[str] = Tagged(1)
    tagged.put(3, "first")
    tagged.put(3, "second")
    tagged.show(4)
    assert tagged.newest() == "second"
    assert tagged.count == 2


def test_a_message_without_a_tick_is_visible_at_once():
    tagged: Tagged[str] = Tagged(3)
    tagged.show(10)
    tagged.put(None, "from a tool")
    assert tagged.newest() == "from a tool"


def test_a_tick_is_complete_only_with_the_due_tock_and_every_message_it_counts():
    clock = ProducerClock("planner", latency=2)
    assert clock.complete(1, {"path": 0})  # nothing can be due before tick 0
    assert not clock.complete(7, {"path": 0})  # no tock of tick 5 yet
    clock.put(TockInfo(0, {"path": 0}))  # the run's first tick: nothing came before it
    clock.put(TockInfo(4, {"path": 1}))
    assert not clock.complete(7, {"path": 1})
    clock.put(TockInfo(5, {"path": 2}))
    assert not clock.complete(7, {"path": 1})  # the tock of 5 counts a second path
    assert clock.complete(7, {"path": 2})
    clock.put(TockInfo(6, {"path": 3}))  # ahead: not due at 7
    assert clock.complete(7, {"path": 2})
    assert clock.due(7) == TockInfo(5, {"path": 2})


def test_a_skipped_tick_is_complete_with_a_later_tock():
    clock = ProducerClock("localizer", latency=1)
    clock.put(TockInfo(0, {"pose": 1}))
    clock.put(TockInfo(3, {"pose": 3}))
    clock.put(TockInfo(5, {"pose": 4}))  # tick 4's scan was dropped
    assert clock.complete(5, {"pose": 3})
    assert clock.due(5) == TockInfo(3, {"pose": 3})


def test_requests_are_handed_out_once_at_the_tick_they_become_visible():
    clock = ProducerClock("supervisor", latency=1)
    clock.put(TockInfo(2, {}, (("planner", {"cmd": "replan"}), ("mapper", {"cmd": "reset"}))))
    clock.put(TockInfo(3, {}, (("planner", {"cmd": "replan", "fine": True}),)))
    assert clock.new_requests(2) == []
    assert clock.new_requests(3) == [("planner", {"cmd": "replan"}), ("mapper", {"cmd": "reset"})]
    assert clock.new_requests(3) == []
    assert clock.new_requests(4) == [("planner", {"cmd": "replan", "fine": True})]


def test_a_restart_of_the_simulator_forgets_the_tocks_of_the_old_run():
    clock = ProducerClock("localizer", latency=1)
    for seq in range(1000, 1010):
        clock.put(TockInfo(seq, {"pose": seq}))
    clock.put(TockInfo(0, {"pose": 1}))
    assert list(clock.tocks) == [0]


def test_the_config_refuses_unknown_services_and_a_controller_latency_other_than_one():
    assert LockstepConfig().latency("planner") == 1
    assert LockstepConfig.model_validate({"planner": 3}).latency("planner") == 3
    with pytest.raises(ValidationError, match="did you mean 'planner'"):
        LockstepConfig.model_validate({"planer": 3})
    with pytest.raises(ValidationError):
        LockstepConfig.model_validate({"controller": 2})
    with pytest.raises(ValidationError):
        LockstepConfig.model_validate({"mapper": 0})


def test_every_output_key_has_one_producer():
    keys = [key for outputs in OUTPUTS.values() for key in outputs]
    assert len(keys) == len(set(keys))
    assert producer_of("pose") == "localizer"
    assert producer_of("event/emergency_stop") == "controller"
    assert producer_of("scan") is None


def test_a_consumer_that_came_in_late_does_not_wait_for_what_was_sent_before_it_listened():
    clock = ProducerClock("localizer", latency=1)
    clock.put(TockInfo(500, {"pose": 501}))  # 501 poses went out before this consumer listened
    assert clock.complete(501, {"pose": 0})
    clock.put(TockInfo(501, {"pose": 502}))
    assert not clock.complete(502, {"pose": 0})  # the pose of 501 is on its way
    assert clock.complete(502, {"pose": 1})


def test_a_restarted_producer_counts_from_zero_again():
    clock = ProducerClock("planner", latency=1)
    clock.put(TockInfo(0, {"path": 0}))
    clock.put(TockInfo(1, {"path": 3}))
    assert clock.complete(2, {"path": 3})
    clock.put(TockInfo(40, {"path": 1}))  # its new life has sent one path, which has come
    assert clock.complete(41, {"path": 4})
    clock.put(TockInfo(41, {"path": 2}))
    assert not clock.complete(42, {"path": 4})
    assert clock.complete(42, {"path": 5})


def test_after_a_dropped_scan_the_tick_before_it_is_what_is_due():
    clock = ProducerClock("supervisor", latency=1)
    clock.put(TockInfo(0, {"goal": 1}))
    clock.put(TockInfo(4, {"goal": 1}))
    # tick 5's scan was dropped: no one handles tick 5, so at 6 the tock of 4 is enough
    assert not clock.complete(6, {"goal": 1})
    assert clock.complete(6, {"goal": 1}, ran=4)


def gate_with(run: set[str], **latency: int) -> TickGate:
    return TickGate(LockstepConfig(**latency), frozenset(run))


def test_the_next_tick_waits_for_each_tock_due_at_it_and_no_other():
    gate = gate_with({"localizer", "mapper"}, mapper=2)
    for tick in range(3):
        gate.sent(tick)
    assert gate.waiting(1) == ["localizer"]  # the mapper's tick 0 is not due before tick 2
    gate.put("localizer", TockInfo(0, {"pose": 1}))
    assert gate.waiting(1) == []
    assert gate.waiting(2) == ["localizer", "mapper"]
    gate.put("mapper", TockInfo(0, {"grid": 1}))
    gate.put("localizer", TockInfo(1, {"pose": 2}))
    assert gate.waiting(2) == []
    assert gate.waiting(2, skip=frozenset({"mapper"})) == []


def test_a_scan_that_did_not_go_out_is_not_waited_for():
    gate = gate_with({"localizer"})
    gate.sent(0)
    gate.sent(2)  # tick 1's scan was dropped: no one handles it
    gate.put("localizer", TockInfo(0, {"pose": 1}))
    assert gate.waiting(2) == []  # the newest tick up to 1 that went out is 0
    assert gate.waiting(3) == ["localizer"]


def test_the_clock_shows_a_tock_exactly_d_ticks_later_with_its_requests_once():
    gate = gate_with({"supervisor"}, supervisor=3)
    request = {"service": "planner", "request": {"cmd": "replan"}}
    gate.put("supervisor", TockInfo(4, {"goal": 2}, (("planner", {"cmd": "replan"}),)))
    assert gate.clock(6) == {"tocks": {}, "requests": []}
    assert gate.clock(7) == {"tocks": {"supervisor": {"seq": 4, "sent": {"goal": 2}}},
                             "requests": [request]}  # fmt: skip
    assert gate.clock(8)["requests"] == []  # handed out once
    assert gate.clock(8)["tocks"]["supervisor"]["seq"] == 4  # still the newest visible


def test_tick_0_waits_until_every_service_of_the_run_said_it_is_ready():
    gate = gate_with({"controller", "supervisor"})
    assert gate.unheard() == ["controller", "supervisor"]
    gate.put("controller", TockInfo(-1, {}))
    gate.put("viewer", TockInfo(-1, {}))  # not a lockstep service: ignored
    assert gate.unheard() == ["supervisor"]
    gate.sent(0)
    assert gate.waiting(1) == ["controller", "supervisor"]  # ready is not done with tick 0


def test_a_service_outside_the_run_is_waited_for_once_it_has_tocked():
    gate = gate_with(set())
    gate.sent(0)
    assert gate.waiting(1) == []
    gate.put("planner", TockInfo(0, {"path": 0}))
    gate.sent(1)
    assert gate.waiting(2) == ["planner"]


def test_after_a_loss_and_a_resync_later_tocks_are_complete_again():
    clock = ProducerClock("localizer", latency=0)
    clock.put(TockInfo(10, {"pose": 3}))
    assert clock.complete(10, {"pose": 3})
    clock.put(TockInfo(11, {"pose": 4}))
    assert not clock.complete(11, {"pose": 3})  # pose 4 was lost on the way
    clock.resync({"pose": 3})
    assert clock.complete(11, {"pose": 3})
    clock.put(TockInfo(12, {"pose": 5}))
    assert not clock.complete(12, {"pose": 3})  # the next one is waited for as before
    assert clock.complete(12, {"pose": 4})


def test_a_tock_relays_only_the_requests_its_sender_may_make():
    """The topic table says who controls whom, as it does for the router's access control."""
    tock = Tock(service="supervisor", seq=3, sent={}, requests=[
        {"service": "planner", "request": {"cmd": "replan"}},
        {"service": "sim", "request": {"cmd": "teleport", "x": 1.0, "y": 1.0}},
    ])  # fmt: skip
    assert tock_info(tock).requests == (("planner", {"cmd": "replan"}),)
    forged = tock.model_copy(update={"service": "controller"})
    assert tock_info(forged).requests == ()
