"""The hospital supervisor's fault clock (services.supervisor.faults), tick by tick."""

from services.supervisor.faults import FaultClock, FaultStep

NEEDED = frozenset({"localizer", "planner", "controller"})


def up(clock, *names):
    for name in names:
        clock.token(name, True)


def test_a_service_never_seen_up_is_not_waited_for():
    clock = FaultClock(NEEDED)
    up(clock, "localizer")
    step = clock.step(1.0)
    assert not step.waiting and not step.began and not step.resend
    assert clock.waiting_for() == []


def test_a_wait_begins_when_a_token_goes_and_ends_with_its_length_and_a_resend():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller")
    assert not clock.step(1.0).waiting
    clock.token("planner", False)
    began = clock.step(2.5)
    assert began.waiting and began.began and began.missing == ("planner",)
    assert not began.resend  # nothing to send to a service that is gone
    again = clock.step(2.6)
    assert again.waiting and not again.began  # one fault, however long
    up(clock, "planner")
    back = clock.step(4.0)
    assert not back.waiting and back.resend
    assert back.waited_s == 4.0 - 2.5
    assert clock.faults == 1 and clock.since is None


def test_gone_and_back_between_two_ticks_resends_without_a_wait():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller")
    clock.step(1.0)
    clock.token("controller", False)
    up(clock, "controller")  # a restart quicker than a tick
    step = clock.step(1.1)
    assert not step.waiting and step.waited_s is None
    assert step.returned == ("controller",) and step.resend
    assert clock.faults == 0
    assert not clock.step(1.2).resend  # once


def test_two_services_gone_are_one_wait_until_both_are_back():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller")
    clock.step(0.0)
    clock.token("planner", False)
    clock.token("localizer", False)
    assert clock.step(1.0).missing == ("localizer", "planner")
    up(clock, "planner")
    half = clock.step(2.0)
    assert half.missing == ("localizer",) and half.waited_s is None and not half.resend
    up(clock, "localizer")
    assert clock.step(3.0).waited_s == 2.0


def test_a_service_the_mission_does_not_need_is_not_waited_for():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller", "viewer")
    clock.step(0.0)
    clock.token("viewer", False)
    assert not clock.step(1.0).waiting
    up(clock, "viewer")
    assert not clock.step(2.0).resend


def test_a_steady_tick_asks_for_nothing():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller")
    assert clock.step(0.5) == FaultStep(())
    step = clock.step(0.6)
    assert step.missing == () and not step.waiting and not step.began
    assert step.waited_s is None and step.returned == () and not step.resend
    assert clock.since is None and clock.faults == 0


def test_a_first_token_or_a_repeated_one_is_not_a_return():
    clock = FaultClock(NEEDED)
    up(clock, "planner")
    assert clock.returned == set()  # first seen: starting, not back
    up(clock, "planner")
    assert clock.returned == set()  # put again while up: nothing went
    clock.token("planner", False)
    assert clock.alive == set() and clock.seen_alive == {"planner"}
    clock.token("planner", False)  # a second delete changes nothing
    assert clock.alive == set()
    up(clock, "planner")
    assert clock.returned == {"planner"} and clock.alive == {"planner"}
    # a service never seen up whose token is deleted is not missing either
    clock.token("controller", False)
    assert clock.waiting_for() == []


def test_the_missing_services_are_sorted_and_only_the_needed_ones():
    clock = FaultClock(NEEDED)
    up(clock, "planner", "localizer", "controller", "viewer")
    for name in ("planner", "viewer", "controller"):
        clock.token(name, False)
    assert clock.waiting_for() == ["controller", "planner"]
    step = clock.step(3.0)
    assert step == FaultStep(("controller", "planner"), began=True)
    assert step.waiting and clock.since == 3.0 and clock.faults == 1


def test_each_wait_is_counted_and_timed_from_its_own_start():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller")
    clock.step(0.0)
    clock.token("planner", False)
    assert clock.step(1.25).began
    up(clock, "planner")
    assert clock.step(2.0) == FaultStep((), waited_s=0.75, resend=True)
    assert clock.since is None
    clock.token("localizer", False)
    second = clock.step(10.5)
    assert second.began and clock.faults == 2 and clock.since == 10.5
    assert clock.step(11.0) == FaultStep(("localizer",))  # still gone: no new fault
    assert clock.faults == 2
    up(clock, "localizer")
    end = clock.step(13.0)
    assert end.waited_s == 2.5 and end.resend and end.returned == () and not end.began
    assert clock.step(13.1) == FaultStep(())  # the return was taken with the wait's end


def test_a_quick_return_during_another_services_wait_asks_for_no_resend():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller")
    clock.step(0.0)
    clock.token("localizer", False)
    assert clock.step(1.0).began
    clock.token("planner", False)
    up(clock, "planner")  # gone and back between ticks while the localizer is still gone
    step = clock.step(2.0)
    assert step == FaultStep(("localizer",))
    assert clock.returned == set()  # taken off even so, once


def test_a_quick_return_of_a_service_not_needed_asks_for_nothing_and_a_needed_one_once():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller", "viewer")
    clock.step(0.0)
    clock.token("viewer", False)
    up(clock, "viewer")
    clock.token("planner", False)
    up(clock, "planner")
    step = clock.step(1.0)
    assert step == FaultStep((), returned=("planner",), resend=True)
    assert clock.returned == {"viewer"}  # not needed: left where it is, never asked about
    assert clock.step(1.1) == FaultStep(())
    # two needed ones back between the same two ticks: both named, sorted
    clock.token("planner", False)
    clock.token("controller", False)
    up(clock, "planner", "controller")
    assert clock.step(1.2).returned == ("controller", "planner")


def test_waiting_is_whether_anything_is_missing():
    assert FaultStep(("planner",)).waiting
    assert not FaultStep(()).waiting
    assert not FaultStep((), waited_s=1.0, resend=True).waiting
